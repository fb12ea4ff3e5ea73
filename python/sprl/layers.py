"""Boundary-layer decomposition (the paper's Section III): the initial
regulator at τ = 0 and the terminal regulator at τ = 1 in reversed time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InvalidArgumentError
from .problem import Problem
from .riccati import lqr

__all__ = ["Regulator", "initial_regulator", "terminal_regulator", "regulator_from_matrices"]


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
