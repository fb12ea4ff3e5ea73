"""Learned-gain error against measurement noise: plain least squares and the
noise-robust estimator (issue 12's setup).

The data are made outside sprl: scipy DOP853 (rtol 1e-11), 1 kHz for 20 s,
a 100-sine input (amplitude 0.5, ±50 rad/s), Gaussian noise of σ × RMS(x)
on x; gains from ``learn_from_recorded(interval=0.02)`` at the defaults but
``max_error = inf``; the worst relative gain error over three seeds, and
whether every estimate covered its error.

Usage: python benches/noise.py [--plot out.png]
"""

import argparse
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
from test_noise import PLANTS, SEEDS, noisy, truth  # noqa: E402  (the tests' data, one owner)

import sprl  # noqa: E402

SIGMAS = (0.0, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2)


def learn(plant, seed, sigma, estimator):
    t, x, u = noisy(plant, seed, sigma)
    n, m = x.shape[1], u.shape[1]
    # Policy iteration's gain: the bench compares its least-squares and instrumental-variable rows.
    reg = sprl.learn_from_recorded(
        t,
        x,
        u,
        Q=np.eye(n),
        R=np.eye(m),
        interval=0.02,
        options=sprl.LearningOptions(max_error=np.inf, estimator=estimator, gain="pi"),
    )
    K = truth(plant)
    return np.abs(reg.K - K).max() / np.abs(K).max(), reg.error_estimate.total


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--plot")
    args = ap.parse_args()
    curves = {}
    print("| plant | estimator | " + " | ".join(f"σ = {s:g}" for s in SIGMAS) + " | covered |")
    print("|---|---|" + "---|" * len(SIGMAS) + "---|")
    for plant in PLANTS:
        for est in ("ls", "iv", "auto"):
            worst, covered = [], True
            for sigma in SIGMAS:
                runs = [learn(plant, s, sigma, est) for s in SEEDS]
                worst.append(max(e for e, _ in runs))
                covered &= all(e <= b for e, b in runs)
            curves[(plant, est)] = worst
            print(
                f"| {plant} | {est} | " + " | ".join(f"{w:.1e}" for w in worst) + f" | {'yes' if covered else 'NO'} |"
            )
    if args.plot:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7, 4), layout="constrained")
        ax = fig.add_subplot()
        for (plant, est), worst in curves.items():
            if est == "auto":
                continue
            ax.loglog(
                SIGMAS[1:],
                worst[1:],
                marker="o",
                ls="-" if est == "iv" else "--",
                label=f"{plant}, {'instrumental variables' if est == 'iv' else 'least squares'}",
            )
        ax.loglog([1e-3, 1e-2], [1e-3, 1e-2], ":", color="gray", label="targets (1e-3, 1e-2)")
        ax.set_xlabel("measurement noise σ / RMS(x)")
        ax.set_ylabel("worst relative gain error (3 seeds)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
