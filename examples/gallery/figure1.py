"""The paper's Figure 1.

The dissipating-mass example `dx/dt = -(1 + 0.2τ)x + u` with `q = r = 1`, `x0 = 0.5`, `xT = 0.9`, at
ε = 0.9, 0.5 and 0.1: the exact optimum (Riccati dichotomy), and the model-based and learned composites in
the feedback form, on the true plant. The learned gains come from exploration data only.
"""

import os
from pathlib import Path

import sprl
from sprl import plotting

OUT = Path(os.environ.get("SPRL_GALLERY_OUT", "."))

cases = []
for eps in (0.9, 0.5, 0.1):
    p = sprl.paper_example(epsilon=eps)
    exact = sprl.solve_exact(p, points=801)
    model = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    learned = sprl.learn_regulators(p)
    runs = {
        "model-based composite": sprl.simulate_composite(p, model),
        "learned composite": sprl.simulate_composite(p, learned.composite_gains()),
    }
    cases.append({"epsilon": eps, "horizon": p.horizon, "exact": exact, "runs": runs})
    print(
        f"epsilon = {eps}: learned K_a = {learned.Ka[0, 0]:.5f}, K_b = {learned.Kb[0, 0]:.5f} "
        f"(model 0.41421, -2.76205); learned composite max state error "
        f"{sprl.compare(runs['learned composite'], exact).max_state_error:.2e}"
    )
plotting.figure1(cases).savefig(OUT / "figure1.png", dpi=100)
