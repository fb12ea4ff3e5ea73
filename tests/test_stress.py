"""Numerical stress: long horizons, extreme exploration amplitudes, nearly
uncontrollable pairs."""

import numpy as np
import pytest

import sprl
from sprl import LearningOptions, Problem, explore, learn_regulator, lqr

A3 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-0.1, -0.5, -0.7]])
B3 = np.array([[0.0], [0.0], [1.0]])


@pytest.mark.parametrize("amplitude", [1e-4, 1e-2, 1.0, 1e2])
def test_learning_is_amplitude_invariant(amplitude):
    p = Problem.create(A3, B3, np.eye(3), np.eye(1), horizon=20, x0=[0, 0, 0], xT=[0, 0, 0])
    opts = LearningOptions(amplitude=amplitude)
    res = learn_regulator(
        explore(p, opts, t1=5.0), Q=np.eye(3), R=np.eye(1), initial_gain=np.zeros((1, 3)), options=opts
    )
    K = lqr(A3, B3, np.eye(3), np.eye(1))[0]
    # From x0 = 0 every datum scales with the amplitude and the PI equations are
    # homogeneous, so only rounding changes across 6 decades: same 1e-7 as at 0.1.
    assert np.abs(res.K - K).max() < 1e-7 * np.abs(K).max()


@pytest.mark.parametrize("delta", [1e-10, 1e-13])
def test_nearly_uncontrollable_unstable_mode_is_an_assumption_error(delta):
    A = np.diag([-1.0, 0.5])
    B = np.array([[1.0], [delta]])
    with pytest.raises(sprl.AssumptionError, match="stabilizable"):
        Problem.create(A, B, np.eye(2), [[1.0]], horizon=10, x0=[1, 1], xT=[0, 0])


def test_weakly_controllable_mode_never_gives_a_wrong_gain():
    # Controllable in exact arithmetic but barely: learning must either refuse
    # (insufficient excitation) or return the right gain.
    A = np.diag([-1.0, 0.5])
    B = np.array([[1.0], [1e-4]])
    p = Problem.create(A, B, np.eye(2), [[1.0]], horizon=50, x0=[1, 1], xT=[0, 0])
    K0 = lqr(A, B, np.eye(2), [[1.0]])[0] * 1.2
    opts = LearningOptions(exploration_gain=K0)
    ep = explore(p, opts, t1=5.0)
    try:
        res = learn_regulator(ep, Q=np.eye(2), R=[[1.0]], initial_gain=K0, options=opts)
    except (sprl.ExcitationError, sprl.ConvergenceError):
        return
    K = lqr(A, B, np.eye(2), [[1.0]])[0]
    assert np.abs(res.K - K).max() < 1e-4 * np.abs(K).max()


def test_exact_solver_at_T_1e4_meets_endpoints():
    A = lambda t: [[0.0, 1.0], [-1.0 - t, -0.5]]  # noqa: E731
    p = Problem.create(A, [[0.0], [1.0]], np.eye(2), [[1.0]], horizon=1e4, x0=[1, 0], xT=[0, 1])
    ex = sprl.solve_exact(p, points=101)
    assert np.abs(ex.x[0] - p.x0).max() < 1e-8 and ex.terminal_error < 1e-8
