"""Side-by-side timings: sprl against the way a Python user would write it.

Run:  python benches/compare.py          (full)
      python benches/compare.py --quick  (CI smoke run; numbers are not meaningful)
      python benches/compare.py --only exact scaling   (some sections)

1. learning: collection + policy iteration on frozen plants (the paper's example
   at tau = 0 and a random n = 6, m = 2 plant, 100 sinusoids per input): sprl's
   public API against scipy ``solve_ivp`` (DOP853) on the augmented state
   [x, vech(x x'), x ⊗ u] -- per interval, and in one call -- plus ``numpy.linalg.lstsq``.
2. exact: sprl's Riccati dichotomy against ``scipy.integrate.solve_bvp`` at matched
   accuracy (solve_bvp swept over tol, both measured against a finer RK4 truth), and
   against Hermite-Simpson collocation solved by IPOPT through CasADi (swept over the
   mesh) when casadi is installed (``pip install -e '.[bench]'``).
   horizon: the exact solver's cost against T -- constant coefficients in closed
   form (``method="expm"``, the default for them) beside the RK4 dichotomy, and a
   time-varying plant.
3. scaling: learning time against the number of rows and against n.
4. efficiency: the RK4 collection's flop rate against a measured single-core peak.

Ratios are measured side by side in one run. Section 1: sprl the best of 200
runs, each baseline the best of 3; section 2: the dichotomy the best of 3,
solve_bvp one run (quick mode: fewer of each).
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


def baseline_learn(A, B, Q, R, K0, freqs, phases, amp, x0, window, dt, rtol=1e-10, one_call=False):
    """Augmented-state solve_ivp plus lstsq policy iteration (plain numpy).

    ``one_call=False`` integrates interval by interval, resetting the
    integrals (the issue's baseline); ``one_call=True`` integrates the whole
    window once with ``t_eval`` on the interval grid and differences the
    running integrals, the cheaper way a Python user might write it.
    """
    n, m = B.shape
    iu = np.triu_indices(n)
    nv = len(iu[0])
    freqs, phases = np.atleast_2d(freqs), np.atleast_2d(phases)

    def e(t):
        return amp * np.sin(freqs * t + phases).sum(axis=1)

    def rhs(t, z):
        x = z[:n]
        u = -K0 @ x + e(t)
        xx = np.outer(x, x)[iu]
        return np.concatenate([A @ x + B @ u, xx, np.outer(x, u).ravel()])

    rows = int(round(window / dt))
    if one_call:
        grid = np.arange(rows + 1) * dt
        z0 = np.concatenate([np.asarray(x0, float), np.zeros(nv + n * m)])
        sol = solve_ivp(rhs, (0.0, grid[-1]), z0, method="DOP853", rtol=rtol, atol=rtol * 1e-2, t_eval=grid)
        Z = sol.y.T
        X = Z[:, :n]
        dxx = np.array([(np.outer(X[k + 1], X[k + 1]) - np.outer(X[k], X[k]))[iu] for k in range(rows)])
        ixx = np.diff(Z[:, n : n + nv], axis=0)
        ixu = np.diff(Z[:, n + nv :], axis=0)
    else:
        x = np.array(x0, float)
        dxx, ixx, ixu = [], [], []
        for k in range(rows):
            z0 = np.concatenate([x, np.zeros(nv + n * m)])
            sol = solve_ivp(rhs, (k * dt, (k + 1) * dt), z0, method="DOP853", rtol=rtol, atol=rtol * 1e-2)
            z = sol.y[:, -1]
            x1 = z[:n]
            dxx.append((np.outer(x1, x1) - np.outer(x, x))[iu])
            ixx.append(z[n : n + nv])
            ixu.append(z[n + nv :])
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
        Knew = z[nv:].reshape(m, n)
        if np.abs(Knew - K).max() < 1e-12 * max(1.0, np.abs(Knew).max()):
            K = Knew
            break
        K = Knew
    return K


def learning_comparison(name, prob, opts, window, repeat, rtols, quick):
    """Section 1 for one frozen (time-invariant) plant: sprl vs the solve_ivp baselines."""
    A, B, Q, R = (np.atleast_2d(v) for v in prob.at(0.0))
    n, m = B.shape
    K0 = np.zeros((m, n))
    rng = np.random.default_rng(opts.seed)
    freqs = rng.uniform(-opts.max_frequency, opts.max_frequency, (m, opts.sines))
    phases = rng.uniform(0, 2 * np.pi, (m, opts.sines))
    lti = sprl.Problem.create(A, B, Q, R, horizon=prob.horizon, x0=prob.x0, xT=prob.xT)

    def ours():
        ep = sprl.explore(lti, opts, t1=window)
        return sprl.learn_regulator(ep, Q=Q, R=R, initial_gain=K0, options=opts).K

    # Sub-millisecond: best of many runs; the baselines: best of 3 (1 in quick mode).
    t_ours, K_ours = best(ours, 5 if quick else 200)
    K_true = sprl.lqr(A, B, Q, R)[0]

    def err(K):
        return np.abs(K - K_true).max() / np.abs(K_true).max()

    print(f"{name}: {int(round(window / opts.interval))} rows")
    print(f"  sprl                          {t_ours * 1e3:9.3f} ms   |K - K*|/|K*| = {err(K_ours):.1e}")
    for one_call in (False, True):
        for rtol in rtols:
            t_base, K_base = best(
                lambda: baseline_learn(
                    A, B, Q, R, K0, freqs, phases, opts.amplitude, prob.x0, window, opts.interval, rtol, one_call
                ),
                1 if quick else 3,
            )
            label = ("one call" if one_call else "per interval") + f", rtol {rtol:.0e}"
            print(
                f"  solve_ivp {label:20s} {t_base * 1e3:9.2f} ms   |K - K*|/|K*| = {err(K_base):.1e}   "
                f"ratio {t_base / t_ours:7.1f}x"
            )


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument(
        "--only",
        nargs="+",
        choices=SECTIONS,
        default=SECTIONS,
        metavar="SECTION",
        help=f"run only these sections ({', '.join(SECTIONS)})",
    )
    args = ap.parse_args(argv)
    repeat = 1 if args.quick else 3
    window = 0.2 if args.quick else 2.0
    for name in args.only:
        globals()[f"section_{name}"](args, repeat, window)


SECTIONS = ["learning", "exact", "horizon", "scaling", "efficiency"]


def section_learning(args, repeat, window):
    print("## 1. collection + policy iteration on frozen plants (K0 = 0)")
    rtols = (1e-6,) if args.quick else (1e-10, 1e-9, 3e-9, 1e-8, 1e-6)
    learning_comparison(
        "paper example at tau = 0 (a = -1, b = 1)",
        sprl.paper_example(epsilon=0.1),
        sprl.LearningOptions(window=window),
        window,
        repeat,
        rtols,
        args.quick,
    )
    learning_comparison(
        "n = 6, m = 2 random stable plant",
        lti_problem(6, 2),
        sprl.LearningOptions(amplitude=1.0),
        2.0 if args.quick else 4.0,
        repeat,
        rtols,
        args.quick,
    )


def section_exact(args, repeat, window):
    print("\n## 2. exact optimum at matched accuracy: Riccati dichotomy (Rust RK4) vs scipy solve_bvp")
    print(
        "error: the largest state difference from a uniform RK4 truth at a third of the default step "
        "(81x less step error), sampled densely in both layers; solve_bvp is swept over tol and its "
        "fastest run at least as accurate as sprl's sets the ratio"
    )
    cases = [(1, 10.0)] if args.quick else [(n, T) for n in (1, 4, 10) for T in (10.0, 100.0, 1000.0)]
    # 1e-10 is left out: it took 171 s at n = 10, T = 1000 and was never needed (sprl errs above 1e-10)
    tols = (1e-7, 1e-8) if args.quick else (1e-6, 1e-7, 1e-8, 1e-9)
    for n, T in cases:
        p = exact_problem(n, T)
        t_ex, ex = best(lambda: sprl.solve_exact(p, points=201), repeat)
        ts, truth, reference = exact_truth(p)
        err = np.abs(ex.at(ts)[0] - truth).max()
        line = f"n = {n:2d}, T = {T:6g}: dichotomy {t_ex * 1e3:8.1f} ms, error {err:.1e};"
        matched, runs = None, []
        for tol in tols:
            t_bvp, ref = best(lambda: sprl.solve_bvp_reference(p, tol=tol, max_nodes=200_000), 1)
            if not ref.success:
                runs.append(f"tol {tol:g} failed")
                continue
            e_bvp = np.abs(ref.at(ts)[0] - truth).max()
            runs.append(f"tol {tol:g}: {t_bvp * 1e3:.0f} ms, {e_bvp:.1e}")
            if e_bvp <= err and (matched is None or t_bvp < matched[0]):
                matched = (t_bvp, tol)
        if matched is None:
            line += " solve_bvp did not reach it"
        else:
            line += f" solve_bvp as accurate at tol {matched[1]:g}: ratio {matched[0] / t_ex:6.1f}x"
        line += "\n    solve_bvp " + "; ".join(runs)
        if casadi_available():
            line += "\n    " + casadi_sweep(p, reference, err, t_ex, args.quick)
        print(line)


def casadi_available():
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True


def casadi_sweep(p, reference, err, t_ex, quick):
    """Hermite-Simpson collocation on finer meshes until it is as accurate as sprl (the first such mesh
    is the fastest: the cost grows with N).

    Its error is taken at its own nodes, where the scheme is fourth order; between them its cubic
    Hermite interpolant is only third order (the node controls are less accurate), so this is kinder
    to the baseline than sprl's dense error.
    """
    runs = []
    for N in (100, 400) if quick else (250, 500, 1000, 2000, 4000, 8000, 16000, 32000):
        try:
            secs, t, X = casadi_collocation(p, N)
        except (RuntimeError, MemoryError) as e:
            runs.append(f"N {N}: {e}")
            break
        e_c = np.abs(X - reference.at(t)[0]).max()
        runs.append(f"N {N}: {secs * 1e3:.0f} ms, {e_c:.1e}")
        if e_c <= err:
            return f"CasADi + IPOPT as accurate at N {N}: ratio {secs / t_ex:6.1f}x; " + "; ".join(runs)
    return "CasADi + IPOPT did not reach it: " + "; ".join(runs)


def casadi_collocation(p, N):
    """The fixed-endpoint LQ problem by Hermite-Simpson collocation, solved by IPOPT through CasADi.

    The mesh of ``N`` intervals is graded into both boundary layers: node density
    ``exp(-mu d / 4) + 0.02`` at distance ``d`` from the nearer end, ``mu`` the slower endpoint
    closed loop's decay rate, which spreads the scheme's O(h^4 mu^4 exp(-mu d)) error evenly across a
    layer (sprl grades its own layers alike): kinder to the baseline than a uniform mesh. The problem
    is handed to IPOPT as a sparse QP (quadratic cost, linear defects). The coefficients are sampled
    before the clock starts; the time returned counts building the QP, creating the solver and
    solving it. Returns ``(seconds, t, x)``: the nodes and the states there.
    """
    import casadi as ca
    from scipy import sparse

    n, m, T = p.states, p.inputs, p.horizon
    _, _, Ka, Kb = p.core.endpoint_roots()
    A0, B0, _, _ = p.at(0.0)
    A1, B1, _, _ = p.at(1.0)
    mu = min(np.abs(np.linalg.eigvals(A0 - B0 @ Ka).real).min(), np.abs(np.linalg.eigvals(-A1 + B1 @ Kb).real).min())
    fine = np.linspace(0.0, T, 200_001)
    density = np.exp(-mu * np.minimum(fine, T - fine) / 4) + 0.02
    mass = np.concatenate([[0.0], np.cumsum(0.5 * (density[1:] + density[:-1]))])
    t = np.interp(np.linspace(0.0, mass[-1], N + 1), mass, fine)
    N = len(t) - 1
    tm = 0.5 * (t[:-1] + t[1:])
    coef = [p.at(s / T) for s in t]
    cm = [p.at(s / T) for s in tm]

    t0 = time.perf_counter()
    A = np.array([c[0] for c in coef])
    B = np.array([c[1] for c in coef])
    Q = np.array([c[2] for c in coef])
    R = np.array([c[3] for c in coef])
    Am = np.array([c[0] for c in cm])
    Bm = np.array([c[1] for c in cm])
    Qm = np.array([c[2] for c in cm])
    Rm = np.array([c[3] for c in cm])
    h = np.diff(t)[:, None, None]
    eye = np.eye(n)
    nx, nu = (N + 1) * n, (N + 1) * m
    nz = nx + nu + N * m
    xi = lambda k: np.arange(n) + k[:, None] * n
    ui = lambda k: nx + np.arange(m) + k[:, None] * m
    wi = lambda k: nx + nu + np.arange(m) + k[:, None] * m
    k = np.arange(N)

    def blocks(rows, cols, vals):
        # vals (N, r, c) placed at rows (N, r) x cols (N, c)
        r = np.broadcast_to(rows[:, :, None], vals.shape)
        c = np.broadcast_to(cols[:, None, :], vals.shape)
        return r.ravel(), c.ravel(), vals.ravel()

    # x_mid = Mx0 x_k + Mx1 x_k+1 + Mu0 u_k + Mu1 u_k+1 (Hermite midpoint)
    Mx0 = 0.5 * eye + h / 8 * A[:-1]
    Mx1 = 0.5 * eye - h / 8 * A[1:]
    Mu0 = h / 8 * B[:-1]
    Mu1 = -h / 8 * B[1:]
    rows = xi(k)
    parts = [
        blocks(rows, xi(k), Mx0),
        blocks(rows, xi(k + 1), Mx1),
        blocks(rows, ui(k), Mu0),
        blocks(rows, ui(k + 1), Mu1),
    ]
    M = sparse.csr_matrix(
        (
            np.concatenate([q[2] for q in parts]),
            (np.concatenate([q[0] for q in parts]), np.concatenate([q[1] for q in parts])),
        ),
        shape=(N * n, nz),
    )
    # defect x_k+1 - x_k - h/6 (f_k + 4 f_mid + f_k+1) = 0
    G = 2 * h / 3 * Am
    D = [
        blocks(rows, xi(k), -eye - h / 6 * A[:-1] - G @ Mx0),
        blocks(rows, xi(k + 1), eye - h / 6 * A[1:] - G @ Mx1),
        blocks(rows, ui(k), -h / 6 * B[:-1] - G @ Mu0),
        blocks(rows, ui(k + 1), -h / 6 * B[1:] - G @ Mu1),
        blocks(rows, wi(k), -2 * h / 3 * Bm),
    ]
    ends = np.arange(n)
    rr = np.concatenate([q[0] for q in D] + [N * n + ends, N * n + n + ends])
    cc = np.concatenate([q[1] for q in D] + [ends, N * n + ends])
    vv = np.concatenate([q[2] for q in D] + [np.ones(2 * n)])
    Aeq = sparse.csc_matrix((vv, (rr, cc)), shape=(N * n + 2 * n, nz))
    beq = np.concatenate([np.zeros(N * n), p.x0, p.xT])
    # Simpson: h/6 (L_k + 4 L_mid + L_k+1), L = (x'Qx + u'Ru) / 2
    w = np.zeros(N + 1)
    w[:-1] += h[:, 0, 0] / 6
    w[1:] += h[:, 0, 0] / 6
    node = sparse.block_diag(
        [
            sparse.block_diag(list(w[:, None, None] * Q)),
            sparse.block_diag(list(w[:, None, None] * R)),
            sparse.block_diag(list(4 * h / 6 * Rm)),
        ]
    )
    H = (node + M.T @ sparse.block_diag(list(4 * h / 6 * Qm)) @ M).tocsc()

    z = ca.MX.sym("z", nz)
    Hc, Ac = ca.DM(H), ca.DM(Aeq)
    nlp = {"x": z, "f": 0.5 * ca.dot(z, ca.mtimes(Hc, z)), "g": ca.mtimes(Ac, z) - ca.DM(beq)}
    solver = ca.nlpsol(
        "hs", "ipopt", nlp, {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.tol": 1e-12}
    )
    sol = solver(x0=np.zeros(nz), lbg=0, ubg=0)
    zs = np.asarray(sol["x"]).ravel()
    seconds = time.perf_counter() - t0
    if not solver.stats()["success"]:
        raise RuntimeError(f"IPOPT: {solver.stats()['return_status']}")
    return seconds, t, zs[:nx].reshape(N + 1, n)


def exact_truth(p):
    """Times dense in both layers and the state there from uniform RK4 at a third of the default
    grid's finest step (RK4's error falls 81x), and that solution: the reference the solvers are measured
    against."""
    Pa, Pb, Ka, Kb = p.core.endpoint_roots()
    h = float(np.diff(p.core.exact_grid(Ka, Kb)).min())
    T = p.horizon
    edge = min(T, 60.0)
    ts = np.unique(
        np.concatenate([np.linspace(0, edge, 3001), np.linspace(T - edge, T, 3001), np.linspace(0, T, 2001)])
    )
    reference = sprl.solve_exact(p, points=2, step=h / 3)
    return ts, reference.at(ts)[0], reference


def constant_problem(n, m, T, fast=None):
    """A random constant plant (n states, m inputs); ``fast`` puts one mode at that rate (an engine-like
    plant: a -85 s^-1 mode beside slow ones)."""
    rng = np.random.default_rng(10 * n + m)
    A = rng.normal(size=(n, n)) / np.sqrt(n) - 0.2 * np.eye(n)
    if fast is not None:
        A[0, :] = 0.0
        A[0, 0] = -fast
    B = rng.normal(size=(n, m))
    return sprl.Problem.create(A, B, np.eye(n), np.eye(m), horizon=T, x0=np.ones(n), xT=np.linspace(-1, 1, n))


def section_horizon(args, repeat, window):
    print("\n## 2b. exact optimum against the horizon: closed form (expm) and the RK4 dichotomy")
    Ts = [10.0, 1e3] if args.quick else [10.0, 100.0, 1e3, 1e4, 1e5]
    cases = [("constant n = 4, m = 2", lambda T: constant_problem(4, 2, T))]
    if not args.quick:
        cases.append(("engine-like n = 6, m = 2, -85 s^-1 mode", lambda T: constant_problem(6, 2, T, 85.0)))
    for name, make in cases:
        for T in Ts:
            p = make(T)
            t_ex, ex = best(lambda: sprl.solve_exact(p, points=201), repeat)
            t_rk, rk = best(lambda: sprl.solve_exact(p, points=201, method="rk4"), repeat)
            print(
                f"{name}, T = {T:6g}: expm {t_ex * 1e3:8.2f} ms, rk4 {t_rk * 1e3:8.1f} ms "
                f"(ratio {t_rk / t_ex:6.1f}x, max|dx| {np.abs(rk.x - ex.x).max():.1e})"
            )
    for n in (1, 4) if args.quick else (1, 4, 10):
        for T in Ts:
            p = exact_problem(n, T)
            t_rk, _ = best(lambda: sprl.solve_exact(p, points=201), repeat)
            print(f"time-varying n = {n:2d} (rk4), T = {T:6g}: {t_rk * 1e3:9.1f} ms")


def section_scaling(args, repeat, window):
    print("\n## 3. scaling of learning time (collection + policy iteration)")
    rows_list = [250, 500] if args.quick else [1000, 2000, 4000, 8000, 16000]
    ts = []
    for rows in rows_list:
        p = lti_problem(2, 1)
        o = sprl.LearningOptions()
        t, _ = best(lambda: learn_once(p, o, rows * o.interval), repeat)
        ts.append(t)
        print(f"n = 2, m = 1, rows = {rows:5d}: {t * 1e3:8.2f} ms")
    print(
        f"fitted slope d log(time) / d log(rows) = {np.polyfit(np.log(rows_list), np.log(ts), 1)[0]:.2f} (linear = 1)"
    )
    ns = [2, 4] if args.quick else [2, 4, 8, 12, 16, 20, 24, 30]
    tn = []
    for n in ns:
        m = max(1, n // 2)
        p = lti_problem(n, m)
        unknowns = n * (n + 1) // 2 + n * m
        # Large n needs more rows and a looser rank tolerance (see BENCHMARKS.md).
        o = sprl.LearningOptions(amplitude=1.0, rank_rtol=1e-9 if n >= 8 else 1e-6)
        window = 7 * unknowns * o.interval
        t, res = best(lambda: learn_once(p, o, window), 1 if n > 16 else repeat)
        tn.append(t)
        K = sprl.lqr(*[np.atleast_2d(v) for v in p.at(0.0)])[0]
        print(
            f"n = {n:2d}, m = {m:2d}, {unknowns:4d} unknowns, {7 * unknowns:5d} rows: {t * 1e3:9.1f} ms, "
            f"|K - K*|/|K*| = {np.abs(res.K - K).max() / np.abs(K).max():.1e}, iterations {res.iterations}"
        )
    print(f"fitted slope d log(time) / d log(n) = {np.polyfit(np.log(ns), np.log(tn), 1)[0]:.2f}")
    p = lti_problem(20, 5)
    o = sprl.LearningOptions(amplitude=1.0, rank_rtol=1e-9)
    # 40 s: the error estimate also learns from a shorter part of the window (1/2, 2/3 or 3/4 of it),
    # and 1500 rows of this plant leave one direction below the rank tolerance.
    t20, res = best(lambda: learn_once(p, o, 40.0), repeat)
    K = sprl.lqr(*[np.atleast_2d(v) for v in p.at(0.0)])[0]
    print(
        f"n = 20, m = 5 (310 unknowns, 4000 rows = 40 s of data): {t20 * 1e3:.1f} ms (target < 1000 ms), "
        f"|K - K*|/|K*| = {np.abs(res.K - K).max() / np.abs(K).max():.1e}"
    )


def section_efficiency(args, repeat, window):
    print("\n## 4. efficiency of the RK4 collection")
    for n, m in ((1, 1), (6, 2), (20, 5)):
        p = lti_problem(n, m)
        o = sprl.LearningOptions()
        seconds = 2.0 if args.quick else 20.0
        t, ep = best(lambda: sprl.explore(p, o, t1=seconds), repeat)
        flops = ep.rows * collection_flops(n, m, o.sines, o.substeps)
        print(
            f"n = {n:2d}, m = {m}: {ep.rows * o.substeps} RK4 steps in {t * 1e3:.2f} ms, {flops / t / 1e9:.2f} GFLOP/s "
            f"= {flops / t / peak_flops():.1%} of the measured single-core peak"
        )


def collection_flops(n, m, sines, substeps):
    """Flops per data row of the collection as implemented (constant coefficients).

    Signal, per channel: the seed rotation (6 per term) and the two products of
    the CHUNK x L seeds with the L x (s+1) bases (2 x 2 L (s+1)). Each RK4 step:
    the forcing B v at three times; then either (n <= 6, m <= min(n, 3)) the
    affine map -- a forcing-only stage recursion (3 matvecs), stage states
    P_s x (3 matvecs), Φ x -- or the stage recursion (4 closed-loop matvecs and
    3 axpys); the controls -K X; the integrands; the update.
    """
    nv = n * (n + 1) // 2
    signal = m * (6 * sines + 4 * sines * (substeps + 1) + 3 * (2 * substeps + 1))
    forcing = 3 * 2 * n * m
    if n <= 6 and m <= min(n, 3):
        dynamics = 7 * 2 * n * n + 12 * n
    else:
        dynamics = 4 * (2 * n * n + n) + 3 * 2 * n + 5 * n
    controls = 4 * 2 * n * m
    integrands = 4 * (2 * nv + n + 2 * n * m + n + 2 * m)
    return signal + substeps * (forcing + dynamics + controls + integrands)


_PEAK = None


def peak_flops():
    """Single-core float64 peak, measured as a large single-threaded matmul in a fresh process."""
    global _PEAK
    if _PEAK is None:
        import os
        import subprocess
        import sys

        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
        env.pop("OPENBLAS_CORETYPE", None)
        env.pop("OPENBLAS_L2_SIZE", None)
        code = (
            "import numpy as np, time; a = np.random.rand(1500, 1500); a @ a; t = time.perf_counter(); "
            "[a @ a for _ in range(3)]; print(3 * 2 * 1500**3 / (time.perf_counter() - t))"
        )
        _PEAK = float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env).stdout)
    return _PEAK


def exact_problem(n, T):
    if n == 1:
        return sprl.paper_example(horizon=T)
    rng = np.random.default_rng(n)
    A0 = rng.normal(size=(n, n)) / np.sqrt(n) - np.eye(n)
    A1 = 0.3 * rng.normal(size=(n, n)) / np.sqrt(n)
    B = rng.normal(size=(n, max(1, n // 2)))
    return sprl.Problem.create(
        {"polynomial": [A0, A1]}, B, np.eye(n), np.eye(B.shape[1]), horizon=T, x0=np.ones(n), xT=np.linspace(-1, 1, n)
    )


def lti_problem(n, m):
    rng = np.random.default_rng(100 + n)
    A = rng.normal(size=(n, n)) / np.sqrt(n) - 1.5 * np.eye(n)
    B = rng.normal(size=(n, m))
    return sprl.Problem.create(A, B, np.eye(n), np.eye(m), horizon=1000.0, x0=np.ones(n), xT=np.zeros(n))


def learn_once(p, o, window):
    ep = sprl.explore(p, o, t1=window)
    _, _, Q, R = p.at(0.0)
    return sprl.learn_regulator(ep, Q=Q, R=R, initial_gain=np.zeros((p.inputs, p.states)), options=o)


if __name__ == "__main__":
    main()
