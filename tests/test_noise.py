"""Learning from noisy measurements: the noise estimate, the bias of plain
least squares against the noise-robust estimator, coverage of the error
estimate under noise, and measurement noise in the built-in simulator.

The data are made outside sprl, as a user's would be: scipy's DOP853
(rtol 1e-11) sampled at 1 kHz for 20 s under a 100-sine input of amplitude
0.5 within ±50 rad/s, with Gaussian noise of σ × RMS(x) added to x.
"""

import functools

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import sprl

PLANTS = {
    "scalar": (np.array([[-1.0]]), np.array([[1.0]]), np.array([1.0])),
    "oscillator": (np.array([[0.0, 1.0], [-1.0, -0.4]]), np.array([[0.0], [1.0]]), np.array([1.0, 0.0])),
}
SEEDS = (0, 1, 2)
SIGMAS = (1e-3, 3e-3, 1e-2)


@functools.cache
def recorded(plant: str, seed: int):
    A, B, x0 = PLANTS[plant]
    rng = np.random.default_rng(seed)
    m = B.shape[1]
    w = rng.uniform(-50, 50, (m, 100))
    ph = rng.uniform(0, 2 * np.pi, (m, 100))

    def u(t):
        return 0.5 * np.sin(np.multiply.outer(t, w) + ph).sum(axis=-1)

    t = np.arange(20001) / 1000.0
    sol = solve_ivp(
        lambda s, x: A @ x + B @ u(np.array(s)), (0, 20), x0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t
    )
    return t, sol.y.T, u(t)


def noisy(plant: str, seed: int, sigma: float):
    t, x, u = recorded(plant, seed)
    rng = np.random.default_rng(100 + seed)
    return t, x + sigma * np.sqrt((x**2).mean(axis=0)) * rng.standard_normal(x.shape), u


def truth(plant: str) -> np.ndarray:
    A, B, _ = PLANTS[plant]
    return sprl.lqr(A, B, np.eye(A.shape[0]), np.eye(B.shape[1]))[0]


@functools.cache
def learned(plant: str, seed: int, sigma: float, estimator: str, gain: str = "pi", drift="auto"):
    # Policy iteration's gain by default: these tests are about its rows (least squares against
    # instrumental variables); certainty equivalence is tested on the same data below.
    t, x, u = noisy(plant, seed, sigma)
    n, m = x.shape[1], u.shape[1]
    L = sprl.learn_from_recorded(
        t,
        x,
        u,
        Q=np.eye(n),
        R=np.eye(m),
        interval=0.02,
        options=sprl.LearningOptions(max_error=np.inf, gain=gain, drift=drift, estimator=estimator),
    )
    K = truth(plant)
    return np.abs(L.K - K).max() / np.abs(K).max(), L


@pytest.mark.parametrize("plant", PLANTS)
def test_noise_level_is_estimated_from_the_samples(plant):
    # The fourth-difference estimator's median over 20 000 samples: ~1.5 % standard
    # error; the smooth signal adds (ωh)⁴ ≈ 6e-6 of its amplitude. 10 % tolerance.
    for sigma in (1e-3, 1e-2):
        t, x, u = noisy(plant, 0, sigma)
        ep = sprl.rows_from_samples(t, x, u, interval=0.02)
        rms = np.sqrt((recorded(plant, 0)[1] ** 2).mean(axis=0))
        np.testing.assert_allclose(ep.noise / rms, sigma, rtol=0.1)
        assert ep.estimator == "iv"
    t, x, u = recorded(plant, 0)
    clean = sprl.rows_from_samples(t, x, u, interval=0.02)
    assert clean.estimator == "ls" and clean.ls_bias < 1e-9


def ls_bias(plant: str, sigma: float) -> float:
    """Least squares' bias at σ: the relative gain error averaged over the seeds, signed, on the whole record."""
    errors = []
    for seed in SEEDS:
        t, x, u = noisy(plant, seed, sigma)
        n, m = x.shape[1], u.shape[1]
        opts = sprl.LearningOptions(window=20.0, max_error=np.inf, gain="pi", drift=False, estimator="ls")
        L = sprl.learn_from_recorded(t, x, u, Q=np.eye(n), R=np.eye(m), interval=0.02, options=opts)
        errors.append((L.K - truth(plant)) / np.abs(truth(plant)).max())
    return float(np.abs(np.mean(errors, axis=0)).max())


