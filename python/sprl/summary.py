"""Solving one problem end to end: the JSON-ready summary that ``sprl solve``
prints and writes (its keys are documented in the README)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .composite import CompositeGains, Form, Replanned, as_form, compare, simulate_composite
from .errors import AccuracyError, ConvergenceError, DivergenceError, ExcitationError, NonFiniteError
from .exact import solve_exact
from .layers import initial_regulator, terminal_regulator
from .learning import LearningOptions, learn_regulators
from .problem import Problem

__all__ = ["solve_problem"]

Progress = Callable[[str], None]


def _m(a) -> list:
    return np.atleast_2d(np.asarray(a, float)).tolist()


def _estimate(e) -> dict:
    """A learned gain's error estimate with all its parts (``total`` is their sum, or the disagreement
    bound when that is larger, or the floor)."""
    return {"total": e.total, "statistical": e.statistical, "drift": e.drift, "discretization": e.discretization,
            "disagreement": e.disagreement, "limited_by": e.limited_by}


def _run(run, exact, points: int) -> dict:
    """A closed loop's metrics (with their ``warnings``) and its trajectory, about ``points`` samples."""
    out = compare(run, exact).as_dict()
    step = max(1, (len(run.t) - 1) // max(points - 1, 1))
    idx = np.unique(np.r_[np.arange(0, len(run.t), step), len(run.t) - 1])
    out.update(form=run.form, t=run.t[idx].tolist(), x=run.x[idx].tolist(), u=run.u[idx].tolist())
    return out


def solve_problem(problem: Problem, *, options: LearningOptions | None = None, learning: bool = True,
                  points: int = 201, form: str | Form = "feedback", progress: Progress | None = None,
                  runs: dict | None = None) -> dict:
    """Runs the model-based and (optionally) learned pipeline.

    Parameters
    ----------
    form : the composite form of the ``model`` and ``learned`` entries (the
        ``*_replanned`` entries are always the replanned form).
    runs : dict, optional
        Filled with the :class:`ClosedLoop` runs by key, and the exact solution under ``"exact"`` (for plots).

    Returns
    -------
    dict
        ``epsilon``, ``horizon``, ``states``, ``inputs``, ``form``, ``model``,
        ``optimal``, ``composite`` (each entry: cost, terminal_error,
        max_state_error, max_control_error, warnings, and its trajectory t, x, u),
        ``warnings`` (every composite's, see :class:`sprl.Metrics`) and
        (with learning) ``learned``. When learning fails, ``learned`` is
        ``{"error": {"type": ..., "message": ...}}`` and the model-based part
        is complete.
    """
    say = progress or (lambda s: None)
    options = options or LearningOptions()
    form = as_form(form)
    runs = {} if runs is None else runs
    say("exact optimum (Riccati dichotomy)")
    exact = solve_exact(problem, points=max(int(points), 2))
    runs["exact"] = exact
    ra, rb = initial_regulator(problem), terminal_regulator(problem)
    model = CompositeGains.from_regulators(ra, rb)
    out = {
        "epsilon": problem.epsilon, "horizon": problem.horizon, "states": problem.states, "inputs": problem.inputs,
        "form": form.name,
        "model": {"Ka": _m(ra.K), "Kb": _m(rb.K), "Pa": _m(ra.P), "Pb": _m(rb.P)},
        "optimal": {"cost": exact.cost, "terminal_error": exact.terminal_error, "t": exact.t.tolist(),
                    "x": exact.x.tolist(), "u": exact.u.tolist()},
        "composite": {},
        "warnings": [],
    }
    say("model-based composites in closed loop")
    for key, gains, f in (("model", model, form), ("model_replanned", model, Replanned())):
        runs[key] = simulate_composite(problem, gains, form=f)
        out["composite"][key] = _run(runs[key], exact, points)
        out["warnings"] += [f"{key}: {w}" for w in out["composite"][key]["warnings"]]
    if learning:
        say("learning both regulators from one exploration episode")
        try:
            res = learn_regulators(problem, options)
        except (ExcitationError, AccuracyError, DivergenceError, ConvergenceError, NonFiniteError) as exc:
            # Learning failed on these data; invalid options still raise.
            out["learned"] = {"error": {"type": type(exc).__name__, "message": str(exc)}}
            return out
        out["learned"] = {
            "Ka": _m(res.Ka), "Kb": _m(res.Kb), "Pa": _m(res.Pa), "Pb": _m(res.Pb),
            "iterations": {"initial": res.initial.iterations, "terminal": res.terminal.iterations},
            "rank": {"initial": res.initial.rank, "terminal": res.terminal.rank},
            "initial_gain_source": {"initial": res.initial.initial_gain_source,
                                    "terminal": res.terminal.initial_gain_source},
            "window": {"initial": res.initial.window, "terminal": res.terminal.window},
            "gain": {"initial": res.initial.gain, "terminal": res.terminal.gain},
            "drift": {"initial": res.initial.drift, "terminal": res.terminal.drift},
            "error_estimate": {"initial": _estimate(res.initial.error_estimate),
                               "terminal": _estimate(res.terminal.error_estimate)},
            "condition": {"initial": res.initial.condition, "terminal": res.terminal.condition},
            "pair_error": res.pair_error,
            "seed": int(options.seed),
        }
        say("learned composites in closed loop")
        lg = res.composite_gains()
        for key, f in (("learned", form), ("learned_replanned", Replanned())):
            runs[key] = simulate_composite(problem, lg, form=f)
            out["composite"][key] = _run(runs[key], exact, points)
            out["warnings"] += [f"{key}: {w}" for w in out["composite"][key]["warnings"]]
    return out
