"""Plants the learner explores without reading their model: python-control and
scipy state-space systems, and Python functions (also nonlinear)."""

import numpy as np
import pytest
import scipy.signal

import sprl

A = np.array([[0.0, 1.0], [-1.0, -0.4]])
B = np.array([[0.0], [1.0]])


def learn(plant, **kw):
    return sprl.learn_regulators(
        plant, sprl.LearningOptions(**kw), Q=np.eye(2), R=np.eye(1), horizon=40.0, x0=[1.0, 0.0], xT=[0.0, 0.0]
    )


def check_are(res, A, B):
    for reg, K in (
        (res.initial, sprl.lqr(A, B, np.eye(2), np.eye(1))[0]),
        (res.terminal, sprl.lqr(-A, -B, np.eye(2), np.eye(1))[0]),
    ):
        err = np.abs(reg.K - K).max() / np.abs(K).max()
        assert err <= reg.error_estimate.total and err < 1e-7, (err, reg.error_estimate)


def test_a_python_control_statespace_plant_learns_the_are_gain():
    control = pytest.importorskip("control")
    sys = control.ss(A, B, np.eye(2), np.zeros((2, 1)))
    res = learn(sprl.Plant.from_statespace(sys))
    check_are(res, A, B)
    assert set(res.pair_error) == {"A0", "B0", "A1", "B1"} and max(res.pair_error.values()) < 1e-6


def test_scipy_systems_are_plants():
    for sys in (
        scipy.signal.StateSpace(A, B, np.eye(2), np.zeros((2, 1))),
        scipy.signal.lti([1.0], [1.0, 0.4, 1.0]),
    ):  # the same oscillator as a transfer function
        plant = sprl.Plant.from_statespace(sys)
        assert (plant.states, plant.inputs) == (2, 1)
    check_are(learn(sprl.Plant.from_statespace(scipy.signal.StateSpace(A, B, np.eye(2), np.zeros((2, 1))))), A, B)


def test_discrete_time_and_non_systems_are_refused():
    control = pytest.importorskip("control")
    with pytest.raises(sprl.InvalidArgumentError, match="discrete-time"):
        sprl.Plant.from_statespace(control.ss([[0.5]], [[1.0]], [[1.0]], 0, 0.1))
    with pytest.raises(sprl.InvalidArgumentError, match="discrete-time"):
        sprl.Plant.from_statespace(scipy.signal.dlti([1.0], [1.0, -0.5], dt=0.1))
    with pytest.raises(sprl.InvalidArgumentError, match="state-space"):
        sprl.Plant.from_statespace(np.eye(2))
    with pytest.raises(sprl.InvalidArgumentError, match="Plant.from_statespace"):
        sprl.learn_regulators(control.ss(A, B, np.eye(2), 0))


def test_a_function_plant_learns_the_are_gain_and_matches_the_linear_plant():
    def f(t, x, u):
        return A @ x + B @ u

    plant = sprl.Plant.from_function(f, states=2, inputs=1)
    res = learn(plant)
    check_are(res, A, B)
    assert res.pair_error == {}
    # The same rows as the linear plant (both RK4 here: h ρ = 1e-3 · 1 < 0.01).
    lin = sprl.explore(sprl.Plant.from_matrices(A, B), sprl.LearningOptions(), t1=2.0, x0=[1.0, 0.0])
    fun = sprl.explore(plant, sprl.LearningOptions(), t1=2.0, x0=[1.0, 0.0])
    np.testing.assert_allclose(fun.ixx, lin.ixx, rtol=1e-12, atol=1e-15)


def test_a_function_plants_errors_reach_the_caller():
    class Boom(RuntimeError):
        pass

    def raising(t, x, u):
        if t > 0.5:
            raise Boom("sensor failure")
        return -x

    with pytest.raises(Boom, match="sensor failure"):
        sprl.explore(sprl.Plant.from_function(raising, states=1, inputs=1), sprl.LearningOptions(), t1=1.0, x0=[1.0])
    with pytest.raises(sprl.ShapeError):
        sprl.explore(
            sprl.Plant.from_function(lambda t, x, u: np.zeros(3), states=1, inputs=1),
            sprl.LearningOptions(),
            t1=1.0,
            x0=[1.0],
        )
    with pytest.raises(sprl.NonFiniteError):
        sprl.explore(
            sprl.Plant.from_function(lambda t, x, u: np.array([np.nan]), states=1, inputs=1),
            sprl.LearningOptions(),
            t1=1.0,
            x0=[1.0],
        )
    with pytest.raises(sprl.InvalidArgumentError, match="states"):
        sprl.Plant.from_function(lambda t, x, u: x, states=0, inputs=1)
    with pytest.raises(sprl.InvalidArgumentError, match="needs Q"):
        sprl.learn_regulators(sprl.Plant.from_matrices(A, B))


