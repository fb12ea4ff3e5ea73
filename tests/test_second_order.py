"""The second-order composite (issue 22): each layer's correction against independent truth (finite
differences of scipy's frozen ARE for P₀', a scipy-integrated Riccati equation for P₁), its O(ε²)
convergence by a fitted slope against the exact optimum, one law in the simulator and the Controller, and
typed refusals where order 2 is not defined."""

import dataclasses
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


# -- learned ------------------------------------------------------------------------------------------


def sine_plant(horizon):
    """Curved drift: the linear-drift rates carry a bias the bounds must see."""
    return sprl.Problem.create("-(1 + 0.5*sin(3*tau))", 1, 1, 1, horizon=horizon, x0=[0.5], xT=[0.9])


def true_pair_rates(problem, side):
    """The model's pair and rates in the regulator's own time (the terminal pair reversed)."""
    end = sprl.EndCoefficients.of(problem, side)
    sign = 1.0 if side == "initial" else -1.0
    return sign * end.A, sign * end.B, end.A_rate, end.B_rate


def random_ltv(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 4))
    m = int(rng.integers(1, n + 1))
    A0, A1 = rng.standard_normal((n, n)) - np.eye(n), 0.5 * rng.standard_normal((n, n))
    shape = ["tau", "sin(3*tau)", "0.3*sin(10*tau)", "exp(-3*tau)-1"][seed % 4]
    rows = ",".join(
        "[" + ",".join(f"{A0[i, j]:.4f} + {A1[i, j]:.4f}*({shape})" for j in range(n)) + "]" for i in range(n)
    )
    horizon = float(rng.choice([20, 40, 80]))
    x0, xT = rng.standard_normal(n), rng.standard_normal(n)
    return sprl.Problem.create(
        f"[{rows}]", rng.standard_normal((n, m)), np.eye(n), np.eye(m), horizon=horizon, x0=x0, xT=xT
    )


def check_rates(problem, res):
    checked = 0
    for side in ("initial", "terminal"):
        reg = getattr(res, side)
        if reg is None or reg.rates is None:
            continue
        r = reg.rates
        A, B, A_rate, B_rate = true_pair_rates(problem, side)
        assert max(np.abs(r.A - A).max(), np.abs(r.B - B).max()) <= r.pair_error, (side, r)
        assert max(np.abs(r.A_rate - A_rate).max(), np.abs(r.B_rate - B_rate).max()) <= r.rate_error, (side, r)
        checked += 1
    return checked


def test_learned_rates_cover_the_models_clean():
    """Random LTV plants, n ≤ 3, four drift shapes, T ∈ {20, 40, 80}: every learned pair and rate is
    within its bound (measured over seeds 0–23: 43 of 43, median bound/true 4.4; exactly linear drifts
    are learned to rounding, which the regression's first-order floor covers)."""
    checked = 0
    for seed in range(12):
        problem = random_ltv(seed)
        try:
            res = sprl.learn_regulators(problem, sprl.LearningOptions(max_error=np.inf))
        except sprl.SprlError:
            continue  # neither side learnable: not this test's subject
        checked += check_rates(problem, res)
    assert checked >= 18


@pytest.mark.parametrize("noise", [1e-3, 1e-2])
def test_learned_rates_cover_the_models_under_noise(noise):
    for make in (sine_plant, spring):
        for seed in range(2):
            problem = make(40.0)
            options = sprl.LearningOptions(measurement_noise=noise, seed=seed, max_error=np.inf)
            assert check_rates(problem, sprl.learn_regulators(problem, options)) == 2


def test_learned_order_two_is_the_models_where_the_gains_are_accurate():
    """The issue's targets: the learned second-order composite within 2× of the model's whenever both
    learned gains' estimates are below 1e-6 (measured: equal to 3 digits), and the paper example at
    T = 10 within 2e-5 of the optimum (measured 1.5e-5, the model's)."""
    compared = 0
    for make, horizon in ((sprl.paper_example, 10.0), (spring, 20.0), (weighted, 40.0), (sine_plant, 160.0)):
        problem = make(horizon=horizon) if make is sprl.paper_example else make(horizon)
        res = sprl.learn_regulators(problem)
        if max(res.initial.error_estimate.total, res.terminal.error_estimate.total) >= 1e-6:
            continue
        exact = sprl.solve_exact(problem)
        model = sprl.compare(
            sprl.simulate_composite(problem, sprl.CompositeGains.from_problem(problem, order=2)), exact
        )
        learned = sprl.compare(sprl.simulate_composite(problem, res.composite_gains(2)), exact)
        assert learned.max_state_error <= 2 * model.max_state_error
        if make is sprl.paper_example:
            assert learned.max_state_error <= 2e-5
        compared += 1
    assert compared >= 3


