"""The second-order composite (issue 22): each layer's correction against independent truth (finite
differences of scipy's frozen ARE for P₀', a scipy-integrated Riccati equation for P₁), its O(ε²)
convergence by a fitted slope against the exact optimum, one law in the simulator and the Controller, and
typed refusals where order 2 is not defined."""

import pickle

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are

import sprl


def spring(horizon):
    """A 2-state oscillator whose stiffness grows, 1 + 0.5τ: a time-varying plant with slow layers."""
    A = {"polynomial": [[[0, 1], [-1, 0]], [[0, 0], [-0.5, 0]]]}
    return sprl.Problem.create(A, [[0], [1]], np.eye(2), [[1]], horizon=horizon, x0=[1, 0], xT=[0.5, -0.5])


def weighted(horizon):
    """Time-varying B, Q and R too: every rate enters the correction."""
    return sprl.Problem.create(
        "[[-0.5 + 0.3*tau, 1], [0.2*sin(2*tau), -1]]",
        "[[0], [1 + 0.4*tau]]",
        "[[1 + tau, 0], [0, 2 - tau]]",
        "[[1 + 0.5*tau**2]]",
        horizon=horizon,
        x0=[1, -1],
        xT=[0.3, 0.6],
    )


def frozen_root(problem, tau, side):
    A, B, Q, R = problem.at(tau)
    if side == "initial":
        return solve_continuous_are(A, B, Q, R)
    return -solve_continuous_are(-A, -B, Q, R)


@pytest.mark.parametrize("make", [spring, weighted])
@pytest.mark.parametrize("side", ["initial", "terminal"])
def test_the_rate_of_the_frozen_root_matches_finite_differences_of_scipys_are(make, side):
    problem = make(20.0)
    tau = sprl.layers.SIDES[side]
    corr = sprl.layer_correction(sprl.EndCoefficients.of(problem, side), side)
    np.testing.assert_allclose(corr.P0, frozen_root(problem, tau, side), rtol=1e-10, atol=1e-12)
    # Second-order one-sided differences into [0, 1]: error O(h²) ≈ 1e-8 of P₀'' at h = 1e-4.
    h = 1e-4 if side == "initial" else -1e-4
    d = -3 * frozen_root(problem, tau, side) + 4 * frozen_root(problem, tau + h, side)
    d -= frozen_root(problem, tau + 2 * h, side)
    fd = d / (2 * h) / problem.horizon
    np.testing.assert_allclose(corr.P_rate, fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())


def riccati_rhs(problem):
    def f(t, p):
        A, B, Q, R = problem.at(t / problem.horizon)
        n = A.shape[0]
        P = p.reshape(n, n)
        S = B @ np.linalg.solve(R, B.T)
        return -(A.T @ P + P @ A - P @ S @ P + Q).ravel()

    return f


@pytest.mark.parametrize("make", [spring, weighted])
@pytest.mark.parametrize("side", ["initial", "terminal"])
def test_P1_matches_the_riccati_equation_solved_by_scipy(make, side):
    """The slow solution of ``−Ṗ = A'P + PA − PSP + Q`` through the end is ``P₀ + εP₁ + O(ε²)`` there:
    integrated by scipy toward the end it attracts (backward for the stabilizing branch, forward for the
    anti-stabilizing one) from the frozen root at the far end, it differs from ``P₀ + εP₁`` by O(ε²): the
    fitted order over ε = 0.1, 0.05, 0.025 is 2 ± 0.3, and P₁'s own size is O(ε)."""
    misses, sizes = [], []
    epsilons = np.array([0.1, 0.05, 0.025])
    for eps in epsilons:
        problem = make(1 / eps)
        T = problem.horizon
        corr = sprl.layer_correction(sprl.EndCoefficients.of(problem, side), side)
        start, end = (T, 0.0) if side == "initial" else (0.0, T)
        p_start = frozen_root(problem, start / T, side)
        sol = solve_ivp(riccati_rhs(problem), (start, end), p_start.ravel(), rtol=1e-12, atol=1e-14, method="DOP853")
        P = sol.y[:, -1].reshape(corr.P0.shape)
        misses.append(np.abs(P - corr.P0 - corr.P1).max())
        sizes.append(np.abs(corr.P1).max())
    order = np.polyfit(np.log(epsilons), np.log(misses), 1)[0]
    assert abs(order - 2) < 0.3, (misses, order)
    assert np.polyfit(np.log(epsilons), np.log(sizes), 1)[0] == pytest.approx(1.0, abs=1e-6)
    # P₁ removes most of P − P₀: the remainder is O(ε) of it (measured at ε = 0.025: 0.08 %–6 %, the
    # largest on the weighted plant's terminal side, whose B, Q and R all drift).
    assert misses[-1] < 0.1 * sizes[-1]


EPSILONS = np.array([0.2, 0.1, 0.05, 0.02, 0.01])


def errors(make, form, order):
    out = []
    for eps in EPSILONS:
        problem = make(1 / eps)
        gains = sprl.CompositeGains.from_problem(problem, order=order)
        out.append(sprl.compare(sprl.simulate_composite(problem, gains, form=form), sprl.solve_exact(problem)))
    return np.array([m.max_state_error for m in out])


def slope(err):
    return np.polyfit(np.log(EPSILONS), np.log(err), 1)[0]


