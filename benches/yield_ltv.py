"""Issue 20's yield set: random LTV plants (n <= 8, five drift shapes, T >= 30) learned at the defaults.

Usage: python benches/yield_ltv.py FIRST_SEED END_SEED   (the numbers in BENCHMARKS.md: 0 60)
"""

import multiprocessing as mp
import sys

import numpy as np

import sprl

SHAPES = ["linear", "sin3", "sin10", "exp", "pwl"]


def plant(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 9))
    m = int(rng.integers(1, max(2, n // 2 + 1)))
    shape = SHAPES[seed % len(SHAPES)]
    T = float(rng.choice([30.0, 60.0, 120.0]))
    A0 = rng.normal(size=(n, n)) / np.sqrt(n) - np.eye(n)
    A1 = 0.5 * rng.normal(size=(n, n)) / np.sqrt(n)
    B = rng.normal(size=(n, m))
    taus = np.linspace(0, 1, 33)
    f = {
        "linear": taus,
        "sin3": np.sin(3 * taus),
        "sin10": 0.3 * np.sin(10 * taus),
        "exp": np.exp(-3 * taus) - 1,
        "pwl": np.minimum(taus, 0.5),
    }[shape]
    vals = np.array([A0 + fi * A1 for fi in f])
    kind = "linear" if shape == "pwl" else "cubic"
    return sprl.Problem.create(
        {"tau": taus.tolist(), "values": vals, "kind": kind},
        B,
        np.eye(n),
        np.eye(m),
        horizon=T,
        x0=np.ones(n),
        xT=np.zeros(n),
    ), (n, m, shape, T)


def run(seed):
    try:
        p, info = plant(seed)
    except sprl.SprlError as e:
        return seed, None, "problem " + type(e).__name__, None
    truth = (sprl.initial_regulator(p).K, sprl.terminal_regulator(p).K)
    rel = lambda a, b: float(np.abs(a - b).max() / np.abs(b).max())
    try:
        res = sprl.learn_regulators(p)
        t, e = [], []
        for side, k in (("initial", 0), ("terminal", 1)):
            reg = getattr(res, side)
            if reg is not None:
                t.append(rel(reg.K, truth[k]))
                e.append(reg.error_estimate.total)
        if not res.complete:
            ((side, ex),) = res.errors.items()
            return seed, info, f"partial {type(ex).__name__}: {str(ex)[:140]}" + learnable(p, truth, side), (t, e)
        return seed, info, "ok", (t, e)
    except sprl.SprlError as ex:
        return (
            seed,
            info,
            f"{type(ex).__name__}: {str(ex)[:120]}" + learnable(p, truth, "initial") + learnable(p, truth, "terminal"),
            None,
        )


def learnable(p, truth, side):
    """Whether the failed side is truly within 1e-2 when refusals are off (max_error = inf)."""
    rel = lambda a, b: float(np.abs(a - b).max() / np.abs(b).max())
    try:
        res = sprl.learn_regulators(p, sprl.LearningOptions(max_error=np.inf))
        reg = getattr(res, side)
        if reg is None:
            return f" [{side}: unlearnable, {type(res.errors[side]).__name__}]"
        err = rel(reg.K, truth[0 if side == "initial" else 1])
        return f" [{side}: true {err:.1e} {'LEARNABLE' if err <= 1e-2 else 'beyond 1e-2'}]"
    except sprl.SprlError as ex:
        return f" [{side}: unlearnable, {type(ex).__name__}]"


if __name__ == "__main__":
    a, b = int(sys.argv[1]), int(sys.argv[2])
    with mp.Pool(2) as pool:
        res = pool.map(run, range(a, b))
    ok = [r for r in res if r[2] == "ok"]
    valid = [r for r in res if r[1] is not None]
    miss = [r for r in res if r[3] is not None and any(t > e for t, e in zip(*r[3]))]
    gains = sum(len(r[3][0]) for r in res if r[3] is not None)
    print(f"gains delivered {gains} of {2 * len(valid)} ({gains / max(2 * len(valid), 1):.0%})")
    print(f"valid {len(valid)} delivered {len(ok)} ({len(ok) / max(len(valid), 1):.0%}) misses {len(miss)}")
    from collections import Counter

    print(Counter(r[2].split(":")[0] for r in valid if r[2] != "ok"))
    lost = sum(r[2].count("LEARNABLE") for r in valid)
    beyond = sum(r[2].count("beyond 1e-2") + r[2].count("unlearnable") for r in valid)
    print(
        f"refused sides truly within 1e-2 (needless): {lost}; refused sides beyond 1e-2 or unlearnable: {beyond}; "
        f"yield over learnable sides {gains}/{gains + lost} = {gains / max(gains + lost, 1):.0%}"
    )
    for r in valid:
        if r[2] != "ok":
            print("  ", r[0], r[1], r[2])
    for r in miss:
        print("  MISS", r)
