"""The simulator on stiff and fast plants: the exact step for constant
coefficients, step control for varying ones, and the learned gains on them
against the ARE gain."""

import json
import pathlib

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import sprl
from sprl import learning as _learning

ROOT = pathlib.Path(__file__).resolve().parents[1]


def learn_initial(A, B, *, exploration_gain=None, **kw):
    n, m = B.shape
    Q, R = np.eye(n), np.eye(m)
    p = sprl.Problem.create(A, B, Q, R, horizon=200.0, x0=np.ones(n), xT=np.zeros(n))
    opts = sprl.LearningOptions(exploration_gain=exploration_gain, **kw)
    ep = sprl.explore(p, opts, t1=100.0)
    reg = sprl.learn_regulator(ep, Q=Q, R=R, options=opts)
    K = sprl.lqr(A, B, Q, R)[0]
    return ep, reg, np.abs(reg.K - K).max() / np.abs(K).max()


def test_a_50_rad_s_mode_learns_to_1e_8_at_the_defaults():
    # Issue 12: RK4 at the default 1 ms step left 4.7e-5 here.
    ep, reg, err = learn_initial(np.array([[-1.0, 1.0], [0.0, -50.0]]), np.array([[0.0], [1.0]]))
    assert ep.integrator == "exponential" and ep.substeps == 10
    assert err <= 1e-8 and err <= reg.error_estimate.total


@pytest.mark.parametrize("fast", [1e5, 1e6])
def test_stiff_constant_plants_run_and_learn(fast):
    # A fast actuator mode (-1e5 or -1e6 rad/s) on a slow chain: RK4 at 1 ms diverges.
    A = np.array([[-1.0, 1.0, 0.0], [0.0, -2.0, 1.0], [0.0, 0.0, -fast]])
    B = np.array([[0.0], [0.0], [fast]])
    ep, reg, err = learn_initial(A, B)
    assert ep.integrator == "exponential"
    assert err <= reg.error_estimate.total and err < 1e-8


def test_the_underwater_vehicle_servo_learns():
    # COMPleib UWV under its LQR behaviour gain has a 1e5 rad/s closed-loop mode.
    models = {d["name"]: d for d in json.loads((ROOT / "benches" / "data" / "compleib.json").read_text())}
    A, B = np.array(models["UWV"]["A"], float), np.array(models["UWV"]["B"], float)
    K = sprl.lqr(A, B, np.eye(8), np.eye(2))[0]
    ep, reg, err = learn_initial(A, B, exploration_gain=K)
    assert ep.integrator == "exponential" and ep.core.spectral_radius > 5e4
    assert err <= reg.error_estimate.total and err < 1e-4


def test_fast_time_varying_loops_get_more_substeps():
    p = sprl.Problem.create(
        "[[-1, 1], [0, -(50 + 10*tau)]]",
        [[0.0], [50.0]],
        np.eye(2),
        [[1.0]],
        horizon=200.0,
        x0=[1.0, 1.0],
        xT=[0.0, 0.0],
    )
    opts = sprl.LearningOptions()
    ep = sprl.explore(p, opts, t1=20.0)
    # h ρ <= 0.01 over the episode: ρ reaches 51 at τ = 0.1, so at least 51 substeps, rounded up to even.
    assert ep.integrator == "rk4" and ep.substeps >= 52 and ep.substeps % 2 == 0
    reg = sprl.learn_regulator(ep, Q=np.eye(2), R=np.eye(1), options=opts)
    A0, B0, Q0, R0 = p.at(0.0)
    K = sprl.lqr(A0, B0, Q0, R0)[0]
    err = np.abs(reg.K - K).max() / np.abs(K).max()
    assert err <= reg.error_estimate.total and err < 1e-8  # measured 7e-15 (the drift model is exact here)


def test_a_stiff_time_varying_loop_beyond_the_budget_is_refused():
    p = sprl.Problem.create(
        "[[-1, 1], [0, -(1e7 + tau)]]", [[1.0], [1.0]], np.eye(2), [[1.0]], horizon=400.0, x0=[1.0, 1.0], xT=[0.0, 0.0]
    )
    with pytest.raises(sprl.InvalidArgumentError, match="stiff"):
        sprl.explore(p, sprl.LearningOptions(), t1=200.0)


def test_a_blow_up_names_the_unstable_behaviour_loop():
    p = sprl.Problem.create([[10.0]], [[1.0]], [[1.0]], [[1.0]], horizon=400.0, x0=[1.0], xT=[0.0])
    with pytest.raises(sprl.NonFiniteError, match="unstable"):
        sprl.explore(p, sprl.LearningOptions(), t1=100.0)


def test_the_exact_step_is_fourth_order():
    # States at the samples against DOP853 (rtol 1e-13) on a 50 rad/s plant, where every
    # step here is beyond RK4's bound; fitted order of the error in h: 4 (RK4's, from the
    # forcing's quadratic interpolation), tolerance ±0.5.
    A, B = np.array([[-1.0, 1.0], [0.0, -50.0]]), np.array([[0.0], [1.0]])
    p = sprl.Problem.create(A, B, np.eye(2), [[1.0]], horizon=10.0, x0=[1.0, 0.0], xT=[0.0, 0.0])
    opts = sprl.LearningOptions(amplitude=1.0)
    freqs, phases, amp = _learning.probe._signal(2, 1, opts)

    def probe(s):
        return amp * np.sin(freqs * s + phases).sum(axis=1)

    errs, hs = [], []
    for substeps in (6, 12, 24):
        t, x, _ = p.core.plant.collect_samples(
            np.array([1.0, 0.0]),
            0.0,
            1.0,
            interval=0.01,
            substeps=substeps,
            k0=np.zeros((1, 2)),
            frequencies=freqs,
            phases=phases,
            amplitude=amp,
        )
        ref = solve_ivp(
            lambda s, z: A @ z + B @ probe(s), (0, 1), [1.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-15, t_eval=t
        )
        errs.append(np.abs(ref.y.T - x).max())
        hs.append(0.01 / substeps)
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert 3.5 <= order <= 4.5, (order, errs)


def test_a_slowly_converging_exact_step_is_covered():
    """CAREX 13 (a 1e6 rad/s loop under its LQR behaviour gain, its own Q and R) on the exact step: the
    gain's step error converges at order ≈ 1.2 (5.3e-7, 2.1e-7, 9.4e-8 at 10, 20, 40 substeps on a fixed
    2.24 s window), below the fourth order a twin at twice the step assumes (|K(2h) − K(h)|/15 read 0.17 of
    it, and the estimate missed: 5.2e-7 against 2.5e-7). Its twin is at half the step, which covers any
    order p >= 1 with the safety factor. Truth: scipy's ARE gain of the model."""
    from scipy.linalg import solve_continuous_are

    cases = {d["name"]: d for d in json.loads((ROOT / "benches" / "data" / "carex.json").read_text())}
    A, B, Q, R = (np.array(cases["CAREX 13"][k], float) for k in "ABQR")
    K = np.linalg.solve(R, B.T @ solve_continuous_are(A, B, Q, R))
    opts = sprl.LearningOptions(exploration_gain=K)
    ep = sprl.explore(sprl.Plant.from_matrices(A, B), opts, t1=100.0, x0=np.ones(4))
    reg = sprl.learn_regulator(ep, Q=Q, R=R, options=opts)
    err = np.abs(reg.K - K).max() / np.abs(K).max()
    assert ep.integrator == "exponential" and reg.error_estimate.limited_by == "step"
    assert err <= reg.error_estimate.total, (err, reg.error_estimate)