@pytest.mark.parametrize("plant", PLANTS)
def test_robust_estimator_meets_the_targets_and_least_squares_is_biased(plant):
    def worst(est, sigmas, drift="auto"):
        return [max(learned(plant, s, sigma, est, drift=drift)[0] for s in SEEDS) for sigma in sigmas]

    iv, ls = worst("iv", SIGMAS), worst("ls", SIGMAS)
    # The targets (worst over seeds): 1e-3 at σ = 0.1 %, 1e-2 at σ = 1 %.
    assert iv[0] <= 1e-3 and iv[-1] <= 1e-2, iv
    # The robust estimator's error (variance) grows as σ: fitted slope of log
    # error on log σ. Least squares' errors-in-variables bias grows as σ² until
    # it saturates (the oscillator's reaches 50 % at σ = 1 %): its slope is
    # fitted below the saturation, on σ = 1e-4..1e-3, with the frozen model on
    # these LTI plants and the whole record (its variance part is smallest
    # there), as the seeds' mean signed error: the bias has one sign, the
    # variance's σ-proportional draws average out (measured slopes 2.29 and
    # 1.80; the worst over seeds at the automatic window measured the window
    # choice as well, and fell to 1.55 when a better window was chosen).
    slope_iv = np.polyfit(np.log(SIGMAS), np.log(iv), 1)[0]
    low = (1e-4, 3e-4, 1e-3)
    slope_ls = np.polyfit(np.log(low), np.log([ls_bias(plant, s) for s in low]), 1)[0]
    assert 0.7 <= slope_iv <= 1.3, slope_iv
    assert 1.6 <= slope_ls <= 2.4, slope_ls
    # And the robust estimator is better by at least 10× at every σ here.
    assert all(i * 10 <= e for i, e in zip(iv, ls)), (iv, ls)


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("sigma", (0.0,) + SIGMAS)
def test_error_estimate_covers_the_truth_under_noise(plant, sigma):
    errors = [learned(plant, seed, sigma, "auto")[0] for seed in SEEDS]
    for seed, err in zip(SEEDS, errors):
        est = learned(plant, seed, sigma, "auto")[1].error_estimate
        assert err <= est.total, (seed, err, est)
        # Loose but not vacuous: within 300× of the worst error over the seeds (a single
        # seed can land far below its own standard error; see BENCHMARKS.md for the ratios).
        assert est.total <= 300 * max(max(errors), 1e-9), (seed, est, errors)


@pytest.mark.parametrize("plant", PLANTS)
def test_auto_keeps_least_squares_on_clean_data(plant):
    # Clean sampled data: least squares is exact up to quadrature (1e-12..1e-8 here).
    for seed in SEEDS:
        err_auto, L = learned(plant, seed, 0.0, "auto")
        err_ls, _ = learned(plant, seed, 0.0, "ls")
        assert err_auto == err_ls and err_auto < 1e-7


def test_simulated_measurement_noise_is_seeded_and_learned_through():
    A, B = np.array([[0.0, 1.0], [-1.0, -0.4]]), np.array([[0.0], [1.0]])
    p = sprl.Problem.create(A, B, np.eye(2), np.eye(1), horizon=40.0, x0=[1.0, 0.0], xT=[0.0, 0.0])
    opts = sprl.LearningOptions(measurement_noise=1e-3, amplitude=0.5, max_error=np.inf)
    ep = sprl.explore(p, opts, t1=5.0)
    again = sprl.explore(p, opts, t1=5.0)
    np.testing.assert_array_equal(ep.dxx, again.dxx)
    assert ep.estimator == "iv"
    np.testing.assert_allclose(ep.noise, 1e-3, rtol=0.1)
    res = sprl.learn_regulators(p, opts)
    K = sprl.lqr(A, B, np.eye(2), np.eye(1))[0]
    for reg in (res.initial, res.terminal):
        Kt = K if reg is res.initial else sprl.lqr(-A, -B, np.eye(2), np.eye(1))[0]
        err = np.abs(reg.K - Kt).max() / np.abs(Kt).max()
        assert err <= reg.error_estimate.total, (err, reg.error_estimate)
        assert err < 1e-2


