"""Property tests over random stabilizable time-invariant systems (n <= 6, m <= 3)."""

import numpy as np
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from scipy.linalg import solve_continuous_lyapunov

from sprl import ExcitationError, LearningOptions, Problem, explore, learn_regulator, lqr, solve_exact

systems = st.tuples(st.integers(1, 6), st.integers(1, 3), st.integers(0, 2**32 - 1))


def random_system(n, m, seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) / np.sqrt(n)
    B = rng.normal(size=(n, m))
    return A, B


def gramian_condition(A, B, K0):
    """Condition number of the closed-loop controllability Gramian: how unevenly
    the behaviour policy can excite the state directions."""
    W = solve_continuous_lyapunov(A - B @ K0, -B @ B.T)
    ev = np.linalg.eigvalsh(0.5 * (W + W.T))
    return ev.max() / max(ev.min(), 1e-300)


def learn(n, m, seed, window=20.0):
    A, B = random_system(n, m, seed)
    Q, R = np.eye(n), np.eye(m)
    K_star, _, _ = lqr(A, B, Q, R)
    K0, _, _ = lqr(A, B, 10 * Q, R)  # stabilizing but not optimal
    p = Problem.create(A, B, Q, R, horizon=100.0, x0=np.ones(n), xT=np.zeros(n))
    # Probes within the closed loop's bandwidth excite every direction of a
    # single-input chain; 50 rad/s probes are filtered away for n >= 4, m = 1,
    # and 20 s resolves enough distinct frequencies for n(n+1)/2 + mn <= 39 unknowns.
    opts = LearningOptions(exploration_gain=K0, seed=seed % 1000, amplitude=1.0, max_frequency=5.0)
    res = learn_regulator(explore(p, opts, t1=window), Q=Q, R=R, initial_gain=K0, options=opts)
    return A, B, K0, K_star, res, (p, opts, Q, R)


@settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(systems)
@example((6, 1, 6))
def test_learned_gain_equals_are_gain(sys_):
    n, m, seed = sys_
    A, B = random_system(n, m, seed)
    K0, _, _ = lqr(A, B, 10 * np.eye(n), np.eye(m))
    # Well-excitable systems only; nearly uncontrollable ones are the next test's business.
    assume(gramian_condition(A, B, K0) < 1e3)
    A, B, K0, K_star, res, (p, opts, Q, R) = learn(n, m, seed)
    # Exact augmented integrals: only RK4 and rounding error remain (issue 5 asks for 1e-6).
    assert np.abs(res.K - K_star).max() <= 1e-6 * np.abs(K_star).max()
    np.testing.assert_allclose(res.P, res.P.T, atol=1e-12 * np.abs(res.P).max())
    assert np.linalg.eigvalsh(res.P).min() >= -1e-9 * np.abs(res.P).max()
    again = learn_regulator(explore(p, opts, t1=20.0), Q=Q, R=R, initial_gain=K0, options=opts)
    np.testing.assert_array_equal(res.K, again.K)  # deterministic for a fixed seed


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(systems)
@example((3, 1, 323))  # Gramian condition 1e5: refused by the rank test
def test_learning_never_returns_a_wrong_gain(sys_):
    # Any random system: either the rank test refuses, or the gain is right.
    n, m, seed = sys_
    try:
        *_, K_star, res, _ = learn(n, m, seed)
    except ExcitationError:
        return
    assert np.abs(res.K - K_star).max() <= 1e-6 * np.abs(K_star).max()


@settings(max_examples=15, deadline=None, derandomize=True)
@given(systems, st.sampled_from([5.0, 50.0]))
def test_exact_optimum_meets_both_endpoints(sys_, T):
    n, m, seed = sys_
    A, B = random_system(n, m, seed)
    rng = np.random.default_rng(seed + 1)
    p = Problem.create(A, B, np.eye(n), np.eye(m), horizon=T, x0=rng.normal(size=n), xT=rng.normal(size=n))
    ex = solve_exact(p, points=11)
    assert np.abs(ex.x[0] - p.x0).max() < 1e-8
    assert ex.terminal_error < 1e-8
