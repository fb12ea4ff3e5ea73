"""Learning from recorded, noisy data.

An oscillator simulated outside sprl (scipy's DOP853), sampled at 1 kHz for 20 s, with Gaussian noise of
σ × RMS(x) on the recorded states; the regulator learned from the samples with plain least squares and
with the noise-robust estimator (instrumental variables on ramp-weighted rows), against the ARE gain.
"""

import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy.integrate import solve_ivp

import sprl

OUT = Path(os.environ.get("SPRL_GALLERY_OUT", "."))
A, B = np.array([[0.0, 1.0], [-1.0, -0.4]]), np.array([[0.0], [1.0]])
K = sprl.lqr(A, B, np.eye(2), np.eye(1))[0]
rng = np.random.default_rng(0)
w, ph = rng.uniform(-50, 50, 100), rng.uniform(0, 2 * np.pi, 100)


def u(t):
    return 0.5 * np.sin(np.multiply.outer(t, w) + ph).sum(axis=-1, keepdims=True)


t = np.arange(20001) / 1000.0
x = solve_ivp(
    lambda s, z: A @ z + B @ u(np.array(s)).ravel(),
    (0, 20),
    [1.0, 0.0],
    method="DOP853",
    rtol=1e-11,
    atol=1e-13,
    t_eval=t,
).y.T
sigmas = (1e-4, 1e-3, 1e-2)
errors = {"ls": [], "iv": []}
for sigma in sigmas:
    noisy = x + sigma * np.sqrt((x**2).mean(axis=0)) * np.random.default_rng(1).standard_normal(x.shape)
    for est in errors:
        reg = sprl.learn_from_recorded(
            t,
            noisy,
            u(t),
            Q=np.eye(2),
            R=np.eye(1),
            interval=0.02,
            options=sprl.LearningOptions(max_error=np.inf, estimator=est, gain="pi"),
        )
        errors[est].append(np.abs(reg.K - K).max() / np.abs(K).max())
        print(
            f"sigma = {sigma:g}, {est}: relative gain error {errors[est][-1]:.1e}, "
            f"estimate {reg.error_estimate.total:.1e}"
        )
fig = Figure(figsize=(5.6, 4.0), layout="constrained")
ax = fig.add_subplot()
ax.loglog(sigmas, errors["ls"], "o--", label="least squares")
ax.loglog(sigmas, errors["iv"], "s-", label="instrumental variables (default for noisy data)")
ax.set_xlabel("measurement noise σ / RMS(x)")
ax.set_ylabel("relative gain error")
ax.grid(alpha=0.3, which="both")
ax.legend(fontsize=8)
fig.savefig(OUT / "recorded_noisy.png", dpi=100)
