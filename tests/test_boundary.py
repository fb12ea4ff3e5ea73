"""The Python/Rust boundary: dtypes, layouts, error mapping, no panics."""

import numpy as np
import pytest

import sprl
from sprl import _core

A = np.array([[-1.0]])
SPEC = ("constant", A)


ROWS = ("t", "x", "u", "dxx", "ixx", "ixu", "ix", "iu")


def call_collect(**kw):
    args = dict(
        a=SPEC,
        b=("constant", np.array([[1.0]])),
        horizon=10.0,
        x0=np.array([0.5]),
        t0=0.0,
        t1=1.0,
        interval=0.01,
        substeps=4,
        k0=np.zeros((1, 1)),
        frequencies=np.array([[3.0, 7.0]]),
        phases=np.zeros((1, 2)),
        amplitude=np.array([0.1]),
    )
    args.update(kw)
    a, b = (_core.Coefficient.from_spec(args.pop(k)) for k in ("a", "b"))
    n = a.shape[0]
    weight = _core.Coefficient.constant(np.eye(max(n, 1)))
    lq = _core.LqProblem(
        a, b, weight, _core.Coefficient.constant(np.eye(b.shape[1])), args.pop("horizon"), np.zeros(n), np.zeros(n)
    )
    return lq.plant.collect(args.pop("x0"), args.pop("t0"), args.pop("t1"), **args)


def test_integer_and_float32_inputs_convert():
    ref = call_collect()
    out = call_collect(
        x0=np.array([0.5], dtype=np.float32), k0=np.zeros((1, 1), dtype=np.int64), frequencies=np.array([[3, 7]])
    )
    np.testing.assert_array_equal(ref.ixx, out.ixx)


def test_non_contiguous_arrays_are_read_correctly():
    big = np.zeros((1, 4))
    big[0, ::2] = [3.0, 7.0]
    ref = call_collect()
    out = call_collect(frequencies=big[:, ::2], phases=np.zeros((2, 1)).T)
    np.testing.assert_array_equal(ref.dxx, out.dxx)
    res = _core.policy_iteration(
        ref.dxx, ref.ixx, ref.ixu, np.eye(1), np.eye(1), np.zeros((1, 1)), tol=1e-10, max_iter=50, rank_rtol=1e-6
    )
    F = np.asfortranarray(ref.ixx)
    res2 = _core.policy_iteration(
        ref.dxx[::-1][::-1], F, ref.ixu, np.eye(1), np.eye(1), np.zeros((1, 1)), tol=1e-10, max_iter=50, rank_rtol=1e-6
    )
    np.testing.assert_array_equal(res.K, res2.K)


@pytest.mark.parametrize(
    "kw, exc",
    [
        (dict(substeps=0), sprl.InvalidArgumentError),
        (dict(substeps=-3), sprl.InvalidArgumentError),
        (dict(interval=0.0), sprl.InvalidArgumentError),
        (dict(interval=-1.0), sprl.InvalidArgumentError),
        (dict(horizon=0.0), sprl.InvalidArgumentError),
        (dict(x0=np.array([np.nan])), sprl.NonFiniteError),
        (dict(x0=np.array([1.0, 2.0])), sprl.ShapeError),
        (dict(x0=np.array([])), sprl.ShapeError),
        (dict(k0=np.zeros((2, 1))), sprl.ShapeError),
        (dict(a=("constant", np.zeros((2, 3)))), sprl.ShapeError),
        (dict(a=("spline", A)), sprl.InvalidArgumentError),
        (dict(a=("piecewise_cubic", np.array([0.0, 0.0]), np.zeros((4, 1, 1, 1)))), sprl.InvalidArgumentError),
        (dict(amplitude=np.array([np.inf])), sprl.NonFiniteError),
        (dict(t1=1e12, interval=1e-6), sprl.InvalidArgumentError),
    ],
)
def test_core_errors_are_typed(kw, exc):
    with pytest.raises(exc) as info:
        call_collect(**kw)
    assert isinstance(info.value, sprl.SprlError)
    assert isinstance(info.value, ValueError)
    assert "PanicException" not in type(info.value).__name__


