"""The deployable controller, run outside sprl's simulator."""

import pathlib
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import sprl

ROOT = pathlib.Path(__file__).resolve().parents[1]


def true_plant(p):
    def f(t, x, ctrl):
        A, B, _, _ = p.at(t / p.horizon)
        return A @ x + B @ ctrl(t, x)

    return f


@pytest.mark.parametrize("form", ["feedback", "additive"])
def test_learned_controller_in_solve_ivp_matches_sprls_own_run(form):
    # The paper example (time-varying A(τ)) at ε = 0.1: the learned composite, as a Controller in an
    # independent DOP853 simulation (rtol 1e-12) of the true plant, against simulate_composite (RK4,
    # h = 1e-3): the two differ by their integration errors only, < 1e-6 (the test's bound).
    p = sprl.paper_example(epsilon=0.1)
    res = sprl.learn_regulators(p)
    ctrl = res.controller(form)
    f = true_plant(p)
    run = sprl.simulate_composite(p, res.composite_gains(), form=form, step=1e-3)
    sol = solve_ivp(
        lambda t, x: f(t, x, ctrl),
        (0, p.horizon),
        p.x0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        t_eval=run.t,
        dense_output=False,
    )
    assert sol.success
    np.testing.assert_allclose(sol.y.T, run.x, atol=1e-6)
    u = np.array([ctrl(t, x) for t, x in zip(run.t, run.x)])
    np.testing.assert_allclose(u, run.u, atol=1e-6)


def test_controller_attributes_and_errors():
    p = sprl.paper_example(epsilon=0.1)
    model = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    ctrl = model.controller(horizon=p.horizon, x0=p.x0, xT=p.xT)
    np.testing.assert_allclose(ctrl.Ka, model.Ka)
    # The layers reproduce the endpoint conditions: x_a(0) + x_b(0) = x0, x_a(T) + x_b(T) = xT.
    np.testing.assert_allclose(ctrl.x_a(0) + ctrl.x_b(0), p.x0, atol=1e-12)
    np.testing.assert_allclose(ctrl.x_a(p.horizon) + ctrl.x_b(p.horizon), p.xT, atol=1e-12)
    with pytest.raises(sprl.ShapeError):
        ctrl(0.0, np.zeros(3))
    with pytest.raises(sprl.InvalidArgumentError):
        model.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form="feedback", sample_time=0.1)
    with pytest.raises(sprl.InvalidArgumentError):
        model.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form="sideways")


def test_replanned_controller_in_a_sampled_loop():
    # A hardware-style loop: zero-order hold at 1 ms, the controller called once per sample. The
    # re-split drives the terminal miss far below the feedback form's O(ε).
    p = sprl.paper_example(epsilon=0.1)
    model = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    misses = {}
    for form in ("feedback", "replanned"):
        kw = dict(sample_time=1e-3) if form == "replanned" else {}
        ctrl = model.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form=form, **kw)
        x, dt = np.array(p.x0, float), 1e-3
        for k in range(int(round(p.horizon / dt))):
            t = k * dt
            u = ctrl(t, x)
            sol = solve_ivp(
                lambda s, z, u=u: p.at(s / p.horizon)[0] @ z + p.at(s / p.horizon)[1] @ u,
                (t, t + dt),
                x,
                rtol=1e-10,
                atol=1e-12,
            )
            x = sol.y[:, -1]
        misses[form] = float(np.abs(x - p.xT).max())
    assert misses["replanned"] < 0.1 * misses["feedback"], misses
    ctrl = model.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form="replanned")
    ctrl(0.5, p.x0)
    with pytest.raises(sprl.InvalidArgumentError, match="nondecreasing"):
        ctrl(0.1, p.x0)
    ctrl.reset()
    ctrl(0.1, p.x0)


def test_learn_regulators_from_recorded_reads_both_ends():
    # One recorded run of an LTI plant: both regulators from it, against the ARE gains.
    A, B = np.array([[0.0, 1.0], [-1.0, -0.4]]), np.array([[0.0], [1.0]])
    p = sprl.Problem.create(A, B, np.eye(2), [[1.0]], horizon=20.0, x0=[1.0, 0.0], xT=[0.0, 0.0])
    opts = sprl.LearningOptions(substeps=10)
    t, x, u = p.core.plant.collect_samples(
        p.x0,
        0.0,
        20.0,
        interval=0.01,
        substeps=10,
        k0=np.zeros((1, 2)),
        **dict(zip(("frequencies", "phases", "amplitude"), sprl.learning.probe._signal(2, 1, opts))),
    )
    res = sprl.learn_regulators_from_recorded(t, x, u, Q=np.eye(2), R=[[1.0]], interval=0.02)
    Ka = sprl.lqr(A, B, np.eye(2), np.eye(1))[0]
    Kb = sprl.lqr(-A, -B, np.eye(2), np.eye(1))[0]
    for reg, K in ((res.initial, Ka), (res.terminal, Kb)):
        err = np.abs(reg.K - K).max() / np.abs(K).max()
        assert err <= reg.error_estimate.total and err < 1e-6
    assert res.pair_error == {} and res.horizon == pytest.approx(20.0)
    with pytest.raises(sprl.InvalidArgumentError, match="Q0"):
        sprl.learn_regulators_from_recorded(t, x, u, R=[[1.0]])