def test_bad_noise_options_are_refused():
    with pytest.raises(sprl.InvalidArgumentError, match="estimator"):
        sprl.LearningOptions(estimator="tls")
    with pytest.raises(sprl.InvalidArgumentError, match="measurement_noise"):
        sprl.LearningOptions(measurement_noise=-1.0)
    with pytest.raises(sprl.InvalidArgumentError, match="measurement_noise"):
        sprl.LearningOptions(measurement_noise="0.1")
    with pytest.raises(sprl.InvalidArgumentError, match="even substeps"):
        sprl.LearningOptions(measurement_noise=0.1, substeps=5)
    t, x, u = recorded("scalar", 0)
    with pytest.raises(sprl.InvalidArgumentError, match="estimator"):
        sprl.rows_from_samples(t, x, u, interval=0.02, estimator="svd")


@pytest.mark.parametrize("plant", PLANTS)
def test_a_default_user_gets_gains_under_noise(plant):
    # What a user gets at the default options (max_error = 1e-2, gain = "auto") on these records. At
    # sigma = 0.1 % every seed delivers within its estimate, and the README's figure holds: worst error 2.7e-4
    # (measured; asserted at 1e-3, the target). At 1 % a run delivers within its estimate and
    # max_error (the scalar plant's every seed: worst 8.1e-4, asserted at 2e-3), or it is refused with an
    # AccuracyError that names noise, not drift (the oscillator's estimates are 1.7e-2 to 2.9e-2 for true
    # errors below 1e-3: the estimate's comparisons are noise there, see BENCHMARKS.md). Before wave 3 every
    # 1 % record was refused (estimates 3.5e-2 to 0.38), and 2 of 3 oscillator seeds at 0.1 %.
    K = truth(plant)
    for sigma, bound in ((1e-3, 1e-3), (1e-2, 2e-3)):
        for seed in SEEDS:
            t, x, u = noisy(plant, seed, sigma)
            n, m = x.shape[1], u.shape[1]
            try:
                reg = sprl.learn_from_recorded(t, x, u, Q=np.eye(n), R=np.eye(m), interval=0.02)
            except sprl.AccuracyError as exc:
                assert sigma == 1e-2 and plant == "oscillator" and exc.estimate.limited_by == "noise", exc
                continue
            err = np.abs(reg.K - K).max() / np.abs(K).max()
            assert err <= reg.error_estimate.total <= sprl.LearningOptions().max_error, (sigma, seed, err)
            assert err <= bound, (sigma, seed, err)


@pytest.mark.parametrize("sigma", [1e2, 1e4])
def test_rows_whose_noise_swamps_the_signal_are_refused_not_learned(sigma):
    # Found by an adversarial pass: at 1e4 times the state a 16-row fit gave K = -1.0 (true 0.414) with an
    # estimate of 5.7e-3, accepted at the default max_error; the estimate shrank as the noise grew.
    p = sprl.paper_example(epsilon=0.1)
    with pytest.raises(sprl.AssumptionError, match="measurement noise.*at least their signal"):
        sprl.learn_regulators(p, sprl.LearningOptions(measurement_noise=sigma, max_error=np.inf))
    # The same from a record (x far below its noise), through the recorded path.
    ep = sprl.explore(p, sprl.LearningOptions(), t1=10.0)
    x = ep.x + sigma * np.random.default_rng(0).normal(size=ep.x.shape)
    with pytest.raises(sprl.AssumptionError, match="at least their signal"):
        sprl.learn_from_recorded(ep.t, x, ep.u, Q=[[1.0]], R=[[1.0]], options=sprl.LearningOptions(max_error=np.inf))

    # A state that never moves has no signal and no noise: the rank test names it, not the noise check.
    dead = np.hstack([ep.x, np.zeros_like(ep.x)])
    with pytest.raises(sprl.ExcitationError, match=r"never leave x\[1\] = 0"):
        sprl.learn_from_recorded(ep.t, dead, ep.u, Q=np.eye(2), R=[[1.0]])
