"""Learning the regulator of a nonlinear pendulum about its hanging equilibrium.

    θ'' = -(g/l) sin θ - b θ' + u,   x = (θ, θ'),   g/l = 1, b = 0.5.

sprl explores the pendulum through a Python function (it never sees the
model) and learns the LQR gain for Q = I, R = 1. The linearization at θ = 0
has an LQR gain K_lin; the learned gain differs from it because the data
see sin θ, whose best linear fit over the explored range is softer than θ:
for a state spread of θ_rms the effective stiffness drops by about θ_rms²/2,
and the gain moves by about θ_rms²/6 (relative). Measured (this script):

    amplitude 0.05: θ_rms 0.067, gap 6.5e-4 (θ_rms²/6 = 7.4e-4)
    amplitude 0.10: θ_rms 0.134, gap 2.6e-3 (3.0e-3)
    amplitude 0.20: θ_rms 0.271, gap 1.1e-2 (1.2e-2)

Smaller probes approach the linearization's gain, as a square; the error
estimate (which sees the nonlinearity as a misfit) covers each gap.

Run: python examples/gallery/pendulum.py
"""

import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import sprl

OUT = Path(os.environ.get("SPRL_GALLERY_OUT", "."))

G_OVER_L, DAMPING = 1.0, 0.5


def pendulum(t, x, u):
    return np.array([x[1], -G_OVER_L * np.sin(x[0]) - DAMPING * x[1] + u[0]])


def main():
    A_lin = np.array([[0.0, 1.0], [-G_OVER_L, -DAMPING]])
    B_lin = np.array([[0.0], [1.0]])
    K_lin = sprl.lqr(A_lin, B_lin, np.eye(2), np.eye(1))[0]
    plant = sprl.Plant.from_function(pendulum, states=2, inputs=1)
    print(f"LQR gain of the linearization: {np.round(K_lin, 6).tolist()}")
    spread, gaps = [], []
    for amplitude in (0.05, 0.1, 0.2):
        opts = sprl.LearningOptions(amplitude=amplitude, window=20.0, drift=False, max_error=np.inf)
        episode = sprl.explore(plant, opts, t1=20.0, x0=[0.0, 0.0])
        learned = sprl.learn_regulator(episode, Q=np.eye(2), R=np.eye(1), options=opts)
        theta_rms = float(np.sqrt(np.mean(episode.x[:, 0] ** 2)))
        gap = float(np.abs(learned.K - K_lin).max() / np.abs(K_lin).max())
        print(
            f"amplitude {amplitude:4.2f}: K = {np.round(learned.K, 6).tolist()}, theta_rms {theta_rms:.3f}, "
            f"gap {gap:.1e} (predicted theta_rms^2/6 = {theta_rms**2 / 6:.1e}, "
            f"estimate {learned.error_estimate.total:.1e})"
        )
        spread.append(theta_rms)
        gaps.append(gap)
    if "SPRL_GALLERY_OUT" in os.environ:
        fig = Figure(figsize=(5.2, 3.8), layout="constrained")
        ax = fig.add_subplot()
        ax.loglog(spread, gaps, "o-", label="learned gain vs the linearization's LQR")
        ax.loglog(spread, np.square(spread) / 6, "k:", label="θ_rms² / 6")
        ax.set_xlabel("θ_rms of the exploration")
        ax.set_ylabel("relative gain gap")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        fig.savefig(OUT / "pendulum.png", dpi=100)


if __name__ == "__main__":
    main()
