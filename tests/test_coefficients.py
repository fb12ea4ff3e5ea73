import math
import re

import numpy as np
import pytest

import sprl
from sprl import DEFAULT_GRID, Coefficient, NonFiniteError, ShapeError, as_coefficient


def test_constant_and_polynomial_are_exact():
    c = as_coefficient([[1.0, 2.0]])
    assert c.kind == "constant" and c.shape == (1, 2)
    p = as_coefficient({"polynomial": [[[-1.0]], [[-0.2]], [[0.3]]]})
    tau = np.linspace(0, 1, 7)
    np.testing.assert_allclose(p(tau)[:, 0, 0], -1 - 0.2 * tau + 0.3 * tau**2, rtol=0, atol=1e-15)


def test_default_grid_interpolation_error_is_documented_size():
    # exp(sin(3τ)) has |f''''| up to ~ 1e3; the docstring promises ~3e-12 |f''''|.
    f = lambda t: np.array([[np.exp(np.sin(3 * t))]])  # noqa: E731
    c = as_coefficient(f)
    assert c.kind == "piecewise_cubic"
    tau = np.linspace(0, 1, 2001)
    err = np.abs(c(tau)[:, 0, 0] - np.exp(np.sin(3 * tau))).max()
    assert err < 3e-12 * 1e3, err
    assert err > 0  # it is an interpolant, not the function


def test_expression_and_callable_agree():
    e = as_coefficient("[[-(1 + 0.2*tau)]]")
    # A linear expression is tabulated and the spline reproduces it to rounding.
    tau = np.linspace(0, 1, 101)
    np.testing.assert_allclose(e(tau)[:, 0, 0], -(1 + 0.2 * tau), atol=1e-14)


def test_physical_time_rescales():
    T = 10.0
    phys = as_coefficient({"polynomial": [[[-1.0]], [[-0.02]]]}, time="physical", horizon=T)
    norm = as_coefficient({"polynomial": [[[-1.0]], [[-0.2]]]})
    tau = np.linspace(0, 1, 11)
    np.testing.assert_allclose(phys(tau), norm(tau), atol=1e-15)
    f = as_coefficient(lambda t: [[-(1 + 0.02 * t)]], time="physical", horizon=T)
    np.testing.assert_allclose(f(tau), norm(tau), atol=1e-13)


def test_table_and_errors():
    t = as_coefficient({"tau": [0, 0.5, 1], "values": [[[0.0]], [[1.0]], [[0.0]]]})
    assert t(0.5)[0, 0] == pytest.approx(1.0)
    with pytest.raises(NonFiniteError):
        as_coefficient([[np.nan]])
    with pytest.raises(NonFiniteError):
        as_coefficient(lambda t: [[1.0 / (t - 0.5) if t != 0.5 else np.inf]])
    with pytest.raises(ShapeError):
        as_coefficient({"bogus": 1})
    with pytest.raises(ShapeError):
        as_coefficient(lambda t: np.ones((1, 1)) if t < 0.5 else np.ones((2, 2)))
    assert DEFAULT_GRID.size == 257
    assert isinstance(as_coefficient(t), Coefficient)


def test_tables_must_cover_the_interval():
    with pytest.raises(sprl.ShapeError, match="must cover"):
        sprl.as_coefficient({"tau": [0.2, 0.5, 0.8], "values": [-1.0, -1.0, -1.0]}, name="A")


def test_table_kinds():
    tau, vals = [0.0, 0.5, 1.0], [0.0, 2.0, 1.0]
    lin = sprl.as_coefficient({"tau": tau, "values": vals, "kind": "linear"})
    prev = sprl.as_coefficient({"tau": tau, "values": vals, "kind": "previous"})
    np.testing.assert_allclose(lin(np.array([0.25, 0.75]))[:, 0, 0], [1.0, 1.5], rtol=1e-15)
    np.testing.assert_allclose(prev(np.array([0.25, 0.75]))[:, 0, 0], [0.0, 2.0], rtol=1e-15)
    with pytest.raises(sprl.ShapeError, match="kind"):
        sprl.as_coefficient({"tau": tau, "values": vals, "kind": "nearest"})


def test_a_step_in_a_callable_is_refused_not_smoothed():
    # The cubic spline of a step overshoots by ~11 %; the midpoint check refuses it, naming the place.
    with pytest.raises(sprl.ShapeError, match=r"not smooth.*tau = 0\.(4999|5)"):
        sprl.as_coefficient(lambda tau: [[-1.0 if tau < 0.5 else -2.0]], name="A")


def test_a_fast_smooth_callable_is_tabulated_finer_until_it_agrees():
    # sin(50 τ): 257 points leave ~2e-5; the grid doubles until the midpoints agree to 1e-8.
    f = lambda tau: [[np.sin(50 * tau)]]  # noqa: E731
    coef = sprl.as_coefficient(f)
    probe = np.random.default_rng(0).uniform(0, 1, 500)
    err = np.abs(coef(probe)[:, 0, 0] - np.sin(50 * probe)).max()
    assert err <= 2e-8, err  # the tolerance 1e-8 at the midpoints; between them about as small


def test_physical_time_expressions_use_t():
    p = sprl.Problem.create(
        "[[-1 - 0.01*t]]", [[1.0]], [[1.0]], [[1.0]], horizon=100.0, x0=[1.0], xT=[0.0], time="physical"
    )
    np.testing.assert_allclose(p.at(1.0)[0], [[-2.0]], rtol=1e-12)
    with pytest.raises(sprl.ExpressionError, match="only t and pi"):
        sprl.Problem.create(
            "[[-1 - 0.01*tau]]", [[1.0]], [[1.0]], [[1.0]], horizon=100.0, x0=[1.0], xT=[0.0], time="physical"
        )


@pytest.mark.parametrize(
    "value",
    [
        math.nan,
        [[math.inf]],
        {"polynomial": [[[1.0]], [[math.nan]]]},
        {"tau": [0, 1], "values": [[[1.0]], [[math.nan]]]},
        "tau +",
        "nan",
        lambda tau: [[math.nan]],
    ],
)
def test_every_bad_form_names_the_coefficient(value):
    # A scalar NaN used to say only "constant coefficient contains NaN" (found by the grammar fuzzer).
    with pytest.raises(sprl.SprlError) as info:
        sprl.as_coefficient(value, name="Q")
    assert re.match(r"Q\b", str(info.value)), str(info.value)
