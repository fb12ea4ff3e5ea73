import dataclasses
import pickle

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from sprl import (
    AccuracyError,
    DivergenceError,
    ExcitationError,
    InvalidArgumentError,
    LearningOptions,
    Plant,
    Problem,
    estimate_pair,
    explore,
    initial_regulator,
    learn_from_recorded,
    learn_regulator,
    learn_regulators,
    learn_regulators_from_recorded,
    paper_example,
    terminal_regulator,
)


def are_gain(A, B, Q, R):
    P = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ P)


def rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def lti(A, B, T=20.0, x0=None, xT=None):
    n = A.shape[0]
    return Problem.create(
        A,
        B,
        np.eye(n),
        np.eye(B.shape[1]),
        horizon=T,
        x0=np.ones(n) if x0 is None else x0,
        xT=np.zeros(n) if xT is None else xT,
    )


def test_core_third_order_gain_matches_are(third_order):
    A, B = third_order
    p = lti(A, B, x0=[0, 0, 0])
    ep = explore(p, LearningOptions(), t1=5.0)
    # Policy iteration's own gain and diagnostics (at the default gain = "auto" the windows past the point
    # where it trails certainty equivalence hopelessly fit CE alone, with the pair's rank).
    res = learn_regulator(
        ep, Q=np.eye(3), R=np.eye(1), initial_gain=np.zeros((1, 3)), options=LearningOptions(gain="pi")
    )
    # Integrals are exact RK4 states: the gain matches the ARE to 1e-7 relative (issue 2).
    assert rel(res.K, are_gain(A, B, np.eye(3), np.eye(1))) < 1e-7
    # Full rank: n(n+1)/2 + mn = 9 unknowns, twice that with the drift model.
    assert res.rank == (18 if res.drift else 9) and res.initial_gain_source == "given"
    np.testing.assert_allclose(res.P, res.P.T)


def test_two_input_unstable_plant_with_stabilizing_k0():
    A = np.array([[0.5, 1.0, 0.0], [0.0, 0.2, 1.0], [0.3, 0.0, -0.4]])
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    assert np.linalg.eigvals(A).real.max() > 0
    K0 = are_gain(A, B, 10 * np.eye(3), np.eye(2))  # a stabilizing, non-optimal gain
    p = lti(A, B)
    opts = LearningOptions(exploration_gain=K0)
    ep = explore(p, opts, t1=4.0)
    res = learn_regulator(ep, Q=np.eye(3), R=np.eye(2), initial_gain=K0, options=opts)
    assert rel(res.K, are_gain(A, B, np.eye(3), np.eye(2))) < 1e-7


def test_one_sinusoid_in_steady_state_is_rank_deficient(third_order):
    A, B = third_order
    opts = LearningOptions(sines=1, seed=4, drift=False)
    rng = np.random.default_rng(4)
    w, phi = rng.uniform(-50, 50), rng.uniform(0, 2 * np.pi)
    # Start on the periodic steady state so no transient adds excitation: x(t)
    # then spans sin/cos only, rank 3 < n(n+1)/2 + mn = 9.
    X = np.linalg.solve(1j * w * np.eye(3) - A, B[:, 0] * opts.amplitude * (-1j))
    xss = np.real(X * np.exp(1j * phi))
    p = lti(A, B, x0=xss)
    ep = explore(p, opts, t1=5.0)
    pi = dataclasses.replace(opts, gain="pi")
    with pytest.raises(ExcitationError) as info:
        learn_regulator(ep, Q=np.eye(3), R=np.eye(1), initial_gain=np.zeros((1, 3)), options=pi)
    assert info.value.needed == 9 and info.value.rank < 9
    assert "longer window" in str(info.value)
    # The pair's regression needs rank n + m = 4 only, which the decaying
    # mismatch from the integrator's steady state supplies: the default
    # delivers the certainty-equivalent gain, and its estimate covers the truth.
    reg = learn_regulator(ep, Q=np.eye(3), R=np.eye(1), initial_gain=np.zeros((1, 3)), options=opts)
    K = B.T @ solve_continuous_are(A, B, np.eye(3), np.eye(1))
    assert reg.gain == "ce" and rel(reg.K, K) <= reg.error_estimate.total <= 1e-2