def test_lqr_follows_python_control():
    A, B = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    K, S, E = sprl.lqr(A, B, np.eye(2), 1.0)  # a scalar R is a 1 × 1 matrix
    np.testing.assert_allclose(K, [[1.0, np.sqrt(3.0)]], rtol=1e-12)  # closed form of the double integrator
    np.testing.assert_allclose(np.sort_complex(E), np.sort_complex(np.linalg.eigvals(A - B @ K)))
    np.testing.assert_allclose(S, S.T)
    with pytest.raises(sprl.InvalidArgumentError, match="positive definite"):
        sprl.lqr(A, B, np.eye(2), -1.0)
    with pytest.raises(sprl.NonFiniteError):
        sprl.lqr(A, B, np.eye(2), np.nan)
    with pytest.raises(sprl.ShapeError):
        sprl.lqr(A, B, np.eye(2), np.eye(2))


@pytest.mark.parametrize("seed", range(5))
def test_lqr_takes_a_system_and_a_cross_weight_as_python_control_does(seed):
    control = pytest.importorskip("control")
    from scipy.signal import StateSpace

    rng = np.random.default_rng(seed)
    n, m = 4, 2
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, m))
    Q, R = np.eye(n), np.eye(m)
    N = 0.1 * rng.standard_normal((n, m))  # ‖N‖ < 1: [[Q, N], [N', R]] is positive definite
    sys = control.ss(A, B, np.eye(n), np.zeros((n, m)))
    for ours, theirs in (
        (sprl.lqr(sys, Q, R), control.lqr(sys, Q, R)),
        (sprl.lqr(A, B, Q, R, N), control.lqr(A, B, Q, R, N)),
        (sprl.lqr(sys, Q, R, N=N), control.lqr(sys, Q, R, N)),
        (sprl.lqr(StateSpace(A, B, np.eye(n), np.zeros((n, m))), Q, R), control.lqr(A, B, Q, R)),
    ):
        # Both solve the same ARE; python-control's root is scipy's unpolished one: 1e-9 relative.
        np.testing.assert_allclose(ours[0], theirs[0], rtol=1e-9, atol=1e-9 * np.abs(theirs[0]).max())
        np.testing.assert_allclose(ours[1], theirs[1], rtol=1e-9, atol=1e-9 * np.abs(theirs[1]).max())
    # The cross weight's closed form on a scalar: K = (b s + n)/r with a s + s a - (b s + n)²/r + q = 0.
    a, b, q, r, nn = 1.0, 1.0, 2.0, 1.0, 0.5
    s_ = (a * r - b * nn + np.sqrt((a * r - b * nn) ** 2 + b * b * r * (q - nn * nn / r))) / (b * b)
    K, S, E = sprl.lqr(a, b, q, r, nn)
    assert K[0, 0] == pytest.approx((b * s_ + nn) / r, rel=1e-12) and S[0, 0] == pytest.approx(s_, rel=1e-12)
    with pytest.raises(sprl.InvalidArgumentError, match="positive semidefinite"):
        sprl.lqr(A, B, Q, R, 10 * np.ones((n, m)))
    with pytest.raises(sprl.InvalidArgumentError, match="continuous-time"):
        sprl.lqr(control.ss(A, B, np.eye(n), np.zeros((n, m)), 0.1), Q, R)
    with pytest.raises(sprl.InvalidArgumentError, match="once"):
        sprl.lqr(A, B, Q, R, N, N=N)


