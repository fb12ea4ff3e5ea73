"""The fixed-endpoint LTV optimal control problem.

``dx/dt = A(τ) x + B(τ) u`` on ``t ∈ [0, T]``, ``τ = t/T``, ``ε = 1/T``;
minimize ``J = ½∫₀ᵀ x'Q(τ)x + u'R(τ)u dt`` subject to ``x(0) = x0``, ``x(T) = xT``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _core
from ._arrays import as_number, as_vector, statespace_matrices
from .coefficients import Coefficient, as_coefficient
from .errors import InvalidArgumentError
from .riccati import check_hamiltonian, check_stabilizable, hamiltonian

__all__ = ["Problem", "paper_example"]


@dataclass(frozen=True, eq=False)
class Problem:
    """A validated problem. Build it with :meth:`Problem.create`.

    ``dx/dt = A(τ)x + B(τ)u`` on ``t ∈ [0, T]``, ``τ = t/T``, ``ε = 1/T``; minimize
    ``J = ½∫₀ᵀ x'Q(τ)x + u'R(τ)u dt`` subject to ``x(0) = x0`` and ``x(T) = xT``.

    Attributes
    ----------
    A, B, Q, R : Coefficient
        Shapes (n, n), (n, m), (n, n), (m, m), functions of τ ∈ [0, 1]
        (Q and R as their symmetric parts).
    horizon : float
        T > 0.
    x0, xT : ndarray, shape (n,)
        Fixed endpoints.

    Examples
    --------
    >>> import sprl
    >>> p = sprl.Problem.create("-(1 + 0.2*tau)", 1.0, 1.0, 1.0, horizon=10.0, x0=[0.5], xT=[0.9])
    >>> p.epsilon, p.A(0.5)
    (0.1, array([[-1.1]]))
    """

    A: Coefficient
    B: Coefficient
    Q: Coefficient
    R: Coefficient
    horizon: float
    x0: np.ndarray
    xT: np.ndarray
    #: The same problem in the Rust core, built once (validated there).
    core: Any = field(repr=False)

    @classmethod
    def create(
        cls,
        A: Any,
        B: Any,
        Q: Any,
        R: Any,
        *,
        horizon: float,
        x0: Any,
        xT: Any,
        time: str = "normalized",
        check_assumptions: bool = True,
    ) -> Problem:
        """Builds and validates a problem.

        Parameters
        ----------
        A, B, Q, R
            Any form :func:`sprl.as_coefficient` accepts.
        horizon : float
            T > 0 (ε = 1/T).
        x0, xT : array_like, shape (n,)
        time : {"normalized", "physical"}
            Whether the coefficients are functions of τ (default) or of t.
        check_assumptions : bool
            Check the Hamiltonian and stabilizability assumptions at τ = 0 and 1.

        Returns
        -------
        Problem

        Raises
        ------
        InvalidProblemError
            Shapes, non-finite values, Q not symmetric PSD or R not symmetric
            PD somewhere on [0, 1] (checked by the core), T <= 0.
        AssumptionError
            M_H has eigenvalues on the imaginary axis, or a frozen pair is not stabilizable.

        Examples
        --------
        A two-state plant with a stiffening spring, ``A`` a function of τ:

        >>> import sprl
        >>> A = lambda tau: [[0, 1], [-(1 + tau), -0.5]]
        >>> p = sprl.Problem.create(A, [[0], [1]], [[1, 0], [0, 1]], 1.0, horizon=20.0, x0=[1, 0], xT=[0, 0])
        >>> p.A(1.0)
        array([[ 0. ,  1. ],
               [-2. , -0.5]])
        >>> sprl.Problem.create(-1.0, 1.0, 1.0, -1.0, horizon=10.0, x0=[0.5], xT=[0.9])
        Traceback (most recent call last):
        ...
        sprl.errors.NotPositiveDefiniteError: R(tau) at tau = 0.000000 must be symmetric positive definite ...
        """
        T = as_number(horizon, "horizon", low=0.0, low_open=True)
        coeffs = [as_coefficient(v, name=k, horizon=T, time=time) for k, v in (("A", A), ("B", B), ("Q", Q), ("R", R))]
        core = _core.LqProblem(*coeffs, T, as_vector(x0, "x0"), as_vector(xT, "xT"))
        prob = cls._from_core(core)
        if check_assumptions:
            prob._check_assumptions()
        return prob

    @classmethod
    def from_statespace(
        cls, sys: Any, Q: Any, R: Any, *, horizon: float, x0: Any, xT: Any, check_assumptions: bool = True
    ) -> Problem:
        """A problem on a continuous-time state-space model's ``(A, B)``: a
        python-control ``StateSpace``, or scipy's ``StateSpace`` or ``lti``.
        Q and R are constant (or any coefficient form of τ)."""
        A, B = statespace_matrices(sys)
        return cls.create(A, B, Q, R, horizon=horizon, x0=x0, xT=xT, check_assumptions=check_assumptions)

    @classmethod
    def _from_core(cls, core: Any) -> Problem:
        A, B, Q, R = core.coefficients
        return cls(A, B, Q, R, core.horizon, core.x0, core.xT, core)

    def __reduce__(self):
        return (Problem._from_core, (self.core,))

    @property
    def epsilon(self) -> float:
        """ε = 1/T."""
        return 1.0 / self.horizon

    @property
    def states(self) -> int:
        return self.core.states

    @property
    def inputs(self) -> int:
        return self.core.inputs

    @property
    def is_constant(self) -> bool:
        """Whether A, B, Q and R are all constant in τ."""
        return all(c.is_constant for c in (self.A, self.B, self.Q, self.R))

    def at(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The frozen matrices ``(A, B, Q, R)`` at normalized time τ."""
        return self.A(tau), self.B(tau), self.Q(tau), self.R(tau)

    def with_horizon(self, horizon: float) -> Problem:
        """The same coefficients of τ with another horizon T."""
        return Problem.create(self.A, self.B, self.Q, self.R, horizon=horizon, x0=self.x0, xT=self.xT)

    def hamiltonian(self, tau: float) -> np.ndarray:
        """``M_H = [[A, -B R⁻¹ B'], [-Q, -A']]`` at τ, shape (2n, 2n)."""
        return hamiltonian(*self.at(tau))

    def _check_assumptions(self) -> None:
        # Constant coefficients: one Hamiltonian (its eigenvalues are 3 s of n = 1000's checks).
        for tau in (0.0,) if self.is_constant else (0.0, 1.0):
            check_hamiltonian(self.hamiltonian(tau), tau)
        A0, B0, _, _ = self.at(0.0)
        A1, B1, _, _ = self.at(1.0)
        check_stabilizable(A0, B0, "the initial regulator pair (A(0), B(0))")
        check_stabilizable(-A1, -B1, "the terminal regulator's reversed pair (-A(1), -B(1))")


