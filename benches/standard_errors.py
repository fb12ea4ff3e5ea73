"""How well the statistical part of the error estimate is calibrated under noise (issue 20).

The estimate's statistical part is ``SAFETY · STATISTICAL_FACTOR · se = 8 se``. On the calibration bench's noisy
sets at ``max_error = inf`` (simulated measurement noise of 1e-3 and 1e-2 on the paper example at T = 50 and
201 and the spring at T = 40, both regulators; scipy-made records of a scalar plant and an oscillator at
0.01-1 % noise) this prints the quantiles of true error / se (|N(0, 1)| has median 0.67 and 99 % at 2.58),
the statistical part's share of the total, and what the misses, median estimate/true and share above 30×
would be with the statistical part at 8, 6, 5 or 4 se and every other part unchanged.

    python benches/standard_errors.py            # noise seeds 0-7, the calibration bench's
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from calibration import SIMULATED_NOISE, rel  # noqa: E402

import sprl  # noqa: E402

#: The statistical part over the standard error (SAFETY 2 times STATISTICAL_FACTOR 4, `learn/accuracy.rs`).
STATISTICAL_PER_SE = 8.0


def parts(reg, truth) -> tuple[float, float, float, float]:
    """(true error, se, total, total less the statistical part) of one learned gain."""
    e = reg.error_estimate
    return rel(reg.K, truth), e.statistical / STATISTICAL_PER_SE, e.total, e.total - e.statistical


def simulated(name: str, sigma: float, seed: int) -> list:
    p = SIMULATED_NOISE[name]()
    truth = (sprl.initial_regulator(p).K, sprl.terminal_regulator(p).K)
    opts = sprl.LearningOptions(seed=seed, measurement_noise=sigma, max_error=np.inf)
    try:
        res = sprl.learn_regulators(p, opts)
    except sprl.SprlError:
        return []
    return [parts(r, k) for r, k in zip((res.initial, res.terminal), truth) if r is not None]


def recorded(plant: str, sigma: float, seed: int) -> list:
    from test_noise import noisy, truth

    t, x, u = noisy(plant, seed, sigma)
    n, m = x.shape[1], u.shape[1]
    opts = sprl.LearningOptions(max_error=np.inf)
    try:
        reg = sprl.learn_from_recorded(t, x, u, Q=np.eye(n), R=np.eye(m), interval=0.02, options=opts)
    except sprl.SprlError:
        return []
    return [parts(reg, truth(plant))]


def report(label: str, gains: np.ndarray) -> None:
    z = gains[:, 0] / gains[:, 1]
    q = np.percentile(z, [50, 90, 99])
    print(
        f"{label}: {len(gains)} gains; true/se median {q[0]:.2f}, 90 % {q[1]:.2f}, 99 % {q[2]:.2f}, max {z.max():.2f}"
    )
    share = STATISTICAL_PER_SE * gains[:, 1] / gains[:, 2]
    print(f"  statistical part's share of the total: median {np.median(share):.2f}")
    for factor in (8, 6, 5, 4):
        total = factor * gains[:, 1] + gains[:, 3]
        ratio = total / gains[:, 0]
        print(
            f"  at {factor} se: misses {int(np.sum(total < gains[:, 0]))}, estimate/true median "
            f"{np.median(ratio):.1f}, above 30x {np.mean(ratio > 30):.1%}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--noise-seeds", type=int, nargs=2, default=(0, 8))
    ap.add_argument("--processes", type=int, default=2)
    args = ap.parse_args()
    seeds = range(*args.noise_seeds)
    with mp.Pool(args.processes) as pool:
        sim = pool.starmap(simulated, [(n, s, k) for n in SIMULATED_NOISE for s in (1e-3, 1e-2) for k in seeds])
        rec = pool.starmap(
            recorded, [(p, s, k) for p in ("scalar", "oscillator") for s in (1e-4, 1e-3, 3e-3, 1e-2) for k in seeds]
        )
    report("simulated noise", np.array([g for r in sim for g in r]))
    report("records", np.array([g for r in rec for g in r]))


if __name__ == "__main__":
    main()
