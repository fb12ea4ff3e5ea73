"""One learned regulator: policy iteration and certainty equivalence on a
window's rows by the core's learning policy, with the error estimate."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import _core
from .._arrays import as_matrix
from ..display import Tabular, html, markdown
from ..errors import InvalidArgumentError
from ..pycontrol import pair_statespace
from .episode import Episode
from .explore import _gain
from .options import LearningOptions, as_options

ErrorEstimate = _core.ErrorEstimate


def estimate_parts(e: ErrorEstimate) -> dict:
    """A learned gain's error estimate with all its parts, JSON-ready (``total`` is their sum, or the
    disagreement bound when that is larger, or the floor): the one serialization, for ``sprl solve``'s JSON
    and saved controllers' metadata."""
    return {
        "total": e.total,
        "statistical": e.statistical,
        "drift": e.drift,
        "discretization": e.discretization,
        "disagreement": e.disagreement,
        "limited_by": e.limited_by,
    }


def estimate_table(e: ErrorEstimate, how: str) -> str:
    """``ErrorEstimate._repr_markdown_`` / ``_repr_html_`` (``how`` names one): every part of
    :func:`estimate_parts` in one table row, so a notebook shows what the JSON holds."""
    parts = estimate_parts(e)
    header = [k.replace("_", " ") for k in parts]
    return {"markdown": markdown, "html": html}[how](header, [list(parts.values())])


@dataclass(frozen=True)
class WindowTrial:
    """One window and drift model tried: rows, length, whether the drift was
    modelled, and its estimate or why it could not be learned."""

    rows: int
    window: float
    drift: bool
    gain: str
    estimate: ErrorEstimate | None
    error: str | None


@dataclass(frozen=True)
class PairRates:
    """The frozen pair at the regulator's endpoint and its drift rates, with bounds: what the learned
    second-order composite needs of that end.

    Fitted by the pair regression with a linear drift, ``Δx = A∫x + B∫u + A_rate∫s x + B_rate∫s u``
    (s from the endpoint), on the window whose rate bound is smallest (rates need longer windows than
    gains). In the regulator's own time: for the terminal regulator the reversed pair ``(−A(1), −B(1))``,
    whose rates are the forward rates ``dA/dt``, ``dB/dt`` at T.

    Attributes
    ----------
    A, B : ndarray, shapes (n, n), (n, m)
    A_rate, B_rate : ndarray, shapes (n, n), (n, m)
        ``dA/ds`` and ``dB/ds`` at the endpoint (s the regulator's time).
    pair_error, rate_error : float
        Bounds on ``max|[A B] − [A B]*|`` and ``max|[A_rate B_rate] − [A_rate B_rate]*|`` (absolute):
        ``2·(2·standard error + the change under a quadratic drift model)``, the gain estimate's rule.
    rows : int
    window : float
        The window the rates were fitted on.
    """

    A: np.ndarray
    B: np.ndarray
    A_rate: np.ndarray
    B_rate: np.ndarray
    pair_error: float
    rate_error: float
    rows: int
    window: float


