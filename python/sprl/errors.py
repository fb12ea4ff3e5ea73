"""Exception hierarchy of sprl.

Every failure that input can cause raises a subclass of :class:`SprlError`.
Each typed error of the Rust core maps onto exactly one class here:

| Rust ``SprlError`` variant | Python class |
|---|---|
| ``DimensionMismatch`` | :class:`ShapeError` |
| ``NonFinite`` | :class:`NonFiniteError` |
| ``InvalidArgument`` | :class:`InvalidArgumentError` |
| ``NotPositiveDefinite`` | :class:`NotPositiveDefiniteError` |
| ``RankDeficient`` | :class:`ExcitationError` |
| ``Divergence`` | :class:`DivergenceError` |
| ``NoConvergence`` | :class:`NoConvergenceError` |
| ``Accuracy`` | :class:`AccuracyError` |
| ``OutOfMemory`` | :class:`OutOfMemoryError` |
| (a caught panic) | :class:`InternalError` |
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "SprlError",
    "InvalidProblemError",
    "ShapeError",
    "NonFiniteError",
    "InvalidArgumentError",
    "NotPositiveDefiniteError",
    "ExpressionError",
    "ProblemFileError",
    "AssumptionError",
    "ExcitationError",
    "ConvergenceError",
    "DivergenceError",
    "NoConvergenceError",
    "AccuracyError",
    "OutOfMemoryError",
    "InternalError",
    "LEARNING_ERRORS",
]


#: Longest error message: longer ones (an input echoed back) are cut in the middle.
MAX_MESSAGE = 1000


class SprlError(Exception):
    """Base class of every error sprl raises on purpose. Its message is at most
    :data:`MAX_MESSAGE` characters: a longer one keeps its start and end."""

    def __init__(self, *args):
        if len(args) == 1 and isinstance(args[0], str) and len(args[0]) > MAX_MESSAGE:
            text = args[0]
            cut = len(text) - MAX_MESSAGE + 60
            args = (f"{text[: MAX_MESSAGE - 260]} ... ({cut} characters cut) ... {text[-200:]}",)
        super().__init__(*args)

    def __reduce__(self):
        # An explicit reduction (class, message, the typed fields): pickling helpers that rebuild exceptions
        # by __new__ (tblib, which Dask installs) cannot do so for a MemoryError subclass.
        return type(self), self.args, self.__dict__ or None


class InvalidProblemError(SprlError, ValueError):
    """Invalid problem data or arguments (also a :class:`ValueError`)."""


class ShapeError(InvalidProblemError):
    """An array has the wrong shape."""


class NonFiniteError(InvalidProblemError):
    """An input (or a simulated state) holds NaN or infinity."""


class InvalidArgumentError(InvalidProblemError):
    """A scalar option is out of range, e.g. ``substeps = 0``."""


class NotPositiveDefiniteError(InvalidProblemError):
    """A weight that must be symmetric positive definite (R) is not."""


class ExpressionError(InvalidProblemError):
    """An expression string uses something outside the whitelist."""


class ProblemFileError(InvalidProblemError):
    """A TOML problem file is malformed or has unknown keys."""


class AssumptionError(SprlError):
    """A standing assumption of the method fails: the Hamiltonian has
    eigenvalues on the imaginary axis, or a frozen pair is not stabilizable."""


class ExcitationError(SprlError):
    """Assumption 3 fails: ``rank[Ixx, Ixu] < n(n+1)/2 + mn`` (``regressor ==
    "policy iteration"``), or the frozen pair's regressor ``[∫x, ∫u]`` is short
    of ``n + m`` per drift order (``regressor == "pair"``: then neither policy
    iteration nor certainty equivalence can be fitted).

    Attributes ``regressor``, ``rank``, ``needed``, ``rows`` and ``rtol`` give the numbers.
    ``unexcited`` names what the rows never move when the pair's regressor is short:
    ``(w, v)``, arrays of shapes (n,) and (m,) with largest entry 1, such that
    ``w @ x + v @ u`` stays zero on every row (e.g. ``x[4] - x[5]`` for two
    states the input cannot move, started equal); otherwise None.
    """

    regressor: str
    rank: int
    needed: int
    rows: int
    rtol: float
    unexcited: tuple[np.ndarray, np.ndarray] | None = None


class ConvergenceError(SprlError):
    """Policy iteration did not produce a trustworthy gain."""


class DivergenceError(ConvergenceError):
    """Policy iteration left the stabilizing set: K0 did not stabilize."""

    iteration: int


class NoConvergenceError(ConvergenceError):
    """Policy iteration hit ``max_iter`` before its stopping test fired."""

    iterations: int
    last_change: float
    tol: float


class AccuracyError(SprlError):
    """A learned gain's estimated relative error exceeds ``max_error``.

    Attributes
    ----------
    estimate : sprl.ErrorEstimate
        The estimate: ``total``, its ``statistical`` and ``drift`` parts,
        ``limited_by`` (``"noise"``, ``"excitation"``, ``"drift"``, ``"step"``, ``"disagreement"`` or
        ``"misfit"``: noise-free rows that the model does not fit) and ``advice`` (what to change).
    max_error : float
    window : float
        Physical length of the best window tried.
    """

    estimate: object
    max_error: float
    window: float


class OutOfMemoryError(SprlError, MemoryError):
    """A buffer the computation needs could not be allocated, or would not fit in what the machine has
    left (also a :class:`MemoryError`). ``bytes`` says how large it was; ``available``, when the
    computation was refused before it started, how many bytes the machine had left for it (its
    available memory or the process's address-space limit, less a reserve), else None."""

    bytes: int
    available: int | None = None


class InternalError(SprlError):
    """A bug in sprl (a caught Rust panic). Please report it."""


#: Learning failures of the data, not of the input: the data could not support a gain to ``max_error``
#: (or policy iteration a stabilizing one). A regulator that fails with one of these is reported as such
#: (:attr:`sprl.LearningResult.terminal_error`) while the other is delivered; invalid input still raises.
LEARNING_ERRORS = (ExcitationError, AccuracyError, ConvergenceError, NonFiniteError)
