"""Every public class pickles and comes back working: a table over ``sprl.__all__`` (a new public class
without an entry fails the test), episodes that learn the same gains, controllers that continue a run."""

import inspect
import pickle
from pathlib import Path

import numpy as np
import pytest

import sprl

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def made():
    p = sprl.paper_example(epsilon=0.1)
    ra, rb = sprl.initial_regulator(p), sprl.terminal_regulator(p)
    gains = sprl.CompositeGains.from_regulators(ra, rb)
    res = sprl.learn_regulators(p)
    run = sprl.simulate_composite(p, gains)
    ex = sprl.solve_exact(p, points=11)
    mass = {
        "horizon": 10.0,
        "x0": [0.5],
        "xT": [0.9],
        "coefficients": {"A": "[[-(1 + 0.2*tau)]]", "B": [[1.0]], "Q": [[1.0]], "R": [[1.0]]},
    }
    study = sprl.Study(mass, {"epsilon": (0.2,)})
    return {
        "Problem": p,
        "ProblemFile": sprl.load_problem(ROOT / "examples" / "paper.toml"),
        "Coefficient": p.A,
        "ExactSolution": ex,
        "BVPReference": sprl.solve_bvp_reference(p),
        "Regulator": ra,
        "CompositeGains": gains,
        "EndCoefficients": sprl.EndCoefficients.of(p, "terminal"),
        "LayerCorrection": sprl.layer_correction(sprl.EndCoefficients.of(p, "initial"), "initial"),
        "Controller": gains.controller(horizon=p.horizon, x0=p.x0, xT=p.xT),
        "ClosedLoop": run,
        "Plant": sprl.Plant.from_problem(p),
        "Metrics": sprl.compare(run, ex),
        "Form": sprl.Feedback(),
        "Additive": sprl.Additive(),
        "Feedback": sprl.Feedback(),
        "Switching": sprl.Switching(),
        "Replanned": sprl.Replanned(replan_every=3),
        "LearningOptions": sprl.LearningOptions(window=2.0, drift=False),
        "Episode": sprl.explore(p, sprl.LearningOptions(), t1=1.0),
        "ErrorEstimate": res.initial.error_estimate,
        "WindowTrial": res.initial.trials[0],
        "LearnedRegulator": res.initial,
        "PairRates": res.initial.rates,
        "LearningResult": res,
        "Run": sprl.run_problem(p, learning=False),
        "Study": study,
        "SweepResult": sprl.sweep(study, inline=True),
    }


PUBLIC_CLASSES = [n for n in sprl.__all__ if inspect.isclass(getattr(sprl, n))]


@pytest.mark.parametrize("name", PUBLIC_CLASSES)
def test_every_public_class_pickles(name, made):
    cls = getattr(sprl, name)
    if issubclass(cls, Exception):
        obj = cls("what went wrong and what to change")
        obj.rank = 3  # the typed errors' numbers are attributes
        back = pickle.loads(pickle.dumps(obj))
        assert type(back) is cls and str(back) == str(obj) and back.rank == 3
        return
    assert name in made, f"{name} is public: add an instance to this test's table"
    obj = made[name]
    back = pickle.loads(pickle.dumps(obj))
    assert type(back) is type(obj)
    same(back, obj, name)


def same(a, b, where, depth=0):
    """a and b hold the same values all the way down: arrays bit for bit, objects by what they reduce to
    (the state pickle saves and the arguments it rebuilds from)."""
    assert type(a) is type(b), where
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), where
    elif isinstance(a, float):
        assert a == b or (np.isnan(a) and np.isnan(b)), where
    elif isinstance(a, (str, bytes, int, bool, type(None))) or inspect.isroutine(a) or inspect.isclass(a):
        assert a == b or a is b, where
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            same(x, y, f"{where}[{i}]", depth + 1)
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            same(a[k], b[k], f"{where}.{k}", depth + 1)
    elif depth < 12:
        ra, rb = a.__reduce_ex__(4), b.__reduce_ex__(4)
        same(list(ra[1:3]), list(rb[1:3]), f"{where}<{type(a).__name__}>", depth + 1)


def test_a_pickled_episode_learns_the_same_gains(made):
    p = made["Problem"]
    opts = sprl.LearningOptions(window=2.0)
    ep = sprl.explore(p, opts, t1=2.0)
    back = pickle.loads(pickle.dumps(ep))
    for name in ("t", "x", "dxx", "ixx", "ixu"):
        np.testing.assert_array_equal(getattr(back.core, name), getattr(ep.core, name))
    A, B, Q, R = p.at(0.0)
    one = sprl.learn_regulator(ep, Q=Q, R=R, options=opts)
    two = sprl.learn_regulator(back, Q=Q, R=R, options=opts)
    assert one.K.tobytes() == two.K.tobytes() and one.error_estimate == two.error_estimate


def test_damaged_episode_bytes_are_a_typed_error(made):
    data = pickle.dumps(made["Episode"].core)
    cut = data.replace(b"SPRLROWS", b"SPRLROWX")
    with pytest.raises(sprl.InvalidArgumentError, match="rows bytes"):
        pickle.loads(cut)


@pytest.mark.parametrize("form", ["replanned", "switching", "feedback"])
def test_a_controller_pickled_mid_run_continues_it(made, form):
    p, gains = made["Problem"], made["CompositeGains"]
    ctrl = gains.controller(horizon=p.horizon, x0=p.x0, xT=p.xT, form=form)
    rng = np.random.default_rng(0)
    times = np.linspace(0.0, p.horizon, 401)
    states = 0.5 + 0.1 * rng.standard_normal((times.size, 1))
    for t, x in zip(times[:200], states[:200]):
        ctrl(t, x)
    back = pickle.loads(pickle.dumps(ctrl))
    np.testing.assert_array_equal(back.b, ctrl.b)
    for t, x in zip(times[200:], states[200:]):
        assert back(t, x).tobytes() == ctrl(t, x).tobytes()


def test_errors_pickle_under_tblib_too():
    # Dask installs tblib's exception pickling, which rebuilt errors by __new__: for OutOfMemoryError (a
    # MemoryError) that raised "MemoryError.__new__(OutOfMemoryError) is not safe".
    pickling_support = pytest.importorskip("tblib.pickling_support")
    pickling_support.install()
    for name in PUBLIC_CLASSES:
        cls = getattr(sprl, name)
        if issubclass(cls, Exception):
            exc = cls("message")
            exc.rank = 2
            back = pickle.loads(pickle.dumps(exc))
            assert type(back) is cls and str(back) == "message" and back.rank == 2