def test_learned_order_two_converges_like_epsilon_squared():
    errs = []
    for eps in EPSILONS:
        problem = sprl.paper_example(epsilon=eps)
        gains = sprl.learn_regulators(problem).composite_gains(2)
        errs.append(sprl.compare(sprl.simulate_composite(problem, gains), sprl.solve_exact(problem)).max_state_error)
    assert abs(slope(np.array(errs)) - 2) < 0.2, errs


def closed_loop_gap(problem, res):
    """max |x_learned − x_model| of the two second-order feedback closed loops on the true plant."""
    runs = [
        sprl.simulate_composite(problem, g, form="feedback")
        for g in (sprl.CompositeGains.from_problem(problem, order=2), res.composite_gains(2))
    ]
    t = np.linspace(0.0, problem.horizon, 4001)
    x = [np.column_stack([np.interp(t, r.t, r.x[:, j]) for j in range(problem.states)]) for r in runs]
    return np.abs(x[0] - x[1]).max()


@pytest.mark.parametrize(
    ("make", "horizon", "noise"),
    [
        (sine_plant, 10.0, 0.0),
        (sine_plant, 40.0, 0.0),
        (weighted, 10.0, 0.0),
        (spring, 40.0, 1e-3),
        (sine_plant, 10.0, 1e-3),
    ],
)
def test_the_learned_composites_bound_covers_its_distance_from_the_models(make, horizon, noise):
    """The error statement against the truth from the model: the closed loops of the learned and the
    model's second-order composites stay within ``composite_bound().total`` (measured over the paper
    example, the sine plant, the spring and the weighted plant at T = 10, 40, clean and at 1e-3 noise:
    16 of 16 covered; clean, 20×–800× above the gap; under noise often infinite: a perturbation within
    the bounds stops a layer from decaying, so the data do not support the correction)."""
    problem = make(horizon)
    res = sprl.learn_regulators(problem, sprl.LearningOptions(measurement_noise=noise, max_error=np.inf))
    bound = res.composite_bound()
    assert closed_loop_gap(problem, res) <= bound.total
    assert bound.total == pytest.approx(2 * (bound.prediction + bound.mismatch))
    with pytest.raises(sprl.InvalidArgumentError, match="feedback form"):
        res.composite_bound(form="additive")


def test_recorded_data_give_a_learned_order_two_composite():
    """A record of the sine plant made by scipy (1 kHz, 20 s, multisine input under a stabilizing
    feedback): constant weights have no rates, so order 2 builds; its rates cover the model's; end
    weights that differ have unknown rates, a typed error."""
    problem = sine_plant(20.0)
    T = problem.horizon
    rng = np.random.default_rng(3)
    freqs, phases = rng.uniform(0.5, 20, 40), rng.uniform(0, 2 * np.pi, 40)

    def u_of(t, x):
        return -0.5 * x[0] + 0.3 * np.sin(np.outer(np.atleast_1d(t), freqs) + phases).sum(axis=1)

    def rhs(t, x):
        a = -(1 + 0.5 * np.sin(3 * t / T))
        return [a * x[0] + u_of(t, x)[0]]

    t = np.linspace(0.0, T, 20001)
    sol = solve_ivp(rhs, (0.0, T), [0.5], t_eval=t, rtol=1e-11, atol=1e-12)
    x = sol.y.T
    u = np.array([u_of(ti, xi)[0] for ti, xi in zip(t, x)])[:, None]
    res = sprl.learn_regulators_from_recorded(t, x, u, Q=1.0, R=1.0)
    assert check_rates(problem, res) == 2
    assert res.composite_gains(2).order == 2
    other = sprl.learn_regulators_from_recorded(t, x, u, Q0=1.0, R0=1.0, Q1=2.0, R1=1.0)
    with pytest.raises(sprl.InvalidArgumentError, match="weights' rates"):
        other.composite_gains(2)


# -- refusals found by an adversarial pass ------------------------------------------------------------


