"""The gain estimator (``LearningOptions.gain``): policy iteration, certainty
equivalence on the same rows, and ``"auto"``, which returns the one with the
smaller estimate. Truth: scipy's ARE gain of the model."""

import dataclasses
import functools

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are
from test_noise import PLANTS, noisy

import sprl

GAINS = ("pi", "ce", "auto")


def are_gain(A, B):
    Q, R = np.eye(A.shape[0]), np.eye(B.shape[1])
    return np.linalg.solve(R, B.T @ solve_continuous_are(A, B, Q, R))


def rel(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


def random_plant(n, m, seed):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, n)) / np.sqrt(n) - 0.5 * np.eye(n), rng.normal(size=(n, m))


@functools.cache
def learned_lti(n, m, seed, seconds):
    """Each estimator's (true error, estimate) on one episode of a time-invariant plant, K0 from the data."""
    A, B = random_plant(n, m, seed)
    opts = sprl.LearningOptions(max_error=np.inf)
    ep = sprl.explore(sprl.Plant.from_matrices(A, B), opts, t1=seconds, x0=np.ones(n))
    out = {}
    for gain in GAINS:
        reg = sprl.learn_regulator(ep, Q=np.eye(n), R=np.eye(m), options=dataclasses.replace(opts, gain=gain))
        out[gain] = (rel(reg.K, are_gain(A, B)), reg.error_estimate.total, reg.gain)
    return out


# 20 s of a 3-state plant, and 2 s of 6-state, 2-input plants: short data is where
# the two estimators differ most (PI 1.5e-8..1.5e-6 there, CE 1.4e-13..2.8e-12, measured).
CASES = [(3, 1, seed, 20.0) for seed in range(6)] + [(6, 2, seed, 2.0) for seed in range(6)]


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"n{c[0]}m{c[1]}s{c[2]}T{c[3]:g}")
def test_every_estimate_covers_the_truth(case):
    for gain, (err, est, _) in learned_lti(*case).items():
        assert err <= est, (gain, err, est)


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"n{c[0]}m{c[1]}s{c[2]}T{c[3]:g}")
def test_auto_is_never_worse_than_twice_the_better_estimator(case):
    out = learned_lti(*case)
    better = min(out["pi"][0], out["ce"][0])
    err, est, chosen = out["auto"]
    assert err <= 2 * better, out
    # It is the estimator with the smaller estimate, and returns that estimator's gain.
    assert chosen == min(("pi", "ce"), key=lambda g: out[g][1]) and err == out[chosen][0]


@pytest.mark.parametrize("case", [c for c in CASES if c[0] == 6], ids=lambda c: f"seed{c[2]}")
def test_two_seconds_of_a_six_state_plant_learn_to_1e_10(case):
    # Measured at most 2.8e-12 (the pair's regression has condition ~1e4; PI's its square):
    # 1e-10 leaves room for a different BLAS's rounding, not for a worse method.
    assert learned_lti(*case)["auto"][0] <= 1e-10


def reversed_truth(plant):
    A, B, _ = PLANTS[plant]
    return are_gain(A, B), are_gain(-A, -B)


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("sigma", (0.0, 1e-3))
def test_records_learn_with_every_choice(plant, sigma):
    # Records made outside sprl (DOP853, 1 kHz, 20 s); the target at sigma = 0.1 %
    # is 1e-3, and clean records are limited by quadrature (measured <= 2e-8; 1e-6 asserted).
    bound = 1e-3 if sigma else 1e-6
    t, x, u = noisy(plant, 0, sigma)
    n, m = x.shape[1], u.shape[1]
    Ka, Kb = reversed_truth(plant)
    for gain in GAINS:
        opts = sprl.LearningOptions(gain=gain, max_error=np.inf)
        one = sprl.learn_from_recorded(t, x, u, Q=np.eye(n), R=np.eye(m), interval=0.02, options=opts)
        assert one.gain == gain or (gain == "auto" and one.gain in ("pi", "ce"))
        assert rel(one.K, Ka) <= min(one.error_estimate.total, bound), (gain, one.error_estimate)
        both = sprl.learn_regulators_from_recorded(t, x, u, Q=np.eye(n), R=np.eye(m), interval=0.02, options=opts)
        for reg, K in ((both.initial, Ka), (both.terminal, Kb)):
            err = rel(reg.K, K)
            assert err <= reg.error_estimate.total, (gain, err, reg.error_estimate)
            assert err <= bound, (gain, err)