def test_non_stabilizing_k0_raises_divergence():
    A = np.array([[1.0]])
    p = Problem.create(A, [[1.0]], [[1.0]], [[1.0]], horizon=10, x0=[0.1], xT=[0.0])
    opts = LearningOptions(exploration_gain=[[3.0]])
    ep = explore(p, opts, t1=2.0)
    with pytest.raises(DivergenceError):
        learn_regulator(ep, Q=[[1.0]], R=[[1.0]], initial_gain=[[0.0]], options=opts)


def test_pipeline_lti_both_regulators_match_are(third_order):
    A, B = third_order
    p = lti(A, B, T=20.0, x0=[1, 0, 0], xT=[0, 0, 1])
    res = learn_regulators(p)
    assert rel(res.Ka, initial_regulator(p).K) < 1e-6
    assert rel(res.Kb, terminal_regulator(p).K) < 1e-6
    assert res.initial.initial_gain_source == "data" == res.terminal.initial_gain_source
    assert np.all(np.linalg.eigvalsh(res.Pb) <= 1e-9)
    assert res.pair_error["A0"] < 1e-6


def test_learned_and_model_regulators_share_one_sign_convention_for_P(third_order):
    # Issue 27: the learned terminal P was the reversed problem's +P⁺, the model's P_b = -P⁺.
    # Truth: scipy's ARE of the reversed pair; 1e-6 relative as the gains above.
    A, B = third_order
    p = lti(A, B, T=20.0, x0=[1, 0, 0], xT=[0, 0, 1])
    res = learn_regulators(p)
    Prev = solve_continuous_are(-A, -B, np.eye(3), np.eye(1))
    model = terminal_regulator(p)
    assert rel(model.P, -Prev) < 1e-9
    assert res.terminal.time_reversed and not res.initial.time_reversed
    assert rel(res.terminal.P, -Prev) < 1e-6 and res.Pb is res.terminal.P
    assert rel(res.Pa, initial_regulator(p).P) < 1e-6
    # K = R⁻¹ B' P with the forward B on both sides, learned as in the model.
    assert rel(B.T @ res.terminal.P, res.Kb) < 1e-6
    # A user's own reversed rows learn the same convention; reversing twice is forward again.
    last = explore(p, LearningOptions(), t1=20.0).select(1000, 2000)
    assert last.reversed(20.0).time_reversed and not last.reversed(20.0).reversed(20.0).time_reversed
    reg = learn_regulator(last.reversed(20.0), Q=np.eye(3), R=np.eye(1))
    assert rel(reg.P, -Prev) < 1e-5


def test_a_divergence_on_noise_free_rows_blames_the_drift_not_noise():
    # A fast-drifting 7-state plant (as in benches/yield_ltv.py, seed 2): policy iteration diverges because the
    # weakest directions hide in the fit's residual; on simulated rows without noise that residual is the
    # drift beyond the model, and the message said "and under noise the noise (excite the plant more)".
    rng = np.random.default_rng(2)
    n, m = 7, 1
    A0 = rng.normal(size=(n, n)) / np.sqrt(n) - np.eye(n)
    A1 = 0.5 * rng.normal(size=(n, n)) / np.sqrt(n)
    B = rng.normal(size=(n, m))
    taus = np.linspace(0, 1, 33)
    table = {"tau": taus.tolist(), "values": np.array([A0 + 0.3 * np.sin(10 * t) * A1 for t in taus]), "kind": "cubic"}
    p = Problem.create(table, B, np.eye(n), np.eye(m), horizon=30.0, x0=np.ones(n), xT=np.zeros(n))
    with pytest.raises(DivergenceError) as info:
        learn_regulators(p, LearningOptions(max_growth=0))
    text = str(info.value)
    assert "directions of the excitation are below" in text and "without measurement noise" in text
    assert "under noise" not in text


@pytest.mark.parametrize("T, target", [(10.0, 1e-3), (100.0, 1e-4), (1000.0, 1e-5)])
def test_paper_gains_meet_the_issue_targets(T, target):
    # Issue 11's targets at default options. A(τ) = -(1 + 0.2τ) is linear, so the drift
    # model leaves only integration error (seen ~1e-10); the estimate must cover it.
    p = paper_example(horizon=T)
    res = learn_regulators(p)
    for reg, truth in ((res.initial, initial_regulator(p).K), (res.terminal, terminal_regulator(p).K)):
        err = rel(reg.K, truth)
        assert err <= target and err <= reg.error_estimate.total, (T, err, reg.error_estimate)


