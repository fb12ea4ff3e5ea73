"""Calibration of the learned gains' error estimates against the truth from the model.

Two sets, each at ``max_error = inf`` (every gain is seen) and at the defaults (what a user gets):

* ``clean``: simulated episodes of 11 plant families (the test suite's and fresh random LTV/LTI plants per
  seed), both regulators, seeds ``--seeds``;
* ``simnoise``: the built-in simulator with ``measurement_noise`` of 1e-3 and 1e-2 (state units) on the
  paper's example at T = 50 and 201 and the spring at T = 40, both regulators, seeds ``--noise-seeds``;
* ``noise``: records made outside sprl (scipy DOP853, 1 kHz, 20 s) of a scalar plant and an oscillator with
  Gaussian measurement noise of 0.01 %, 0.1 %, 0.3 % and 1 % of the state's RMS, ``learn_from_recorded`` with
  ``interval = 0.02``, noise seeds ``--noise-seeds``.

For each set it prints: runs, misses (true error above the estimate, at either max_error), the
estimate/true ratio (median, p90, share above 30x, over true errors above 1e-11) and the yield (the share of
gains delivered at the defaults among those truly within 1e-2; a regulator refused beside a delivered one
counts as refused, its partner as delivered).

    python benches/calibration.py                 # seeds 0-19, noise seeds 0-7
    python benches/calibration.py --seeds 20 60   # a fresh set

It runs on any sprl with ``learn_regulators`` and ``learn_from_recorded``, so the same script measures an
older version in its own venv (``OLD/bin/python benches/calibration.py``).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import sprl  # noqa: E402
from sprl import LearningOptions, Problem  # noqa: E402


def rel(a, b) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def random_ltv(n, m, seed, T, curvature=0.5):
    rng = np.random.default_rng(seed)
    A0 = rng.normal(size=(n, n)) / np.sqrt(n) - np.eye(n)
    A1 = 0.5 * rng.normal(size=(n, n)) / np.sqrt(n)
    B = rng.normal(size=(n, m))
    return Problem.create(
        {"polynomial": [A0, A1, curvature * A1]}, B, np.eye(n), np.eye(m), horizon=T, x0=np.ones(n), xT=np.zeros(n)
    )


def random_lti(n, m, seed, T=100.0):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) / np.sqrt(n) - 0.5 * np.eye(n)
    B = rng.normal(size=(n, m))
    return Problem.create(A, B, np.eye(n), np.eye(m), horizon=T, x0=np.ones(n), xT=np.zeros(n))


FAMILIES = {
    "paper T=10": lambda s: sprl.paper_example(horizon=10.0),
    "paper T=100": lambda s: sprl.paper_example(horizon=100.0),
    "spring": lambda s: Problem.create(
        "[[0, 1], [-(1 + 0.5*tau), -0.2]]", [[0.0], [1.0]], np.eye(2), [[1.0]], horizon=20.0, x0=[1, 0], xT=[0, 0]
    ),
    "curved T=20": lambda s: Problem.create(
        "[[-(1 + 0.5*sin(3*tau))]]", [[1.0]], [[1.0]], [[1.0]], horizon=20.0, x0=[0.5], xT=[0.9]
    ),
    "MIMO exp": lambda s: Problem.create(
        "[[-1 + 0.3*exp(-2*tau), 0.5], [0.2*tau, -0.5 - tau**2]]",
        "[[1, 0], [0.5*tau, 1]]",
        np.eye(2),
        np.eye(2),
        horizon=30.0,
        x0=[1, -1],
        xT=[0.5, 0.5],
    ),
    "LTV n=4 m=2": lambda s: random_ltv(4, 2, 5, 50.0),
    "LTV n=3 m=1": lambda s: random_ltv(3, 1, 8, 60.0),
    "LTI n=3 m=1": lambda s: random_lti(3, 1, 1),
    "LTI n=5 m=2": lambda s: random_lti(5, 2, 2),
    "rand LTV n=3": lambda s: random_ltv(3, 1, 1000 + s, 40.0),
    "rand LTI n=4": lambda s: random_lti(4, 2, 2000 + s),
}


def sides(res, truth) -> list:
    """(true error, estimate) of each side, None for a side refused (a partial result)."""
    return [
        None if r is None else (rel(r.K, k), float(r.error_estimate.total))
        for r, k in zip((res.initial, res.terminal), truth)
    ]


def clean_run(name: str, seed: int) -> list[dict]:
    p = FAMILIES[name](seed)
    amp = 1.0 if p.states > 2 else 0.1
    truth = (sprl.initial_regulator(p).K, sprl.terminal_regulator(p).K)
    out = []
    for max_error in (np.inf, LearningOptions().max_error):
        try:
            res = sprl.learn_regulators(p, LearningOptions(seed=seed, amplitude=amp, max_error=max_error))
            out.append(sides(res, truth))
        except sprl.SprlError:
            out.append(None)
    return out


SIMULATED_NOISE = {
    "paper T=50": lambda: sprl.paper_example(horizon=50.0),
    "paper T=201": lambda: sprl.paper_example(horizon=201.0),
    "spring T=40": lambda: Problem.create(
        "[[0, 1], [-(1 + 0.5*tau), -0.2]]", [[0.0], [1.0]], np.eye(2), [[1.0]], horizon=40.0, x0=[1, 0], xT=[0, 0]
    ),
}


def simnoise_run(name: str, sigma: float, seed: int) -> list:
    p = SIMULATED_NOISE[name]()
    truth = (sprl.initial_regulator(p).K, sprl.terminal_regulator(p).K)
    out = []
    for max_error in (np.inf, LearningOptions().max_error):
        try:
            res = sprl.learn_regulators(p, LearningOptions(seed=seed, measurement_noise=sigma, max_error=max_error))
            out.append(sides(res, truth))
        except sprl.SprlError:
            out.append(None)
    return out


def noise_run(plant: str, sigma: float, seed: int) -> list:
    from test_noise import noisy, truth

    t, x, u = noisy(plant, seed, sigma)
    n, m = x.shape[1], u.shape[1]
    K = truth(plant)
    out = []
    for max_error in (np.inf, LearningOptions().max_error):
        try:
            L = sprl.learn_from_recorded(
                t, x, u, Q=np.eye(n), R=np.eye(m), interval=0.02, options=LearningOptions(max_error=max_error)
            )
            out.append([(rel(L.K, K), float(L.error_estimate.total))])
        except sprl.SprlError:
            out.append(None)
    return out


def summary(label: str, results: list) -> None:
    # Each result: [sides at max_error = inf, sides at the default], a side (true, estimate) or None.
    full = [r for r in results if r[0] is not None]
    cases = [c for r in full for c in r[0] if c is not None]
    misses = sum(t > e for t, e in cases) + sum(
        t > e for r in full if r[1] is not None for c in r[1] if c is not None for t, e in [c]
    )
    ratios = np.array([e / t for t, e in cases if t > 1e-11])
    # Yield: of the gains truly within 1e-2 (at max_error = inf), the share delivered at the default.
    learnable = [(r, i) for r in full for i, c in enumerate(r[0]) if c is not None and c[0] <= 1e-2]
    delivered = sum(r[1] is not None and r[1][i] is not None for r, i in learnable)
    print(
        f"{label:8s} runs {len(results):4d}  gains {len(cases):4d}  misses {misses}  estimate/true median "
        f"{np.median(ratios):5.1f}  p90 {np.percentile(ratios, 90):6.1f}  >30x {np.mean(ratios > 30):6.1%}  "
        f"yield {delivered}/{len(learnable)} ({delivered / max(len(learnable), 1):.0%}) of learnable gains"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs=2, default=(0, 20))
    ap.add_argument("--noise-seeds", type=int, nargs=2, default=(0, 8))
    ap.add_argument("--processes", type=int, default=2)
    args = ap.parse_args()
    print(f"sprl {getattr(sprl, '__version__', '?')} from {Path(sprl.__file__).parent}")
    with mp.Pool(args.processes) as pool:
        clean_tasks = [(n, s) for n in FAMILIES for s in range(*args.seeds)]
        clean = pool.starmap(clean_run, clean_tasks)
        simnoise = pool.starmap(
            simnoise_run,
            [(n, s, seed) for n in SIMULATED_NOISE for s in (1e-3, 1e-2) for seed in range(*args.noise_seeds)],
        )
        noise = pool.starmap(
            noise_run,
            [
                (p, s, seed)
                for p in ("scalar", "oscillator")
                for s in (1e-4, 1e-3, 3e-3, 1e-2)
                for seed in range(*args.noise_seeds)
            ],
        )
    summary("clean", clean)
    summary("simnoise", simnoise)
    summary("noise", noise)
    for task, r in zip(clean_tasks, clean):
        for level, got in zip(("inf", "default"), r):
            for side, c in zip(("initial", "terminal"), got or ()):
                if c is not None and c[0] > c[1]:
                    print(f"  MISS clean {task} max_error {level} {side}: true {c[0]:.2e} > estimate {c[1]:.2e}")


if __name__ == "__main__":
    main()
