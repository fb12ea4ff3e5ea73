"""A MIMO time-varying plant.

Two states, two inputs, `A(τ)` and `B(τ)` drifting over the horizon: the exact optimum, the model-based and
learned composites (feedback and re-planned), and the learned gains against the model's, with their error
estimates. The curves lie on top of each other; the bottom panel tells them apart by their distance from
the optimum.
"""

import os
from pathlib import Path

import numpy as np

import sprl
from sprl import plotting

OUT = Path(os.environ.get("SPRL_GALLERY_OUT", "."))
p = sprl.Problem.create(
    "[[-1 + 0.3*exp(-2*tau), 0.5], [0.2*tau, -0.5 - tau**2]]",
    "[[1, 0], [0.5*tau, 1]]",
    np.eye(2),
    np.eye(2),
    horizon=30.0,
    x0=[1.0, -1.0],
    xT=[0.5, 0.5],
)
exact = sprl.solve_exact(p)
model = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
learned = sprl.learn_regulators(p, sprl.LearningOptions(amplitude=1.0))
for name, reg, K in (("K_a", learned.initial, model.Ka), ("K_b", learned.terminal, model.Kb)):
    err = np.abs(reg.K - K).max() / np.abs(K).max()
    print(
        f"{name}: relative error {err:.1e}, estimate {reg.error_estimate.total:.1e} "
        f"({reg.error_estimate.limited_by}), window {reg.window:g}"
    )
runs = [
    sprl.simulate_composite(p, model),
    sprl.simulate_composite(p, learned.composite_gains()),
    sprl.simulate_composite(p, learned.composite_gains(), form="replanned"),
]
for label, run in zip(("model feedback", "learned feedback", "learned re-planned"), runs):
    m = sprl.compare(run, exact)
    print(f"{label:20s} max state error {m.max_state_error:.2e}, terminal miss {m.terminal_error:.2e}")
plotting.compare(exact, *runs, labels=["model-based", "learned", "learned, re-planned"], errors=True).savefig(
    OUT / "mimo_ltv.png", dpi=100
)
