"""The fixed-endpoint LTV optimal control problem.

``dx/dt = A(τ) x + B(τ) u`` on ``t ∈ [0, T]``, ``τ = t/T``, ``ε = 1/T``;
minimize ``J = ½∫₀ᵀ x'Q(τ)x + u'R(τ)u dt`` subject to ``x(0) = x0``, ``x(T) = xT``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .coefficients import Coefficient, as_coefficient
from .errors import (AssumptionError, InvalidArgumentError, NonFiniteError, NotPositiveDefiniteError,
                     ProblemFileError, ShapeError, SprlError)

__all__ = ["Problem", "paper_example", "load_problem", "parse_problem", "ProblemFile", "VALIDATION_TAUS"]

#: τ points at which shapes, symmetry and definiteness are checked.
VALIDATION_TAUS = np.linspace(0.0, 1.0, 33)


@dataclass(frozen=True, eq=False)
class Problem:
    """A validated problem. Build it with :meth:`Problem.create`.

    Attributes
    ----------
    A, B, Q, R : Coefficient
        Shapes (n, n), (n, m), (n, n), (m, m), functions of τ ∈ [0, 1].
    horizon : float
        T > 0.
    x0, xT : ndarray, shape (n,)
        Fixed endpoints.
    """

    A: Coefficient
    B: Coefficient
    Q: Coefficient
    R: Coefficient
    horizon: float
    x0: np.ndarray
    xT: np.ndarray

    @classmethod
    def create(cls, A: Any, B: Any, Q: Any, R: Any, *, horizon: float, x0: Any, xT: Any,
               time: str = "normalized", check_assumptions: bool = True) -> "Problem":
        """Builds and validates a problem.

        Parameters
        ----------
        A, B, Q, R
            Any form :func:`sprl.coefficients.as_coefficient` accepts.
        horizon : float
            T > 0 (ε = 1/T).
        x0, xT : array_like, shape (n,)
        time : {"normalized", "physical"}
            Whether the coefficients are functions of τ (default) or of t.
        check_assumptions : bool
            Check the Hamiltonian and stabilizability assumptions at τ = 0 and 1.

        Raises
        ------
        InvalidProblemError
            Shapes, non-finite values, Q not symmetric PSD, R not symmetric PD, T <= 0.
        AssumptionError
            M_H has eigenvalues on the imaginary axis, or a frozen pair is not stabilizable.
        """
        try:
            T = float(horizon)
        except (TypeError, ValueError):
            raise InvalidArgumentError(f"horizon must be a number, got {horizon!r}") from None
        if not math.isfinite(T) or T <= 0:
            raise InvalidArgumentError(f"horizon must be finite and > 0, got {horizon!r}")
        coeffs = {k: as_coefficient(v, name=k, horizon=T, time=time) for k, v in
                  (("A", A), ("B", B), ("Q", Q), ("R", R))}
        x0 = _vector(x0, "x0")
        xT = _vector(xT, "xT")
        prob = cls(coeffs["A"], coeffs["B"], coeffs["Q"], coeffs["R"], T, x0, xT)
        prob._validate(check_assumptions)
        return prob

    @property
    def epsilon(self) -> float:
        """ε = 1/T."""
        return 1.0 / self.horizon

    @property
    def states(self) -> int:
        return self.A.shape[0]

    @property
    def inputs(self) -> int:
        return self.B.shape[1]

    def at(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The frozen matrices ``(A, B, Q, R)`` at normalized time τ."""
        return self.A(tau), self.B(tau), self.Q(tau), self.R(tau)

    def with_horizon(self, horizon: float) -> "Problem":
        """The same coefficients of τ with another horizon T."""
        return Problem.create(self.A, self.B, self.Q, self.R, horizon=horizon, x0=self.x0, xT=self.xT)

    def hamiltonian(self, tau: float) -> np.ndarray:
        """``M_H = [[A, -B R⁻¹ B'], [-Q, -A']]`` at τ, shape (2n, 2n)."""
        A, B, Q, R = self.at(tau)
        S = B @ np.linalg.solve(R, B.T)
        return np.block([[A, -S], [-Q, -A.T]])

    def _validate(self, check_assumptions: bool) -> None:
        n, m = self.A.shape[0], self.B.shape[1]
        expected = {"A": (n, n), "B": (n, m), "Q": (n, n), "R": (m, m)}
        if self.A.shape[0] != self.A.shape[1]:
            raise ShapeError(f"A must be square (n, n), got {self.A.shape}")
        for k, shp in expected.items():
            got = getattr(self, k).shape
            if got != shp:
                raise ShapeError(f"{k} has shape {got}, expected {shp} for n = {n} states and m = {m} inputs")
        for k, v in (("x0", self.x0), ("xT", self.xT)):
            if v.shape != (n,):
                raise ShapeError(f"{k} has length {v.size}, expected n = {n}")
        taus = VALIDATION_TAUS
        vals = {k: getattr(self, k)(taus) for k in "ABQR"}
        for k, v in vals.items():
            if not np.all(np.isfinite(v)):
                raise NonFiniteError(f"{k}(tau) is not finite somewhere on [0, 1]; check the coefficient")
        for tau, Qt, Rt in zip(taus, vals["Q"], vals["R"]):
            scale = max(np.abs(Qt).max(), 1e-300)
            if np.abs(Qt - Qt.T).max() > 1e-10 * scale:
                raise InvalidArgumentError(f"Q(tau) must be symmetric; at tau = {tau:.4g} it is not")
            if np.linalg.eigvalsh(Qt).min() < -1e-10 * scale:
                raise InvalidArgumentError(f"Q(tau) must be positive semidefinite; at tau = {tau:.4g} it is not")
            rscale = max(np.abs(Rt).max(), 1e-300)
            if np.abs(Rt - Rt.T).max() > 1e-10 * rscale:
                raise NotPositiveDefiniteError(f"R(tau) must be symmetric positive definite; at tau = {tau:.4g} it is not symmetric")
            if np.linalg.eigvalsh(Rt).min() <= 1e-12 * rscale:
                raise NotPositiveDefiniteError(
                    f"R(tau) must be symmetric positive definite; at tau = {tau:.4g} its smallest eigenvalue is "
                    f"{np.linalg.eigvalsh(Rt).min():.3g}. Use a positive definite input weight")
        if check_assumptions:
            for tau in (0.0, 1.0):
                check_hamiltonian(self.hamiltonian(tau), tau)
            A0, B0 = self.A(0.0), self.B(0.0)
            A1, B1 = self.A(1.0), self.B(1.0)
            check_stabilizable(A0, B0, "the initial regulator pair (A(0), B(0))")
            check_stabilizable(-A1, -B1, "the terminal regulator's reversed pair (-A(1), -B(1))")


