"""Algebraic Riccati equations and the standing assumptions they need.

``lqr`` solves ``A'S + SA - SBR⁻¹B'S + Q = 0`` for the stabilizing root with
:func:`scipy.linalg.solve_continuous_are` and returns ``(K, S, E)`` as
python-control's ``lqr`` does. The checks below are the
assumptions of the method at a frozen time: the Hamiltonian has no
eigenvalues on the imaginary axis, and a pair is stabilizable (PBH test).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack, qr, solve_continuous_are

from . import _core
from ._arrays import as_matrix, statespace_matrices
from .errors import AssumptionError, InvalidArgumentError, NonFiniteError, ShapeError

__all__ = ["lqr", "hamiltonian", "check_hamiltonian", "check_stabilizable", "ARE_RESIDUAL"]

# the largest relative ARE residual lqr accepts from scipy (see lqr's Notes)
ARE_RESIDUAL = _core.ARE_RESIDUAL


def lqr(*args, N=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear-quadratic regulator, in python-control's convention: ``lqr(A, B, Q, R[, N])`` or
    ``lqr(sys, Q, R[, N])`` for a continuous-time state-space system (python-control's or scipy's).

    Solves ``A'S + SA - SBR⁻¹B'S + Q = 0`` for the stabilizing root with
    :func:`scipy.linalg.solve_continuous_are`, the gain of ``u = -Kx``
    minimizing ``∫ x'Qx + u'Ru dt`` (sprl's costs carry a ½ in front, which
    changes neither S's role nor K).

    Parameters
    ----------
    *args : ``(A, B, Q, R[, N])`` or ``(sys, Q, R[, N])``
        ``A, B, Q, R`` of shapes (n, n), (n, m), (n, n), (m, m): scalars are
        1 × 1 matrices and a 1-D B is a column; Q and R are used through their
        symmetric parts; R must be positive definite. ``sys`` instead of A and
        B: anything with ``A`` and ``B`` attributes and a continuous time base
        (``dt`` 0 or None), ``control.StateSpace`` or ``scipy.signal.StateSpace``.
    N : (n, m), optional
        The cross weight of ``∫ x'Qx + u'Ru + 2x'Nu dt`` (positionally, the fifth
        argument); ``[[Q, N], [N', R]]`` must be positive semidefinite.

    Returns
    -------
    K : (m, n)
        ``K = R⁻¹(B'S + N')``.
    S : (n, n)
        The stabilizing root, symmetric.
    E : (n,)
        The closed-loop eigenvalues, of ``A - BK``.

    Raises
    ------
    ShapeError
        Inconsistent shapes.
    NonFiniteError
        NaN or infinite entries.
    InvalidArgumentError
        R not positive definite.
    AssumptionError
        No stabilizing solution (an unstabilizable pair, or a mode of A on the
        imaginary axis that Q does not see), or scipy's root fails the checks
        below (weights too badly scaled for the solver).

    Notes
    -----
    The root is checked, not trusted: scipy's root is polished by Newton–Kleinman
    steps in the Rust core, then ``A - BK`` must be Hurwitz, S semidefinite and
    the ARE's relative residual ``‖A'S + SA - SBR⁻¹B'S + Q‖ / (2‖A'S‖ + ‖SBR⁻¹B'S‖ + ‖Q‖)``
    at rounding level for the problem's conditioning (``1e3 ε ‖F‖/sep(F)``, and at
    least ``1e-8``). scipy's own root can miss that (with ``R = 1e-308`` it
    returns ``S = 0``; on some well-posed n = 8 pairs its residual is 2e-8).

    Examples
    --------
    The scalar closed form ``S = r(a + √(a² + b²q/r))/b²``, here ``1 + √2`` for
    the unstable ``a = 1`` and ``b = q = r = 1``:

    >>> import sprl
    >>> K, S, E = sprl.lqr(1.0, 1.0, 1.0, 1.0)
    >>> round(float(S[0, 0]), 6), round(float(E[0].real), 6)
    (2.414214, -1.414214)
    """
    A, B, Q, R, N = _lqr_arguments(args, N)
    A = as_matrix(A, "A")
    n = A.shape[0]
    B = as_matrix(B, "B")
    m = B.shape[1]
    if A.shape != (n, n) or B.shape[0] != n:
        raise ShapeError(f"A {A.shape} and B {B.shape} need shapes (n, n) and (n, m)")
    Q = as_matrix(Q, "Q", shape=(n, n))
    R = as_matrix(R, "R", shape=(m, m))
    for name, v in (("A", A), ("B", B), ("Q", Q), ("R", R)):
        if not np.all(np.isfinite(v)):
            raise NonFiniteError(f"{name} contains NaN or infinity; pass finite values only")
    Q, R = 0.5 * (Q + Q.T), 0.5 * (R + R.T)
    r_min = np.linalg.eigvalsh(R).min()
    if not r_min > 0:
        raise InvalidArgumentError(
            f"R must be positive definite (its smallest eigenvalue is {r_min:.3g}); "
            "use a positive definite control weight"
        )
    A_given = A
    if N is not None:
        N = as_matrix(N, "N", shape=(n, m))
        if not np.all(np.isfinite(N)):
            raise NonFiniteError("N contains NaN or infinity; pass finite values only")
        joint = np.block([[Q, N], [N.T, R]])
        low = np.linalg.eigvalsh(joint).min()
        if low < -1e-12 * max(np.abs(joint).max(), 1.0):
            raise InvalidArgumentError(
                f"the joint weight [[Q, N], [N', R]] must be positive semidefinite (its smallest eigenvalue is "
                f"{low:.3g}); make N smaller or Q larger"
            )
        # u = v - R⁻¹N'x removes the cross term: (A - BR⁻¹N', B, Q - NR⁻¹N', R).
        A = A - B @ np.linalg.solve(R, N.T)
        Q = Q - N @ np.linalg.solve(R, N.T)
        Q = 0.5 * (Q + Q.T)
    try:
        with np.errstate(under="ignore"):  # scipy's symmetry test takes np.spacing of tiny norms: harmless
            S = solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise AssumptionError(
            f"the algebraic Riccati equation has no stabilizing solution: {exc}; "
            "check that (A, B) is stabilizable and (A, Q) detectable"
        ) from None
    if not np.all(np.isfinite(S)):
        raise AssumptionError("solve_continuous_are returned a non-finite root; rescale A, B, Q or R")
    try:
        K, S, _, _ = _core.polish_care(A, B, Q, R, S)
    except AssumptionError as exc:
        raise AssumptionError(
            f"solve_continuous_are returned a root that is not the stabilizing solution, and Newton steps do not "
            f"make it one ({exc}); make (A, Q) detectable, or rescale Q and R (R's smallest eigenvalue "
            f"{r_min:.3g}, ‖Q‖ = {np.linalg.norm(Q, 1):.3g})"
        ) from None
    if N is not None:
        K = K + np.linalg.solve(R, N.T)
    E = np.linalg.eigvals(A_given - B @ K)
    return K, S, E