@pytest.mark.parametrize(("make", "form"), [(sprl.paper_example, "additive"), (sprl.paper_example, "feedback")])
def test_order_two_converges_like_epsilon_squared_on_the_paper_example(make, form):
    """Fitted slope of max |x − x*| over ε ∈ [0.01, 0.2]: 2 ± 0.2 (the issue's target); order 1 stays
    1 ± 0.1; at T = 10 order 2 is within the issue's 2e-5 (measured 1.9e-5 additive, 1.5e-5 feedback)."""

    def make_h(horizon):
        return make(horizon=horizon)

    two, one = errors(make_h, form, 2), errors(make_h, form, 1)
    assert abs(slope(two) - 2) < 0.2, two
    assert abs(slope(one) - 1) < 0.1, one
    assert two[1] <= 2e-5
    assert np.all(two < one)


def test_order_two_converges_like_epsilon_squared_on_a_two_state_plant():
    """The spring in the feedback form (the default): slope 2 ± 0.2 (measured 1.96). The additive form
    is pre-asymptotic at ε ≥ 0.1 on this lightly damped plant (slope 1.7 over the same range), but still
    more accurate than order 1 at every ε."""
    two = errors(spring, "feedback", 2)
    assert abs(slope(two) - 2) < 0.2, two
    assert np.all(errors(spring, "additive", 2) < errors(spring, "additive", 1))


def test_zero_rates_give_the_first_order_composite():
    """An LTI plant has no rates: order 2 is order 1 (to rounding of the block exponentials)."""
    problem = sprl.Problem.create([[0, 1], [-2, -0.5]], [[0], [1]], np.eye(2), [[1]], horizon=20, x0=[1, 0], xT=[0, 1])
    one = sprl.CompositeGains.from_problem(problem)
    two = sprl.CompositeGains.from_problem(problem, order=2)
    for form in ("additive", "feedback"):
        a, b = (sprl.simulate_composite(problem, g, form=form) for g in (one, two))
        np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12)


@pytest.mark.parametrize("form", ["additive", "feedback"])
def test_the_controller_runs_the_simulators_law(form):
    """One law: the deployable controller reproduces the simulator's controls along its own run."""
    problem = weighted(15.0)
    gains = sprl.CompositeGains.from_problem(problem, order=2)
    run = sprl.simulate_composite(problem, gains, form=form)
    ctrl = gains.controller(horizon=problem.horizon, x0=problem.x0, xT=problem.xT, form=form)
    idx = np.linspace(0, len(run.t) - 1, 40).astype(int)
    u = np.array([ctrl(run.t[i], run.x[i]) for i in idx])
    # The simulator tabulates the layers by products of step exponentials: rounding, 1e-12 of |u|.
    np.testing.assert_allclose(u, run.u[idx], rtol=0, atol=1e-11 * np.abs(run.u).max())
    assert ctrl.gains.order == 2


def test_order_two_is_refused_where_it_is_not_defined():
    problem = sprl.paper_example(epsilon=0.1)
    gains = sprl.CompositeGains.from_problem(problem, order=2)
    for form in ("replanned", "switching"):
        with pytest.raises(sprl.InvalidArgumentError, match="first-order composite only"):
            sprl.simulate_composite(problem, gains, form=form)
        with pytest.raises(sprl.InvalidArgumentError, match="first-order composite only"):
            gains.controller(horizon=10, x0=problem.x0, xT=problem.xT, form=form)
    for bad in (3, 0, True, "2", 1.5):
        with pytest.raises(sprl.InvalidArgumentError, match="order must be 1 or 2"):
            sprl.CompositeGains.from_problem(problem, order=bad)
    with pytest.raises(sprl.InvalidArgumentError, match="EndCoefficients"):
        sprl.CompositeGains(gains.Ka, gains.Kb, gains.Ma, gains.Mb, ends=(1, 2))
    end = sprl.EndCoefficients.of(problem, "initial")
    wrong = sprl.EndCoefficients(*end.astuple()[:7], np.zeros((2, 2)))  # R_rate of the wrong shape
    with pytest.raises(sprl.ShapeError, match="R rate"):
        sprl.CompositeGains(gains.Ka, gains.Kb, gains.Ma, gains.Mb, ends=(wrong, end))
    nan = sprl.EndCoefficients(*end.astuple()[:4], np.full((1, 1), np.nan), *end.astuple()[5:])
    with pytest.raises(sprl.NonFiniteError, match="A rate"):
        sprl.CompositeGains(gains.Ka, gains.Kb, gains.Ma, gains.Mb, ends=(end, nan))


def test_a_short_horizon_whose_correction_is_not_small_is_refused():
    """At T = 0.2 (ε = 5) the 'correction' of a fast-drifting plant is O(1) and its corrected loop no
    longer decays: a typed error that names the horizon, never a composite that diverges."""
    problem = sprl.Problem.create("-(0.2 + 3*tau)", 1, 1, 1, horizon=0.05, x0=[1], xT=[0])
    with pytest.raises(sprl.AssumptionError, match="longer horizon or order 1"):
        sprl.CompositeGains.from_problem(problem, order=2)


def test_order_two_round_trips_through_pickle_and_save(tmp_path):
    problem = weighted(12.0)
    gains = sprl.CompositeGains.from_problem(problem, order=2)
    ctrl = gains.controller(horizon=problem.horizon, x0=problem.x0, xT=problem.xT)
    x = np.array([0.2, -0.1])
    for back in (pickle.loads(pickle.dumps(ctrl)), sprl.load(sprl.save(ctrl, tmp_path / "c"))):
        assert back.gains.order == 2
        assert back(3.0, x).tobytes() == ctrl(3.0, x).tobytes()
    assert pickle.loads(pickle.dumps(gains)).core.order == 2