def test_policy_iteration_errors_are_typed():
    d = call_collect()
    base = dict(tol=1e-10, max_iter=50, rank_rtol=1e-6)
    with pytest.raises(sprl.NotPositiveDefiniteError):
        _core.policy_iteration(d.dxx, d.ixx, d.ixu, np.eye(1), -np.eye(1), np.zeros((1, 1)), **base)
    with pytest.raises(sprl.ShapeError):
        _core.policy_iteration(d.dxx, d.ixx, d.ixu, np.eye(2), np.eye(1), np.zeros((1, 2)), **base)
    with pytest.raises(sprl.ExcitationError) as info:
        _core.policy_iteration(d.dxx[:1], d.ixx[:1], d.ixu[:1], np.eye(1), np.eye(1), np.zeros((1, 1)), **base)
    assert info.value.needed == 2
    with pytest.raises(sprl.InvalidArgumentError):
        _core.policy_iteration(
            d.dxx, d.ixx, d.ixu, np.eye(1), np.eye(1), np.zeros((1, 1)), tol=1e-10, max_iter=1, rank_rtol=1e-6
        )
    with pytest.raises(sprl.NoConvergenceError):
        _core.policy_iteration(
            d.dxx, d.ixx, d.ixu, np.eye(1), np.eye(1), np.zeros((1, 1)), tol=1e-300, max_iter=2, rank_rtol=1e-6
        )


def test_gil_released_results_are_deterministic():
    a, b = call_collect(), call_collect()
    for k in ROWS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))


def test_frozen_pair_boundary():
    d = call_collect()
    A, B = _core.frozen_pair(d.x, d.ix, d.iu)
    assert A.shape == (1, 1) and B.shape == (1, 1) and A.dtype == np.float64
    # Non-contiguous and float32 views of the same data give the same pair (to float32 rounding).
    x2 = np.repeat(d.x, 2, axis=1)[:, ::2]
    A2, B2 = _core.frozen_pair(x2, d.ix.astype(np.float32), d.iu)
    np.testing.assert_allclose(A2, A, rtol=1e-5)
    with pytest.raises(sprl.ShapeError):
        _core.frozen_pair(d.x[:-1], d.ix, d.iu)  # x must have one row more than ix
    with pytest.raises(sprl.ShapeError):
        _core.frozen_pair(d.x, d.ix, d.iu + 1j)
    with pytest.raises(sprl.NonFiniteError):
        _core.frozen_pair(d.x, np.full_like(d.ix, np.nan), d.iu)
    assert _core.frozen_pair(d.x[:2], d.ix[:1], d.iu[:1]) is None  # 1 row < n + m unknowns


def _learn_in_a_worker(epsilon):
    return sprl.learn_regulators(sprl.paper_example(epsilon=epsilon))


def test_results_and_their_errors_pickle():
    import pickle
    from concurrent.futures import ProcessPoolExecutor

    p = sprl.paper_example(epsilon=0.1)
    res = sprl.learn_regulators(p)
    back = pickle.loads(pickle.dumps(res))
    np.testing.assert_array_equal(back.Ka, res.Ka)
    np.testing.assert_array_equal(back.Kb, res.Kb)
    est = res.initial.error_estimate
    assert back.initial.error_estimate == est and back.initial.error_estimate.advice == est.advice
    assert back.terminal.alternatives == res.terminal.alternatives
    # The restored result deploys the same controller, to the bit.
    c, c_back = res.controller(), back.controller()
    assert c(0.3, np.array([0.4])).tobytes() == c_back(0.3, np.array([0.4])).tobytes()
    # A partial result keeps its failed side's typed error, with the error's numbers.
    half = sprl.learn_regulators(
        sprl.Problem.create("[[-1 + 3*tau**6]]", [[1.0]], [[1.0]], [[1.0]], horizon=20.0, x0=[1.0], xT=[0.5]),
        sprl.LearningOptions(max_error=1e-6, max_growth=0),
    )
    half_back = pickle.loads(pickle.dumps(half))
    err = half_back.terminal_error
    assert isinstance(err, sprl.AccuracyError) and str(err) == str(half.terminal_error)
    assert err.estimate == half.terminal_error.estimate and err.max_error == 1e-6
    # What a process pool returns.
    with ProcessPoolExecutor(max_workers=1) as pool:
        remote = pool.submit(_learn_in_a_worker, 0.1).result()
    np.testing.assert_array_equal(remote.Ka, res.Ka)
    with pytest.raises(sprl.InvalidArgumentError, match="limited_by"):
        type(est)(*([0.0] * 10), "luck")


def test_options_as_a_dict_are_checked_like_the_dataclass():
    p = sprl.paper_example(epsilon=0.1)
    assert sprl.learn_regulators(p, options={"window": 2.0}).Ka == pytest.approx(
        sprl.learn_regulators(p, options=sprl.LearningOptions(window=2.0)).Ka, abs=0
    )
    with pytest.raises(sprl.InvalidArgumentError, match="unknown keys \\['windw'\\]"):
        sprl.learn_regulators(p, options={"windw": 2.0})
    with pytest.raises(sprl.InvalidArgumentError, match="interval must be a number"):
        sprl.explore(p, {"interval": "0.01"}, t1=1.0)
    with pytest.raises(sprl.InvalidArgumentError, match="LearningOptions"):
        sprl.learn_regulators(p, options=3)
    assert sprl.learn_regulators(p, options=None).Ka.tobytes() == sprl.learn_regulators(p).Ka.tobytes()


