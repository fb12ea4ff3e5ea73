"""Coefficient functions A(τ), B(τ), Q(τ), R(τ) of normalized time τ = t/T.

Any of these is accepted wherever sprl takes a coefficient:

* a constant array (scalar, vector as a column, or matrix);
* a Python callable ``f(tau) -> array`` (tabulated on :data:`DEFAULT_GRID`);
* an expression string (see :mod:`sprl.expr`), tabulated on the same grid;
* ``{"polynomial": [C0, C1, ...]}`` for ``Σ C_k τ^k`` (degree at most 1000), evaluated exactly in Rust;
* ``{"tau": [...], "values": [...]}``, a user table.

Callables, expressions and tables are turned into a not-a-knot cubic spline
(:class:`scipy.interpolate.CubicSpline`) that the Rust core evaluates. On the
default grid of 257 points (h = 1/256) the interpolation error of a smooth
coefficient is about ``(5/384) h⁴ max|f''''| ≈ 3e-12 max|f''''|``;
``tests/test_coefficients.py`` measures it on ``exp(sin(3τ))``.

:class:`Coefficient` is the Rust core's type: it is evaluated by the same
code the integrators use, and it pickles.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from . import _core
from ._arrays import as_matrix, as_real_array
from .errors import NonFiniteError, ShapeError, SprlError
from .expr import compile_expression

__all__ = ["Coefficient", "as_coefficient", "DEFAULT_GRID", "TABULATION_RTOL", "MAX_GRID", "TABLE_KINDS"]

#: Default τ grid on which callables and expressions are tabulated.
DEFAULT_GRID = np.linspace(0.0, 1.0, 257)

#: Largest spline-against-function difference at the grid's midpoints, relative to max|f| (and 1).
TABULATION_RTOL = 1e-8

#: The finest grid tabulation refines to.
MAX_GRID = 4097

#: How a table is interpolated.
TABLE_KINDS = ("cubic", "linear", "previous")

Coefficient = _core.Coefficient


def _check_table(tau: np.ndarray, values: np.ndarray, name: str) -> None:
    if tau.ndim != 1 or tau.size < 2 or values.shape[0] != tau.size:
        raise ShapeError(f"{name}: a table needs a 1-D tau grid of >= 2 points and one matrix per point")
    if not np.all(np.isfinite(tau)):
        raise NonFiniteError(f"{name}: table tau values must be finite, got {tau[~np.isfinite(tau)][:3].tolist()}")
    if not np.all(np.isfinite(values)):
        bad = tau[~np.all(np.isfinite(values.reshape(tau.size, -1)), axis=1)]
        raise NonFiniteError(f"{name} is NaN or infinite at tau = {bad[:3].tolist()}; it must be finite on [0, 1]")
    if np.any(np.diff(tau) <= 0):
        raise ShapeError(f"{name}: table tau values must be strictly increasing")


def _spline(tau: np.ndarray, values: np.ndarray, name: str, kind: str = "cubic") -> Coefficient:
    _check_table(tau, values, name)
    if kind == "cubic":
        from scipy.interpolate import CubicSpline  # on first use: it is most of `import sprl`'s time

        with np.errstate(over="ignore", invalid="ignore"):
            try:
                spline = CubicSpline(tau, values, axis=0, bc_type="natural" if tau.size < 4 else "not-a-knot")
            except ValueError:  # finite values whose slopes overflow (±1e308 a knot apart)
                spline = None
        if spline is None or not np.all(np.isfinite(spline.c)):
            raise NonFiniteError(f"{name}: the table's cubic spline overflows (values too large for their spacing)")
        return Coefficient.piecewise_cubic(spline.x, spline.c)
    # Piecewise polynomials in the core's layout: c[k, i] multiplies (τ - τ_i)^(3 - k).
    c = np.zeros((4, tau.size - 1) + values.shape[1:])
    c[3] = values[:-1]
    if kind == "linear":
        c[2] = np.diff(values, axis=0) / np.diff(tau).reshape((-1,) + (1,) * (values.ndim - 1))
    return Coefficient.piecewise_cubic(tau, c)


def _tabulated(f, grid: np.ndarray, name: str) -> Coefficient:
    """``f`` (vectorized over τ) as a constant when it is one, else a spline checked at the midpoints."""
    values = f(grid)
    if np.all(values == values[0]) and np.all(np.isfinite(values)):
        return Coefficient.constant(values[0])
    while True:
        coef = _spline(grid, values, name)
        mid = 0.5 * (grid[1:] + grid[:-1])
        exact = f(mid)
        approx = coef(mid)
        scale = max(1.0, float(np.abs(values).max()))
        diff = np.abs(approx - exact).reshape(mid.size, -1).max(axis=1)
        worst = int(np.argmax(diff))
        if diff[worst] <= TABULATION_RTOL * scale:
            return coef
        if grid.size >= MAX_GRID:
            raise ShapeError(
                f"{name} is not smooth enough to tabulate: on {grid.size} points its spline still differs "
                f"from it by {diff[worst]:.2e} near tau = {mid[worst]:.4g} (tolerance {TABULATION_RTOL:g} of its "
                "scale). For a step or a kink pass a table {'tau': [...], 'values': [...], 'kind': 'previous' or "
                "'linear'}"
            )
        grid = np.sort(np.concatenate([grid, mid]))
        values = f(grid)


def as_coefficient(
    value: Any,
    *,
    name: str = "coefficient",
    horizon: float | None = None,
    time: str = "normalized",
    grid: np.ndarray | None = None,
) -> Coefficient:
    """Normalizes any supported form into a :class:`Coefficient` of τ.

    Parameters
    ----------
    value
        Constant, callable, expression string, ``{"polynomial": [...]}`` or
        ``{"tau": [...], "values": [...]}``.
    name : str
        Used in error messages.
    horizon : float, optional
        T; needed when ``time="physical"``.
    time : {"normalized", "physical"}
        ``"normalized"`` (default): ``value`` is a function of τ ∈ [0, 1].
        ``"physical"``: a function of t ∈ [0, T]; then ``A(τ) = A_phys(τ T)``.
    grid : array, optional
        τ grid for callables and expressions (default :data:`DEFAULT_GRID`).

    Raises
    ------
    ShapeError, NonFiniteError, ExpressionError
        Input that is not a coefficient, with the reason; the message starts with ``name``.
    """
    if isinstance(value, Coefficient):
        return value
    try:
        return _as_coefficient(value, name, horizon, time, grid)
    except SprlError as exc:
        if re.match(rf"{re.escape(name)}\b", str(exc)):
            raise
        # the core's checks (finiteness of a constant, a polynomial term) and the expression parser
        # do not know which coefficient they were given
        raise type(exc)(f"{name}: {exc}") from None


def _as_coefficient(value: Any, name: str, horizon: float | None, time: str, grid: np.ndarray | None) -> Coefficient:
    if not isinstance(value, np.ndarray) and (hasattr(value, "to_ss") or (hasattr(value, "A") and hasattr(value, "B"))):
        # A system is callable (its frequency response): say what was meant instead of tabulating it.
        as_real_array(value, name)
    if time not in ("normalized", "physical"):
        raise ShapeError(f"time must be 'normalized' or 'physical', got {time!r}")
    scale = 1.0
    if time == "physical":
        if horizon is None:
            raise ShapeError("time='physical' needs the horizon T")
        scale = float(horizon)
    grid = DEFAULT_GRID if grid is None else np.asarray(grid, dtype=float)

    if isinstance(value, str):
        expr = compile_expression(value, variable="t" if time == "physical" else "tau")
        return _tabulated(lambda g: expr(g * scale), grid, name)
    if isinstance(value, dict):
        if set(value) == {"polynomial"}:
            terms = value["polynomial"]
            if not isinstance(terms, (list, tuple, np.ndarray)) or len(terms) == 0:
                raise ShapeError(f"{name}: 'polynomial' needs a non-empty list of matrices [C0, C1, ...]")
            mats = [as_matrix(c, f"{name} polynomial term {k}") for k, c in enumerate(terms)]
            if len({m.shape for m in mats}) != 1:
                raise ShapeError(f"{name}: polynomial terms have different shapes {[m.shape for m in mats]}")
            stacked = np.array(mats) * (scale ** np.arange(len(mats)))[:, None, None]
            return Coefficient.polynomial(stacked)
        if set(value) in ({"tau", "values"}, {"tau", "values", "kind"}):
            kind = value.get("kind", "cubic")
            if kind not in TABLE_KINDS:
                raise ShapeError(f"{name}: table kind must be one of {TABLE_KINDS}, got {kind!r}")
            tau = as_real_array(value["tau"], f"{name} table tau") / scale
            vals = value["values"]
            if not isinstance(vals, (list, tuple, np.ndarray)):
                raise ShapeError(f"{name}: table 'values' must be a list of matrices, one per tau")
            mats = [as_matrix(v, f"{name} table entry") for v in vals]
            if len({m.shape for m in mats}) > 1:
                raise ShapeError(f"{name}: table entries have different shapes {sorted({m.shape for m in mats})}")
            if tau.ndim == 1 and tau.size >= 2 and not (abs(tau[0]) <= 1e-12 and abs(tau[-1] - 1) <= 1e-12):
                span = "t" if time == "physical" else "tau"
                lo, hi = (tau[0] * scale, tau[-1] * scale)
                raise ShapeError(
                    f"{name}: the table covers {span} in [{lo:g}, {hi:g}], but it must cover "
                    f"[0, {scale:g}]: it would be extrapolated. Add the end points"
                )
            return _spline(tau, np.array(mats), name, kind)
        raise ShapeError(
            f"{name}: a dict coefficient has keys {{'polynomial'}} or {{'tau', 'values'[, 'kind']}}, "
            f"got {sorted(value)}"
        )
    if callable(value):
        try:
            mats = [as_matrix(value(t * scale), name) for t in grid]
        except (ShapeError, NonFiniteError):
            raise
        except Exception as exc:  # user code failed: say where
            raise ShapeError(f"{name}: calling the coefficient function failed: {exc!r}") from None
        shapes = {m.shape for m in mats}
        if len(shapes) != 1:
            raise ShapeError(f"{name}: the function returns different shapes at different tau: {sorted(shapes)}")
        cache = {float(t): m for t, m in zip(grid, mats)}

        def f(g: np.ndarray) -> np.ndarray:
            out = []
            for t in g:
                m = cache.get(float(t))
                if m is None:
                    try:
                        m = as_matrix(value(float(t) * scale), name)
                    except (ShapeError, NonFiniteError):
                        raise
                    except Exception as exc:  # user code failed: say where
                        raise ShapeError(f"{name}: calling the coefficient function failed: {exc!r}") from None
                    if m.shape not in shapes:
                        raise ShapeError(
                            f"{name}: the function returns shape {m.shape} at tau = {t:g}, "
                            f"{next(iter(shapes))} elsewhere"
                        )
                    cache[float(t)] = m
                out.append(m)
            return np.array(out)

        return _tabulated(f, grid, name)
    return Coefficient.constant(as_matrix(value, name))
