"""The exact solver against `scipy.integrate.solve_bvp`.

The Riccati dichotomy (Rust RK4) and scipy's collocation solver on the same fixed-endpoint problem: the
trajectories, their largest difference, and the costs.
"""

import os
from pathlib import Path

import numpy as np

import sprl
from sprl import plotting

OUT = Path(os.environ.get("SPRL_GALLERY_OUT", "."))
p = sprl.Problem.create(
    "[[0, 1], [-(1 + 0.5*tau), -0.2]]", [[0.0], [1.0]], np.eye(2), [[1.0]], horizon=20.0, x0=[1.0, 0.0], xT=[0.0, 0.0]
)
exact = sprl.solve_exact(p, points=401)
ref = sprl.solve_bvp_reference(p)
xs = exact.at(ref.t)[0]
print(f"solve_bvp: {ref.message} ({ref.nodes} nodes)")
print(f"max |x_dichotomy - x_bvp| = {np.abs(xs - ref.x).max():.2e}; costs {exact.cost:.10f} and {ref.cost:.10f}")
fig, axes = plotting.new_figure(size=(6.0, 4.0))
ax = axes[0][0]
exact.plot(ax)
plotting.trajectory(ref.t, ref.x, ax=ax, label="solve_bvp", style="C1:", lw=2)  # one legend entry
ax.legend(fontsize=8)
fig.savefig(OUT / "exact_vs_bvp.png", dpi=100)
