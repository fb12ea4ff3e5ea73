"""Array layout never changes a result.

Every public entry point that takes arrays is called with the same values laid out four ways: C order,
Fortran order, a non-contiguous view (every other row and column of a larger array) and a view with
negative strides. The results must be bit-identical to the C-ordered call (issue 25: Fortran-ordered
recorded data, e.g. ``solve_ivp(...).y.T``, once gave a gain of -2105 instead of 0.414).
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import sprl


def layouts(a):
    """The same values as C order, Fortran order, a strided view and a negative-stride view."""
    a = np.ascontiguousarray(np.asarray(a, dtype=float))
    big = np.zeros(tuple(2 * s for s in a.shape))
    big[tuple(slice(None, None, 2) for _ in a.shape)] = a
    strided = big[tuple(slice(None, None, 2) for _ in a.shape)]
    flipped = np.ascontiguousarray(a[tuple(slice(None, None, -1) for _ in a.shape)])[
        tuple(slice(None, None, -1) for _ in a.shape)
    ]
    out = {"C": a, "F": np.asfortranarray(a), "strided": strided, "negative": flipped}
    for name, v in out.items():
        np.testing.assert_array_equal(v, a, err_msg=name)
    assert not out["strided"].flags.c_contiguous and out["negative"].strides[0] < 0
    if a.ndim == 2 and min(a.shape) > 1:
        assert out["F"].flags.f_contiguous and not out["F"].flags.c_contiguous
    return out


def same(results):
    """All results bit-identical to the first (C order)."""
    first = results["C"]
    for name, r in results.items():
        pairs = zip(first, r) if isinstance(first, tuple) else [(first, r)]
        for a, b in pairs:
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)


@pytest.fixture(scope="module")
def record():
    # A damped oscillator under a three-sine probe, recorded at 500 Hz: scipy returns y as (n, k), so y.T
    # is Fortran-ordered, the layout issue 25 found.
    t = np.linspace(0.0, 10.0, 5001)
    probe = lambda s: 0.3 * (np.sin(3 * s) + np.sin(7.3 * s) + np.cos(1.1 * s) + np.sin(0.4 * s))
    A, B = np.array([[0.0, 1.0], [-1.0, -0.4]]), np.array([0.0, 1.0])
    run = solve_ivp(lambda s, x: A @ x + B * probe(s), (0.0, 10.0), [1.0, 0.0], t_eval=t, rtol=1e-12, atol=1e-12)
    assert run.y.T.flags.f_contiguous
    return t, np.ascontiguousarray(run.y.T), probe(t)[:, None], A, B[:, None]


def test_learn_from_recorded_is_layout_independent(record):
    t, x, u, A, B = record
    opts = sprl.LearningOptions(max_error=np.inf)
    res = {
        k: sprl.learn_from_recorded(t, xv, uv, Q=np.eye(2), R=1.0, options=opts).K
        for (k, xv), uv in zip(layouts(x).items(), layouts(u).values())
    }
    same(res)
    K = sprl.lqr(A, B, np.eye(2), 1.0)[0]
    assert np.abs(res["F"] - K).max() < 1e-3 * np.abs(K).max()


def test_rows_from_samples_and_both_regulators_are_layout_independent(record):
    t, x, u, _, _ = record
    xs, us, ts = layouts(x), layouts(u), layouts(t)
    same({k: sprl.rows_from_samples(ts[k], xs[k], us[k]).ixx for k in xs})
    opts = sprl.LearningOptions(max_error=np.inf)
    same(
        {
            k: (lambda r: (r.Ka, r.Kb))(
                sprl.learn_regulators_from_recorded(ts[k], xs[k], us[k], Q=np.eye(2), R=1.0, options=opts)
            )
            for k in xs
        }
    )


def test_policy_iteration_and_pairs_are_layout_independent():
    p = sprl.Problem.create(
        [[0.0, 1.0], [-1.0, -0.5]], [[0.0], [1.0]], np.eye(2), [[1.0]], horizon=10.0, x0=[1.0, 0.0], xT=[0.0, 0.0]
    )
    ep = sprl.explore(p)
    blocks = {name: layouts(getattr(ep, name)) for name in ("dxx", "ixx", "ixu", "x", "ix", "iu")}
    k0 = layouts(np.zeros((1, 2)))
    q = layouts(np.eye(2))
    kw = dict(tol=1e-10, max_iter=50, rank_rtol=1e-12)
    same(
        {
            k: sprl._core.policy_iteration(
                blocks["dxx"][k], blocks["ixx"][k], blocks["ixu"][k], q[k], [[1.0]], k0[k], **kw
            ).K
            for k in k0
        }
    )
    same({k: sprl._core.frozen_pair(blocks["x"][k], blocks["ix"][k], blocks["iu"][k]) for k in k0})
    same({k: sprl.learn_regulator(ep, Q=q[k], R=[[1.0]], initial_gain=k0[k]).K for k in k0})


def test_model_entry_points_are_layout_independent():
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-0.1, -0.5, -0.7]])
    B = np.array([[0.0, 0.3], [0.0, 0.0], [1.0, 0.2]])
    As, Bs, Qs, Rs = layouts(A), layouts(B), layouts(np.diag([1.0, 2.0, 3.0])), layouts(np.diag([1.0, 0.5]))
    same({k: sprl.lqr(As[k], Bs[k], Qs[k], Rs[k])[0] for k in As})
    x0s = layouts(np.array([1.0, 0.0, -1.0]))
    probs = {
        k: sprl.Problem.create(As[k], Bs[k], Qs[k], Rs[k], horizon=12.0, x0=x0s[k], xT=x0s["C"][::-1].copy())
        for k in As
    }
    same({k: sprl.solve_exact(probs[k]).x for k in As})
    table = layouts(np.stack([A, 1.1 * A, 1.2 * A]))
    same({k: sprl.as_coefficient({"tau": [0.0, 0.5, 1.0], "values": table[k]})(0.3) for k in table})
    ra, rb = sprl.initial_regulator(probs["C"]), sprl.terminal_regulator(probs["C"])
    gains = {k: sprl.CompositeGains(*(layouts(v)[k] for v in (ra.K, rb.K, ra.closed_loop, rb.closed_loop))) for k in As}
    same({k: sprl.simulate_composite(probs["C"], gains[k]).x for k in As})
    ctrl = gains["C"].controller(horizon=12.0, x0=x0s["C"], xT=x0s["C"][::-1].copy())
    same({k: ctrl(1.0, v) for k, v in x0s.items()})
    plants = {k: sprl.Plant.from_matrices(As[k], Bs[k]) for k in As}
    opts = sprl.LearningOptions(window=2.0, max_error=np.inf)
    same({k: sprl.explore(plants[k], opts, t1=2.0, x0=x0s[k]).ixx for k in As})
