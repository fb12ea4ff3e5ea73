"""Fuzz-style suite: >= 10,000 generated bad inputs through the public API,
the Rust bindings and the CLI. Each must end in a typed sprl error whose
message says what to change: never a PanicException, a crash, a hang or a
silent NaN. Counts per category are printed in pytest's terminal summary."""

from __future__ import annotations

import collections
import contextlib
import signal

import numpy as np

import sprl
from sprl import _core

COUNTS: collections.Counter = collections.Counter()
RNG = np.random.default_rng(20261212)

# Words every message should carry so that it says what to change.
HINT_WORDS = (
    "expected",
    "must",
    "use",
    "pass",
    "allowed",
    "need",
    "give",
    "check",
    "change",
    "raise",
    "increase",
    "remove",
    "only",
    "lengthen",
    "make",
)


@contextlib.contextmanager
def time_limit(seconds: float):
    def handler(signum, frame):
        raise TimeoutError("input hung")

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def expect_sprl_error(category: str, fn, *args, expected=sprl.SprlError, **kw):
    with time_limit(10.0):
        try:
            result = fn(*args, **kw)
        except expected as exc:
            msg = str(exc)
            assert msg and any(w in msg.lower() for w in HINT_WORDS), (category, msg)
            assert type(exc).__name__ != "PanicException"
            COUNTS[category] += 1
            return exc
        except BaseException as exc:  # noqa: BLE001 -- anything else is a failure
            raise AssertionError(f"{category}: {type(exc).__name__}: {exc} for args {args!r} {kw!r}") from exc
    raise AssertionError(f"{category}: no error; got {result!r} for args {args!r} {kw!r}")


def collect_args(**kw):
    args = dict(
        a=("constant", np.array([[-1.0]])),
        b=("constant", np.array([[1.0]])),
        horizon=10.0,
        x0=np.array([0.5]),
        t0=0.0,
        t1=0.2,
        interval=0.01,
        substeps=2,
        k0=np.zeros((1, 1)),
        frequencies=np.array([[3.0, 7.0]]),
        phases=np.zeros((1, 2)),
        amplitude=np.array([0.1]),
    )
    args.update(kw)
    return args


def collect(**args):
    """The core's collection through the stateful boundary; bad specs, shapes and values must raise typed errors."""
    a, b = (_core.Coefficient.from_spec(args.pop(k)) for k in ("a", "b"))
    n, m = a.shape[0], b.shape[1]
    lq = _core.LqProblem(
        a,
        b,
        _core.Coefficient.constant(np.eye(n)),
        _core.Coefficient.constant(np.eye(m)),
        args.pop("horizon"),
        np.zeros(n),
        np.zeros(n),
    )
    return lq.plant.collect(args.pop("x0"), args.pop("t0"), args.pop("t1"), **args)


GOOD = collect(**collect_args(t1=1.0))


def random_bad_shape(shape):
    """A shape that differs from ``shape`` (possibly in dimension)."""
    while True:
        nd = RNG.integers(0, 4)
        s = tuple(int(v) for v in RNG.integers(0, 4, nd))
        if s != tuple(shape):
            return s


def test_bindings_wrong_shapes():
    fields = {"x0": (1,), "k0": (1, 1), "frequencies": (1, 2), "phases": (1, 2), "amplitude": (1,)}
    for _ in range(1500):
        name = list(fields)[RNG.integers(len(fields))]
        shape = random_bad_shape(fields[name])
        if name in ("frequencies", "phases") and len(shape) == 2 and shape[0] == 1:
            # (1, s) is a valid sine count only if both match; make them differ.
            kw = {
                name: np.ones(shape),
                ("phases" if name == "frequencies" else "frequencies"): np.ones((1, shape[1] + 1)),
            }
        else:
            kw = {name: np.ones(shape)}
        expect_sprl_error("bindings: wrong shapes", collect, **collect_args(**kw), expected=sprl.ShapeError)


