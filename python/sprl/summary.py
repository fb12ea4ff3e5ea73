"""Solving one problem end to end: the JSON-ready summary that ``sprl solve``
prints and writes (its keys are documented in the README)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .composite import Form, Replanned, as_form, as_order
from .learning import LearningOptions
from .learning.regulator import estimate_parts
from .pipeline import as_loop_dict, run_problem
from .problem import Problem

__all__ = ["solve_problem"]

Progress = Callable[[str], None]


def _m(a) -> list:
    return np.atleast_2d(np.asarray(a, float)).tolist()


def _error(exc) -> dict:
    return {"type": type(exc).__name__, "message": str(exc)}


def _rates(reg) -> dict | None:
    """A learned side's drift rates at its end (regulator's time) with their bounds, for the JSON."""
    r = reg.rates
    if r is None:
        return None
    return {
        "A_rate": _m(r.A_rate),
        "B_rate": _m(r.B_rate),
        "rate_error": r.rate_error,
        "pair_error": r.pair_error,
        "window": r.window,
    }


def solve_problem(
    problem: Problem,
    *,
    options: LearningOptions | None = None,
    learning: bool = True,
    points: int = 201,
    form: str | Form = "feedback",
    order: int = 1,
    progress: Progress | None = None,
    runs: dict | None = None,
) -> dict:
    """Runs the model-based and (optionally) learned pipeline.

    Parameters
    ----------
    form : the composite form of the ``model`` and ``learned`` entries (the
        ``*_replanned`` entries are always the replanned form).
    order : 2 adds the second-order composites in ``form`` as ``model_order2`` and ``learned_order2``
        (a form of ``sprl._core.SECOND_ORDER_FORMS``); one that cannot be built is reported under
        ``composite_errors``.
    runs : dict, optional
        Filled with the :class:`ClosedLoop` runs by key, the exact solution under ``"exact"`` (for plots) and
        the :class:`sprl.Run` under ``"run"``.

    Returns
    -------
    dict
        ``epsilon``, ``horizon``, ``states``, ``inputs``, ``form``, ``model``,
        ``optimal``, ``composite`` (each entry: cost, terminal_error,
        max_state_error, max_control_error, warnings, and its trajectory t, x, u),
        ``warnings`` (every composite's, see :class:`sprl.Metrics`), ``order``, ``composite_errors``
        (composites that could not be built: ``{key: {"type", "message"}}``) and
        (with learning) ``learned``, whose ``rates`` give each side's learned drift rates' bounds. When learning fails, ``learned`` is
        ``{"error": {"type": ..., "message": ...}}`` and the model-based part
        is complete.
    """
    options = options or LearningOptions()
    form = as_form(form)
    runs = {} if runs is None else runs
    order = as_order(order)
    composites = {"model": ("model", form), "model_replanned": ("model", Replanned())}
    if order == 2:
        composites["model_order2"] = ("model", form, 2)
    if learning:
        composites.update(learned=("learned", form), learned_replanned=("learned", Replanned()))
        if order == 2:
            composites["learned_order2"] = ("learned", form, 2)
    run = run_problem(
        problem, options=options, learning=learning, composites=composites, points=points, progress=progress
    )
    exact, ra, rb = run.exact, run.initial, run.terminal
    runs["exact"], runs["run"] = exact, run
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
        "order": order,
        "composite": {key: as_loop_dict(run.loops[key], m, points) for key, m in run.metrics.items()},
        "composite_errors": {key: _error(e) for key, e in run.loop_errors.items()},
        "warnings": run.warnings,
    }
    if not learning:
        return out
    res = run.learned
    if res is None:
        exc = run.learning_error
        out["learned"] = {"error": _error(exc)}  # neither side learned: its message names both
        return out

    def one(side: str, get):
        # A failed side's values are None; its error is in "errors".
        return None if (reg := getattr(res, side)) is None else get(reg)

    def each(get) -> dict:
        return {side: one(side, get) for side in ("initial", "terminal")}

    out["learned"] = {
        "Ka": one("initial", lambda r: _m(r.K)),
        "Kb": one("terminal", lambda r: _m(r.K)),
        "Pa": one("initial", lambda r: _m(r.P)),
        "Pb": one("terminal", lambda r: _m(r.P)),
        "iterations": each(lambda r: r.iterations),
        "rank": each(lambda r: r.rank),
        "initial_gain_source": each(lambda r: r.initial_gain_source),
        "window": each(lambda r: r.window),
        "gain": each(lambda r: r.gain),
        "drift": each(lambda r: r.drift),
        "error_estimate": each(lambda r: estimate_parts(r.error_estimate)),
        "condition": each(lambda r: r.condition),
        "rates": each(_rates),
        "pair_error": res.pair_error,
        "seed": int(options.seed),
        "errors": {
            side: _error(e) if (e := getattr(res, f"{side}_error")) is not None else None
            for side in ("initial", "terminal")
        },
    }
    if not res.complete:
        out["learned"]["error"] = _error(run.learning_error)
    return out
