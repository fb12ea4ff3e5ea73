import numpy as np
import pytest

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
