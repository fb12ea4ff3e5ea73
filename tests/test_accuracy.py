"""Learned gains carry an error estimate that covers the truth from the model.

The truth is the relative error ``max|K̂ − K|/max|K|`` against the ARE gain of
the frozen endpoint pair (the initial and terminal regulators of the model).
Issue 11 asks that across the project's test plants (LTI and LTV, clean, n up
to 20) the true error never exceed the estimate, and that the estimate be
within about 30× of the truth where the truth is above 1e-8.

Coverage is asserted for every case. Tightness is asserted as a distribution
over the default-option cases: a true error is a draw of size ~σ, and an
estimate that covers reliably (6σ) exceeds 30× the draw whenever the draw
falls below σ/5, which a fraction of honest draws does. So: at least 85 % of
the cases within 30×, the median within 10×, none beyond 300×. (Measured
while calibrating, over 177 default-option cases: median 6.2×, 3.4 % above
30×, at most 194×.) Non-default stress options (the frozen model on fixed
windows) are checked for coverage only: there the comparison fits are
noisier than the learned one and the estimate is honestly loose.
"""

import dataclasses

import numpy as np
import pytest

import sprl
from sprl import AccuracyError, LearningOptions, Problem, initial_regulator, learn_regulators, terminal_regulator


def rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def random_ltv(n, m, seed, T, curvature=0.5):
    rng = np.random.default_rng(seed)
    A0 = rng.normal(size=(n, n)) / np.sqrt(n) - np.eye(n)
    A1 = 0.5 * rng.normal(size=(n, n)) / np.sqrt(n)
    B = rng.normal(size=(n, m))
    return Problem.create(
        {"polynomial": [A0, A1, curvature * A1]}, B, np.eye(n), np.eye(m), horizon=T, x0=np.ones(n), xT=np.zeros(n)
    )


def random_lti(n, m, seed, T=100.0):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) / np.sqrt(n) - 0.5 * np.eye(n)
    B = rng.normal(size=(n, m))
    return Problem.create(A, B, np.eye(n), np.eye(m), horizon=T, x0=np.ones(n), xT=np.zeros(n))


PLANTS = {
    "paper T=10": lambda: sprl.paper_example(horizon=10.0),
    "paper T=100": lambda: sprl.paper_example(horizon=100.0),
    "spring": lambda: Problem.create(
        "[[0, 1], [-(1 + 0.5*tau), -0.2]]", [[0.0], [1.0]], np.eye(2), [[1.0]], horizon=20.0, x0=[1, 0], xT=[0, 0]
    ),
    "curved drift T=20": lambda: Problem.create(
        "[[-(1 + 0.5*sin(3*tau))]]", [[1.0]], [[1.0]], [[1.0]], horizon=20.0, x0=[0.5], xT=[0.9]
    ),
    "curved drift T=40": lambda: Problem.create(
        "[[-(1 + 0.5*sin(3*tau))]]", [[1.0]], [[1.0]], [[1.0]], horizon=40.0, x0=[0.0], xT=[0.9]
    ),
    "MIMO exp drift": lambda: Problem.create(
        "[[-1 + 0.3*exp(-2*tau), 0.5], [0.2*tau, -0.5 - tau**2]]",
        "[[1, 0], [0.5*tau, 1]]",
        np.eye(2),
        np.eye(2),
        horizon=30.0,
        x0=[1, -1],
        xT=[0.5, 0.5],
    ),
    "LTV n=4 m=2": lambda: random_ltv(4, 2, 5, 50.0),
    "LTV n=3 m=1": lambda: random_ltv(3, 1, 8, 60.0),
    "LTI n=3 m=1": lambda: random_lti(3, 1, 1),
    "LTI n=5 m=2": lambda: random_lti(5, 2, 2),
}


def check_covers(reg, truth_gain, label):
    truth = rel(reg.K, truth_gain)
    est = reg.error_estimate.total
    assert truth <= est, f"{label}: true error {truth:.2e} exceeds the estimate {est:.2e} ({reg.error_estimate})"
    return truth, est