def test_the_ends_must_be_the_composites_own():
    p = sprl.paper_example(epsilon=0.1)
    q = sprl.Problem.create("5 + tau", "3", "10", "0.1", horizon=10, x0=[0.5], xT=[0.9])
    first = sprl.CompositeGains.from_problem(p)
    ends = [sprl.EndCoefficients.of(p, s) for s in ("initial", "terminal")]
    with pytest.raises(sprl.InvalidArgumentError, match="not this composite's"):
        first.second_order(sprl.EndCoefficients.of(q, "initial"), sprl.EndCoefficients.of(q, "terminal"))
    with pytest.raises(sprl.InvalidArgumentError, match="not this composite's"):
        first.second_order(ends[1], ends[0])  # swapped


def test_end_weights_are_checked_like_a_problems():
    p = weighted(20.0)
    first = sprl.CompositeGains.from_problem(p)
    a, b = (sprl.EndCoefficients.of(p, s) for s in ("initial", "terminal"))
    with pytest.raises(sprl.InvalidArgumentError, match="rate of a symmetric weight"):
        first.second_order(dataclasses.replace(a, Q_rate=[[0, 0.5], [0, 0]]), b)
    with pytest.raises(sprl.NotPositiveDefiniteError, match="end's R"):
        first.second_order(dataclasses.replace(a, R=[[-1.0]]), b)
    with pytest.raises(sprl.ShapeError, match="end's B"):
        first.second_order(dataclasses.replace(a, B=np.zeros((3, 3))), b)


def test_a_correction_that_is_not_small_is_refused_where_order_two_would_lose():
    """a = −(1 + 5τ), b = 1 + 3τ: order 2 is worse than order 1 at T ≤ 5 (6.8× at T = 3; the correction
    is 0.52 of the gain there) and better from T = 10 (0.16): refused below, built above."""

    def fast(T):
        return sprl.Problem.create("-(1 + 5*tau)", "1 + 3*tau", 1, 1, horizon=T, x0=[0.5], xT=[0.9])

    with pytest.raises(sprl.AssumptionError, match="too short for the O"):
        sprl.CompositeGains.from_problem(fast(3.0), order=2)
    p = fast(10.0)
    exact = sprl.solve_exact(p)
    err = [
        sprl.compare(sprl.simulate_composite(p, sprl.CompositeGains.from_problem(p, order=o)), exact).max_state_error
        for o in (1, 2)
    ]
    assert err[1] < err[0]
    run = sprl.run_problem(
        fast(3.0), learning=False, composites={"m": ("model", "feedback"), "m2": ("model", "feedback", 2)}
    )
    assert set(run.loops) == {"m"} and isinstance(run.loop_errors["m2"], sprl.AssumptionError)


def test_the_prediction_is_defined_on_the_horizon_only():
    p = sprl.paper_example(epsilon=0.1)
    ctrl = sprl.CompositeGains.from_problem(p, order=2).controller(horizon=10.0, x0=p.x0, xT=p.xT)
    x, u = ctrl.predict([0.0, 10.0])
    np.testing.assert_allclose(x[:, 0], [0.5, 0.9], atol=1e-12)  # the split meets both endpoints
    for t in (np.nan, -1.0, 10.5):
        with pytest.raises(sprl.InvalidArgumentError, match="outside the controller's horizon"):
            ctrl.predict([t])
        with pytest.raises(sprl.InvalidArgumentError, match="outside the controller's horizon"):
            ctrl.x_a(t)


def test_orders_are_integers():
    p = sprl.paper_example(epsilon=0.1)
    for bad in (2.0, np.float64(2.0)):
        with pytest.raises(sprl.InvalidArgumentError, match="an integer"):
            sprl.CompositeGains.from_problem(p, order=bad)
    assert sprl.CompositeGains.from_problem(p, order=np.int64(2)).order == 2
    for bad_side in (None, ["initial"], 0):
        with pytest.raises(sprl.InvalidArgumentError, match="side must be"):
            sprl.layer_correction(sprl.EndCoefficients.of(p, "initial"), bad_side)


def test_a_study_records_why_a_second_order_composite_was_refused(tmp_path):
    study = sprl.Study(
        {
            "horizon": 10.0,
            "x0": [0.5],
            "xT": [0.9],
            "coefficients": {"A": "[[-(1 + 0.2*tau)]]", "B": [[1.0]], "Q": [[1.0]], "R": [[1.0]]},
        },
        {"epsilon": (20.0, 0.1)},
        forms=("feedback",),
        learning=False,
        orders=(1, 2),
    )
    rows = {r["epsilon"]: r for r in sprl.sweep(study, inline=True).rows}
    assert rows[20.0]["model_feedback_order2_refused"].startswith("AssumptionError: ")
    assert rows[0.1]["model_feedback_order2_state_error"] < 2e-5 and not rows[0.1].get("model_feedback_order2_refused")