def _lqr_arguments(args: tuple, N) -> tuple:
    """``(A, B, Q, R, N)`` from python-control's two calling forms."""
    if len(args) in (3, 4) and hasattr(args[0], "A") and hasattr(args[0], "B"):
        system, *weights = args
        args = (*statespace_matrices(system), *weights)
    if len(args) == 5:
        if N is not None:
            raise InvalidArgumentError("pass the cross weight N once: as the fifth argument or as N=")
        *args, N = args
    if len(args) != 4:
        raise InvalidArgumentError(
            f"lqr takes (A, B, Q, R[, N]) or (sys, Q, R[, N]); got {len(args)} positional arguments"
        )
    return (*args, N)


def hamiltonian(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``M_H = [[A, -B R⁻¹ B'], [-Q, -A']]``, shape (2n, 2n)."""
    S = B @ np.linalg.solve(R, B.T)
    return np.block([[A, -S], [-Q, -A.T]])


def check_hamiltonian(H: np.ndarray, tau: float, *, rtol: float = 1e-9) -> None:
    """Raises :class:`AssumptionError` if ``M_H`` has eigenvalues on the imaginary axis."""
    try:
        ev = np.linalg.eigvals(H)
    except np.linalg.LinAlgError:
        raise AssumptionError(
            f"the Hamiltonian M_H at tau = {tau:g} cannot be decomposed (its entries overflow "
            "double precision); rescale A, B, Q or R"
        ) from None
    scale = max(np.abs(ev).max(), 1.0)
    close = ev[np.abs(ev.real) <= rtol * scale]
    if close.size:
        raise AssumptionError(
            f"the Hamiltonian M_H at tau = {tau:g} has eigenvalues on the imaginary axis "
            f"({np.round(close, 6).tolist()}); the boundary layers do not separate. Make (A, B) "
            "stabilizable and (A, Q) detectable, e.g. with Q positive definite"
        )


def check_stabilizable(A: np.ndarray, B: np.ndarray, what: str, *, rtol: float = 1e-9) -> None:
    """PBH test: ``rank[A - λI, B] = n`` for every eigenvalue with Re λ >= 0.

    An SVD per eigenvalue is O(n⁴) when most are unstable (the terminal pair of a stable plant: 10 s at
    n = 300), so the test runs only at the eigenvalues that a staircase reduction (orthogonal, O(n³))
    leaves outside the controllable subspace, with a rank tolerance looser than the test's: those
    candidates contain every mode the test can refuse, and the test itself is unchanged."""
    n = A.shape[0]
    try:
        eigenvalues = np.linalg.eigvals(A)
    except np.linalg.LinAlgError:
        raise AssumptionError(f"{what}: A cannot be decomposed (its entries overflow); rescale A or B") from None
    unstable = eigenvalues[eigenvalues.real >= -rtol * np.maximum(1.0, np.abs(eigenvalues))]
    if unstable.size == 0:
        return
    block = _uncontrollable_block(A, B, STAIRCASE_RTOL)
    if block.shape[0] == 0:
        return
    # The block's eigenvalues are A's to the size of the couplings the reduction dropped: test A's own
    # eigenvalues nearest to them.
    candidates = {int(np.argmin(np.abs(unstable - mu))) for mu in np.linalg.eigvals(block)}
    for lam in unstable[sorted(candidates)]:
        M = np.hstack([A - lam * np.eye(n), B])
        s = np.linalg.svd(M, compute_uv=False)
        if s[-1] <= rtol * max(s[0], 1.0):
            raise AssumptionError(
                f"{what} is not stabilizable: the mode at eigenvalue {complex(lam):.6g} cannot be "
                "moved by the input. Change B or the coefficients"
            )


#: The staircase's rank tolerance, relative to ``max(‖[A, B]‖_F, 1)``: looser than the PBH test's 1e-9, so
#: that every mode the test refuses is among its candidates (a weakly moved mode only costs an SVD).
STAIRCASE_RTOL = 1e-6


def _uncontrollable_block(A: np.ndarray, B: np.ndarray, rtol: float) -> np.ndarray:
    """The trailing block of the staircase form ``U'AU``, ``U'B`` (Van Dooren's reduction with pivoted
    Householder QR): its eigenvalues are the modes the input does not move, to the couplings below
    ``rtol · max(‖[A, B]‖_F, 1)`` that the rank decisions dropped; an empty block when (A, B) is controllable."""
    n = A.shape[0]
    tol = rtol * max(float(np.linalg.norm(np.hstack([A, B]))), 1.0)
    A = np.array(A, dtype=float, order="F")
    inputs, k = np.array(B, dtype=float), 0
    while k < n:
        (raw, tau), R, _ = qr(inputs, mode="raw", pivoting=True)
        diag = np.abs(np.diag(R)) if R.size else np.zeros(0)
        r = int(np.sum(diag > tol))
        if r == 0:
            break
        # Rotate the states k: by Q (rows by Q', columns by Q) with the reflectors, O(n (n - k) r).
        lwork = 64 * n
        raw = raw[:, : tau.size]
        A[k:, :] = lapack.dormqr("L", "T", raw, tau, A[k:, :], lwork)[0]
        A[:, k:] = lapack.dormqr("R", "N", raw, tau, A[:, k:], lwork)[0]
        if k + r >= n:
            return np.zeros((0, 0))
        inputs, k = A[k + r :, k : k + r], k + r
    return A[k:, k:]