@dataclass(frozen=True)
class LearnedRegulator(Tabular):
    """A regulator learned by policy iteration or certainty equivalence, with its error estimate.

    Attributes
    ----------
    K, P : ndarray, shapes (m, n), (n, n)
        Learned gain and value matrix in the paper's forward-time convention, as the model's
        :class:`sprl.Regulator` gives them: ``u = -K x`` and ``K = R⁻¹ B' P`` with the forward
        ``B``. On forward rows ``P = P_a ⪰ 0``; on rows read backwards in time (``time_reversed``,
        the terminal regulator) ``P = P_b ⪯ 0``, the negated value matrix ``P⁺ ⪰ 0`` that policy
        iteration learns for the reversed pair ``(−A(1), −B(1))``. ``K`` is the same in either time.
    error_estimate : ErrorEstimate
        Estimate of ``max|K − K*|/max|K*|`` against the gain that exact data of
        the frozen pair at the window's start (the endpoint) would give:
        ``total = statistical + drift + discretization`` (each part already
        carries a safety factor 2), and at least the fit's first-order bound
        (capped at 1e-8); with ``limited_by`` and ``advice``. The statistical
        part is 4× the largest standard error of K (row-to-row
        errors: integration error, noise, weak excitation); the drift part
        comes from the change of K when the window is shortened and from the
        next drift order; the discretization part from re-simulating at half
        the step, or at twice it where RK4's fourth order is sure (simulated
        data), or from the rows' quadrature twin (recorded data). See the how-to on reading the estimates.
        Not included: errors common to every row (a biased sensor) and the bias
        of noisy regressors.
    iterations, history, rank, condition, k_std_error, relative_residual
        PI diagnostics: solves, relative ‖ΔP‖ per solve, rank of the
        excitation matrix, regressor condition number, standard errors of
        K, the fit's relative residual.
    initial_gain : ndarray, shape (m, n)
        K0 of the first policy.
    initial_gain_source : {"given", "data"}
        Whether K0 was given or designed from the data's frozen pair.
    window : float
        Physical length of the window used; ``rows`` its data rows.
    drift : bool
        Whether the linear drift across the window was modelled.
    trials : tuple of WindowTrial
        The windows the automatic window tried (empty for a fixed window).
    A_estimate, B_estimate : (n, n), (n, m)
        The least-squares frozen pair at the window's start in the rows'
        own time (``(−A(1), −B(1))`` for the terminal regulator),
        drift-corrected with ``drift``; NaN if the data do not identify it.
    time_reversed : bool
        Whether the rows were read backwards in time (:meth:`Episode.reversed`).
    gain : {"pi", "ce"}
        Which estimator gave ``K``: policy iteration or certainty
        equivalence (for ``"ce"``, ``condition``, ``k_std_error`` and
        ``relative_residual`` are the pair regression's).
    alternatives : dict
        Each estimator's :class:`ErrorEstimate` on the returned window and
        drift model, ``{"pi": ..., "ce": ...}``; CE's alone on a window where
        policy iteration was not fitted (too short for it, or after it trailed
        CE's estimate by ``1e4``, ``1e7`` on its first window: its estimates
        are then in ``trials``).
    rates : PairRates or None
        The pair and its drift rates at the endpoint with their bounds (the learned second-order
        composite's data); None when no window identifies a quadratic drift model.
    """

    K: np.ndarray
    P: np.ndarray
    error_estimate: ErrorEstimate
    iterations: int
    history: np.ndarray
    rank: int
    condition: float
    k_std_error: np.ndarray
    relative_residual: float
    initial_gain: np.ndarray
    initial_gain_source: str
    window: float
    rows: int
    drift: bool
    trials: tuple
    A_estimate: np.ndarray
    B_estimate: np.ndarray
    gain: str = "pi"
    alternatives: dict = field(default_factory=dict)
    rates: PairRates | None = None
    time_reversed: bool = False

    #: The columns of the notebook table (``_repr_markdown_``, ``_repr_html_``).
    TABLE = ("gain", "K", "estimate", "limited by", "window", "rows", "drift model", "K0")

    def _row(self) -> list:
        e = self.error_estimate
        return [self.gain, self.K, e.total, e.limited_by, self.window, self.rows, self.drift, self.initial_gain_source]

    def _table(self):
        return self.TABLE, [self._row()]

    def pair_statespace(self, *, name: str | None = None):
        """The estimated frozen pair as a python-control ``StateSpace`` (C = I, D = 0); see
        :func:`sprl.pycontrol.pair_statespace`."""
        return pair_statespace(self, name=name)


def keyword_weights(where: str, args: tuple, Q: Any, R: Any) -> tuple:
    """``(Q, R)`` from the keywords, or from the deprecated positional form (with a ``FutureWarning``):
    every learning entry point takes the weights by keyword."""
    if args:
        if len(args) != 2 or Q is not None or R is not None:
            raise InvalidArgumentError(f"{where} takes the weights as Q= and R= (got {len(args)} extra positional)")
        warnings.warn(
            f"{where}(..., Q, R) with positional weights is deprecated; pass Q= and R= by keyword",
            FutureWarning,
            stacklevel=3,
        )
        Q, R = args
    if Q is None or R is None:
        raise InvalidArgumentError(f"{where} needs the weights Q= and R=")
    return Q, R


