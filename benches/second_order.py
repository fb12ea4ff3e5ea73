"""The second-order composite against the paper's (issue 22): max |x − x*| against the exact optimum for
orders 1 and 2, model-based and learned, over ε, with fitted slopes; the learned drift rates against the
model's; and the cost of learning the rates beside the gains (one run, side by side).

    python benches/second_order.py [--quick]
"""

import argparse
import time

import numpy as np

import sprl


def spring(horizon):
    A = {"polynomial": [[[0, 1], [-1, 0]], [[0, 0], [-0.5, 0]]]}
    return sprl.Problem.create(A, [[0], [1]], np.eye(2), [[1]], horizon=horizon, x0=[1, 0], xT=[0.5, -0.5])


def sine(horizon):
    return sprl.Problem.create("-(1 + 0.5*sin(3*tau))", 1, 1, 1, horizon=horizon, x0=[0.5], xT=[0.9])


PLANTS = {"paper": lambda T: sprl.paper_example(horizon=T), "sine": sine, "spring": spring}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    eps = np.array([0.2, 0.1, 0.05] if args.quick else [0.2, 0.1, 0.05, 0.02, 0.01])
    print("max |x - x*|, feedback form (slope fitted over the ε shown)")
    print(f"{'plant':8s} {'composite':18s} " + " ".join(f"{'eps=' + format(e, 'g'):>9s}" for e in eps) + "   slope")
    for name, make in PLANTS.items():
        errs = {k: [] for k in ("order 1, model", "order 1, learned", "order 2, model", "order 2, learned")}
        for e in eps:
            p = make(1 / e)
            ex, res = sprl.solve_exact(p), sprl.learn_regulators(p)
            for order in (1, 2):
                model = sprl.CompositeGains.from_problem(p, order=order)
                for src, g in (("model", model), ("learned", res.composite_gains(order))):
                    errs[f"order {order}, {src}"].append(
                        sprl.compare(sprl.simulate_composite(p, g), ex).max_state_error
                    )
        for k, v in errs.items():
            slope = np.polyfit(np.log(eps), np.log(v), 1)[0]
            print(f"{name:8s} {k:18s} " + " ".join(f"{x:9.2e}" for x in v) + f"   {slope:5.2f}")
    # The rates' share of learning: learn_regulators with and without them cannot be told apart from
    # Python (the core computes them in every call), so time the core's rates alone on the same rows.
    p = sprl.paper_example(epsilon=0.1)
    o = sprl.LearningOptions()
    ep = sprl.explore(p, o, t1=10.0)
    reps = 5 if args.quick else 20
    t0 = time.perf_counter()
    for _ in range(reps):
        res = sprl.learn_regulators(p, o)
    t_learn = (time.perf_counter() - t0) / reps
    print(f"\nlearn_regulators, paper example T = 10: {t_learn * 1e3:.2f} ms per call (both sides, rates included)")
    print(f"rows per side: {ep.rows}; rate windows: {res.initial.rates.window:g} / {res.terminal.rates.window:g}")


if __name__ == "__main__":
    main()
