"""One conversion rule for array input, shared by every public function.

Real numbers only: booleans, strings, complex and object arrays are refused
with a :class:`~sprl.ShapeError` (numpy would silently cast them). A scalar
is a 1 × 1 matrix. A 1-D array is read as the expected shape when that shape
has a unit dimension (a row for a gain K of one input, a column for B of one
input), and as a column when no shape is expected. Values (finiteness,
definiteness) are checked by the Rust core, which owns those rules.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import InvalidArgumentError, ShapeError

__all__ = ["as_matrix", "as_vector", "as_real_array"]


def as_real_array(value: Any, name: str) -> np.ndarray:
    """``value`` as a float64 array, refusing anything that is not real numbers."""
    if isinstance(value, (bool, np.bool_, str, bytes)):
        raise ShapeError(f"{name}: expected real numbers, got {type(value).__name__} {value!r}")
    if not isinstance(value, np.ndarray) and (hasattr(value, "to_ss") or (hasattr(value, "A") and hasattr(value, "B"))):
        raise ShapeError(
            f"{name}: got a {type(value).__name__} system, not a matrix; use "
            "sprl.Problem.from_statespace(sys, Q, R, ...) or sprl.Plant.from_statespace(sys)"
        )
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name}: cannot read {value!r} as an array of numbers ({exc})") from None
    if arr.dtype.kind not in "iuf":
        what = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes", "O": "mixed or ragged values"}
        raise ShapeError(
            f"{name}: expected real numbers, got {what.get(arr.dtype.kind, arr.dtype.name)}; "
            "pass a (nested) list or array of floats"
        )
    try:
        return arr.astype(float, copy=False)
    except OverflowError:
        raise ShapeError(f"{name}: a value is too large for a float") from None


def as_matrix(value: Any, name: str, *, shape: tuple[int, int] | None = None) -> np.ndarray:
    """A 2-D float array under the one 1-D rule (see the module docstring).

    Raises
    ------
    ShapeError
        Not real numbers, not 0-, 1- or 2-D, empty, or not ``shape``.
    """
    arr = as_real_array(value, name)
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        if shape is not None and shape[0] == 1 and shape[1] == arr.size:
            arr = arr.reshape(1, -1)
        else:
            arr = arr.reshape(-1, 1)
    if arr.ndim != 2 or arr.size == 0:
        raise ShapeError(f"{name}: expected a non-empty matrix, got shape {arr.shape}")
    if shape is not None and arr.shape != tuple(shape):
        raise ShapeError(f"{name} has shape {arr.shape}, expected {tuple(shape)}")
    return arr


def as_vector(value: Any, name: str, *, length: int | None = None) -> np.ndarray:
    """A 1-D float array (a scalar is a vector of one)."""
    arr = as_real_array(value, name)
    if arr.ndim == 2 and 1 in arr.shape:  # a row or a column
        arr = arr.reshape(-1)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1 or arr.size == 0:
        raise ShapeError(f"{name}: expected a non-empty vector, got shape {arr.shape}")
    if length is not None and arr.size != length:
        raise ShapeError(f"{name} has length {arr.size}, expected n = {length}")
    return arr


def as_number(
    value: Any,
    name: str,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    integer: bool = False,
    low_open: bool = False,
) -> float | int:
    """The one checked conversion of a scalar option: a real number (never a boolean or a string),
    finite, in ``[low, high]`` (``(low, high]`` with ``low_open``), and a whole number when
    ``integer``. Integers too large for a float are refused, not overflowed.

    Raises
    ------
    InvalidArgumentError
        Naming ``name``, the value and what it must be.
    """
    kind = "an integer" if integer else "a number"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidArgumentError(f"{name} must be {kind}, got {_short(value)}")
    if integer and not isinstance(value, (int, np.integer)):
        raise InvalidArgumentError(f"{name} must be {kind}, got {_short(value)}")
    try:
        as_float = float(value)
    except OverflowError:
        raise InvalidArgumentError(
            f"{name} = {_short(value)} is too large (beyond {np.finfo(float).max:.3g})"
        ) from None
    if not math.isfinite(as_float):
        raise InvalidArgumentError(f"{name} must be finite, got {value!r}")
    below = as_float <= low if low_open else as_float < low
    if below or as_float > high:
        lo = "(" if low_open else "["
        raise InvalidArgumentError(f"{name} must lie in {lo}{low:g}, {high:g}], got {_short(value)}")
    return int(value) if integer else as_float


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def list_keys(keys, limit: int = 10) -> str:
    """``['a', 'b', ...]`` of at most ``limit`` sorted keys, and how many more."""
    ordered = sorted(map(str, keys))
    shown = ", ".join(repr(k[:40]) for k in ordered[:limit])
    return f"[{shown}" + (f", ... and {len(ordered) - limit} more]" if len(ordered) > limit else "]")


def statespace_matrices(sys: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of a continuous-time python-control ``StateSpace`` or scipy ``StateSpace`` / ``lti``.

    Raises
    ------
    InvalidArgumentError
        A discrete-time system, or an object that is not a state-space model.
    ShapeError
        Complex matrices.
    """
    dt = getattr(sys, "dt", None)
    if hasattr(sys, "to_ss") and not hasattr(sys, "A"):
        sys = sys.to_ss()  # a scipy lti in transfer-function or zpk form
        dt = getattr(sys, "dt", None)
    if not (hasattr(sys, "A") and hasattr(sys, "B")):
        raise InvalidArgumentError(f"expected a state-space system with A and B, got {type(sys).__name__}")
    # python-control: dt = 0 continuous, True or > 0 discrete, None unspecified; scipy: None continuous.
    if dt is not None and dt is not False and dt != 0:
        raise InvalidArgumentError(
            f"the system is discrete-time (dt = {dt!r}); sprl learns continuous-time "
            "plants: pass a continuous-time model"
        )
    A, B = np.asarray(sys.A), np.asarray(sys.B)
    if np.iscomplexobj(A) or np.iscomplexobj(B):
        raise ShapeError("the state-space matrices are complex; sprl needs real A and B")
    return as_matrix(A, "A"), as_matrix(B, "B")
