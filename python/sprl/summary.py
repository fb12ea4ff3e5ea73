"""Solving one problem end to end: the JSON-ready summary that ``sprl solve``
prints and writes (its keys are documented in the README)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .composite import CompositeGains, Replanned, compare, simulate_composite
from .exact import solve_exact
from .layers import initial_regulator, terminal_regulator
from .learning import LearningOptions, learn_regulators
from .problem import Problem

__all__ = ["solve_problem"]

Progress = Callable[[str], None]


def _m(a) -> list:
    return np.atleast_2d(np.asarray(a, float)).tolist()


def _estimate(e) -> dict:
    return {"total": e.total, "statistical": e.statistical, "drift": e.drift, "limited_by": e.limited_by}


def solve_problem(problem: Problem, *, options: LearningOptions | None = None, learning: bool = True,
                  points: int = 201, progress: Progress | None = None) -> dict:
    """Runs the model-based and (optionally) learned pipeline.

    Returns
    -------
    dict
        ``epsilon``, ``horizon``, ``states``, ``inputs``, ``model``,
        ``optimal``, ``composite`` and (with learning) ``learned``.
    """
    say = progress or (lambda s: None)
    options = options or LearningOptions()
    say("exact optimum (Riccati dichotomy)")
    exact = solve_exact(problem, points=max(int(points), 2))
    ra, rb = initial_regulator(problem), terminal_regulator(problem)
    model = CompositeGains.from_regulators(ra, rb)
    out = {
        "epsilon": problem.epsilon, "horizon": problem.horizon, "states": problem.states, "inputs": problem.inputs,
        "model": {"Ka": _m(ra.K), "Kb": _m(rb.K), "Pa": _m(ra.P), "Pb": _m(rb.P)},
        "optimal": {"cost": exact.cost, "terminal_error": exact.terminal_error, "t": exact.t.tolist(),
                    "x": exact.x.tolist(), "u": exact.u.tolist()},
        "composite": {},
    }
    say("model-based composites in closed loop")
    out["composite"]["model"] = compare(simulate_composite(problem, model), exact).as_dict()
    out["composite"]["model_replanned"] = compare(simulate_composite(problem, model, form=Replanned()), exact).as_dict()
    if learning:
        say("learning both regulators from one exploration episode")
        res = learn_regulators(problem, options)
        out["learned"] = {
            "Ka": _m(res.Ka), "Kb": _m(res.Kb), "Pa": _m(res.Pa), "Pb": _m(res.Pb),
            "iterations": {"initial": res.initial.iterations, "terminal": res.terminal.iterations},
            "rank": {"initial": res.initial.rank, "terminal": res.terminal.rank},
            "initial_gain_source": {"initial": res.initial.initial_gain_source,
                                    "terminal": res.terminal.initial_gain_source},
            "window": {"initial": res.initial.window, "terminal": res.terminal.window},
            "drift": {"initial": res.initial.drift, "terminal": res.terminal.drift},
            "error_estimate": {"initial": _estimate(res.initial.error_estimate),
                               "terminal": _estimate(res.terminal.error_estimate)},
            "condition": {"initial": res.initial.condition, "terminal": res.terminal.condition},
            "pair_error": res.pair_error,
        }
        say("learned composites in closed loop")
        lg = res.composite_gains()
        out["composite"]["learned"] = compare(simulate_composite(problem, lg), exact).as_dict()
        out["composite"]["learned_replanned"] = compare(simulate_composite(problem, lg, form=Replanned()), exact).as_dict()
    return out