#: Seeds of the coverage and tightness tests (issue 25: >= 20 per plant family; the suite once ran 0-2, the
#: best block of three).
SEEDS = range(20)

#: True errors below this are rounding (the estimates' own floor is 1e-12); above it every case is in the
#: tightness ratio, the clean ones included.
TIGHTNESS_FLOOR = 1e-11


@pytest.fixture(scope="module")
def default_runs():
    """Every family x seed at the default options (max_error = inf, so every gain is seen)."""
    out = []
    for name, make in PLANTS.items():
        p = make()
        amp = 1.0 if p.states > 2 else 0.1
        truth = (initial_regulator(p).K, terminal_regulator(p).K)
        for seed in SEEDS:
            res = learn_regulators(p, LearningOptions(seed=seed, amplitude=amp, max_error=np.inf))
            out.append((name, seed, (res.initial, res.terminal), truth))
    return out


def test_estimate_covers_the_truth_on_every_family_and_seed(default_runs):
    # 10 families x 20 seeds x 2 regulators: no true error above its estimate.
    for name, seed, regs, truth in default_runs:
        for label, reg, gain in zip(("K_a", "K_b"), regs, truth):
            check_covers(reg, gain, f"{name} seed {seed} {label}")


def test_estimate_is_tight_on_every_family_and_seed(default_runs):
    # A true error is a draw of size ~sigma, and an estimate that covers reliably (6 sigma) exceeds 30x the
    # draw whenever the draw falls below sigma/5, which a fraction of honest draws does. So: at least 85 %
    # of the cases within 30x, the median within 10x, none beyond 300x, over every case whose true error is
    # above rounding (measured over 217 such cases: median 3.4, 6.5 % above 30x, at most 240x; with the
    # drift part a sum of its two comparisons, median 5.5, 8.4 %, 189x).
    ratios = []
    for name, seed, regs, truth in default_runs:
        for label, reg, gain in zip(("K_a", "K_b"), regs, truth):
            t = rel(reg.K, gain)
            if t > TIGHTNESS_FLOOR:
                ratios.append((reg.error_estimate.total / t, f"{name} seed {seed} {label}"))
    r = np.array([x[0] for x in ratios])
    worst = sorted(ratios)[-3:]
    assert len(r) >= 150
    assert np.mean(r <= 30) >= 0.85 and np.median(r) <= 10 and r.max() <= 300, (np.median(r), np.mean(r <= 30), worst)


def test_time_invariant_plants_learn_the_are_gain_to_1e_8(default_runs):
    # The README: on a time-invariant plant the learned gain equals the ARE gain to better than 1e-8
    # (measured over 80 gains: at most 2.7e-9, median 4e-13). Asserted at 1e-8 on every seed.
    for name, seed, regs, truth in default_runs:
        if name.startswith("LTI"):
            for label, reg, gain in zip(("K_a", "K_b"), regs, truth):
                assert rel(reg.K, gain) < 1e-8, (name, seed, label, reg.gain)


def test_the_issue_25_seeds_are_right_or_refused():
    # LTV n = 3, m = 1 at the default options: seed 9 once delivered K_b = [4.01, 4.53, 3.42] against the true
    # [57.1, -152.7, -13.4] with an estimate of 7.2e-3, and 20 of 40 seeds were refused. The frozen fit on a
    # window too short for the embedded pair absorbed the drift; the drift model's fits and the certainty-
    # equivalent gain now contradict it. Every seed either refuses with a typed error or delivers gains
    # within their estimates and within max_error (measured: 39 of 40 deliver).
    p = PLANTS["LTV n=3 m=1"]()
    truth = (initial_regulator(p).K, terminal_regulator(p).K)
    delivered = 0
    for seed in range(40):
        try:
            res = learn_regulators(p, LearningOptions(seed=seed))
        except sprl.SprlError:
            continue
        delivered += 1
        for label, reg, gain in zip(("K_a", "K_b"), (res.initial, res.terminal), truth):
            t, _ = check_covers(reg, gain, f"seed {seed} {label}")
            assert t <= reg.error_estimate.total <= LearningOptions().max_error
    assert delivered >= 36