def test_each_estimator_refuses_with_its_own_cause():
    # Issue 20: gain="ce" on a window too short for any fit reported policy iteration's regressor, and a
    # policy-iteration gain with no rows beyond its unknowns ("inf") was labelled "misfit" on clean rows.
    p = sprl.paper_example(epsilon=0.1)
    refused = {}
    for gain in GAINS:
        with pytest.raises(sprl.ExcitationError) as info:
            sprl.learn_regulators(p, sprl.LearningOptions(window=0.02, gain=gain, max_growth=0))
        refused[gain] = info.value.regressor
    assert refused == {"ce": "pair", "pi": "policy iteration", "auto": "policy iteration"}
    with pytest.raises(sprl.AccuracyError) as info:
        sprl.learn_regulators(p, sprl.LearningOptions(window=0.03, gain="pi", max_growth=0))
    assert info.value.estimate.total == np.inf and info.value.estimate.limited_by == "excitation"
    # Certainty equivalence on those 3 rows cannot fit the next drift order, so its estimate would rest on
    # the halving alone, which missed (K 2.7e-4 off, estimate 1.2e-5): refused, naming the window. On 4
    # rows it delivers within its estimate of the ARE gain.
    with pytest.raises(sprl.InvalidArgumentError, match="longer window"):
        sprl.learn_regulators(p, sprl.LearningOptions(window=0.03, gain="ce", drift=False, max_growth=0))
    reg = sprl.learn_regulators(p, sprl.LearningOptions(window=0.04, gain="ce", drift=False, max_growth=0)).initial
    assert reg.gain == "ce" and rel(reg.K, sprl.initial_regulator(p).K) <= reg.error_estimate.total <= 1e-2


@pytest.mark.parametrize("name", ["AC7", "AC8", "ROC2"])
def test_a_drift_order_never_identified_leaves_the_halving(name):
    """COMPleib's AC7, AC8 and ROC2 (``benches/learn_rate.py``'s setup: 100 s under the LQR behaviour gain)
    have nearly defective loop modes (three within 0.004-0.009 of each other), so on the windows chosen
    (432-1 200 rows) the linear drift model is not identified and certainty equivalence has no next-order
    comparison. There its halving sees the frozen model's bias; refusing for want of the comparison (meant
    for a 3-row window, above) refused all three. Truth: scipy's ARE gain; measured 7.8e-7, 1.1e-6 and 1.4e-7 against estimates
    1.3e-5, 9.6e-6 and 1.7e-6 (the 1e-5 bound is learn_rate's "ok")."""
    import json
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benches" / "data" / "compleib.json"
    model = {d["name"]: d for d in json.loads(path.read_text())}[name]
    A, B = np.array(model["A"], float), np.array(model["B"], float)
    n, m = B.shape
    opts = sprl.LearningOptions(exploration_gain=sprl.lqr(A, B, np.eye(n), np.eye(m))[0])
    ep = sprl.explore(sprl.Plant.from_matrices(A, B), opts, t1=100.0, x0=np.ones(n))
    reg = sprl.learn_regulator(ep, Q=np.eye(n), R=np.eye(m), options=opts)
    err = rel(reg.K, are_gain(A, B))
    assert reg.gain == "ce" and err <= reg.error_estimate.total and err < 1e-5, (err, reg.error_estimate)