def learn_regulator(
    ep: Episode, *args, Q=None, R=None, initial_gain=None, options: LearningOptions = LearningOptions()
) -> LearnedRegulator:
    """Off-policy policy iteration on the rows of ``ep``, with an error estimate.

    The learning policy is the Rust core's: each drift model (``options.drift``) on each window
    (``options.window``, or the automatic windows up to ``options.max_window``), from K0 (given, or the
    stabilizing Riccati root of the data's estimated frozen pair); every learned gain must make its
    window's estimated loop ``Â − B̂K`` Hurwitz; fits that disagree beyond their estimates have their
    estimates raised (the ``disagreement`` part); the fit with the smallest estimate is returned (the drift
    model unless the frozen one's is below a quarter of it) and accepted by ``max_error``.

    Parameters
    ----------
    ep : Episode
        Rows in the regulator's own time, starting at its endpoint (use
        :meth:`Episode.reversed` for the terminal regulator).
    *args : (Q, R), deprecated
        The weights positionally, as before: a ``FutureWarning``; pass ``Q=`` and ``R=``.
    Q, R : array_like, shapes (n, n), (m, m)
        The regulator's weights, by keyword as in every learning entry point.
    initial_gain : (m, n), optional
        K0; it must stabilize the data's estimated frozen pair. If absent, the
        stabilizing Riccati root of that pair.

    Raises
    ------
    ExcitationError
        Too few rows, or ``[Ixx, Ixu]`` rank deficient to the data's accuracy.
    DivergenceError
        K0 does not stabilize the estimated pair, no stabilizing K0 can be
        derived, or the learned gain does not stabilize it (naming the mode).
    NoConvergenceError
        ``max_iter`` reached.
    AccuracyError
        The estimated gain error exceeds ``options.max_error``.

    Returns
    -------
    LearnedRegulator
        ``K`` (m, n), ``P`` (n, n), the :class:`ErrorEstimate` and the diagnostics.

    Examples
    --------
    On a time-invariant plant the learned gain equals the ARE gain:

    >>> import numpy as np, sprl
    >>> A, B = [[0, 1], [-1, -0.5]], [[0], [1]]
    >>> ep = sprl.explore(sprl.Plant.from_matrices(A, B), t1=10.0, x0=[1.0, 0.0])
    >>> reg = sprl.learn_regulator(ep, Q=np.eye(2), R=1.0)
    >>> K, S, E = sprl.lqr(A, B, np.eye(2), 1.0)
    >>> bool(np.max(np.abs(reg.K - K)) <= reg.error_estimate.total * np.max(np.abs(K)))
    True
    """
    Q, R = keyword_weights("learn_regulator", args, Q, R)
    options = as_options(options)
    return _learn(ep, Q, R, initial_gain, options, options.learn_options())


def _learn(ep: Episode, Q, R, initial_gain, options: LearningOptions, core_options: Any) -> LearnedRegulator:
    n, m = ep.states, ep.inputs
    Q = as_matrix(Q, "Q", shape=(n, n))
    R = as_matrix(R, "R", shape=(m, m))
    k0 = None if initial_gain is None else _gain(initial_gain, m, n, "initial gain K0")
    res = _core.learn_regulator(ep.core, Q, R, k0, core_options)
    pi = res.pi
    if res.pair is None:
        A_est, B_est = np.full((n, n), np.nan), np.full((n, m), np.nan)
    else:
        A_est, B_est = res.pair
    return LearnedRegulator(
        K=pi.K,
        # The reversed problem's root P⁺ ⪰ 0 is the paper's P_b = -P⁺ in forward time.
        P=-pi.P if ep.time_reversed else pi.P,
        error_estimate=res.estimate,
        iterations=pi.iterations,
        history=pi.history,
        rank=pi.rank,
        condition=pi.condition,
        k_std_error=pi.k_std_error,
        relative_residual=pi.relative_residual,
        initial_gain=res.initial_gain,
        initial_gain_source=res.initial_gain_source,
        window=res.window,
        rows=res.rows,
        drift=res.drift,
        trials=tuple(WindowTrial(*t) for t in res.trials),
        A_estimate=A_est,
        B_estimate=B_est,
        gain=res.method,
        alternatives=dict(res.alternatives),
        rates=None if res.rates is None else PairRates(*res.rates),
        time_reversed=ep.time_reversed,
    )
