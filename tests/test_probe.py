"""Exploration designed for the plant: log-spaced probes, the band from a
pre-run, and growth of the excitation until the regulators can be learned."""

from dataclasses import replace

import numpy as np
import pytest

import sprl
from sprl import LearningOptions


def chain(n, rate=0.1):
    """A slow single-input integrator chain (time constants ~1/rate) and its LQR behaviour gain."""
    A = rate * np.diag(np.ones(n - 1), 1) - 0.05 * np.eye(n)
    B = np.zeros((n, 1))
    B[-1] = rate
    K = sprl.lqr(A, B, np.eye(n), np.eye(1))[0]
    return A, B, K


def test_log_probe_is_log_spaced_interleaved_and_seeded():
    p = sprl.Problem.create(np.diag([-1.0, -2.0]), np.eye(2), np.eye(2), np.eye(2), horizon=20.0, x0=[1, 1], xT=[0, 0])
    opts = LearningOptions(probe="log", min_frequency=0.5, max_frequency=20.0, sines=10)
    ep = sprl.explore(p, opts, t1=5.0)
    freqs, _, _ = ep.design.signal(2)
    flat = np.sort(freqs.ravel())
    np.testing.assert_allclose(flat[[0, -1]], [0.5, 20.0])
    np.testing.assert_allclose(np.diff(np.log(flat)), np.log(40.0) / 19)  # geometric grid
    assert freqs[0, 0] < freqs[1, 0] < freqs[0, 1]  # interleaved: each input spans the band
    np.testing.assert_array_equal(ep.dxx, sprl.explore(p, opts, t1=5.0).dxx)


@pytest.mark.parametrize("n", [5, 6])
def test_auto_band_follows_the_behaviour_loop_of_a_slow_chain(n):
    A, B, K = chain(n)
    p = sprl.Problem.create(A, B, np.eye(n), np.eye(1), horizon=400.0, x0=np.ones(n), xT=np.zeros(n))
    opts = LearningOptions(exploration_gain=K, probe="auto")
    ep = sprl.explore(p, opts, t1=100.0)
    d = ep.design
    assert d.source == "pre-run" and d.spacing == "log"
    # The pre-run's frozen pair sees the loop's eigenvalue magnitudes (0.09..0.11 rad/s here) to 10 %.
    true = np.abs(np.linalg.eigvals(A - B @ K))
    np.testing.assert_allclose(d.loop_band, [true.min(), true.max()], rtol=0.1)
    assert d.band[1] == pytest.approx(10 * d.loop_band[1])
    reg = sprl.learn_regulator(ep, Q=np.eye(n), R=np.eye(1), options=opts)
    err = np.abs(reg.K - K).max() / np.abs(K).max()
    assert err <= reg.error_estimate.total and err < 1e-5


def test_excitation_grows_until_the_regulators_can_be_learned():
    # One sinusoid from its periodic steady state spans sin/cos only: rank 3 < 9 unknowns
    # (policy iteration's rank test refuses). Doubling the sines breaks the steady state and
    # excites all. (Certainty equivalence needs rank n + m = 4 only, which the integrator's
    # small mismatch from the steady state supplies: gain = "pi" keeps this test about growth.)
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -2.0]])
    B = np.array([[0.0], [0.0], [1.0]])
    opts = LearningOptions(sines=1, seed=4, drift=False, gain="pi")
    freqs, phases, amp = sprl.learning.probe._fixed_design(opts).signal(1)
    w, phi = freqs[0, 0], phases[0, 0]
    X = np.linalg.solve(1j * w * np.eye(3) - A, B[:, 0] * amp[0] * (-1j))
    xss = np.real(X * np.exp(1j * phi))
    # A horizon of 10 keeps one episode (both windows in it), started on the steady state.
    p = sprl.Problem.create(A, B, np.eye(3), [[1.0]], horizon=10.0, x0=xss, xT=np.zeros(3))
    with pytest.raises(sprl.ExcitationError):
        sprl.learn_regulators(p, replace(opts, max_growth=0))
    res = sprl.learn_regulators(p, replace(opts, max_growth=3))
    assert res.growths >= 1
    assert res.designs[0].sines == 2**res.growths and res.designs[0].amplitude == pytest.approx(0.1 * 2**res.growths)
    K = sprl.lqr(A, B, np.eye(3), np.eye(1))[0]
    err = np.abs(res.Ka - K).max() / np.abs(K).max()
    assert err <= res.initial.error_estimate.total <= sprl.LearningOptions().max_error


def test_bad_probe_options_are_refused():
    for kw in (dict(probe="chirp"), dict(min_frequency=0.0), dict(min_frequency=100.0), dict(max_growth=-1)):
        with pytest.raises(sprl.InvalidArgumentError):
            LearningOptions(**kw)
