"""Boundary-layer decomposition (the paper's Section III): the initial
regulator at τ = 0 and the terminal regulator at τ = 1 in reversed time, and
each layer's first correction for the second-order composite (issue 22):
:class:`EndCoefficients` and :func:`layer_correction`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from . import _core
from ._arrays import as_matrix
from .errors import InvalidArgumentError
from .problem import Problem
from .riccati import lqr

__all__ = [
    "Regulator",
    "initial_regulator",
    "terminal_regulator",
    "regulator_from_matrices",
    "EndCoefficients",
    "LayerCorrection",
    "layer_correction",
    "SIDES",
]

#: The two boundary layers, by the end of the horizon they sit at.
SIDES = {"initial": 0.0, "terminal": 1.0}


@dataclass(frozen=True)
class Regulator:
    """A boundary-layer regulator.

    Attributes
    ----------
    name : {"initial", "terminal"}
    tau : float
        0 for the initial, 1 for the terminal regulator.
    A, B, Q, R : ndarray
        Frozen matrices at ``tau`` (for the terminal regulator the *forward-time*
        ``A(1)``, ``B(1)``; its reversed pair is ``(-A, -B)``).
    P : ndarray, shape (n, n)
        ``P_a(0) ⪰ 0`` (stabilizing ARE root) or ``P_b(1) ⪯ 0`` (anti-stabilizing root).
    K : ndarray, shape (m, n)
        ``K = R⁻¹ B' P``; ``u = -K x``.
    closed_loop : ndarray, shape (n, n)
        ``A - B K`` in forward time: Hurwitz for the initial layer, anti-Hurwitz for the terminal one.
    """

    name: str
    tau: float
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    K: np.ndarray
    closed_loop: np.ndarray


def regulator_from_matrices(name: str, A, B, Q, R) -> Regulator:
    """The initial (forward) or terminal (reversed-time) regulator of a frozen pair.

    Raises
    ------
    InvalidArgumentError
        ``name`` is neither ``"initial"`` nor ``"terminal"``.
    AssumptionError
        The (reversed) pair has no stabilizing ARE solution.
    """
    A, B, Q, R = (np.asarray(v, dtype=float) for v in (A, B, Q, R))
    if name == "initial":
        K, P, _ = lqr(A, B, Q, R)
        tau = 0.0
    elif name == "terminal":
        # K_b is the LQR gain of the reversed pair (-A, -B); P_b = -P⁺(-A, -B).
        K, P_rev, _ = lqr(-A, -B, Q, R)
        P = -P_rev
        tau = 1.0
    else:
        raise InvalidArgumentError(f"name must be 'initial' or 'terminal', got {name!r}")
    return Regulator(name, tau, A, B, Q, R, P, K, A - B @ K)


def initial_regulator(problem: Problem) -> Regulator:
    """The initial regulator: frozen plant at τ = 0, cost over [0, ∞).

    ``P_a(0)`` is the stabilizing root of ``A'P + PA - PSP + Q = 0`` at τ = 0 and
    ``K_a = R(0)⁻¹ B(0)' P_a(0)``.

    Parameters
    ----------
    problem : Problem

    Returns
    -------
    Regulator
        ``K`` (m, n), ``P`` (n, n) ⪰ 0 and the Hurwitz ``closed_loop = A(0) - B(0)K``.

    Raises
    ------
    AssumptionError
        ``(A(0), B(0))`` is not stabilizable (no stabilizing root).

    Examples
    --------
    >>> import sprl
    >>> ra = sprl.initial_regulator(sprl.paper_example(epsilon=0.1))
    >>> ra.K, ra.closed_loop
    (array([[0.41421356]]), array([[-1.41421356]]))
    """
    return regulator_from_matrices("initial", *problem.at(0.0))


def terminal_regulator(problem: Problem) -> Regulator:
    """The terminal regulator: frozen plant at τ = 1 in reversed time β = T - t.

    ``dx_b/dβ = -A(1) x_b - B(1) u_b``; ``P_b(1) ⪯ 0`` is the anti-stabilizing root
    ``-P⁺(-A(1), -B(1))`` and ``K_b = R(1)⁻¹ B(1)' P_b(1)``.

    Parameters
    ----------
    problem : Problem

    Returns
    -------
    Regulator
        ``K`` (m, n), ``P`` (n, n) ⪯ 0 and the anti-Hurwitz ``closed_loop = A(1) - B(1)K``.

    Raises
    ------
    AssumptionError
        ``(-A(1), -B(1))`` is not stabilizable.

    Examples
    --------
    >>> import sprl
    >>> rb = sprl.terminal_regulator(sprl.paper_example(epsilon=0.1))
    >>> rb.K, rb.P, rb.closed_loop
    (array([[-2.76204994]]), array([[-2.76204994]]), array([[1.56204994]]))
    """
    return regulator_from_matrices("terminal", *problem.at(1.0))


@dataclass(frozen=True)
class EndCoefficients:
    """The coefficients at one end of the horizon and their rates: what the second-order composite needs
    of that end.

    Attributes
    ----------
    A, B, Q, R : ndarray
        Frozen at τ = 0 (the initial end) or τ = 1 (the terminal end), in forward time.
    A_rate, B_rate, Q_rate, R_rate : ndarray
        Their rates in physical time, ``dA/dt = ε dA/dτ`` and so on, in forward time. From a model,
        :meth:`of`; from data, the learned drift of the end's window (:meth:`LearningResult.composite_gains`).
    """

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    A_rate: np.ndarray
    B_rate: np.ndarray
    Q_rate: np.ndarray
    R_rate: np.ndarray

    FIELDS: ClassVar[tuple] = ("A", "B", "Q", "R", "A_rate", "B_rate", "Q_rate", "R_rate")

    def __post_init__(self):
        for name in self.FIELDS:
            object.__setattr__(self, name, as_matrix(getattr(self, name), name))

    @classmethod
    def of(cls, problem: Problem, side: str) -> EndCoefficients:
        """The model's coefficients at the ``"initial"`` (τ = 0) or ``"terminal"`` (τ = 1) end, with their
        rates: the core differentiates each coefficient's representation exactly (divided by T), so
        constants and polynomials give exact rates and a tabulated expression or callable its spline's
        (about 1e-7 relative on the default grid; refine it for more).

        >>> import sprl
        >>> end = sprl.EndCoefficients.of(sprl.paper_example(epsilon=0.1), "terminal")
        >>> end.A, end.A_rate
        (array([[-1.2]]), array([[-0.02]]))
        """
        _check_side(side)
        if not isinstance(problem, Problem):
            raise InvalidArgumentError(f"problem must be an sprl.Problem, got {type(problem).__name__}")
        return cls(*problem.core.end_coefficients(SIDES[side]))

    def astuple(self) -> tuple:
        """The eight matrices in :attr:`FIELDS` order (the core's layout)."""
        return tuple(getattr(self, name) for name in self.FIELDS)


@dataclass(frozen=True)
class LayerCorrection:
    """One boundary layer's first-order correction (the method page's "Second order" section).

    Attributes
    ----------
    side : {"initial", "terminal"}
    P0 : ndarray, shape (n, n)
        The frozen root at the end: stabilizing (initial) or anti-stabilizing (terminal).
    P_rate : ndarray, shape (n, n)
        ``dP₀/dt = ε dP₀/dτ``, from ``F₀'Ṗ₀ + Ṗ₀F₀ = −(Ȧ'P₀ + P₀Ȧ − P₀ṠP₀ + Q̇)``, ``F₀ = A − SP₀``.
    P1 : ndarray, shape (n, n)
        ``εP₁``, from ``F₀'X + XF₀ = −Ṗ₀``: the slow Riccati solution is ``P₀(τ) + εP₁(τ) + O(ε²)``.
    K_rate, K1 : ndarray, shape (m, n)
        ``dK₀/dt`` and ``εK₁ = R⁻¹B'(εP₁)``: the layer's gain is ``K₀ + K1 ± s K_rate`` at ``s`` from its end.
    """

    side: str
    P0: np.ndarray
    P_rate: np.ndarray
    P1: np.ndarray
    K_rate: np.ndarray
    K1: np.ndarray


def layer_correction(end: EndCoefficients, side: str) -> LayerCorrection:
    """The ``"initial"`` or ``"terminal"`` layer's correction from its end's coefficients and rates.

    >>> import sprl
    >>> p = sprl.paper_example(epsilon=0.1)
    >>> c = sprl.layer_correction(sprl.EndCoefficients.of(p, "initial"), "initial")
    >>> round(float(c.P_rate[0, 0]), 6), round(float(c.P1[0, 0]), 6)
    (-0.005858, -0.002071)
    """
    if not isinstance(end, EndCoefficients):
        raise InvalidArgumentError(f"end must be an EndCoefficients, got {type(end).__name__}")
    _check_side(side)
    return LayerCorrection(side, *_core.layer_correction(end.astuple(), side))


def _check_side(side) -> None:
    if not (isinstance(side, str) and side in SIDES):
        raise InvalidArgumentError(f"side must be 'initial' or 'terminal', got {side!r}")