def test_the_controller_runs_in_python_controls_interconnect():
    control = pytest.importorskip("control")
    # The issue-25 chain (terminal layer up to 2.34 1/s), model gains, feedback form: python-control's
    # adaptive DOP853 loop against sprl's simulator, 1e-6 as for any adaptive loop (measured 4.9e-10 at T).
    A = np.array([[-0.6, 0.3, 0.0], [0.3, -0.6, 0.3], [0.0, 0.3, -0.5]])
    B = np.array([[1.0], [0.0], [0.0]])
    p = sprl.Problem.create(A, B, np.eye(3), [[0.2]], horizon=10.0, x0=[0.0, 0.0, 0.0], xT=[1.0, 0.8, 0.6])
    gains = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    ctrl = gains.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form="feedback")
    states = [f"x[{i}]" for i in range(3)]
    plant = control.ss(A, B, np.eye(3), np.zeros((3, 1)), inputs=["u[0]"], outputs=states, name="plant")
    loop = control.interconnect([plant, ctrl.to_iosystem()], inplist=[], outlist=states)
    ours = sprl.simulate_composite(p, gains, form="feedback")
    resp = control.input_output_response(
        loop, T=ours.t, X0=p.x0, solve_ivp_method="DOP853", solve_ivp_kwargs=dict(rtol=1e-11, atol=1e-13)
    )
    assert np.abs(np.asarray(resp.outputs).T - ours.x).max() < 1e-6
    assert np.abs(np.asarray(resp.outputs)[:, -1] - p.xT).max() < 1e-6
    with pytest.raises(sprl.InvalidArgumentError, match="replanned"):
        gains.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form="replanned").to_iosystem()


def test_the_learned_pair_is_a_statespace():
    control = pytest.importorskip("control")
    p = sprl.paper_example(epsilon=0.1)
    res = sprl.learn_regulators(p)
    sys = res.initial.pair_statespace(name="pair")
    A0, B0 = p.at(0.0)[:2]
    assert isinstance(sys, control.StateSpace) and sys.name == "pair"
    np.testing.assert_allclose(sys.A, A0, atol=1e-8)
    np.testing.assert_allclose(sys.B, B0, atol=1e-8)
    # The learned gain is the LQR gain of the learned pair (certainty equivalence) or close to it.
    K = sprl.lqr(sys, np.eye(1), np.eye(1))[0]
    assert np.abs(K - res.Ka).max() <= res.initial.error_estimate.total + 1e-8


@pytest.mark.parametrize("q, r", [(1.0, 2.2e-308), (0.0, 1.0)])
def test_lqr_refuses_a_root_that_is_not_stabilizing(q, r):
    # scipy returns S = 0 (closed loop λ = 0, the ARE unsolved) for these scalar problems with a = 0, where
    # the true root is S = √(qr) (or, for q = 0, no stabilizing root exists); lqr used to return it as is.
    with pytest.raises(sprl.AssumptionError, match="not the stabilizing solution"):
        sprl.lqr(0.0, 1.0, q, r)


@pytest.mark.parametrize("seed", range(20))
def test_lqr_accepts_scipys_root_on_random_well_posed_plants(seed):
    # the residual check must not refuse good roots: random (A, B) with n = 2..6, Q = I, R = I
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 7)), int(rng.integers(1, 3))
    A, B = rng.standard_normal((n, n)), rng.standard_normal((n, m))
    K, S, E = sprl.lqr(A, B, np.eye(n), np.eye(m))
    assert np.max(E.real) < 0
    residual = A.T @ S + S @ A - S @ B @ B.T @ S + np.eye(n)
    assert np.linalg.norm(residual, 1) <= 1e-9 * np.linalg.norm(S, 1) ** 2


def rk4_with_controller(p, ctrl, grid):
    """A user's fixed-step RK4 loop on sprl's own grid: each step's first stage is the measurement."""

    def f(t, x, u):
        A, B, _, _ = p.at(t / p.horizon)
        return A @ x + B @ u

    x = np.array(p.x0, float)
    xs, us = [x.copy()], [ctrl(0.0, x, sample=False)]
    for t0, h, steps, _ in grid:
        for i in range(steps):
            t = t0 + i * h
            k1 = f(t, x, ctrl(t, x))
            x2 = x + 0.5 * h * k1
            k2 = f(t + 0.5 * h, x2, ctrl(t + 0.5 * h, x2, sample=False))
            x3 = x + 0.5 * h * k2
            k3 = f(t + 0.5 * h, x3, ctrl(t + 0.5 * h, x3, sample=False))
            x4 = x + h * k3
            k4 = f(t + h, x4, ctrl(t + h, x4, sample=False))
            x = x + h / 6 * (k1 + 2 * (k2 + k3) + k4)
            xs.append(x.copy())
            us.append(ctrl(t + h, x, sample=False))
    return np.array(xs), np.array(us)


