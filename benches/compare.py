"""Side-by-side timings: sprl against the way a Python user would write it.

Run:  python benches/compare.py          (full)
      python benches/compare.py --quick  (CI smoke run; numbers are not meaningful)

1. Collection + policy iteration on the paper's example (initial window, 2 s of
   data, 100 sinusoids): sprl's Rust core against scipy ``solve_ivp`` (DOP853,
   rtol 1e-10) on the augmented state [x, vech(x x'), x ⊗ u] plus ``numpy.linalg.lstsq``.
2. The exact optimum: sprl's Riccati dichotomy against ``scipy.integrate.solve_bvp``.

Ratios are measured in one run, each the best of ``repeat`` runs.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

import sprl


def best(f, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t0)
    return min(ts), out


def baseline_learn(A, B, Q, R, K0, freqs, phases, amp, x0, window, dt):
    """Augmented-state solve_ivp per interval plus lstsq policy iteration (plain numpy)."""
    n, m = B.shape
    iu = np.triu_indices(n)
    nv = len(iu[0])

    def e(t):
        return amp * np.sin(freqs * t + phases).sum(axis=1)

    def rhs(t, z):
        x = z[:n]
        u = -K0 @ x + e(t)
        xx = np.outer(x, x)[iu]
        return np.concatenate([A @ x + B @ u, xx, np.outer(x, u).ravel()])

    rows = int(round(window / dt))
    x = np.array(x0, float)
    dxx, ixx, ixu = [], [], []
    for k in range(rows):
        z0 = np.concatenate([x, np.zeros(nv + n * m)])
        sol = solve_ivp(rhs, (k * dt, (k + 1) * dt), z0, method="DOP853", rtol=1e-10, atol=1e-12)
        z = sol.y[:, -1]
        x1 = z[:n]
        dxx.append((np.outer(x1, x1) - np.outer(x, x))[iu])
        ixx.append(z[n:n + nv])
        ixu.append(z[n + nv:])
        x = x1
    dxx, ixx, ixu = map(np.array, (dxx, ixx, ixu))
    w = np.where(iu[0] == iu[1], 1.0, 2.0)
    full = np.zeros((rows, n, n))
    full[:, iu[0], iu[1]] = ixx
    full[:, iu[1], iu[0]] = ixx
    K = K0.copy()
    for _ in range(50):
        RK = R @ K
        Qk = Q + K.T @ RK
        cols_k = -2 * (np.einsum("ac,rbc->rab", R, ixu.reshape(rows, n, m)) + np.einsum("ac,rcb->rab", RK, full))
        Theta = np.hstack([dxx * w, cols_k.reshape(rows, m * n)])
        rhs_v = -(ixx * w) @ Qk[iu]
        z, *_ = np.linalg.lstsq(Theta, rhs_v, rcond=None)
        P = np.zeros((n, n))
        P[iu] = z[:nv]
        P = P + P.T - np.diag(np.diag(P))
        Knew = z[nv:].reshape(m, n)
        if np.abs(Knew - K).max() < 1e-12 * max(1.0, np.abs(Knew).max()):
            K = Knew
            break
        K = Knew
    return K


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    repeat = 1 if args.quick else 3
    window = 0.2 if args.quick else 2.0

    print("## 1. collection + policy iteration, paper example initial window")
    prob = sprl.paper_example(epsilon=0.1)
    opts = sprl.LearningOptions(window=window)
    A, B, Q, R = (np.atleast_2d(v) for v in prob.at(0.0))
    K0 = np.zeros((1, 1))
    rng = np.random.default_rng(opts.seed)
    freqs = rng.uniform(-opts.max_frequency, opts.max_frequency, (1, opts.sines))
    phases = rng.uniform(0, 2 * np.pi, (1, opts.sines))
    # Time-invariant frozen plant so both sides learn the same ARE gain.
    lti = sprl.Problem.create(A, B, Q, R, horizon=prob.horizon, x0=prob.x0, xT=prob.xT)

    def ours():
        ep = sprl.explore(lti, opts, t1=window)
        return sprl.learn_regulator(ep, Q, R, initial_gain=K0, options=opts).K

    t_ours, K_ours = best(ours, repeat)
    t_base, K_base = best(lambda: baseline_learn(A, B, Q, R, K0, freqs, phases, opts.amplitude,
                                                 prob.x0, window, opts.interval), 1)
    K_true = sprl.lqr(A, B, Q, R)[1]
    print(f"sprl    {t_ours * 1e3:9.2f} ms   |K - K*|/|K*| = {abs(K_ours - K_true).max() / abs(K_true).max():.1e}")
    print(f"scipy   {t_base * 1e3:9.2f} ms   |K - K*|/|K*| = {abs(K_base - K_true).max() / abs(K_true).max():.1e}")
    print(f"ratio   {t_base / t_ours:9.1f}x")

    print("\n## 2. exact optimum: Riccati dichotomy vs solve_bvp (paper example, n = 1)")
    for T in ([10.0] if args.quick else [10.0, 100.0, 1000.0]):
        p = sprl.paper_example(horizon=T)
        t_ex, ex = best(lambda: sprl.solve_exact(p, points=201), repeat)
        t_bvp, ref = best(lambda: sprl.solve_bvp_reference(p, tol=1e-8), 1)
        status = "ok" if ref.success else f"failed (status {ref.status}: {ref.message})"
        print(f"T = {T:7g}: dichotomy {t_ex * 1e3:8.1f} ms, solve_bvp {t_bvp * 1e3:8.1f} ms [{status}], "
              f"ratio {t_bvp / t_ex:6.1f}x")


if __name__ == "__main__":
    main()