def test_bindings_wrong_dtypes_and_layouts():
    bad_values = [
        np.array([["a"]]),
        np.array([[1 + 2j]]),
        np.array([[None]], dtype=object),
        "text",
        {"a": 1},
        [[1.0], [2.0, 3.0]],
    ]
    names = ["x0", "k0", "frequencies", "phases", "amplitude"]
    for i in range(600):
        kw = {names[i % len(names)]: bad_values[(i // len(names)) % len(bad_values)]}
        expect_sprl_error("bindings: wrong dtypes", collect, **collect_args(**kw), expected=sprl.ShapeError)
    for i in range(400):
        # Non-contiguous views of the wrong size: a strided slice must be read as its logical shape.
        big = np.ones((4, 6))
        view = big[:: 1 + i % 3, :: 2 + i % 2]
        expect_sprl_error(
            "bindings: non-contiguous wrong-size arrays", collect, **collect_args(k0=view), expected=sprl.ShapeError
        )


def test_bindings_empty_arrays():
    for i in range(500):
        name = ["x0", "k0", "amplitude", "frequencies"][i % 4]
        shape = [(0,), (0, 1), (0,), (0, 2)][i % 4]
        expect_sprl_error(
            "bindings: empty arrays",
            collect,
            **collect_args(**{name: np.ones(shape)}),
            expected=sprl.InvalidProblemError,
        )


def test_bindings_nan_inf():
    values = [np.nan, np.inf, -np.inf]
    for i in range(1200):
        v = values[i % 3]
        which = i % 6
        if which == 0:
            kw = {"x0": np.array([v])}
        elif which == 1:
            kw = {"k0": np.array([[v]])}
        elif which == 2:
            kw = {"frequencies": np.array([[1.0, v]])}
        elif which == 3:
            kw = {"amplitude": np.array([v])}
        elif which == 4:
            kw = {"a": ("constant", np.array([[v]]))}
        else:
            kw = {"b": ("polynomial", np.array([[[1.0]], [[v]]]))}
        expect_sprl_error("bindings: NaN and inf", collect, **collect_args(**kw), expected=sprl.NonFiniteError)


def test_bindings_bad_grids():
    for i in range(1000):
        which = i % 5
        if which == 0:
            kw = {"substeps": -int(RNG.integers(0, 100))}
        elif which == 1:
            kw = {"interval": -float(RNG.uniform(0, 1)) * (i % 2)}
        elif which == 2:
            kw = {"interval": float("nan")}
        elif which == 3:
            kw = {"t1": -float(RNG.uniform(0, 5))}
        else:
            kw = {"horizon": -float(RNG.uniform(0, 5)) * (i % 2)}
        expect_sprl_error(
            "bindings: substeps <= 0, interval <= 0, bad spans",
            collect,
            **collect_args(**kw),
            expected=sprl.InvalidArgumentError,
        )


def pi(dxx=None, ixx=None, ixu=None, q=None, r=None, k0=None, **kw):
    opts = dict(tol=1e-10, max_iter=50, rank_rtol=1e-6)
    opts.update(kw)
    return _core.policy_iteration(
        GOOD.dxx if dxx is None else dxx,
        GOOD.ixx if ixx is None else ixx,
        GOOD.ixu if ixu is None else ixu,
        np.eye(1) if q is None else q,
        np.eye(1) if r is None else r,
        np.zeros((1, 1)) if k0 is None else k0,
        **opts,
    )


def test_weights_singular_indefinite_nonsymmetric():
    for i in range(800):
        r = np.array([[-float(RNG.uniform(0, 10)) * (i % 2)]])
        expect_sprl_error("R singular or indefinite", pi, r=r, expected=sprl.NotPositiveDefiniteError)
    # Two inputs: indefinite or non-symmetric R, and Q not symmetric.
    rows2 = collect(
        **collect_args(
            b=("constant", np.array([[1.0, 0.5]])),
            k0=np.zeros((2, 1)),
            frequencies=RNG.uniform(-50, 50, (2, 20)),
            phases=np.zeros((2, 20)),
            amplitude=np.array([0.3, 0.3]),
            t1=1.0,
        )
    )
    for i in range(400):
        a = float(RNG.uniform(0.1, 2))
        r = np.array([[1.0, a + 1.0], [a + 1.0, 1.0]]) if i % 2 else np.array([[1.0, a], [0.0, 1.0]])
        expect_sprl_error(
            "R singular or indefinite",
            _core.policy_iteration,
            rows2.dxx,
            rows2.ixx,
            rows2.ixu,
            np.eye(1),
            r,
            np.zeros((2, 1)),
            tol=1e-10,
            max_iter=50,
            rank_rtol=1e-6,
            expected=sprl.NotPositiveDefiniteError,
        )
    for _ in range(500):
        n = 2
        q = np.eye(n) + np.triu(RNG.uniform(0.1, 1, (n, n)), 1)
        expect_sprl_error(
            "Q not symmetric",
            sprl.Problem.create,
            np.diag([-1.0, -2.0]),
            np.ones((2, 1)),
            q,
            [[1.0]],
            horizon=5.0,
            x0=[1, 0],
            xT=[0, 0],
            expected=sprl.InvalidProblemError,
        )


def test_rank_deficient_exploration_and_nonstabilizing_k0():
    for _i in range(400):
        rows = int(RNG.integers(0, 2))
        expect_sprl_error(
            "rank-deficient exploration",
            pi,
            dxx=GOOD.dxx[:rows],
            ixx=GOOD.ixx[:rows],
            ixu=GOOD.ixu[:rows],
            expected=(sprl.ExcitationError, sprl.InvalidArgumentError),
        )
    zero = collect(**collect_args(amplitude=np.array([0.0]), k0=np.array([[0.5]]), t1=1.0))
    for _i in range(100):
        expect_sprl_error(
            "rank-deficient exploration", pi, dxx=zero.dxx, ixx=zero.ixx, ixu=zero.ixu, expected=sprl.ExcitationError
        )
    unstable = collect(
        **collect_args(
            a=("constant", np.array([[1.0]])),
            k0=np.array([[3.0]]),
            t1=1.0,
            amplitude=np.array([0.5]),
            frequencies=RNG.uniform(-50, 50, (1, 30)),
            phases=np.zeros((1, 30)),
        )
    )
    for _i in range(300):
        k0 = np.array([[float(RNG.uniform(-5, 0.9))]])  # a - b k0 > 0: not stabilizing
        expect_sprl_error(
            "non-stabilizing K0",
            pi,
            dxx=unstable.dxx,
            ixx=unstable.ixx,
            ixu=unstable.ixu,
            k0=k0,
            expected=sprl.DivergenceError,
        )


def test_problem_level_bad_inputs():
    for i in range(300):
        h = [0.0, -1.0, float("nan"), float("inf"), "ten"][i % 5]
        expect_sprl_error(
            "zero or bad horizon",
            sprl.Problem.create,
            [[-1.0]],
            [[1.0]],
            [[1.0]],
            [[1.0]],
            horizon=h,
            x0=[0.0],
            xT=[1.0],
            expected=sprl.InvalidProblemError,
        )
    for _ in range(200):
        T = float(RNG.uniform(0.5, 3.0))
        p = sprl.paper_example(horizon=T)
        expect_sprl_error(
            "window longer than the horizon",
            sprl.learn_regulators,
            p,
            sprl.LearningOptions(window=T * float(RNG.uniform(1.01, 3))),
            expected=sprl.InvalidArgumentError,
        )
    for _ in range(300):
        # Hamiltonian eigenvalues on the imaginary axis: a purely oscillatory, unweighted plant.
        w = float(RNG.uniform(0.1, 3))
        A = [[0.0, w], [-w, 0.0]]
        expect_sprl_error(
            "Hamiltonian eigenvalues on the imaginary axis",
            sprl.Problem.create,
            A,
            [[0.0], [1.0]],
            np.zeros((2, 2)),
            [[1.0]],
            horizon=5,
            x0=[1, 0],
            xT=[0, 0],
            expected=sprl.AssumptionError,
        )
    for i in range(300):
        which = i % 3
        if which == 0:
            kw = dict(substeps=-int(RNG.integers(0, 5)))
        elif which == 1:
            kw = dict(interval=-float(RNG.uniform(0, 1)) * (i % 2))
        else:
            kw = dict(max_iter=int(RNG.integers(-3, 2)))
        expect_sprl_error(
            "bad learning options",
            lambda kw=kw: sprl.learn_regulators(sprl.paper_example(epsilon=0.1), sprl.LearningOptions(**kw)),
            expected=sprl.InvalidArgumentError,
        )
    for _ in range(300):
        shape = random_bad_shape((1,))
        expect_sprl_error(
            "problem shapes",
            sprl.Problem.create,
            [[-1.0]],
            [[1.0]],
            [[1.0]],
            [[1.0]],
            horizon=5,
            x0=np.ones(shape) if np.prod(shape) != 1 else np.ones(2),
            xT=[0.0],
            expected=sprl.ShapeError,
        )
    for _ in range(200):
        ns = int(RNG.integers(2, 4))
        expect_sprl_error(
            "recorded data shapes",
            sprl.learn_from_recorded,
            np.arange(10) * 0.01,
            np.ones((ns, 10)),
            np.ones(10),
            Q=[[1.0]],
            R=[[1.0]],
            expected=sprl.InvalidProblemError,
        )


EVIL = [
    "__import__('os').system('echo hi')",
    "().__class__.__bases__[0].__subclasses__()",
    "tau.__class__",
    "open('/etc/passwd').read()",
    "exec('1')",
    "eval('1')",
    "globals()",
    "[x for x in ()]",
    "lambda: 0",
    "tau if tau else 1",
    "9 ** 9 ** 9",
    "2 ** 1e6",
    "10 ** 400",
    "a.b",
    "tau[0]",
    "{1: 2}",
    "{1, 2}",
    "'str'",
    "b'bytes'",
    "True",
    "None",
    "1 @ 2",
    "1 // 2",
    "1 % 2",
    "1 < 2",
    "not tau",
    "~1",
    "f(tau)",
    "sin(tau, 1)",
    "sin(x=tau)",
    "__builtins__",
    "_",
    "tau; 1",
    "import os",
    "(yield)",
    "await tau",
    "*tau",
    "[[",
    "",
]


def test_expression_attacks():
    atoms = ["tau", "pi", "1", "2.5", "sin(tau)", "exp(tau)"]
    for i in range(2000):
        evil = EVIL[i % len(EVIL)]
        if i >= len(EVIL):
            a, b = atoms[RNG.integers(len(atoms))], atoms[RNG.integers(len(atoms))]
            evil = [f"[[{a} + {evil}]]", f"{a} * ({evil})", f"[[{evil}, {b}]]"][i % 3] if evil else f"[[{a} + ]]"
        expect_sprl_error(
            "expressions: attribute access, imports, dunders, huge exponents",
            sprl.compile_expression,
            evil,
            expected=sprl.ExpressionError,
        )


def test_cli_bad_inputs(tmp_path, capsys):
    from sprl.cli import main

    good = (
        'epsilon = 0.1\nx0 = [0.5]\nxT = [0.9]\n[coefficients]\nA = "[[-(1 + 0.2*tau)]]"\nB = [[1.0]]\n'
        "Q = [[1.0]]\nR = [[1.0]]\n"
    )
    mutations = [
        ("epsilon = 0.1", "epsilon = 0"),
        ("epsilon = 0.1", "horizon = -1"),
        ("x0 = [0.5]", "x0 = []"),
        ("R = [[1.0]]", "R = [[-1.0]]"),
        ("Q = [[1.0]]", "Q = [[nan]]"),
        ("[[-(1 + 0.2*tau)]]", "[[tau.real]]"),
        ("B = [[1.0]]", "B = [[1.0, 2.0], [3.0]]"),
        ("xT = [0.9]", 'xT = "x"'),
        ("[coefficients]", "[coef]"),
    ]
    for i in range(100):
        old, new = mutations[i % len(mutations)]
        f = tmp_path / f"bad{i}.toml"
        f.write_text(good.replace(old, new) + ("\n[learning]\nsubsteps = 0\n" if i % 11 == 10 else ""))
        with time_limit(20):
            rc = main(["solve", str(f), "--quiet", "--no-learning"] if i % 11 != 10 else ["solve", str(f), "--quiet"])
        err = capsys.readouterr().err
        assert rc == 2 and err.startswith("sprl: error:") and "Traceback" not in err, (i, err)
        COUNTS["CLI: bad problem files"] += 1


def test_total_count_is_at_least_ten_thousand():
    # Self-contained: runs every generator of this module (whatever ran before), then counts.
    COUNTS.clear()
    for name, fn in list(globals().items()):
        if name.startswith("test_") and name != "test_total_count_is_at_least_ten_thousand" and callable(fn):
            if "tmp_path" in fn.__code__.co_varnames[: fn.__code__.co_argcount]:
                continue  # the CLI cases need pytest fixtures; the rest already exceed 10 000
            fn()
    assert sum(COUNTS.values()) >= 10_000, COUNTS
