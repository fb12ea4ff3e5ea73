"""One problem end to end: the boundary-layer regulators, the exact optimum, learning, and the composites in
closed loop against the optimum.

``sprl solve`` (:func:`sprl.solve_problem`), studies (``sprl sweep``) and the reproduction run problems
through :func:`run_problem`: one set of caught errors (a learning failure on the data leaves the model-based
results standing; invalid input raises), one set of Riccati solves (the regulators' gains serve the exact
solver too), and the composites' checks against their theory (:attr:`sprl.Metrics.warnings`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from .composite import ClosedLoop, CompositeGains, Form, Metrics, as_form, compare, simulate_composite
from .errors import LEARNING_ERRORS, SprlError
from .exact import ExactSolution, solve_exact
from .layers import Regulator, initial_regulator, terminal_regulator
from .learning import LearningOptions, LearningResult, learn_regulators
from .problem import Problem

__all__ = ["LEARNING_ERRORS", "Run", "run_problem", "as_loop_dict"]

Progress = Callable[[str], None]


@dataclass(frozen=True)
class Run:
    """A problem's results.

    Attributes
    ----------
    problem : Problem
    exact : ExactSolution
    initial, terminal : Regulator
        The model's boundary-layer regulators.
    model : CompositeGains
    learned : LearningResult or None
        None when learning was not asked for or learned neither regulator; a partial result (one
        regulator and the other's error) when one side failed.
    learning_error : SprlError or None
        Why learning did not deliver both regulators (a failed side's error), else None.
    loops : dict of str to ClosedLoop
        The composites run, by the key they were asked under.
    metrics : dict of str to Metrics
        Each loop against the exact optimum.
    seconds : dict of str to float
        ``exact``, ``learning`` and ``total``.
    """

    problem: Problem
    exact: ExactSolution
    initial: Regulator
    terminal: Regulator
    model: CompositeGains
    learned: LearningResult | None
    learning_error: SprlError | None
    loops: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)

    @property
    def warnings(self) -> list[str]:
        """Every composite's warnings, prefixed with its key."""
        return [f"{key}: {w}" for key, m in self.metrics.items() for w in m.warnings]


def run_problem(
    problem: Problem,
    *,
    options: LearningOptions | None = None,
    learning: bool = True,
    composites: Mapping[str, tuple[str, str | Form]] | None = None,
    points: int = 201,
    loop_points: int = 2001,
    progress: Progress | None = None,
) -> Run:
    """Solves ``problem`` end to end.

    Parameters
    ----------
    problem : Problem
    options : LearningOptions, optional
        The learning options (defaults if absent).
    learning : bool
        Learn both regulators from exploration of the plant.
    composites : mapping of key to (source, form)
        The closed loops to run: source ``"model"`` or ``"learned"`` (skipped when learning did not
        deliver both regulators) in a form. Default: the feedback form of each source.
    points : int
        Samples of the exact optimum.
    loop_points : int
        About this many samples of each closed loop per segment of equal steps.
    progress : callable, optional
        Called with a line before each phase.

    Returns
    -------
    Run
    """
    say = progress or (lambda s: None)
    start = time.perf_counter()
    composites = (
        composites if composites is not None else {"model": ("model", "feedback"), "learned": ("learned", "feedback")}
    )
    ra, rb = initial_regulator(problem), terminal_regulator(problem)
    model = CompositeGains.from_regulators(ra, rb)
    # The closed loops' step budgets first (their grids are cheap): a horizon too long for them is refused
    # in milliseconds, not after the exact solve and the learning (T = 1e6 failed after 35 s).
    for _, form in composites.values():
        problem.core.closed_loop_grid(model.core, as_form(form).name, points=loop_points)
    say("exact optimum (Riccati dichotomy)")
    t0 = time.perf_counter()
    exact = solve_exact(problem, points=max(int(points), 2), gains=(ra.K, rb.K))
    seconds = {"exact": time.perf_counter() - t0}
    learned, error = None, None
    if learning:
        say("learning both regulators from exploration")
        t0 = time.perf_counter()
        try:
            learned = learn_regulators(problem, options or LearningOptions())
        except LEARNING_ERRORS as exc:
            error = exc
        else:
            # One regulator learned, the other not: the learned composite needs both.
            error = next(iter(learned.errors.values()), None)
        seconds["learning"] = time.perf_counter() - t0
    complete = learned is not None and learned.complete
    sources = {"model": model, "learned": learned.composite_gains() if complete else None}
    loops, metrics = {}, {}
    say("composites in closed loop")
    for key, (source, form) in composites.items():
        gains = sources[source]
        if gains is None:
            continue
        loops[key] = simulate_composite(problem, gains, form=as_form(form), points=loop_points)
        metrics[key] = compare(loops[key], exact)
    seconds["total"] = time.perf_counter() - start
    return Run(problem, exact, ra, rb, model, learned, error, loops, metrics, seconds)


def as_loop_dict(loop: ClosedLoop, metrics: Metrics, points: int) -> dict:
    """A closed loop's metrics (with their warnings) and its trajectory, about ``points`` samples: the one
    serialization of a composite (the JSON's ``M``)."""
    out = metrics.as_dict()
    step = max(1, (len(loop.t) - 1) // max(points - 1, 1))
    idx = np.unique(np.r_[np.arange(0, len(loop.t), step), len(loop.t) - 1])
    out.update(form=loop.form, t=loop.t[idx].tolist(), x=loop.x[idx].tolist(), u=loop.u[idx].tolist())
    return out
