"""Solving one problem end to end: the JSON-ready summary that ``sprl solve``
prints and writes (its keys are documented in the README)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .composite import Form, Replanned, as_form
from .learning import LearningOptions
from .pipeline import as_loop_dict, run_problem
from .problem import Problem

__all__ = ["solve_problem"]

Progress = Callable[[str], None]


def _m(a) -> list:
    return np.atleast_2d(np.asarray(a, float)).tolist()


def _estimate(e) -> dict:
    """A learned gain's error estimate with all its parts (``total`` is their sum, or the disagreement
    bound when that is larger, or the floor)."""
    return {
        "total": e.total,
        "statistical": e.statistical,
        "drift": e.drift,
        "discretization": e.discretization,
        "disagreement": e.disagreement,
        "limited_by": e.limited_by,
    }


def solve_problem(
    problem: Problem,
    *,
    options: LearningOptions | None = None,
    learning: bool = True,
    points: int = 201,
    form: str | Form = "feedback",
    progress: Progress | None = None,
    runs: dict | None = None,
) -> dict:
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
    options = options or LearningOptions()
    form = as_form(form)
    runs = {} if runs is None else runs
    composites = {"model": ("model", form), "model_replanned": ("model", Replanned())}
    if learning:
        composites.update(learned=("learned", form), learned_replanned=("learned", Replanned()))
    run = run_problem(
        problem, options=options, learning=learning, composites=composites, points=points, progress=progress
    )
    exact, ra, rb = run.exact, run.initial, run.terminal
    runs["exact"] = exact
    runs.update(run.loops)
    out = {
        "epsilon": problem.epsilon,
        "horizon": problem.horizon,
        "states": problem.states,
        "inputs": problem.inputs,
        "form": form.name,
        "model": {"Ka": _m(ra.K), "Kb": _m(rb.K), "Pa": _m(ra.P), "Pb": _m(rb.P)},
        "optimal": {
            "cost": exact.cost,
            "terminal_error": exact.terminal_error,
            "t": exact.t.tolist(),
            "x": exact.x.tolist(),
            "u": exact.u.tolist(),
        },
        "composite": {key: as_loop_dict(run.loops[key], m, points) for key, m in run.metrics.items()},
        "warnings": run.warnings,
    }
    if not learning:
        return out
    if run.learning_error is not None:
        exc = run.learning_error
        out["learned"] = {"error": {"type": type(exc).__name__, "message": str(exc)}}
        return out
    res = run.learned
    out["learned"] = {
        "Ka": _m(res.Ka),
        "Kb": _m(res.Kb),
        "Pa": _m(res.Pa),
        "Pb": _m(res.Pb),
        "iterations": {"initial": res.initial.iterations, "terminal": res.terminal.iterations},
        "rank": {"initial": res.initial.rank, "terminal": res.terminal.rank},
        "initial_gain_source": {
            "initial": res.initial.initial_gain_source,
            "terminal": res.terminal.initial_gain_source,
        },
        "window": {"initial": res.initial.window, "terminal": res.terminal.window},
        "gain": {"initial": res.initial.gain, "terminal": res.terminal.gain},
        "drift": {"initial": res.initial.drift, "terminal": res.terminal.drift},
        "error_estimate": {
            "initial": _estimate(res.initial.error_estimate),
            "terminal": _estimate(res.terminal.error_estimate),
        },
        "condition": {"initial": res.initial.condition, "terminal": res.terminal.condition},
        "pair_error": res.pair_error,
        "seed": int(options.seed),
    }
    return out