def pendulum(g_over_l=1.0, damping=0.5):
    """θ'' = -(g/l) sin θ - b θ' + u about the hanging equilibrium θ = 0."""

    def f(t, x, u):
        return np.array([x[1], -g_over_l * np.sin(x[0]) - damping * x[1] + u[0]])

    A_lin = np.array([[0.0, 1.0], [-g_over_l, -damping]])
    return f, A_lin, np.array([[0.0], [1.0]])


def test_a_nonlinear_pendulum_learns_its_linearizations_lqr_to_the_amplitudes_square():
    # The learned gain is that of the data's "best linear fit" of sin θ ≈ θ - θ³/6: the gap to the
    # linearization's LQR grows as the exploration's θ² (fitted slope of log gap on log amplitude: 2 ± 0.3).
    f, A_lin, B_lin = pendulum()
    K = sprl.lqr(A_lin, B_lin, np.eye(2), np.eye(1))[0]
    plant = sprl.Plant.from_function(f, states=2, inputs=1)
    amps, gaps = (0.05, 0.1, 0.2), []
    for amp in amps:
        opts = sprl.LearningOptions(amplitude=amp, window=20.0, drift=False, max_error=np.inf)
        ep = sprl.explore(plant, opts, t1=20.0, x0=[0.0, 0.0])
        reg = sprl.learn_regulator(ep, Q=np.eye(2), R=np.eye(1), options=opts)
        gaps.append(np.abs(reg.K - K).max() / np.abs(K).max())
    slope = np.polyfit(np.log(amps), np.log(gaps), 1)[0]
    assert 1.7 <= slope <= 2.3, (slope, gaps)


def test_the_pendulum_gallery_example_runs():
    import runpy
    from pathlib import Path

    runpy.run_path(
        str(Path(__file__).resolve().parents[1] / "examples" / "gallery" / "pendulum.py"), run_name="__main__"
    )


def test_problem_from_statespace_and_a_system_passed_as_a_matrix():
    control = pytest.importorskip("control")
    sys = control.ss(A, B, np.eye(2), np.zeros((2, 1)))
    p = sprl.Problem.from_statespace(sys, np.eye(2), [[1.0]], horizon=20.0, x0=[1.0, 0.0], xT=[0.0, 0.0])
    np.testing.assert_array_equal(p.at(0.5)[0], A)
    with pytest.raises(sprl.ShapeError, match="from_statespace"):
        sprl.Problem.create(sys, B, np.eye(2), [[1.0]], horizon=20.0, x0=[1.0, 0.0], xT=[0.0, 0.0])


def test_a_time_varying_plant_is_not_run_past_its_horizon():
    # Plant.from_matrices defaults to horizon = 1; learning over T = 10 used to extrapolate A(τ) to τ = 10 and
    # return K_b = -6.16 (pair error 1.8) for the paper's plant instead of -2.76205.
    A = "-(1 + 0.2*tau)"
    with pytest.raises(sprl.InvalidArgumentError, match="horizon"):
        sprl.learn_regulators(sprl.Plant.from_matrices(A, 1.0), Q=1.0, R=1.0, horizon=10.0, x0=[0.5], xT=[0.9])
    with pytest.raises(sprl.InvalidArgumentError, match="horizon"):
        sprl.explore(sprl.Plant.from_matrices(A, 1.0), t1=2.0, x0=[0.5])
    res = sprl.learn_regulators(
        sprl.Plant.from_matrices(A, 1.0, horizon=10.0), Q=1.0, R=1.0, horizon=10.0, x0=[0.5], xT=[0.9]
    )
    Kb = sprl.terminal_regulator(sprl.paper_example(epsilon=0.1)).K
    assert abs(res.Kb[0, 0] - Kb[0, 0]) <= res.terminal.error_estimate.total * abs(Kb[0, 0])
    assert abs(res.Kb[0, 0] - Kb[0, 0]) < 1e-9 * abs(Kb[0, 0])  # the drift model is exact here (measured 1e-14)
    # constant plants have no τ: any horizon
    sprl.explore(sprl.Plant.from_matrices(-1.0, 1.0), t1=50.0, x0=[0.5])
