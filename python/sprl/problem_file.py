"""TOML problem files: the problem and its ``[learning]`` options.

Files are parsed with :mod:`tomllib` (``tomli`` on Python 3.10) and never
evaluated as code; expression strings go through :mod:`sprl.expr`'s whitelist.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from ._arrays import as_number, list_keys
from .errors import InvalidArgumentError, ProblemFileError, SprlError
from .learning import LearningOptions
from .problem import Problem

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["ProblemFile", "load_problem", "parse_problem", "learning_options"]

_TOP_KEYS = {"horizon", "epsilon", "x0", "xT", "time", "coefficients", "learning"}
_GAINS = ("initial_gain", "terminal_gain", "exploration_gain")


@dataclass(frozen=True)
class ProblemFile:
    """A parsed problem file: the problem and its ``[learning]`` options."""

    problem: Problem
    learning: LearningOptions
    path: str | None = None


def learning_options(data: Mapping[str, Any]) -> LearningOptions:
    """:class:`LearningOptions` from a ``[learning]`` mapping, refusing unknown keys.

    Raises
    ------
    ProblemFileError
        Not a table, or unknown keys (all allowed keys are listed).
    InvalidArgumentError
        An option of the wrong type or range.
    """
    if not isinstance(data, Mapping):
        raise ProblemFileError(f"[learning] must be a table of options, got {type(data).__name__}")
    known = {f.name for f in fields(LearningOptions)}
    unknown = set(data) - known
    if unknown:
        raise ProblemFileError(f"unknown [learning] keys {list_keys(unknown)}; allowed: {sorted(known)}")
    kw = dict(data)
    for k in _GAINS:
        if k in kw:
            try:
                kw[k] = np.atleast_2d(np.array(kw[k], dtype=float))
            except (TypeError, ValueError):
                raise ProblemFileError(f"[learning] {k} must be a matrix of numbers") from None
    return LearningOptions(**kw)


def parse_problem(data: Mapping[str, Any], *, path: str | None = None) -> ProblemFile:
    """Builds a :class:`ProblemFile` from the parsed TOML mapping (see the README for the keys).

    Every error names the file (when given) once.

    Parameters
    ----------
    data : mapping
        ``tomllib.load`` output: ``horizon`` or ``epsilon``, ``x0``, ``xT``, ``[coefficients]`` and an
        optional ``[learning]``.
    path : str, optional
        The file's name, for messages.

    Returns
    -------
    ProblemFile

    Raises
    ------
    ProblemFileError
        Unknown or missing keys, wrong types.
    InvalidProblemError, AssumptionError, ExpressionError
        From the problem's own checks.

    Examples
    --------
    The mapping a TOML file parses to (``tomllib.load``):

    >>> import sprl
    >>> pf = sprl.parse_problem({
    ...     "horizon": 10.0, "x0": [0.5], "xT": [0.9],
    ...     "coefficients": {"A": "[[-(1 + 0.2*tau)]]", "B": [[1.0]], "Q": [[1.0]], "R": [[1.0]]},
    ...     "learning": {"sines": 50}})
    >>> pf.problem.A(1.0), pf.learning.sines
    (array([[-1.2]]), 50)
    >>> sprl.parse_problem({"horizon": 10.0, "A": 1.0})
    Traceback (most recent call last):
    ...
    sprl.errors.ProblemFileError: unknown top-level keys ['A']; allowed: [...]
    """
    try:
        return _parse(data, path)
    except SprlError as exc:
        if path and not str(exc).startswith(f"{path}: "):
            raise type(exc)(f"{path}: {exc}") from None
        raise


def _parse(data: Mapping[str, Any], path: str | None) -> ProblemFile:
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ProblemFileError(f"unknown top-level keys {list_keys(unknown)}; allowed: {sorted(_TOP_KEYS)}")
    coeffs = data.get("coefficients")
    if not isinstance(coeffs, Mapping):
        raise ProblemFileError("missing [coefficients] table with A, B, Q, R")
    missing = {"A", "B", "Q", "R"} - set(coeffs)
    extra = set(coeffs) - {"A", "B", "Q", "R"}
    if missing or extra:
        raise ProblemFileError(
            f"[coefficients] needs exactly A, B, Q, R (missing {sorted(missing)}, unknown {list_keys(extra)})"
        )
    if ("horizon" in data) == ("epsilon" in data):
        raise ProblemFileError("give exactly one of 'horizon' (T) or 'epsilon' (1/T)")
    for key in ("x0", "xT"):
        if key not in data:
            raise ProblemFileError(f"missing '{key}'")
    if "horizon" in data:
        horizon = as_number(data["horizon"], "horizon", low=0.0, low_open=True)
    else:
        horizon = 1.0 / as_number(data["epsilon"], "epsilon", low=0.0, low_open=True)
        if not math.isfinite(horizon):
            raise InvalidArgumentError(f"epsilon = {data['epsilon']!r} is too small: T = 1/epsilon overflows")
    time = data.get("time", "normalized")
    problem = Problem.create(
        coeffs["A"], coeffs["B"], coeffs["Q"], coeffs["R"], horizon=horizon, x0=data["x0"], xT=data["xT"], time=time
    )
    return ProblemFile(problem, learning_options(data.get("learning", {})), path)


#: The largest problem file read.
MAX_FILE_BYTES = 16 << 20


def load_problem(path: str | Path) -> ProblemFile:
    """Reads a TOML problem file (parsed, never evaluated as code).

    Raises
    ------
    ProblemFileError
        The file cannot be read or is not valid TOML.
    InvalidProblemError, AssumptionError
        From :func:`parse_problem`.

    Examples
    --------
    >>> import pathlib, tempfile, sprl
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "mass.toml"
    >>> _ = path.write_text('''
    ... epsilon = 0.1
    ... x0 = [0.5]
    ... xT = [0.9]
    ... [coefficients]
    ... A = "[[-(1 + 0.2*tau)]]"
    ... B = [[1.0]]
    ... Q = [[1.0]]
    ... R = [[1.0]]
    ... ''')
    >>> sprl.load_problem(path).problem.horizon
    10.0
    """
    p = Path(path)
    return parse_problem(read_toml(p, "problem file"), path=str(p))


def read_toml(path: Path, what: str) -> dict:
    """The parsed TOML of a problem or study file (``what`` names it in messages), at most
    ``MAX_FILE_BYTES`` read; every failure is a :class:`ProblemFileError`."""
    try:
        if path.is_dir():
            raise ProblemFileError(f"{str(path)!r} is a directory, not a {what}")
        with path.open("rb") as f:
            text = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ProblemFileError(f"cannot read {what} {str(path)!r}: {exc.strerror}") from None
    if len(text) > MAX_FILE_BYTES:
        raise ProblemFileError(f"{path}: larger than {MAX_FILE_BYTES >> 20} MiB; a {what} is a few lines of TOML")
    try:
        return tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ProblemFileError(f"{path}: not valid TOML: {exc}") from None