def test_without_the_drift_model_the_bias_is_order_window_over_T():
    # The frozen model averages A(τ) over the window: a bias that falls like 1/T
    # (window 2 s; factor 10 per decade of T, with the window/T = 0.2 case not yet asymptotic).
    errs = []
    for T in (100.0, 1000.0):
        p = paper_example(horizon=T)
        res = learn_regulators(p, LearningOptions(window=2.0, drift=False))
        err = rel(res.Kb, terminal_regulator(p).K)
        # covered, and O(window/T) with a constant below 1 (measured 2.0e-3 at T = 100, 1.7e-4 at 1000)
        assert err <= res.terminal.error_estimate.total and err < 2.0 / T
        errs.append(err)
    assert 5 < errs[0] / errs[1] < 20, errs


def test_auto_window_reports_its_length_and_trials(third_order):
    A, B = third_order
    p = lti(A, B)
    res = learn_regulators(p, LearningOptions(window="auto"))
    reg = res.initial
    trials = reg.trials
    assert len(trials) >= 2 and all(t.rows > 0 for t in trials)
    chosen = [t for t in trials if (t.rows, t.drift, t.gain) == (reg.rows, reg.drift, reg.gain)]
    assert len(chosen) == 1 and chosen[0].estimate.total == reg.error_estimate.total
    # The chosen fit has the smallest estimate of its drift model, and the other model's is not 4x smaller
    # (drift = "auto" keeps the drift model unless the frozen one is clearly better).
    own = [t.estimate.total for t in trials if t.estimate is not None and t.drift == reg.drift]
    other = [t.estimate.total for t in trials if t.estimate is not None and t.drift != reg.drift]
    assert reg.error_estimate.total == min(own)
    assert not other or reg.drift or reg.error_estimate.total < 0.25 * min(other)
    # Both estimators on the chosen window, unless policy iteration trailed hopelessly (1e4 times the best CE
    # estimate on an earlier window of its own, 1e7 on its first) and the longer windows fitted CE alone.
    assert reg.gain in reg.alternatives and set(reg.alternatives) <= {"pi", "ce"}
    if "pi" not in reg.alternatives:
        pi = [t for t in trials if t.gain == "pi" and t.drift == reg.drift and t.estimate is not None]
        best_ce = min(t.estimate.total for t in trials if t.gain == "ce" and t.drift == reg.drift)
        assert pi and pi[-1].rows < reg.rows
        assert pi[-1].estimate.total > (1e4 if len(pi) >= 2 else 1e7) * best_ce
    assert 0 < res.initial.window <= p.horizon / 2
    assert rel(res.Ka, initial_regulator(p).K) < 1e-7


def test_auto_window_stops_once_a_gain_reaches_the_rounding_floor():
    # Clean rows of the scalar plant: certainty equivalence reaches the estimates' rounding floor (1e-12) on
    # the first window, so no longer window is fitted (none could be chosen: no estimate is below the floor,
    # and a tie goes to the shorter window). The gain is the one the same window gives when fixed.
    p = paper_example(epsilon=0.1)
    opts = LearningOptions()
    ep = explore(p, opts, t1=5.0)
    _, _, Q, R = p.at(0.0)
    auto = learn_regulator(ep, Q=Q, R=R, options=opts)
    assert auto.error_estimate.total == 1e-12 and auto.gain == "ce"
    assert max(t.rows for t in auto.trials) == auto.rows < len(ep.t) // 4
    fixed = learn_regulator(ep, Q=Q, R=R, options=dataclasses.replace(opts, window=auto.window))
    assert (fixed.rows, fixed.gain, fixed.error_estimate.total) == (auto.rows, "ce", 1e-12)
    # Policy iteration from another K0 (designed from all the rows, or from this window) to its tolerance.
    assert rel(fixed.K, auto.K) < 1e-12
    # Where no gain reaches the floor the search goes on to the longest window.
    pi = learn_regulator(ep, Q=Q, R=R, options=dataclasses.replace(opts, gain="pi"))
    assert max(t.rows for t in pi.trials) == len(ep.t) - 1


def test_window_longer_than_horizon_is_an_error():
    with pytest.raises(InvalidArgumentError, match="longer than the horizon"):
        learn_regulators(paper_example(horizon=1.0), LearningOptions(window=2.0))


