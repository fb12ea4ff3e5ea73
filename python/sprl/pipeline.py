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

from . import _core
from .composite import ClosedLoop, CompositeGains, Form, Metrics, as_form, as_order, compare, simulate_composite
from .errors import LEARNING_ERRORS, AssumptionError, InvalidArgumentError, SprlError
from .exact import ExactSolution, solve_exact
from .layers import Regulator, initial_regulator, terminal_regulator
from .learning import LearningOptions, LearningResult, learn_regulators
from .problem import Problem

__all__ = ["LEARNING_ERRORS", "Run", "run_problem", "as_loop_dict", "SOURCES"]

#: Where a composite's gains come from.
SOURCES = ("model", "learned")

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
    loop_errors : dict of str to SprlError
        The composites asked for that could not be built, by key (a second-order composite refused at a
        short horizon, or whose learned drift rates the data do not identify), with why.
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
    loop_errors: dict = field(default_factory=dict)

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
    composites : mapping of key to (source, form) or (source, form, order)
        The closed loops to run: source ``"model"`` or ``"learned"`` (skipped when learning did not
        deliver both regulators) in a form, of order 1 (the default) or 2 (:meth:`CompositeGains.second_order`;
        one that cannot be built is skipped with its error in :attr:`Run.loop_errors`). Default: the feedback
        form of each source.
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
    specs = {key: _spec(key, spec) for key, spec in composites.items()}
    ra, rb = initial_regulator(problem), terminal_regulator(problem)
    model = CompositeGains.from_regulators(ra, rb)
    # The closed loops' step budgets first (their grids are cheap): a horizon too long for them is refused
    # in milliseconds, not after the exact solve and the learning (T = 1e6 failed after 35 s).
    for _, form, _ in specs.values():
        problem.core.closed_loop_grid(model.core, form.name, points=loop_points)
    say("exact optimum (Riccati dichotomy)")
    t0 = time.perf_counter()
    exact = solve_exact(problem, points=max(int(points), 2), gains=(ra.K, rb.K))
    seconds = {"exact": time.perf_counter() - t0}
    learned, error = None, None
    if learning:
        say("learning both regulators from exploration")
        t0 = time.perf_counter()
        try:
            learned = learn_regulators(problem, options or LearningOptions(), progress=say)
        except LEARNING_ERRORS as exc:
            error = exc
        else:
            # One regulator learned, the other not: the learned composite needs both.
            error = next(iter(learned.errors.values()), None)
        seconds["learning"] = time.perf_counter() - t0
    complete = learned is not None and learned.complete
    builders = {
        "model": lambda order: model if order == 1 else CompositeGains.from_problem(problem, order=order),
        "learned": lambda order: learned.composite_gains(order) if complete else None,
    }
    built: dict = {}
    loops, metrics, loop_errors = {}, {}, {}
    say("composites in closed loop")
    for key, (source, form, order) in specs.items():
        try:
            if (source, order) not in built:
                built[source, order] = builders[source](order)
            gains = built[source, order]
            if gains is None:
                continue
            loops[key] = simulate_composite(problem, gains, form=form, points=loop_points)
        except (*LEARNING_ERRORS, AssumptionError, InvalidArgumentError) as exc:
            if order == 1:
                raise
            loop_errors[key] = exc  # order 2 has conditions of its own: the run stands without it
            continue
        metrics[key] = compare(loops[key], exact)
    seconds["total"] = time.perf_counter() - start
    return Run(problem, exact, ra, rb, model, learned, error, loops, metrics, seconds, loop_errors)


def _spec(key: str, spec) -> tuple[str, Form, int]:
    """A composite's ``(source, form[, order])`` checked: the source's name, a :class:`Form`, the order."""
    if not isinstance(spec, (tuple, list)) or len(spec) not in (2, 3):
        raise InvalidArgumentError(f"composite {key!r} must be (source, form) or (source, form, order), got {spec!r}")
    source, form, *order = spec
    if source not in SOURCES:
        raise InvalidArgumentError(f"composite {key!r}: source must be one of {SOURCES}, got {source!r}")
    form, order = as_form(form), as_order(order[0] if order else 1)
    if order == 2 and form.name not in _core.SECOND_ORDER_FORMS:
        raise InvalidArgumentError(
            f"composite {key!r}: the {form.name} form is first-order only; order 2 runs in {_core.SECOND_ORDER_FORMS}"
        )
    return source, form, order


def as_loop_dict(loop: ClosedLoop, metrics: Metrics, points: int) -> dict:
    """A closed loop's metrics (with their warnings) and its trajectory, about ``points`` samples: the one
    serialization of a composite (the JSON's ``M``)."""
    out = metrics.as_dict()
    step = max(1, (len(loop.t) - 1) // max(points - 1, 1))
    idx = np.unique(np.r_[np.arange(0, len(loop.t), step), len(loop.t) - 1])
    out.update(form=loop.form, t=loop.t[idx].tolist(), x=loop.x[idx].tolist(), u=loop.u[idx].tolist())
    return out
