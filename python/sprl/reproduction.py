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
from .composite import CompositeGains, compare, simulate_composite
from .exact import solve_exact
from .layers import initial_regulator, terminal_regulator
from .learning import LearningOptions, learn_regulators
from .problem import paper_example

__all__ = ["reproduce", "Reproduction", "PAPER_GAINS"]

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


def _fit_slope(eps: np.ndarray, err: np.ndarray) -> float:
    return float(np.polyfit(np.log(eps), np.log(err), 1)[0])


def _run(eps: float, options: LearningOptions):
    prob = paper_example(epsilon=eps)
    exact = solve_exact(prob, points=801)
    model = CompositeGains.from_regulators(initial_regulator(prob), terminal_regulator(prob))
    learned = learn_regulators(prob, options)
    cm = simulate_composite(prob, model, points=801)
    cl = simulate_composite(prob, learned.composite_gains(), points=801)
    return prob, exact, cm, cl, learned


def reproduce(out: str | Path = "reproduction", *, epsilons=(0.9, 0.5, 0.1),
              sweep=tuple(np.geomspace(0.9, 0.01, 10)), options: LearningOptions | None = None,
              progress: Progress | None = None) -> Reproduction:
    """Reproduces the paper's simulation example into ``out``.

    Writes ``figure1.png``, ``error_vs_epsilon.png`` and ``report.md``.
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
        cases.append({"epsilon": eps, "horizon": prob.horizon, "exact": exact,
                      "runs": {"model-based composite": cm, "learned composite": cl}})
        gains.append({"epsilon": eps, "Ka": float(learned.Ka[0, 0]), "Kb": float(learned.Kb[0, 0]),
                      "window": learned.initial.window, "window_b": learned.terminal.window,
                      "est_a": learned.initial.error_estimate.total, "est_b": learned.terminal.error_estimate.total,
                      "model_error": compare(cm, exact).max_state_error,
                      "learned_error": compare(cl, exact).max_state_error})
    figure = outdir / "figure1.png"
    plotting.figure1(cases).savefig(figure, dpi=110)

    eps_arr = np.array(sorted(sweep, reverse=True), float)
    rows = []
    for eps in eps_arr:
        say(f"error sweep: epsilon = {eps:.3g}")
        _, exact, cm, cl, _ = _run(float(eps), options)
        ml = compare(cl, exact)
        rows.append((compare(cm, exact).max_state_error, ml.max_state_error, ml.relative_cost_gap, cl.terminal_error))
    err_model, err_learned = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
    slope_model, slope_learned = _fit_slope(eps_arr, err_model), _fit_slope(eps_arr, err_learned)
    error_plot = outdir / "error_vs_epsilon.png"
    plotting.error_vs_epsilon(eps_arr, {"model-based composite": err_model, "learned composite": err_learned},
                              {"model-based composite": slope_model, "learned composite": slope_learned}
                              ).savefig(error_plot, dpi=110)

    seconds = time.perf_counter() - start
    ka, kb = math.sqrt(2) - 1, -1.2 - math.sqrt(2.44)
    text = Template(files("sprl").joinpath("templates/report.md").read_text(encoding="utf-8")).substitute(
        epsilons=", ".join(f"{g['epsilon']:g}" for g in gains),
        paper_ka=f"{PAPER_GAINS['Ka']:.3f}", paper_kb=f"{PAPER_GAINS['Kb']:.2f}",
        model_ka=f"{ka:.5f}", model_kb=f"{kb:.5f}",
        learned_ka=", ".join(f"{g['Ka']:.5f}" for g in gains), learned_kb=", ".join(f"{g['Kb']:.5f}" for g in gains),
        windows=", ".join(f"ε = {g['epsilon']:g}: {g['window']:.3g} / {g['window_b']:.3g}" for g in gains),
        est_ka=", ".join(f"{g['est_a']:.1e}" for g in gains), est_kb=", ".join(f"{g['est_b']:.1e}" for g in gains),
        err_ka=", ".join(f"{abs(g['Ka'] - ka) / ka:.1e}" for g in gains),
        err_kb=", ".join(f"{abs(g['Kb'] - kb) / abs(kb):.1e}" for g in gains),
        error_rows="\n".join(f"| {e:.4g} | {a:.3e} | {b:.3e} | {c:.3e} | {d:.2e} |" for e, (a, b, c, d) in zip(eps_arr, rows)),
        eps_min=f"{eps_arr.min():.3g}", eps_max=f"{eps_arr.max():.3g}",
        slope_model=f"{slope_model:.3f}", slope_learned=f"{slope_learned:.3f}", seconds=f"{seconds:.1f}")
    report = outdir / "report.md"
    report.write_text(text, encoding="utf-8")
    return Reproduction(outdir, figure, error_plot, report, gains, slope_model, slope_learned, seconds)