@pytest.mark.parametrize("h, bound", [(1e-3, 1e-3), (2.5e-4, 5e-6)])
def test_recorded_data_accuracy_against_sampling_rate(third_order, h, bound):
    # Fine "measurements" from the simulator, sampled at rate h, learned by Simpson's rule.
    A, B = third_order
    p = lti(A, B, x0=[0, 0, 0])
    opts = LearningOptions(interval=h, substeps=4, max_frequency=20.0)
    ep = explore(p, opts, t1=5.0)
    res = learn_from_recorded(
        ep.t, ep.x, ep.u, Q=np.eye(3), R=np.eye(1), interval=10 * h, initial_gain=np.zeros((1, 3))
    )
    assert rel(res.K, are_gain(A, B, np.eye(3), np.eye(1))) < bound


def test_default_window_is_capped_by_the_horizon_and_max_window():
    # The automatic window never exceeds T/2, nor max_window; a fixed one is used as given.
    p = paper_example(epsilon=0.9)
    res = learn_regulators(p)
    assert 0 < res.initial.window <= p.horizon / 2 + 1e-12
    res = learn_regulators(paper_example(epsilon=0.01), LearningOptions(max_window=3.0))
    assert res.initial.window <= 3.0 and res.terminal.window <= 3.0
    res = learn_regulators(paper_example(epsilon=0.1), LearningOptions(window=2.0))
    assert res.initial.window == pytest.approx(2.0) and {t.rows for t in res.initial.trials} == {res.initial.rows}


def test_estimate_pair_matches_numpy_lstsq_and_the_truth(third_order):
    A, B = third_order
    ep = explore(lti(A, B), LearningOptions(), t1=3.0)
    A_est, B_est = estimate_pair(ep)
    sol, *_ = np.linalg.lstsq(np.hstack([ep.ix, ep.iu]), ep.x[1:] - ep.x[:-1], rcond=None)
    # Same least-squares problem, two solvers (pivoted QR vs SVD): rounding only (seen 1.7e-15).
    np.testing.assert_allclose(np.hstack([A_est, B_est]), sol.T, rtol=0, atol=1e-12 * np.abs(sol).max())
    # For constant A, B the RK4 step is x+ - x = A∫x + B∫u with the integrals taken by the same
    # stage weights, so the data satisfy it to rounding and the estimate is exact (seen 5.5e-14).
    assert rel(A_est, A) < 1e-11 and rel(B_est, B) < 1e-11


def test_estimate_pair_is_nan_when_the_input_never_moves(third_order):
    A, B = third_order
    ep = explore(lti(A, B), LearningOptions(amplitude=0.0), t1=1.0)  # ∫u = 0: B is unidentifiable
    A_est, B_est = estimate_pair(ep)
    assert A_est.shape == (3, 3) and B_est.shape == (3, 1)
    assert np.isnan(A_est).all() and np.isnan(B_est).all()


def test_excitation_error_carries_its_numbers_on_the_no_k0_path(third_order):
    # Deriving K0 from the data used to raise an ExcitationError without .rank / .needed. An input that
    # never moves leaves the frozen pair's regressor [∫x, ∫u] short (n + m = 4 is needed): that is what is
    # named, not policy iteration's quadratic regressor.
    A, B = third_order
    ep = explore(lti(A, B), LearningOptions(amplitude=0.0), t1=1.0)
    with pytest.raises(ExcitationError) as info:
        learn_regulator(ep, Q=np.eye(3), R=np.eye(1))
    e = info.value
    assert (e.regressor, e.needed, e.rows, e.rtol) == ("pair", 4, ep.rows, LearningOptions().rank_rtol) and e.rank < 4
    # What never moves is named: u = 0 on every row.
    w, v = e.unexcited
    assert np.abs(w).max() < 1e-9 and v.tolist() == [1.0]
    assert "rank[∫x, ∫u]" in str(e) and "the rows never leave u[0] = 0" in str(e)