@pytest.mark.parametrize("name", ["paper T=10", "spring", "curved drift T=20", "MIMO exp drift", "LTV n=4 m=2"])
@pytest.mark.parametrize("window", [1.0, 4.0])
def test_estimate_covers_the_truth_without_the_drift_model(name, window):
    # Without the drift model the O(window/T) bias dominates; the estimate must still cover it.
    p = PLANTS[name]()
    amp = 1.0 if p.states > 2 else 0.1
    res = learn_regulators(p, LearningOptions(window=window, drift=False, amplitude=amp, max_error=np.inf))
    for label, reg, gain in (
        ("K_a", res.initial, initial_regulator(p).K),
        ("K_b", res.terminal, terminal_regulator(p).K),
    ):
        truth, est = check_covers(reg, gain, f"{name} w={window} {label}")
        # and bounded: the frozen model's bias is O(window/T) (measured: at most 1.05 window/T), and the
        # estimate is usable (measured: at most 5.1 window/T); bounds at twice those
        assert truth < 2 * window / p.horizon and est < 10 * window / p.horizon, (label, truth, est)


def test_estimate_covers_the_truth_at_n_20():
    # The benchmark's n = 20, m = 5 plant from 20 s of data (310 unknowns, 620 with drift).
    rng = np.random.default_rng(120)
    n, m = 20, 5
    A = rng.normal(size=(n, n)) / np.sqrt(n) - 1.5 * np.eye(n)
    B = rng.normal(size=(n, m))
    p = Problem.create(A, B, np.eye(n), np.eye(m), horizon=1000.0, x0=np.ones(n), xT=np.zeros(n))
    opts = LearningOptions(amplitude=1.0, max_window=20.0, max_error=np.inf)
    ep = sprl.explore(p, opts, t1=20.0)
    reg = sprl.learn_regulator(ep, Q=np.eye(n), R=np.eye(m), options=opts)
    truth, est = check_covers(reg, initial_regulator(p).K, "n=20 m=5")
    # Learned to ~2e-6 (the benchmark's figure). The only comparison window 2000 rows allow
    # (2/3 of them, for 310 unknowns) is poorly determined itself, so the estimate (~1e-3) is
    # loose, but accepted at the default max_error: the gain is no longer refused.
    assert truth < 1e-5 and est < LearningOptions().max_error


def test_the_spring_case_is_right_or_refused():
    # Issue 11's case: window="auto" once returned K_a 81 % off in silence. Now each
    # gain is within 1e-2 of the model gain, or its side carries an AccuracyError.
    p = PLANTS["spring"]()
    for opts in (LearningOptions(), LearningOptions(drift=False)):
        try:
            res = learn_regulators(p, opts)
        except AccuracyError as exc:
            assert exc.estimate.total > opts.max_error
            continue
        for side, model in (("initial", initial_regulator(p)), ("terminal", terminal_regulator(p))):
            reg, exc = getattr(res, side), getattr(res, f"{side}_error")
            if reg is None:
                assert isinstance(exc, AccuracyError) and exc.estimate.total > opts.max_error
            else:
                assert rel(reg.K, model.K) < 1e-2
    res = learn_regulators(p)  # the default models the drift: the plant's k(τ) is linear, so the gain is exact
    assert rel(res.Ka, initial_regulator(p).K) < 1e-8