def check_hamiltonian(H: np.ndarray, tau: float, *, rtol: float = 1e-9) -> None:
    """Raises :class:`AssumptionError` if ``M_H`` has eigenvalues on the imaginary axis."""
    ev = np.linalg.eigvals(H)
    scale = max(np.abs(ev).max(), 1.0)
    close = ev[np.abs(ev.real) <= rtol * scale]
    if close.size:
        raise AssumptionError(
            f"the Hamiltonian M_H at tau = {tau:g} has eigenvalues on the imaginary axis "
            f"({np.round(close, 6).tolist()}); the boundary layers do not separate. Make (A, B) "
            "stabilizable and (A, Q) detectable, e.g. with Q positive definite")


def check_stabilizable(A: np.ndarray, B: np.ndarray, what: str, *, rtol: float = 1e-9) -> None:
    """PBH test: ``rank[A - λI, B] = n`` for every eigenvalue with Re λ >= 0."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real >= -rtol * max(1.0, abs(lam)):
            M = np.hstack([A - lam * np.eye(n), B])
            s = np.linalg.svd(M, compute_uv=False)
            if s[-1] <= rtol * max(s[0], 1.0):
                raise AssumptionError(
                    f"{what} is not stabilizable: the mode at eigenvalue {complex(lam):.6g} cannot be "
                    "moved by the input. Change B or the coefficients")


def _vector(v: Any, name: str) -> np.ndarray:
    try:
        arr = np.array(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ShapeError(f"{name}: cannot read {v!r} as a numeric vector") from None
    if arr.size == 0:
        raise ShapeError(f"{name} is empty; give n values")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(f"{name} contains NaN or infinity; pass finite values only")
    return arr


def paper_example(*, epsilon: float | None = None, horizon: float | None = None) -> Problem:
    """The paper's dissipating-mass example.

    ``A(τ) = -(1 + 0.2τ)`` (from ``m(t) = -1/(1 + 0.2t)`` read in normalized
    time), ``B = 1``, ``q = r = 1``, ``x0 = 0.5``, ``xT = 0.9``. Give either
    ``epsilon`` or ``horizon`` (default ε = 0.1).
    """
    if epsilon is not None and horizon is not None:
        raise InvalidArgumentError("give epsilon or horizon, not both")
    if horizon is None:
        eps = 0.1 if epsilon is None else float(epsilon)
        if not eps > 0:
            raise InvalidArgumentError(f"epsilon must be > 0, got {epsilon!r}")
        horizon = 1.0 / eps
    return Problem.create({"polynomial": [[[-1.0]], [[-0.2]]]}, [[1.0]], [[1.0]], [[1.0]],
                          horizon=horizon, x0=[0.5], xT=[0.9])


@dataclass(frozen=True)
class ProblemFile:
    """A parsed problem file: the problem and its ``[learning]`` options."""

    problem: Problem
    learning: Any  # sprl.learning.LearningOptions
    path: str | None = None


_TOP_KEYS = {"horizon", "epsilon", "x0", "xT", "time", "coefficients", "learning"}


def parse_problem(data: dict, *, path: str | None = None) -> ProblemFile:
    """Builds a :class:`ProblemFile` from the parsed TOML mapping (see README for keys)."""
    from .learning import LearningOptions

    where = f"{path}: " if path else ""
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ProblemFileError(f"{where}unknown top-level keys {sorted(unknown)}; allowed: {sorted(_TOP_KEYS)}")
    if "coefficients" not in data or not isinstance(data["coefficients"], dict):
        raise ProblemFileError(f"{where}missing [coefficients] table with A, B, Q, R")
    coeffs = data["coefficients"]
    missing = {"A", "B", "Q", "R"} - set(coeffs)
    extra = set(coeffs) - {"A", "B", "Q", "R"}
    if missing or extra:
        raise ProblemFileError(f"{where}[coefficients] needs exactly A, B, Q, R (missing {sorted(missing)}, unknown {sorted(extra)})")
    if ("horizon" in data) == ("epsilon" in data):
        raise ProblemFileError(f"{where}give exactly one of 'horizon' (T) or 'epsilon' (1/T)")
    for key in ("x0", "xT"):
        if key not in data:
            raise ProblemFileError(f"{where}missing '{key}'")
    try:
        if "horizon" in data:
            horizon = float(data["horizon"])
        else:
            eps = float(data["epsilon"])
            if not eps > 0:
                raise InvalidArgumentError(f"epsilon must be > 0, got {data['epsilon']!r}")
            horizon = 1.0 / eps
    except (TypeError, ValueError):
        raise ProblemFileError(f"{where}horizon/epsilon must be a number") from None
    try:
        problem = Problem.create(coeffs["A"], coeffs["B"], coeffs["Q"], coeffs["R"], horizon=horizon,
                                 x0=data["x0"], xT=data["xT"], time=data.get("time", "normalized"))
        learning = LearningOptions.from_mapping(data.get("learning", {}), where=where)
    except SprlError as exc:
        raise type(exc)(f"{where}{exc}") from None
    return ProblemFile(problem, learning, path)


def load_problem(path: str | Path) -> ProblemFile:
    """Reads a TOML problem file with :mod:`tomllib` (never evaluated as code)."""
    p = Path(path)
    try:
        text = p.read_bytes()
    except OSError as exc:
        raise ProblemFileError(f"cannot read problem file {str(p)!r}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ProblemFileError(f"{p}: not valid TOML: {exc}") from None
    return parse_problem(data, path=str(p))
