"""Beyond the paper: the second-order composite.

A 2-state oscillator whose stiffness grows over the horizon, `k = 1 + 0.5τ`. The paper's composite freezes
each boundary layer at its end and is optimal to O(ε); correcting each layer from its end's coefficients and
their rates (model-based: the model's; learned: the pair and drift rates learned at each end) makes it
O(ε²). Trajectories at T = 20 against the exact optimum, then the error against ε for both orders, model-based
and learned, with fitted slopes, and the learned composite's error statement (`composite_bound`).
"""

import os
from pathlib import Path

import numpy as np

import sprl
from sprl import plotting

OUT = Path(os.environ.get("SPRL_GALLERY_OUT", "."))
quick = bool(os.environ.get("SPRL_DOCS_QUICK"))


def spring(horizon):
    A = {"polynomial": [[[0, 1], [-1, 0]], [[0, 0], [-0.5, 0]]]}
    return sprl.Problem.create(A, [[0], [1]], np.eye(2), [[1]], horizon=horizon, x0=[1, 0], xT=[0.5, -0.5])


p = spring(20.0)
exact = sprl.solve_exact(p)
learned = sprl.learn_regulators(p)
runs = {
    "order 1, model": sprl.simulate_composite(p, sprl.CompositeGains.from_problem(p)),
    "order 2, model": sprl.simulate_composite(p, sprl.CompositeGains.from_problem(p, order=2)),
    "order 2, learned": sprl.simulate_composite(p, learned.composite_gains(2)),
}
for label, run in runs.items():
    print(f"T = 20, {label:17s} max |x - x*| = {sprl.compare(run, exact).max_state_error:.2e}")
bound = learned.composite_bound()
print(f"learned order 2: bound on its distance from the model's order 2 {bound.total:.1e}")
# The curves lie on top of each other; the bottom panel tells them apart by their distance from the optimum.
plotting.compare(exact, *runs.values(), labels=list(runs), errors=True).savefig(OUT / "trajectories.png", dpi=100)

epsilons = np.array([0.2, 0.1, 0.05] if quick else [0.2, 0.1, 0.05, 0.02, 0.01])
errors = {name: [] for name in ("order 1, model", "order 1, learned", "order 2, model", "order 2, learned")}
for eps in epsilons:
    q = spring(1 / eps)
    ex, res = sprl.solve_exact(q), sprl.learn_regulators(q)
    for order in (1, 2):
        for source, gains in (
            ("model", sprl.CompositeGains.from_problem(q, order=order)),
            ("learned", res.composite_gains(order)),
        ):
            run = sprl.simulate_composite(q, gains)
            errors[f"order {order}, {source}"].append(sprl.compare(run, ex).max_state_error)
slopes = {name: float(np.polyfit(np.log(epsilons), np.log(e), 1)[0]) for name, e in errors.items()}
for name, s in slopes.items():
    print(f"{name:17s} slope {s:.2f}: " + ", ".join(f"{e:.1e}" for e in errors[name]))
plotting.error_vs_epsilon(epsilons, {k: np.array(v) for k, v in errors.items()}, slopes).savefig(
    OUT / "error_vs_epsilon.png", dpi=100
)
