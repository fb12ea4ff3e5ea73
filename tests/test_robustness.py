"""Hypothesis over the surfaces a user feeds by hand (issue 26): recorded samples, callback plants, the
deployable controller's inputs and study files. Each case ends in a correct result or a typed :class:`sprl.SprlError`, never
another exception (a numpy or Python error is a traceback the user cannot act on). Derandomized, so the suite
is reproducible; the case counts are in docs/reliability.md."""

import functools
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import sprl
from sprl.problem_file import tomllib  # tomli on 3.10
from sprl.sweep.study import parse_study

SETTINGS = settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))

DTYPES = [np.float64, np.float32, np.int64, np.bool_, np.complex128, object]
SPECIALS = [np.nan, np.inf, -np.inf, 1e308, -0.0, 5e-324]


def typed_or_result(call):
    """The call's result, or None when it raised a typed SprlError; anything else fails the test."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a silent cast (complex to real) is a wrong number, not a warning
        try:
            return call()
        except sprl.SprlError:
            return None


def record_plant(n, m, seed):
    """The recorded plant (A, B), and the random stream its probe is drawn from next."""
    rng = np.random.default_rng(seed)
    return -np.eye(n) + 0.3 * np.eye(n, k=1), rng.normal(size=(n, m)), rng


@functools.lru_cache(maxsize=64)
def record(k, n, m, h, seed):
    """A clean record of dx/dt = A x + B u(t) under a smooth multisine u (what rows from samples assume),
    integrated by scipy at rtol 1e-10 and sampled every h."""
    A, B, rng = record_plant(n, m, seed)
    freqs, phases = rng.uniform(0.2, 0.2 / h, (m, 5)), rng.uniform(0, 6, (m, 5))
    probe = lambda s: np.sin(np.multiply.outer(s, freqs) + phases).sum(-1)
    t = np.arange(k) * h
    if k < 2:
        return t, np.zeros((k, n)), probe(t).reshape(k, m)
    run = solve_ivp(lambda s, x: A @ x + B @ probe(s), (0, t[-1]), np.ones(n), t_eval=t, rtol=1e-10, atol=1e-12)
    return t, run.y.T, probe(t)


@functools.lru_cache(maxsize=64)
def record_gain(n, m, seed):
    """The ARE gain of :func:`record`'s plant with Q = I, R = I (scipy)."""
    A, B, _ = record_plant(n, m, seed)
    P = scipy.linalg.solve_continuous_are(A, B, np.eye(n), np.eye(m))
    return B.T @ P