def test_drift_model_beats_order_one_over_T():
    # A curved drift A(τ) = -(1 + 0.5 sin 3τ) at a fixed 2 s window: the frozen model's
    # endpoint bias is O(window/T), the drift model's O((window/T)^2). Fitted slopes of
    # log(error) against log(T) over T = 20..160 (seen about -1.0 and -2.3).
    Ts = np.array([20.0, 40.0, 80.0, 160.0])
    errs = {True: [], False: []}
    for T in Ts:
        p = Problem.create("[[-(1 + 0.5*sin(3*tau))]]", [[1.0]], [[1.0]], [[1.0]], horizon=T, x0=[0.5], xT=[0.9])
        for drift in (True, False):
            res = learn_regulators(p, LearningOptions(window=2.0, drift=drift, max_error=np.inf))
            errs[drift].append(rel(res.Kb, terminal_regulator(p).K))
    slope = {d: np.polyfit(np.log(Ts), np.log(errs[d]), 1)[0] for d in errs}
    assert -1.3 < slope[False] < -0.7, (slope, errs)
    assert slope[True] < -1.8, (slope, errs)
    assert np.all(np.array(errs[True]) < np.array(errs[False]) / 10)


def test_accuracy_error_says_what_limited_it():
    with pytest.raises(AccuracyError) as info:
        learn_regulators(sprl.paper_example(horizon=20.0), LearningOptions(max_error=1e-14))
    exc = info.value
    assert isinstance(exc, sprl.SprlError)
    assert exc.estimate.total > exc.max_error == 1e-14 and exc.window > 0
    assert exc.estimate.limited_by in ("noise", "excitation", "drift", "step", "misfit") and exc.estimate.advice
    assert "max_error" in str(exc) and exc.estimate.limited_by in str(exc)


def test_rows_without_measurement_noise_are_never_limited_by_noise():
    """The scatter of noise-free rows about their fit is what the model leaves out ("misfit"), never
    "noise" (whose advice is cleaner measurements); with 1 % measurement noise on the same record it is
    noise. Simulated episodes of the paper example and a record of an oscillator made by scipy."""
    from scipy.integrate import solve_ivp

    limits = lambda reg: {t.estimate.limited_by for t in reg.trials if t.estimate is not None}
    for eps in (0.1, 0.02):
        res = learn_regulators(sprl.paper_example(epsilon=eps))
        for side in ("initial", "terminal"):
            assert "noise" not in limits(res.regulator(side)), (eps, side, limits(res.regulator(side)))
    rng = np.random.default_rng(0)
    freqs, phases = rng.uniform(0.5, 10, 8), rng.uniform(0, 6, 8)
    probe = lambda s: 0.5 * np.sin(np.multiply.outer(s, freqs) + phases).sum(-1)
    t = np.linspace(0.0, 20.0, 20001)
    run = solve_ivp(
        lambda s, x: [x[1], -x[0] - 0.4 * x[1] + probe(s)], (0, 20), [1, 0], t_eval=t, rtol=1e-11, atol=1e-12
    )
    seen = {}
    for sigma in (0.0, 1e-2):
        x = run.y.T + sigma * run.y.std() * rng.normal(size=run.y.T.shape)
        reg = sprl.learn_from_recorded(
            t, x, probe(t)[:, None], Q=np.eye(2), R=np.eye(1), interval=0.02, options=LearningOptions(max_error=np.inf)
        )
        seen[sigma] = limits(reg)
    assert "noise" not in seen[0.0] and "misfit" in seen[0.0], seen
    assert "noise" in seen[1e-2] and "misfit" not in seen[1e-2], seen