def paper_example(*, epsilon: float | None = None, horizon: float | None = None) -> Problem:
    """The paper's dissipating-mass example.

    ``A(τ) = -(1 + 0.2τ)`` (from ``m(t) = -1/(1 + 0.2t)`` read in normalized
    time), ``B = 1``, ``q = r = 1``, ``x0 = 0.5``, ``xT = 0.9``.

    Parameters
    ----------
    epsilon : float, optional
        ε = 1/T > 0 (default 0.1).
    horizon : float, optional
        T, instead of ``epsilon``.

    Returns
    -------
    Problem

    Raises
    ------
    InvalidArgumentError
        Both given, or ε ≤ 0.

    Examples
    --------
    >>> import sprl
    >>> p = sprl.paper_example(epsilon=0.05)
    >>> p.horizon, p.A(0.0), p.A(1.0)
    (20.0, array([[-1.]]), array([[-1.2]]))
    """
    if epsilon is not None and horizon is not None:
        raise InvalidArgumentError("give epsilon or horizon, not both")
    if horizon is None:
        eps = 0.1 if epsilon is None else as_number(epsilon, "epsilon", low=0.0, low_open=True)
        horizon = 1.0 / eps
    return Problem.create(
        {"polynomial": [[[-1.0]], [[-0.2]]]}, [[1.0]], [[1.0]], [[1.0]], horizon=horizon, x0=[0.5], xT=[0.9]
    )