@pytest.mark.parametrize(
    "form", [sprl.Additive(), sprl.Feedback(), sprl.Switching(), sprl.Replanned(), sprl.Replanned(replan_every=7)]
)
def test_the_controller_in_an_rk4_loop_is_the_simulation(form):
    # Issue 23: one control law. The Controller in a fixed-step RK4 loop at sprl's own step (the core's grid)
    # reproduces simulate_composite to 1e-9 in x and u, for every form: the same split, stop rule and
    # replan_every (the re-split at each sampled step start, the switch at the first sample at t_c, which
    # the grid makes a step boundary). Only the arithmetic order differs (measured: ~1e-15).
    p = sprl.paper_example(epsilon=0.1)
    g = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    grid = p.core.closed_loop_grid(g.core, form.name, points=10**6)
    hs = {h for _, h, _, _ in grid}
    run = sprl.simulate_composite(p, g, form=form, points=10**6)
    kw = {"sample_time": min(hs)} if form.name == "replanned" else {}
    ctrl = g.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form=form, **kw)
    x, u = rk4_with_controller(p, ctrl, grid)
    assert x.shape == run.x.shape
    np.testing.assert_allclose(x, run.x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(u[1:], run.u[1:], rtol=0, atol=1e-9)
    if form.name == "replanned":
        assert ctrl.stop_before == pytest.approx(5.5 * min(hs))


def test_the_controller_refuses_calls_outside_its_domain():
    # Issue 25: u = 1.7e7 at 2T, inf at 100T and NaN for a NaN state, without an error.
    p = sprl.paper_example(epsilon=0.1)
    g = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    for form in ("additive", "feedback", "switching", "replanned"):
        ctrl = g.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form=form)
        for t in (-0.1, 2 * p.horizon, 100 * p.horizon, np.nan, np.inf):
            with pytest.raises(sprl.InvalidArgumentError, match="outside the controller's horizon|t must be finite"):
                ctrl(t, p.x0)
        with pytest.raises(sprl.NonFiniteError, match="measured state"):
            ctrl(1.0, [np.nan])
        assert np.all(np.isfinite(ctrl(p.horizon, p.xT)))


def test_a_stage_time_computed_as_t_plus_h_is_the_same_time():
    # Issue 23: 0.05 + 0.01 != 0.06 in floating point; a replanned sample there once raised
    # "called at t = 0.06 after t = 0.06".
    p = sprl.paper_example(epsilon=0.1)
    g = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    ctrl = g.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form="replanned")
    ctrl(0.06, p.x0)
    ctrl(0.05 + 0.01, p.x0)
    ctrl(0.07 - 0.01, p.x0)


def test_a_controller_keeps_the_time_of_its_start():
    # Issue 25: a controller learned from a record over t in [100, 110] returned -3.5e57 at t = 105. Its t0
    # is the record's start: called at absolute times, it is the controller of the record's own horizon.
    A, B = np.array([[0.0, 1.0], [-1.0, -0.4]]), np.array([[0.0], [1.0]])
    p = sprl.Problem.create(A, B, np.eye(2), [[1.0]], horizon=10.0, x0=[1.0, 0.0], xT=[0.0, 0.0])
    opts = sprl.LearningOptions(substeps=10)
    t, x, u = p.core.plant.collect_samples(
        p.x0,
        0.0,
        10.0,
        interval=0.01,
        substeps=10,
        k0=np.zeros((1, 2)),
        **dict(zip(("frequencies", "phases", "amplitude"), sprl.learning.probe._signal(2, 1, opts))),
    )
    res = sprl.learn_regulators_from_recorded(t + 100.0, x, u, Q=np.eye(2), R=[[1.0]], interval=0.02)
    ctrl = res.controller()
    assert ctrl.t0 == pytest.approx(100.0) and ctrl.horizon == pytest.approx(10.0)
    shifted = res.composite_gains().controller(horizon=10.0, x0=x[0], xT=x[-1])
    np.testing.assert_allclose(ctrl(105.0, x[2500]), shifted(5.0, x[2500]), rtol=1e-12)
    with pytest.raises(sprl.InvalidArgumentError, match="outside"):
        ctrl(5.0, x[2500])


def test_lqr_returns_on_carex_6():
    # CAREX 6 (n = 30, badly scaled): nalgebra's unbounded eigenvalue iteration in the core's root check
    # never returned (over 300 s); faer's eigensolver takes milliseconds. In a subprocess, so that a
    # regression fails here instead of hanging the suite; the root is scipy's (polished) to 1e-12.
    script = (
        "import json, sys, numpy as np, sprl\n"
        "from scipy.linalg import solve_continuous_are\n"
        "case = next(c for c in json.load(open(sys.argv[1])) if c['name'] == 'CAREX 6')\n"
        "A, B, Q, R = (np.array(case[k], float) for k in 'ABQR')\n"
        "K, S, E = sprl.lqr(A, B, Q, R)\n"
        "ref = solve_continuous_are(A, B, Q, R)\n"
        "assert np.abs(S - ref).max() <= 1e-12 * np.abs(ref).max() and E.real.max() < 0\n"
    )
    data = ROOT / "benches" / "data" / "carex.json"
    subprocess.run([sys.executable, "-c", script, str(data)], check=True, timeout=120)