def test_drift_falls_back_when_the_data_cannot_resolve_it():
    # The drift model has twice the unknowns. With n = 6 and 10 s of data at 5 rad/s policy iteration
    # cannot resolve it, the frozen model can, and drift="auto" uses it (and says so). Certainty
    # equivalence's pair regression has far fewer unknowns (14, not 54) and does fit the drift model.
    p = random_lti(6, 1, 3)
    opts = LearningOptions(amplitude=1.0, max_frequency=5.0, max_error=np.inf)
    ep = sprl.explore(p, opts, t1=10.0)
    with pytest.raises(sprl.ExcitationError):
        sprl.learn_regulator(ep, Q=np.eye(6), R=np.eye(1), options=dataclasses.replace(opts, drift=True, gain="pi"))
    ce = sprl.learn_regulator(ep, Q=np.eye(6), R=np.eye(1), options=dataclasses.replace(opts, drift=True))
    assert ce.drift is True and ce.gain == "ce"
    assert check_covers(ce, initial_regulator(p).K, "n=6 drift by CE")[0] < 1e-8  # measured 1.6e-10
    reg = sprl.learn_regulator(ep, Q=np.eye(6), R=np.eye(1), options=opts)
    assert reg.drift is False
    truth, _ = check_covers(reg, initial_regulator(p).K, "n=6 fallback")
    assert truth < 1e-8  # an LTI plant: the frozen model is exact (measured 1.3e-12)


def test_a_lone_certainty_equivalent_gain_is_confirmed_by_a_longer_window():
    # The calibration's random LTV n = 3 plant of seed 11: policy iteration cannot be fitted on any terminal
    # window (rank 11-13 of 18), and the 0.32 s window's pair, near-singular in the same direction as its
    # half, gave K_b 101 % off with an estimate of 9.9e-3, delivered at the defaults. Its doubled window's
    # CE gain contradicts it now: the terminal side is refused, the initial one still delivered.
    p = random_ltv(3, 1, 1011, 40.0)
    for max_error in (np.inf, LearningOptions().max_error):
        res = learn_regulators(p, LearningOptions(seed=11, amplitude=1.0, max_error=max_error))
        for side, model in (("initial", initial_regulator(p)), ("terminal", terminal_regulator(p))):
            reg = getattr(res, side)
            if reg is not None:
                assert rel(reg.K, model.K) <= reg.error_estimate.total, (side, max_error)
        assert res.initial is not None and rel(res.Ka, initial_regulator(p).K) < 1e-3


@pytest.mark.parametrize("substeps", [2, 3, 4, 6, 8, 16])
def test_the_step_part_is_the_simulators_step_error(substeps):
    """On a constant plant's noise-free rows with the frozen model, the learned gain's error is the
    simulator's step error alone, and the estimate's step part is that error times its safety factor 2.
    RK4 at even substeps has a twin at twice the step, the exact step and odd substeps one at half. At ρ = 1
    and a 0.05 s interval the exact step takes over from RK4 at h ρ = 0.01 (2, 3 and 4 substeps are exact
    steps, 6, 8 and 16 RK4), and the twin keeps the episode's integrator: twins across the switch read 0.42 of the error (3, 4 against
    half-step twins at 6, 8, the old twin) and 0.04 (6, 8 against 3, 4 at twice the step), before the
    factor 2. Tolerance: within each method the errors fall as h⁴ to 0.2 % (2 → 4 substeps 15.99×,
    6 → 12 16.03×), so step doubling is within 20 % of the truth (seen 2.00 ± 0.01 at every count)."""
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -2.0]])  # poles -1, e^{±2πi/3}
    B = np.array([[0.0], [0.0], [1.0]])
    p = Problem.create(A, B, np.eye(3), np.eye(1), horizon=20.0, x0=[1, 0, 0], xT=[0, 0, 0])
    opts = LearningOptions(
        interval=0.05, substeps=substeps, max_frequency=1.0, amplitude=1.0, window=5.0, drift=False, gain="pi"
    )
    reg = sprl.learn_regulator(
        sprl.explore(p, opts, t1=5.0),
        Q=np.eye(3),
        R=np.eye(1),
        initial_gain=np.zeros((1, 3)),
        options=dataclasses.replace(opts, max_error=np.inf),
    )
    truth = rel(reg.K, initial_regulator(p).K)
    assert truth > 1e-10  # the step error stands far above rounding (1e-14)
    assert 1.6 <= reg.error_estimate.discretization / truth <= 2.4, (reg.error_estimate, truth)
