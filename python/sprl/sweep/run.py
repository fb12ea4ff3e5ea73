"""One run of a study: a grid point's problem solved end to end, as a row."""

from __future__ import annotations

import json
import time

import numpy as np

from ..errors import SprlError
from ..pipeline import run_problem
from ..problem_file import parse_problem
from .study import PROBLEM_AXES, REFUSED, Study, point_key


def run_point(problem: dict, point: dict, *, index: int, run_seed: int, study: Study) -> dict:
    """One run of the study: the problem at ``point``, its exact optimum, the model-based and (with
    the study's ``learning``) learned gains and composites. Typed sprl errors become the row's ``error_*``;
    a second-order composite that cannot be built leaves its columns empty."""
    learning = study.learning
    start = time.perf_counter()
    row: dict = {
        "index": index,
        "key": point_key(point),
        **point,
        "run_seed": run_seed,
        "error_type": "",
        "error_message": "",
    }
    data = dict(problem)
    for name in PROBLEM_AXES:
        if name in point:
            data.pop("epsilon", None)
            data.pop("horizon", None)
            data[name] = point[name]
    learn_keys = {k: v for k, v in point.items() if k not in PROBLEM_AXES}
    if "seed" not in learn_keys:
        learn_keys["seed"] = run_seed
    data["learning"] = {**dict(problem.get("learning", {})), **learn_keys}
    try:
        pf = parse_problem(data, path="study point")
        sources = ("model", "learned") if learning else ("model",)
        run = run_problem(
            pf.problem,
            options=pf.learning,
            learning=learning,
            composites=study.composites(sources),
        )
        ra, rb = run.initial, run.terminal
        row["seconds_exact"] = run.seconds["exact"]
        row["model_Ka"], row["model_Kb"] = json.dumps(ra.K.tolist()), json.dumps(rb.K.tolist())
        if learning:
            row["seconds_learning"] = run.seconds["learning"]
        if run.learning_error is not None:
            exc = run.learning_error
            row["error_type"], row["error_message"] = type(exc).__name__, str(exc)[:500]
        res = run.learned
        if res is not None:
            # Each side learned is reported, also when the other failed (a partial result).
            covered = True
            for side, key, model in (("initial", "Ka", ra.K), ("terminal", "Kb", rb.K)):
                reg = getattr(res, side)
                if reg is None:
                    continue
                err = float(np.abs(reg.K - model).max() / np.abs(model).max())
                est = reg.error_estimate.total
                covered = covered and err <= est
                row.update(
                    {
                        f"learned_{key}": json.dumps(reg.K.tolist()),
                        f"error_{key}": err,
                        f"estimate_{key}": est,
                        f"window_{key[-1]}": reg.window,
                    }
                )
            if res.complete:  # covered is a property of both gains
                row["covered"] = covered
        for key, exc in run.loop_errors.items():
            row[f"{key}{REFUSED}"] = f"{type(exc).__name__}: {exc}"[:500]
        for key, m in run.metrics.items():
            prefix = f"{key}_"
            row.update(
                {
                    prefix + "state_error": m.max_state_error,
                    prefix + "control_error": m.max_control_error,
                    prefix + "terminal_error": m.terminal_error,
                    prefix + "cost_gap": m.relative_cost_gap,
                }
            )
    except SprlError as exc:
        row["error_type"], row["error_message"] = type(exc).__name__, str(exc)[:500]
    row["seconds_total"] = time.perf_counter() - start
    return row


def run_chunk(problem: dict, tasks: list, study: Study) -> list[dict]:
    """A chunk of runs on one worker (small tasks are chunked so that Dask's overhead stays small)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with np.errstate(all="ignore"):
            return [run_point(problem, point, index=i, run_seed=s, study=study) for i, point, s in tasks]