@pytest.fixture(scope="module")
def record():
    p = sprl.paper_example(epsilon=0.1)
    ep = sprl.explore(p, sprl.LearningOptions(), t1=10.0)
    return ep.t, ep.x, ep.u


@pytest.mark.parametrize("horizon", [float("nan"), float("inf"), -1.0, 5.0, True])
def test_a_reversed_record_needs_a_horizon_at_or_after_its_end(record, horizon):
    # NaN hung the window search (ignoring Ctrl-C); -1 and 5 returned a wrong gain (K = -2.380 for -2.762).
    t, x, u = record
    with pytest.raises(sprl.InvalidArgumentError, match="horizon"):
        sprl.learn_from_recorded(t, x, u, Q=[[1.0]], R=[[1.0]], reverse=True, horizon=horizon)


def test_rows_reversed_within_a_span_are_the_first_rows_of_all_reversed(record):
    # The terminal side reverses only what its windows read (issue 26: a record held once, not twice).
    t, x, u = record
    ep = sprl.rows_from_samples(t, x, u)
    T = float(ep.t[-1])
    full, tail = ep.reversed(T), ep.reversed(T, within=2.0)
    k = tail.rows
    assert 0 < k < full.rows and tail.time_reversed and float(tail.t[-1]) <= 2.0 + 1e-9 < float(full.t[k + 1])
    for name in ("t", "x", "u", "dxx", "ixx", "ixu", "jxx", "j2xu"):
        got, want = getattr(tail, name), getattr(full, name)
        assert got.tobytes() == want[: len(got)].tobytes(), name
    with pytest.raises(sprl.InvalidArgumentError, match="within"):
        ep.reversed(T, within=-1.0)
    # A learner limited to windows of 2 learns the same bits from either.
    o = sprl.LearningOptions(max_window=2.0)
    a, b = (sprl.learn_regulator(e, Q=[[1.0]], R=[[1.0]], options=o) for e in (full, tail))
    assert a.K.tobytes() == b.K.tobytes() and a.error_estimate == b.error_estimate


def test_timestamps_in_float32_and_unix_time_are_uniform_to_their_rounding(record):
    t, x, u = record
    want = sprl.learn_regulators_from_recorded(t, x, u, Q=[[1.0]], R=[[1.0]])
    # Unix time: float64 rounding at 1.7e9 is 2e-7 s, 5e-5 of the 4 ms step; the same rows.
    epoch = sprl.learn_regulators_from_recorded(1.7e9 + t, x, u, Q=[[1.0]], R=[[1.0]])
    np.testing.assert_allclose(epoch.Ka, want.Ka, rtol=1e-9)
    single = sprl.learn_regulators_from_recorded(t.astype(np.float32), x, u, Q=[[1.0]], R=[[1.0]])
    np.testing.assert_allclose(single.Ka, want.Ka, rtol=1e-6)
    # Precision coarser than the step is refused, saying so; a real gap says how far off and the tolerance.
    with pytest.raises(sprl.InvalidArgumentError, match="cannot tell the samples apart"):
        sprl.learn_regulators_from_recorded((1.7e9 + t).astype(np.float32), x, u, Q=[[1.0]], R=[[1.0]])
    with pytest.raises(sprl.InvalidArgumentError, match="rounding .* above 1 % of the sample step"):
        sprl.learn_regulators_from_recorded((1e5 + t).astype(np.float32), x, u, Q=[[1.0]], R=[[1.0]])
    gap = t.copy()
    gap[5:] += 1e-4
    with pytest.raises(sprl.InvalidArgumentError, match="differs from h .* above the tolerance"):
        sprl.rows_from_samples(gap, x, u)
    with pytest.raises(sprl.InvalidArgumentError, match="interval must be finite"):
        sprl.rows_from_samples(t, x, u, interval=float("nan"))


def test_true_is_not_a_horizon_or_epsilon():
    with pytest.raises(sprl.InvalidArgumentError, match="epsilon must be a number"):
        sprl.paper_example(epsilon=True)
    with pytest.raises(sprl.InvalidArgumentError, match="horizon must be a number"):
        sprl.Plant.from_matrices([[-1.0]], [[1.0]], horizon=True)
    plant = sprl.Plant.from_matrices([[-1.0]], [[1.0]], horizon=10.0)
    with pytest.raises(sprl.InvalidArgumentError, match="horizon must be a number"):
        sprl.learn_regulators(plant, Q=1.0, R=1.0, horizon=True, x0=[1.0], xT=[0.0])


