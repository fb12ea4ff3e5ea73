"""The reproduction of the paper's simulation example: Figure 1, the gains
table with the erratum, and the composite's error against ε.

The prose of ``report.md`` lives in ``templates/report.md``; this module
only computes the numbers and fills it in.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from string import Template

import numpy as np

from . import plotting
from .composite import compare
from .errors import ConvergenceError
from .learning import LearningOptions
from .pipeline import run_problem
from .problem import paper_example
from .sweep import Study, slope_with_interval
from .sweep import sweep as run_sweep

__all__ = ["reproduce", "Reproduction", "PAPER_GAINS"]

#: The second-order composites' slopes are fitted over ε up to this (the issue's range, where the ε²
#: term dominates; at ε = 0.9, T ≈ 1.1, the layers overlap).
ORDER2_FIT_MAX = 0.2

#: The learned gains printed in the paper.
PAPER_GAINS = {"Ka": 0.410, "Kb": -2.46}

Progress = Callable[[str], None]


@dataclass(frozen=True)
class Reproduction:
    """Paths and numbers of a reproduction run."""

    out: Path
    figure: Path
    error_plot: Path
    report: Path
    gains: list
    slope_model: float
    slope_learned: float
    seconds: float
    #: Half-widths of the slopes' 95 % intervals, by composite.
    slope_intervals: dict | None = None
    #: The second-order composites' slopes (fitted over ε ≤ ORDER2_FIT_MAX).
    slope_model2: float | None = None
    slope_learned2: float | None = None


#: The paper's example as problem-file data (what a study's runs parse on the workers).
PAPER_DATA = {
    "horizon": 10.0,
    "x0": [0.5],
    "xT": [0.9],
    "coefficients": {"A": {"polynomial": [[[-1.0]], [[-0.2]]]}, "B": [[1.0]], "Q": [[1.0]], "R": [[1.0]]},
}


def _slope_text(slope: tuple[float, float]) -> str:
    s, ci = slope
    return f"{s:.3f} ± {ci:.3f}" if math.isfinite(ci) else f"{s:.3f}"


def _run(eps: float, options: LearningOptions):
    prob = paper_example(epsilon=eps)
    run = run_problem(prob, options=options, points=801, loop_points=801)
    if run.learning_error is not None:
        raise run.learning_error  # the reproduction needs the learned gains
    return prob, run.exact, run.loops["model"], run.loops["learned"], run.learned


def reproduce(
    out: str | Path = "reproduction",
    *,
    epsilons=(0.9, 0.5, 0.1),
    sweep=tuple(np.geomspace(0.9, 0.01, 10)),
    seeds=(0, 1, 2, 3),
    options: LearningOptions | None = None,
    progress: Progress | None = None,
) -> Reproduction:
    """Reproduces the paper's simulation example into ``out``.

    Writes ``figure1.png``, ``error_vs_epsilon.png`` (mean and ±1 sd over ``seeds`` for each ε of
    ``sweep``, with fitted slopes and 95 % intervals, from :func:`sprl.sweep`) and ``report.md``.
    """
    say = progress or (lambda s: None)
    start = time.perf_counter()
    options = options or LearningOptions()
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)

    cases, gains = [], []
    for eps in epsilons:
        say(f"Figure 1: epsilon = {eps:g}")
        prob, exact, cm, cl, learned = _run(eps, options)
        cases.append(
            {
                "epsilon": eps,
                "horizon": prob.horizon,
                "exact": exact,
                "runs": {"model-based composite": cm, "learned composite": cl},
            }
        )
        gains.append(
            {
                "epsilon": eps,
                "Ka": float(learned.Ka[0, 0]),
                "Kb": float(learned.Kb[0, 0]),
                "window": learned.initial.window,
                "window_b": learned.terminal.window,
                "est_a": learned.initial.error_estimate.total,
                "est_b": learned.terminal.error_estimate.total,
                "model_error": compare(cm, exact).max_state_error,
                "learned_error": compare(cl, exact).max_state_error,
            }
        )
    figure = outdir / "figure1.png"
    plotting.figure1(cases).savefig(figure, dpi=110)

    say(f"error against epsilon: {len(sweep)} values x {len(seeds)} seeds (sprl.sweep, in this process)")
    study = Study(
        PAPER_DATA,
        {"epsilon": tuple(float(e) for e in sorted(sweep, reverse=True)), "seed": tuple(seeds)},
        forms=("feedback", "replanned"),
        learning=True,
        orders=(1, 2),
    )
    res = run_sweep(study, inline=True)
    failed = [r for r in res.rows if r["error_type"]]
    if failed:
        raise ConvergenceError(f"{len(failed)} runs of the error sweep failed, e.g. {failed[0]['error_message']}")
    eps_arr = np.array(study.axes["epsilon"])
    kinds = {
        "model-based composite": "model_feedback_state_error",
        "learned composite": "learned_feedback_state_error",
        "learned, re-planned": "learned_replanned_state_error",
        "model-based, order 2": "model_feedback_order2_state_error",
        "learned, order 2": "learned_feedback_order2_state_error",
    }
    errors, bands, slopes = {}, {}, {}
    for label, col in kinds.items():
        per = np.array([[float(r[col]) for r in res.rows if r["epsilon"] == e] for e in eps_arr])
        errors[label], bands[label] = per.mean(axis=1), per.std(axis=1)
        # Order 2 is fitted where it is asymptotic, ε ≤ ORDER2_FIT_MAX (its ε² term dominates there).
        keep = eps_arr <= (ORDER2_FIT_MAX if "order 2" in label else np.inf)
        keep = keep if keep.sum() >= 2 else np.ones_like(keep)  # a short sweep: all its ε
        slopes[label] = slope_with_interval(np.repeat(eps_arr[keep], per.shape[1]), per[keep].ravel())
    rows = []
    for i, e in enumerate(eps_arr):
        sel = [r for r in res.rows if r["epsilon"] == e]
        rows.append(
            (
                errors["model-based composite"][i],
                errors["learned composite"][i],
                float(np.mean([float(r["learned_feedback_cost_gap"]) for r in sel])),
                float(np.mean([float(r["learned_feedback_terminal_error"]) for r in sel])),
                errors["learned, re-planned"][i],
                errors["model-based, order 2"][i],
                errors["learned, order 2"][i],
            )
        )
    error_plot = outdir / "error_vs_epsilon.png"
    plotting.error_vs_epsilon(eps_arr, errors, slopes, bands=bands).savefig(error_plot, dpi=110)
    slope_model, slope_learned = slopes["model-based composite"][0], slopes["learned composite"][0]
    slope_model2, slope_learned2 = slopes["model-based, order 2"][0], slopes["learned, order 2"][0]

    seconds = time.perf_counter() - start
    ka, kb = math.sqrt(2) - 1, -1.2 - math.sqrt(2.44)
    text = Template(files("sprl").joinpath("templates/report.md").read_text(encoding="utf-8")).substitute(
        epsilons=", ".join(f"{g['epsilon']:g}" for g in gains),
        paper_ka=f"{PAPER_GAINS['Ka']:.3f}",
        paper_kb=f"{PAPER_GAINS['Kb']:.2f}",
        model_ka=f"{ka:.5f}",
        model_kb=f"{kb:.5f}",
        learned_ka=", ".join(f"{g['Ka']:.5f}" for g in gains),
        learned_kb=", ".join(f"{g['Kb']:.5f}" for g in gains),
        windows=", ".join(f"ε = {g['epsilon']:g}: {g['window']:.3g} / {g['window_b']:.3g}" for g in gains),
        est_ka=", ".join(f"{g['est_a']:.1e}" for g in gains),
        est_kb=", ".join(f"{g['est_b']:.1e}" for g in gains),
        err_ka=", ".join(f"{abs(g['Ka'] - ka) / ka:.1e}" for g in gains),
        err_kb=", ".join(f"{abs(g['Kb'] - kb) / abs(kb):.1e}" for g in gains),
        error_rows="\n".join(
            f"| {e:.4g} | {a:.3e} | {b:.3e} | {f:.3e} | {g:.3e} | {h:.3e} | {c:.3e} | {d:.2e} |"
            for e, (a, b, c, d, f, g, h) in zip(eps_arr, rows)
        ),
        eps_min=f"{eps_arr.min():.3g}",
        eps_max=f"{eps_arr.max():.3g}",
        seeds=len(seeds),
        slope_model=_slope_text(slopes["model-based composite"]),
        slope_learned=_slope_text(slopes["learned composite"]),
        slope_replanned=_slope_text(slopes["learned, re-planned"]),
        slope_model2=_slope_text(slopes["model-based, order 2"]),
        slope_learned2=_slope_text(slopes["learned, order 2"]),
        order2_max=f"{ORDER2_FIT_MAX:g}",
        seconds=f"{seconds:.1f}",
    )
    report = outdir / "report.md"
    report.write_text(text, encoding="utf-8")
    return Reproduction(
        outdir,
        figure,
        error_plot,
        report,
        gains,
        slope_model,
        slope_learned,
        seconds,
        {k: v[1] for k, v in slopes.items()},
        slope_model2,
        slope_learned2,
    )