def test_excitation_error_names_the_mode_the_input_cannot_move():
    # An uncontrollable mode (left eigenvector w of A with w B = 0) that x0 does not excite keeps w x = 0 on
    # every row, so the pair's regressor is short. The error names that combination: the truth is the model's
    # left eigenvector, here a non-axis-aligned one (the plant diag(-1, -2, -0.5) seen through a change of
    # coordinates T, its second mode uncontrollable and x0 free of it).
    T = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, -0.3], [0.2, 0.0, 1.0]])
    Ti = np.linalg.inv(T)
    A = T @ np.diag([-1.0, -2.0, -0.5]) @ Ti
    B = T @ np.array([[1.0], [0.0], [1.0]])
    x0 = T @ np.array([1.0, 0.0, 1.0])
    w_true = Ti[1] / Ti[1][np.abs(Ti[1]).argmax()]
    assert np.abs(w_true @ A - (-2.0) * w_true).max() < 1e-12 and abs(w_true @ B[:, 0]) < 1e-12
    # A plant, not a problem: the terminal regulator's reversed pair is not stabilizable.
    ep = explore(Plant.from_matrices(A, B), LearningOptions(), t1=5.0, x0=x0)
    with pytest.raises(ExcitationError) as info:
        learn_regulator(ep, Q=np.eye(3), R=np.eye(1))
    e = info.value
    assert e.regressor == "pair" and e.rank == 3
    w, v = e.unexcited
    # To rounding (measured 1.9e-14): the simulator's linear steps keep w x at zero up to rounding.
    assert np.abs(w - w_true).max() < 1e-10 and np.abs(v).max() < 1e-10, (w, v)
    assert "the rows never leave" in str(e) and "uncontrollable mode" in str(e)
    back = pickle.loads(pickle.dumps(e))
    assert str(back) == str(e) and back.unexcited[0].tobytes() == w.tobytes()


# A plant constant near tau = 0 that drifts fast near tau = 1 (A = -1 + 3 tau^6): the
# initial regulator learns to rounding, the terminal one not to 1e-6.
DRIFTING_END = "[[-1 + 3*tau**6]]"


def drifting_end(T=20.0):
    return Problem.create(DRIFTING_END, [[1.0]], [[1.0]], [[1.0]], horizon=T, x0=[1.0], xT=[0.5])


def test_one_regulator_is_delivered_when_the_other_cannot_be():
    p = drifting_end()
    res = learn_regulators(p, LearningOptions(max_error=1e-6, max_growth=1))
    assert not res.complete and res.terminal is None and set(res.errors) == {"terminal"}
    # The delivered side is right (the model's gain to 1e-9, within its estimate)...
    assert rel(res.Ka, initial_regulator(p).K) <= min(res.initial.error_estimate.total, 1e-9)
    assert set(res.pair_error) == {"A0", "B0"} and res.growths == 1
    # ...and the failed one is its typed error, named, wherever its gain is asked for.
    err = res.terminal_error
    assert isinstance(err, AccuracyError) and str(err).startswith("terminal regulator: ") and err.max_error == 1e-6
    for get in (lambda: res.Kb, lambda: res.Pb, res.composite_gains, lambda: res.controller()):
        with pytest.raises(AccuracyError, match="terminal regulator"):
            get()
    # At the defaults the same terminal data deliver (true 4.9e-3 < 1e-2 here).
    full = learn_regulators(p)
    assert full.complete and rel(full.Kb, terminal_regulator(p).K) <= full.terminal.error_estimate.total


def test_a_kept_error_does_not_hold_its_episode():
    # A failed side's error is kept (a partial result; the growth round after it): its traceback's frames
    # held the episode, 1.2 GB at n = 40 (a second round peaked at 5.9 GB instead of 2.3 GB).
    import gc

    from sprl import Episode

    res = learn_regulators(drifting_end(), LearningOptions(max_error=1e-6, max_growth=1))
    assert isinstance(res.terminal_error, AccuracyError)
    try:
        learn_regulators(drifting_end(), LearningOptions(max_error=1e-16, max_growth=0))
    except AccuracyError as exc:
        kept = exc
    gc.collect()
    assert kept is not None and [o for o in gc.get_objects() if isinstance(o, Episode)] == []


def test_both_regulators_failing_raises_one_error_naming_both():
    p = drifting_end()
    with pytest.raises(AccuracyError) as info:
        learn_regulators(p, LearningOptions(max_error=1e-16, max_growth=0))
    text = str(info.value)
    assert text.startswith("initial regulator: ") and "the terminal regulator failed too (AccuracyError" in text


def test_a_non_stabilizing_terminal_k0_leaves_the_initial_regulator():
    p = paper_example(epsilon=0.1)
    # K_b's reversed pair is (-A(1), -B(1)); a gain of the wrong sign destabilizes it.
    res = learn_regulators(p, LearningOptions(terminal_gain=[[50.0]]))
    assert isinstance(res.terminal_error, DivergenceError) and rel(res.Ka, initial_regulator(p).K) < 1e-8
    # A given K0 is the caller's to change: no more excitation is tried for it.
    assert res.growths == 0