def test_a_table_with_a_nan_tau_is_a_typed_error():
    with pytest.raises(sprl.NonFiniteError, match="tau values must be finite"):
        sprl.as_coefficient({"tau": [0.0, float("nan"), 1.0], "values": [[[-1.0]], [[-1.1]], [[-1.2]]]}, name="A")


def test_the_weights_are_keywords_everywhere_and_positional_ones_warn():
    p = sprl.paper_example(epsilon=0.1)
    ep = sprl.explore(p, sprl.LearningOptions(), t1=5.0)
    want = sprl.learn_regulator(ep, Q=[[1.0]], R=[[1.0]]).K
    with pytest.warns(FutureWarning, match="pass Q= and R= by keyword"):
        assert sprl.learn_regulator(ep, [[1.0]], [[1.0]]).K.tobytes() == want.tobytes()
    with pytest.warns(FutureWarning, match="learn_from_recorded"):
        sprl.learn_from_recorded(ep.t, ep.x, ep.u, [[1.0]], [[1.0]])
    with pytest.raises(sprl.InvalidArgumentError, match="needs the weights"):
        sprl.learn_regulator(ep)
    with pytest.raises(sprl.InvalidArgumentError, match="extra positional"):
        sprl.learn_regulator(ep, [[1.0]], R=[[1.0]])


P = sprl.paper_example(epsilon=0.1)

# Inputs an adversarial pass found raising raw scipy, numpy or Python errors (or recursing): each now a typed
# error naming the argument.
BAD_CALLS = {
    "expression nested 990 deep": (
        lambda: sprl.Problem.create(
            "-(" + "+".join(["tau"] * 990) + ")", 1.0, 1.0, 1.0, horizon=10, x0=[0.5], xT=[0.9]
        ),
        sprl.ExpressionError,
        "nested more than",
    ),
    "interval 1e300": (
        lambda: sprl.rows_from_samples(np.arange(101) * 1e-2, np.ones((101, 1)), np.ones(101), interval=1e300),
        sprl.InvalidArgumentError,
        "interval",
    ),
    "a table whose spline overflows": (
        lambda: sprl.Problem.create(
            {"tau": [0.0, 1.0], "values": [[[-1e308]], [[1e308]]]}, 1.0, 1.0, 1.0, horizon=10, x0=[0.5], xT=[0.9]
        ),
        sprl.NonFiniteError,
        "overflows",
    ),
    "atol < 0": (lambda: sprl.solve_exact(P, method="solve_ivp", atol=-1.0), sprl.InvalidArgumentError, "atol"),
    "rtol a string": (lambda: sprl.solve_exact(P, method="solve_ivp", rtol="a"), sprl.InvalidArgumentError, "rtol"),
    "rtol NaN": (lambda: sprl.solve_exact(P, method="solve_ivp", rtol=float("nan")), sprl.InvalidArgumentError, "rtol"),
    "gains of one": (lambda: sprl.solve_exact(P, gains=(1,)), sprl.InvalidArgumentError, "gains"),
    "replan_every 2**70": (lambda: sprl.Replanned(replan_every=2**70), sprl.InvalidArgumentError, "replan_every"),
    "compare swapped": (
        lambda: sprl.compare(sprl.solve_exact(P), sprl.simulate_composite(P, sprl.CompositeGains.from_problem(P))),
        sprl.InvalidArgumentError,
        "ClosedLoop and an ExactSolution",
    ),
    "compare of two problems": (
        lambda: sprl.compare(
            sprl.simulate_composite(P, sprl.CompositeGains.from_problem(P)),
            sprl.solve_exact(sprl.paper_example(epsilon=0.2)),
        ),
        sprl.InvalidArgumentError,
        "not of the same problem",
    ),
    "max_frequency below the default min_frequency": (
        lambda: sprl.LearningOptions(max_frequency=1e-9),
        sprl.InvalidArgumentError,
        "raise max_frequency or lower min_frequency",
    ),
    "from_regulators of arrays": (
        lambda: sprl.CompositeGains.from_regulators(np.eye(1), np.eye(1)),
        sprl.InvalidArgumentError,
        "sprl.Regulator",
    ),
}


@pytest.mark.parametrize("case", BAD_CALLS)
def test_bad_inputs_found_adversarially_are_typed_errors(case):
    call, error, words = BAD_CALLS[case]
    with pytest.raises(error, match=words):
        call()
