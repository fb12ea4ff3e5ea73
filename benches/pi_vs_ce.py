"""Policy iteration against certainty equivalence on the same rows: the true relative gain error of each
(``LearningOptions(gain="pi")`` and ``gain="ce"``, ``max_error = inf``) against the ARE gain of the model.

    python benches/pi_vs_ce.py

Sets: the paper's example at T = 10 (both regulators); the time-invariant test plants (n = 3 and 5, seeds
0-4); records made outside sprl (scipy DOP853, 1 kHz, 20 s) of a scalar plant and an oscillator at 0, 0.1 %
and 1 % noise (seeds 0-2); the paper's example at T = 201 with simulated measurement noise of 1e-2.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from calibration import FAMILIES, rel  # noqa: E402

import sprl  # noqa: E402


def both(gains) -> str:
    return "  ".join(f"{g} {min(v):.1e}..{max(v):.1e}" for g, v in gains.items())


def regulators(problem, **kw) -> dict:
    out = {"pi": [], "ce": []}
    truth = (sprl.initial_regulator(problem).K, sprl.terminal_regulator(problem).K)
    for gain in out:
        res = sprl.learn_regulators(problem, sprl.LearningOptions(gain=gain, max_error=np.inf, **kw))
        out[gain] += [rel(res.Ka, truth[0]), rel(res.Kb, truth[1])]
    return out


def main() -> None:
    print(f"{'paper T=10, K_a and K_b':42s}", both(regulators(sprl.paper_example(horizon=10.0))))
    for name in ("LTI n=3 m=1", "LTI n=5 m=2"):
        acc = {"pi": [], "ce": []}
        for seed in range(5):
            p = FAMILIES[name](seed)
            for g, v in regulators(p, seed=seed, amplitude=1.0).items():
                acc[g] += v
        print(f"{name + ', seeds 0-4':42s}", both(acc))
    from test_noise import noisy, truth

    for plant in ("scalar", "oscillator"):
        for sigma in (0.0, 1e-3, 1e-2):
            acc = {"pi": [], "ce": []}
            for seed in range(3):
                t, x, u = noisy(plant, seed, sigma)
                n, m = x.shape[1], u.shape[1]
                for gain in acc:
                    opts = sprl.LearningOptions(gain=gain, max_error=np.inf)
                    reg = sprl.learn_from_recorded(t, x, u, Q=np.eye(n), R=np.eye(m), interval=0.02, options=opts)
                    acc[gain].append(rel(reg.K, truth(plant)))
            print(f"{f'{plant} record, noise {sigma:g} x RMS, seeds 0-2':42s}", both(acc))
    p = sprl.paper_example(horizon=201.0)
    acc = {"pi": [], "ce": []}
    for seed in range(3):
        for g, v in regulators(p, seed=seed, measurement_noise=1e-2).items():
            acc[g] += v
    print(f"{'paper T=201, measurement_noise 1e-2, seeds 0-2':42s}", both(acc))


if __name__ == "__main__":
    main()
