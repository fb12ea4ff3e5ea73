"""Learned-gain accuracy at default options, for the BENCHMARKS.md tables.

Prints, for the paper example at T = 10, 100, 1000 and the spring problem,
the relative error of the learned K_a and K_b against the model's endpoint
gains, and (when this sprl has one) the error estimate. Runs on any version
of sprl's public API, so the same script gives the "before" column when run
with an older installation:

    python benches/accuracy.py                       # this tree
    /path/to/old/venv/bin/python benches/accuracy.py # a previous version
"""

from __future__ import annotations

import numpy as np

import sprl


def rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


def spring():
    return sprl.Problem.create(
        "[[0, 1], [-(1 + 0.5*tau), -0.2]]", [[0.0], [1.0]], np.eye(2), [[1.0]], horizon=20.0, x0=[1, 0], xT=[0, 0]
    )


def row(label, p, opts):
    try:
        res = sprl.learn_regulators(p, opts)
    except sprl.SprlError as exc:
        print(f"| {label} | {type(exc).__name__}: {str(exc)[:70]} | | |")
        return
    cells = []
    for reg, gain in ((res.initial, sprl.initial_regulator(p).K), (res.terminal, sprl.terminal_regulator(p).K)):
        est = getattr(reg, "error_estimate", None)
        cells.append(f"{rel(reg.K, gain):.1e}" + (f" (est. {est.total:.1e})" if est is not None else ""))
    print(f"| {label} | {cells[0]} | {cells[1]} | {res.initial.window:g} / {res.terminal.window:g} |")


def main():
    print(f"sprl {getattr(sprl, '__version__', '?')}")
    print("| case | K_a relative error | K_b relative error | windows |")
    print("|---|---|---|---|")
    for T in (10.0, 100.0, 1000.0):
        row(f"paper example, T = {T:g}, defaults", sprl.paper_example(horizon=T), sprl.LearningOptions())
    row("spring, defaults", spring(), sprl.LearningOptions())
    row("spring, window = 'auto'", spring(), sprl.LearningOptions(window="auto"))
    row(
        "curved drift -(1 + 0.5 sin 3τ), T = 20, defaults",
        sprl.Problem.create("[[-(1 + 0.5*sin(3*tau))]]", [[1.0]], [[1.0]], [[1.0]], horizon=20.0, x0=[0.5], xT=[0.9]),
        sprl.LearningOptions(),
    )
    for T in (20.0, 40.0, 80.0, 160.0):
        curved = sprl.Problem.create(
            "[[-(1 + 0.5*sin(3*tau))]]", [[1.0]], [[1.0]], [[1.0]], horizon=T, x0=[0.5], xT=[0.9]
        )
        row(f"curved drift -(1 + 0.5 sin 3τ), T = {T:g}, window 2", curved, sprl.LearningOptions(window=2.0))


if __name__ == "__main__":
    main()
