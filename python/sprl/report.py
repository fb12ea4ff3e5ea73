"""Solving one problem end to end, and the reproduction of the paper's
simulation example (Figure 1, the gains table, error against ε)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .composite import CompositeGains, compare, simulate_composite
from .exact import solve_exact
from .layers import initial_regulator, terminal_regulator
from .learning import LearningOptions, learn_regulators
from .problem import Problem, paper_example

__all__ = ["solve_problem", "reproduce", "PAPER_GAINS", "Reproduction"]

#: The learned gains printed in the paper.
PAPER_GAINS = {"Ka": 0.410, "Kb": -2.46}

Progress = Callable[[str], None]


def _m(a) -> list:
    return np.atleast_2d(np.asarray(a, float)).tolist()


def solve_problem(problem: Problem, *, options: LearningOptions | None = None, learning: bool = True,
                  points: int = 201, progress: Progress | None = None) -> dict:
    """Runs the model-based and (optionally) learned pipeline and returns the
    JSON-ready summary documented in the README."""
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
    say("model-based composite in closed loop")
    out["composite"]["model"] = compare(simulate_composite(problem, model), exact).as_dict()
    out["composite"]["model_replanned"] = compare(simulate_composite(problem, model, form="replanned"), exact).as_dict()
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
            "condition": {"initial": res.initial.condition, "terminal": res.terminal.condition},
            "estimate_error": res.estimates_error,
        }
        say("learned composite in closed loop")
        lg = res.composite_gains()
        out["composite"]["learned"] = compare(simulate_composite(problem, lg), exact).as_dict()
        out["composite"]["learned_replanned"] = compare(simulate_composite(problem, lg, form="replanned"), exact).as_dict()
    return out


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


def reproduce(out: str | Path = "reproduction", *, epsilons=(0.9, 0.5, 0.1),
              sweep=tuple(np.geomspace(0.9, 0.01, 10)), options: LearningOptions | None = None,
              progress: Progress | None = None) -> Reproduction:
    """Reproduces the paper's simulation example and writes Figure 1, the
    error-vs-ε plot and ``report.md`` into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    say = progress or (lambda s: None)
    start = time.perf_counter()
    options = options or LearningOptions()
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)

    def run(eps: float):
        prob = paper_example(epsilon=eps)
        exact = solve_exact(prob, points=801)
        model = CompositeGains.from_regulators(initial_regulator(prob), terminal_regulator(prob))
        learned = learn_regulators(prob, options)
        cm = simulate_composite(prob, model, points=801)
        cl = simulate_composite(prob, learned.composite_gains(), points=801)
        return prob, exact, cm, cl, learned

    fig, axes = plt.subplots(2, len(epsilons), figsize=(4.2 * len(epsilons), 6.4), squeeze=False)
    gains = []
    for j, eps in enumerate(epsilons):
        say(f"Figure 1: epsilon = {eps:g}")
        prob, exact, cm, cl, learned = run(eps)
        T = prob.horizon
        gains.append({"epsilon": eps, "Ka": float(learned.Ka[0, 0]), "Kb": float(learned.Kb[0, 0]),
                      "window": learned.initial.window,
                      "model_error": compare(cm, exact).max_state_error,
                      "learned_error": compare(cl, exact).max_state_error})
        for row, (key, label) in enumerate((("x", "x(t)"), ("u", "u(t)"))):
            ax = axes[row][j]
            ax.plot(exact.t / T, getattr(exact, key)[:, 0], "k-", lw=2, label="optimal (exact)")
            ax.plot(cm.t / T, getattr(cm, key)[:, 0], "C0--", lw=1.5, label="model-based composite")
            ax.plot(cl.t / T, getattr(cl, key)[:, 0], "C3:", lw=1.8, label="learned composite")
            ax.set_title(f"({'abc'[j] if row == 0 else 'def'[j]}) {label}, ε = {eps:g}")
            ax.set_xlabel("τ = t/T")
            ax.grid(alpha=0.3)
            if row == 0 and j == 0:
                ax.legend(fontsize=8)
    fig.tight_layout()
    figure = outdir / "figure1.png"
    fig.savefig(figure, dpi=110)
    plt.close(fig)

    eps_arr = np.array(sorted(sweep, reverse=True), float)
    err_model, err_learned, cost_gap, miss = [], [], [], []
    for eps in eps_arr:
        say(f"error sweep: epsilon = {eps:.3g}")
        prob, exact, cm, cl, learned = run(float(eps))
        err_model.append(compare(cm, exact).max_state_error)
        err_learned.append(compare(cl, exact).max_state_error)
        cost_gap.append(compare(cl, exact).relative_cost_gap)
        miss.append(cl.terminal_error)
    err_model, err_learned = np.array(err_model), np.array(err_learned)
    slope_model, slope_learned = _fit_slope(eps_arr, err_model), _fit_slope(eps_arr, err_learned)
    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    ax.loglog(eps_arr, err_model, "o-", label=f"model-based composite (slope {slope_model:.2f})")
    ax.loglog(eps_arr, err_learned, "s--", label=f"learned composite (slope {slope_learned:.2f})")
    ax.set_xlabel("ε = 1/T")
    ax.set_ylabel("max |x(t) - x*(t)|")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    error_plot = outdir / "error_vs_epsilon.png"
    fig.savefig(error_plot, dpi=110)
    plt.close(fig)

    ka, kb = math.sqrt(2) - 1, -1.2 - math.sqrt(2.44)
    lines = [
        "# Reproduction of the simulation example",
        "",
        "Plant `dx/dt = -(1 + 0.2τ) x + u`, `q = r = 1`, `x0 = 0.5`, `xT = 0.9` (generated by `sprl reproduce`).",
        "",
        "## Gains",
        "",
        "| quantity | paper (learned) | model, correct | learned here, ε = " + ", ".join(f"{g['epsilon']:g}" for g in gains) + " |",
        "|---|---|---|---|",
        f"| K_a | {PAPER_GAINS['Ka']:.3f} | {ka:.5f} | " + ", ".join(f"{g['Ka']:.5f}" for g in gains) + " |",
        f"| K_b | {PAPER_GAINS['Kb']:.2f} | {kb:.5f} | " + ", ".join(f"{g['Kb']:.5f}" for g in gains) + " |",
        "",
        "**Erratum.** The paper prints `P_b(1) = -1 - √2 = -2.414`, which evaluates `A` at τ = 0. "
        "At τ = 1, `A(1) = -1.2` and the anti-stabilizing root of `P² + 2(1 + 0.2τ)P - 1 = 0` is "
        f"`P_b(1) = -1.2 - √(1.44 + 1) = {kb:.5f}` (so `K_b = P_b(1)`, as `B = R = 1`). Its learned "
        "-2.46 lies between the two because a data window near t = T covers a stretch of τ over which A drifts; "
        "that O(window/T) bias vanishes as ε → 0, as the learned values above show. The equation (ex) also "
        "lost a `P` and the roots formula should read `(1 + 0.2t)²`.",
        "",
        "Learning windows: " + ", ".join(f"ε = {g['epsilon']:g}: {g['window']:.3g}" for g in gains)
        + " (the default 2.0, halved to T/2 where the horizon is shorter).",
        "",
        "## Figure 1",
        "",
        "![Figure 1](figure1.png)",
        "",
        "x(t) (top) and u(t) (bottom) against τ for each ε: the exact optimum (Riccati dichotomy, checked "
        "against `scipy.integrate.solve_bvp` in the tests), the model-based composite and the learned composite, "
        "both in the feedback form `u = -K_a x + (K_a - K_b) x_b(t)` on the true plant.",
        "",
        "## Error against ε",
        "",
        "![error vs epsilon](error_vs_epsilon.png)",
        "",
        "| ε | model-based max state error | learned max state error | learned relative cost gap | learned terminal miss |",
        "|---|---|---|---|---|",
    ]
    lines += [f"| {e:.4g} | {a:.3e} | {b:.3e} | {c:.3e} | {d:.2e} |"
              for e, a, b, c, d in zip(eps_arr, err_model, err_learned, cost_gap, miss)]
    lines += ["", "A composite's cost can fall below the optimum J* because it does not hit xT exactly: the "
              "cost gap must be read together with the terminal miss |x(T) - xT|."]
    lines += ["", f"Fitted log-log slopes over ε ∈ [{eps_arr.min():.3g}, {eps_arr.max():.3g}]: model-based "
              f"{slope_model:.3f}, learned {slope_learned:.3f} (Theorem 2.1 predicts O(ε), slope 1).", ""]
    seconds = time.perf_counter() - start
    lines += [f"Run time: {seconds:.1f} s.", ""]
    report = outdir / "report.md"
    report.write_text("\n".join(lines), encoding="utf-8")
    return Reproduction(outdir, figure, error_plot, report, gains, slope_model, slope_learned, seconds)