def test_a_record_delivers_the_regulator_its_data_support():
    from scipy.integrate import solve_ivp

    T = 20.0
    t = np.linspace(0.0, T, 20001)
    probe = lambda s: 0.1 * (np.sin(3.1 * s) + np.sin(7.3 * s) + np.cos(1.1 * s) + np.sin(13.7 * s))  # noqa: E731
    a = lambda s: -1 + 3 * (s / T) ** 6 - 2.0  # noqa: E731  (-3 + 3 tau^6: no growth)
    run = solve_ivp(lambda s, x: a(s) * x + probe(s), (0.0, T), [0.5], t_eval=t, rtol=1e-12, atol=1e-12)
    x, u = run.y.T, probe(t)[:, None]
    res = learn_regulators_from_recorded(t, x, u, Q=1.0, R=1.0, options=LearningOptions(max_error=1e-5))
    assert not res.complete and isinstance(res.terminal_error, AccuracyError)
    K = are_gain(np.array([[-3.0]]), np.eye(1), np.eye(1), np.eye(1))
    assert rel(res.Ka, K) <= res.initial.error_estimate.total <= 1e-5


def test_learning_reports_its_phases_to_a_progress_callback():
    lines = []
    res = learn_regulators(paper_example(epsilon=0.1), progress=lines.append)
    assert res.complete
    # T = 10 and windows of up to T/2: one episode over the horizon, both regulators from its rows.
    assert lines[0] == "learning: exploring the whole horizon [0, 10]"
    rows = len(explore(paper_example(epsilon=0.1), LearningOptions(), t1=10.0).t) - 1
    assert lines[1:] == [
        f"learning: the initial regulator from {rows} rows",
        f"learning: the terminal regulator from {rows} rows (reversed time)",
    ]


def test_where_pi_cannot_be_fitted_the_pipeline_explores_the_pairs_moments_alone(monkeypatch):
    # n = 6, m = 2, T = 5: each side's window has 250 rows, and policy iteration's shortest window (132 rows
    # frozen, 264 with a drift) needs twice its rows, so neither side fits PI and the episode carries the
    # pair's moments only (at n = 50, 290 MB against 4.7 GB). The gains are those of the full episode.
    rng = np.random.default_rng(8)
    n, m = 6, 2
    A = rng.normal(size=(n, n)) / np.sqrt(n) - 1.5 * np.eye(n)
    B = rng.normal(size=(n, m))
    p = lti(A, B, T=5.0)
    opts = LearningOptions(max_error=np.inf)
    core = opts.learn_options(max_window=2.5)
    assert not core.fits_policy_iteration(n, m, 263) and core.fits_policy_iteration(n, m, 264)
    asked = []
    collect = Plant._collect

    def spy(self, *args, pair_only=False, **kw):
        asked.append(pair_only)
        return collect(self, *args, pair_only=pair_only, **kw)

    monkeypatch.setattr(Plant, "_collect", spy)
    res = learn_regulators(p, opts)
    assert asked == [True]
    monkeypatch.setattr(Plant, "_collect", collect)
    full = explore(p, opts)
    for reg, ep, K in (
        (res.initial, full, are_gain(A, B, np.eye(n), np.eye(m))),
        (res.terminal, full.reversed(5.0, within=2.5), are_gain(-A, -B, np.eye(n), np.eye(m))),
    ):
        by_hand = learn_regulator(ep, Q=np.eye(n), R=np.eye(m), options=dataclasses.replace(opts, max_window=2.5))
        assert all(t.gain == "ce" for t in by_hand.trials)
        # The pair's moments summed point by point, not by a matrix product: equal to rounding.
        assert rel(reg.K, by_hand.K) < 1e-12
        assert reg.error_estimate.total == pytest.approx(by_hand.error_estimate.total, rel=0.5)
        assert rel(reg.K, K) <= reg.error_estimate.total


def test_a_window_of_more_rows_than_an_index_holds_is_a_typed_error():
    # The pipeline sizes the episode's moments from the window's rows before exploring: 1e26 rows are
    # the sampling's to refuse (InvalidArgumentError), not an OverflowError of the size's conversion.
    A = np.array([[-1.0, 0.2, 0], [0, -2.0, 0.1], [0.3, 0, -1.5]])
    p = lti(A, np.array([[1.0], [0.5], [0.2]]), T=1e25)
    with pytest.raises(InvalidArgumentError, match="intervals is too many"):
        learn_regulators(p, LearningOptions(max_window=1e24))