@st.composite
def records(draw):
    """t, x, u of a record, mostly well formed, with one defect drawn from the issue's list."""
    k = draw(st.sampled_from([2001, 401, 40, 7, 4, 3, 2, 1, 0]))
    n, m = draw(st.integers(1, 3)), draw(st.integers(1, 2))
    h = draw(st.sampled_from([0.01, 1e-3, 0.5]))
    seed = draw(st.integers(0, 3))
    t, x, u = record(k, n, m, h, seed)
    t = t + draw(st.sampled_from([0.0, 1.7e9, -3.0]))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    x = x + draw(st.sampled_from([0.0, 1e-6, 1e-3])) * rng.normal(size=x.shape)
    defect = draw(
        st.sampled_from(
            [
                "none",
                "none",
                "none",
                "dtype",
                "special",
                "duplicate",
                "reversed",
                "jitter",
                "transposed",
                "flat",
                "short",
                "scalar",
            ]
        )
    )
    if defect == "dtype":
        dt = draw(st.sampled_from(DTYPES))
        which = draw(st.sampled_from(["t", "x", "u"]))
        arr = {"t": t, "x": x, "u": u}[which]
        arr = arr.astype(dt) if dt is not object else arr.astype(object)
        t, x, u = (arr if w == which else v for w, v in (("t", t), ("x", x), ("u", u)))
    elif defect == "special" and k:
        which = draw(st.sampled_from(["t", "x", "u"]))
        arr = {"t": t, "x": x, "u": u}[which].copy()
        arr.flat[draw(st.integers(0, arr.size - 1))] = draw(st.sampled_from(SPECIALS))
        t, x, u = (arr if w == which else v for w, v in (("t", t), ("x", x), ("u", u)))
    elif defect == "duplicate" and k > 2:
        t = t.copy()
        t[k // 2] = t[k // 2 - 1]
    elif defect == "reversed":
        t = t[::-1]
    elif defect == "jitter" and k:
        t = t + draw(st.sampled_from([1e-9, 1e-4, 0.3])) * h * rng.normal(size=k)
    elif defect == "transposed":
        x = x.T
    elif defect == "flat":
        x, u = x.ravel(), u.ravel()
    elif defect == "short":
        u = u[: max(k - 1, 0)]
    elif defect == "scalar":
        t = draw(st.sampled_from([1.0, "t", None]))
    interval = draw(st.sampled_from([None, None, 2 * h, 6 * h, 20 * h, 3 * h, 0.0, -h, np.nan, "0.02", True]))
    return t, x, u, interval, (n, m, seed)


@SETTINGS
@given(records())
def test_recorded_samples_give_rows_or_a_typed_error(case):
    t, x, u, interval, _ = case
    ep = typed_or_result(lambda: sprl.rows_from_samples(t, x, u, interval=interval))
    if ep is not None:
        assert ep.rows >= 1 and np.all(np.isfinite(ep.ixx)) and np.all(np.isfinite(ep.dxx))


@SETTINGS
@given(records())
def test_learning_from_a_record_gives_a_gain_or_a_typed_error(case):
    t, x, u, interval, (n, m, seed) = case
    reg = typed_or_result(lambda: sprl.learn_from_recorded(t, x, u, Q=np.eye(n), R=np.eye(m), interval=interval))
    if reg is not None:
        # Delivered: within max_error by its estimate, and the estimate covers the truth.
        K = record_gain(n, m, seed)
        assert reg.K.shape == (m, n) and reg.error_estimate.total <= sprl.LearningOptions().max_error
        assert np.abs(reg.K - K).max() / np.abs(K).max() <= reg.error_estimate.total


def callback(kind):
    """dx/dt = f(t, x, u) of a stable 2-state plant, or one defect of a user's callback."""

    def f(t, x, u):
        xdot = np.array([x[1], -x[0] - 0.5 * x[1] + u[0]])
        if kind == "raises" and t > 0.3:
            raise RuntimeError("the user's model failed")
        if kind == "shape":
            return xdot[:1]
        if kind == "nan" and t > 0.2:
            return xdot * np.nan
        if kind == "complex":
            return xdot + 1j
        if kind == "list":
            return list(xdot)
        if kind == "string":
            return "x"
        if kind == "none":
            return None
        if kind == "blowup":
            return 1e3 * np.abs(x) + 1.0
        if kind == "int":
            return np.zeros(2, dtype=int)
        return xdot

    return f


@pytest.mark.parametrize("kind", ["ok", "raises", "shape", "nan", "complex", "list", "string", "none", "blowup", "int"])
def test_callback_plants_give_data_or_a_typed_error(kind):
    plant = sprl.Plant.from_function(callback(kind), states=2, inputs=1)
    opts = sprl.LearningOptions(window=2.0)
    try:
        ep = typed_or_result(lambda: sprl.explore(plant, opts, t1=2.0, x0=[1.0, 0.0]))
    except RuntimeError as exc:
        # The user's own exception reaches them unchanged (as with any callback API).
        assert kind == "raises" and "the user's model failed" in str(exc)
        return
    if kind in ("shape", "nan", "complex", "string", "none"):
        assert ep is None, kind
    if ep is not None:
        reg = typed_or_result(lambda: sprl.learn_regulator(ep, Q=np.eye(2), R=np.eye(1), options=opts))
        if kind in ("ok", "list"):
            # The plant itself: the ARE gain, within the estimate (measured 6e-15 against 1e-12).
            K = sprl.lqr([[0, 1], [-1, -0.5]], [[0], [1]], np.eye(2), 1.0)[0]
            assert reg is not None and np.abs(reg.K - K).max() <= reg.error_estimate.total * np.abs(K).max()
        elif reg is not None:
            assert np.all(np.isfinite(reg.K))


CONTROLLER = None


def controller():
    global CONTROLLER
    if CONTROLLER is None:
        p = sprl.paper_example(epsilon=0.1)
        gains = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
        CONTROLLER = {
            form: gains.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form=form) for form in ("additive", "feedback")
        }
    return CONTROLLER


@SETTINGS
@given(
    st.sampled_from(["additive", "feedback"]),
    st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(10**30), 10**30),
        st.sampled_from(["1.0", None, True, [1.0], np.float32(2.0), np.array(3.0), np.array([1.0, 2.0]), 1j]),
    ),
    st.one_of(
        st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=3),
        st.sampled_from([0.5, "x", None, [[0.5]], np.array([0.5], dtype=np.float32), np.array([1j]), [True]]),
    ),
)
def test_controller_inputs_give_a_control_or_a_typed_error(form, t, x):
    ctrl = controller()[form]
    u = typed_or_result(lambda: ctrl(t, x))
    if u is not None:
        assert np.shape(u) == (1,) and np.all(np.isfinite(u))


VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**20), 10**20),
    st.booleans(),
    st.text(max_size=5),
    st.none(),
)
AXIS_VALUES = st.one_of(
    st.lists(VALUES, max_size=4),
    VALUES,
    st.fixed_dictionaries(
        {"start": VALUES, "stop": st.one_of(VALUES, st.just(10**12))},
        optional={"step": VALUES, "extra": VALUES},
    ),
    st.dictionaries(st.text(max_size=3), VALUES, max_size=2),
)
AXES = st.sampled_from(["epsilon", "horizon", "seed", "window", "sines", "amplitude", "max_error", "bogus", ""])


@SETTINGS
@given(
    st.dictionaries(AXES, AXIS_VALUES, max_size=3),
    st.dictionaries(
        st.sampled_from(["forms", "plot", "learning", "orders", "other"]),
        st.one_of(VALUES, st.lists(st.one_of(VALUES, st.sampled_from(["feedback", "epsilon", 2])), max_size=3)),
        max_size=3,
    ),
    st.one_of(st.just(0), VALUES),
    st.sampled_from(["inline", "missing.toml", "/dev/null", "../../etc/passwd", 3, None]),
)
def test_study_files_give_a_study_or_a_typed_error(axes, outputs, seed, problem):
    inline = tomllib.loads((Path(__file__).parents[1] / "examples" / "paper.toml").read_text())
    data = {"problem": inline if problem == "inline" else problem, "axes": axes, "outputs": outputs, "seed": seed}
    study = typed_or_result(lambda: parse_study(data, base=Path(__file__).parent))
    if study is not None:
        assert 1 <= study.size <= 10**6
