"""Model-free learning of both boundary-layer regulators (the paper's
Section IV, off-policy policy iteration of Jiang & Jiang 2012).

One exploration episode runs on the black-box plant under the behaviour
input ``u = -K_e x + e(t)``, with ``e`` a sum of sinusoids of random
frequencies. The initial regulator is learned from ``[0, t_w]``; the
terminal regulator from ``[T - t_w, T]`` read backwards in time, which is
exactly the data of the reversed pair ``(-A(1), -B(1))``. Policy iteration
runs in the Rust core.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import _core
from ._arrays import as_matrix
from .composite import CompositeGains
from .errors import AssumptionError, DivergenceError, ExcitationError, InvalidArgumentError, NonFiniteError, ShapeError
from .problem import Problem
from .riccati import lqr

#: Default physical length of each learning window (capped at T/2 for short horizons).
DEFAULT_WINDOW = 2.0

__all__ = ["DEFAULT_WINDOW", "LearningOptions", "Episode", "LearnedRegulator", "LearningResult", "explore",
           "learn_regulator", "learn_regulators", "learn_from_recorded", "rows_from_samples", "estimate_pair"]


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)) \
        and math.isfinite(float(v))


@dataclass(frozen=True)
class LearningOptions:
    """Options of the learning pipeline (the ``[learning]`` table of a problem file).

    Attributes
    ----------
    window : float or "auto", optional
        Physical length of each data window (default 2.0, or T/2 when T < 4).
        ``"auto"`` grows it interval by interval until the rank condition holds
        with ``row_margin`` times the unknowns in rows (Algorithm 1's data
        loop), up to ``max_window``.
    interval : float
        δt: one data row per interval.
    substeps : int
        RK4 steps per interval.
    sines, amplitude, max_frequency, seed
        Exploration ``e_j(t) = amplitude Σ_l sin(ω_l t + φ_l)``, ω uniform in
        ``[-max_frequency, max_frequency]`` rad/s, φ uniform in [0, 2π).
    initial_gain, terminal_gain : array (m, n), optional
        K0 of each policy iteration; derived from the window's data when absent.
    exploration_gain : array (m, n), optional
        Behaviour feedback ``K_e`` during the episode (default 0).
    tol, max_iter, rank_rtol
        Policy-iteration stopping test and rank tolerance.
    row_margin, max_window
        ``window = "auto"``: rows wanted per unknown, and the longest window.
    """

    window: float | str | None = None
    interval: float = 0.01
    substeps: int = 10
    sines: int = 100
    amplitude: float = 0.1
    max_frequency: float = 50.0
    seed: int = 0
    initial_gain: np.ndarray | None = None
    terminal_gain: np.ndarray | None = None
    exploration_gain: np.ndarray | None = None
    tol: float = 1e-10
    max_iter: int = 50
    rank_rtol: float = 1e-6
    row_margin: float = 2.0
    max_window: float | None = None

    def __post_init__(self):
        self.check()

    def check(self) -> None:
        """Checks option types and the ranges of the options the core never sees.

        Raises
        ------
        InvalidArgumentError
            Naming the option and what it must be. The numeric options the
            core consumes (interval, substeps, tol, max_iter, rank_rtol) are
            checked by the core's own rules.
        """
        def bad(msg):
            raise InvalidArgumentError(f"[learning] {msg}")
        if self.window is not None and self.window != "auto":
            if not (_is_real(self.window) and self.window > 0):
                bad(f"window must be a positive number or 'auto', got {self.window!r}")
        for k in ("substeps", "sines", "max_iter", "seed"):
            if not _is_int(getattr(self, k)):
                bad(f"{k} must be an integer, got {getattr(self, k)!r}")
        for k in ("interval", "amplitude", "max_frequency", "tol", "rank_rtol", "row_margin"):
            if not _is_real(getattr(self, k)):
                bad(f"{k} must be a finite number, got {getattr(self, k)!r}")
        if self.sines < 0:
            bad(f"sines must be >= 0, got {self.sines}")
        if self.seed < 0:
            bad(f"seed must be >= 0, got {self.seed}")
        if self.amplitude < 0 or self.max_frequency < 0:
            bad("amplitude and max_frequency must be >= 0")
        if self.row_margin < 1:
            bad(f"row_margin must be >= 1 (rows per unknown), got {self.row_margin!r}")
        if self.max_window is not None and not (_is_real(self.max_window) and self.max_window > 0):
            bad(f"max_window must be a positive number, got {self.max_window!r}")
        try:
            _core.check_learning_options(interval=float(self.interval), substeps=int(self.substeps),
                                         tol=float(self.tol), max_iter=int(self.max_iter),
                                         rank_rtol=float(self.rank_rtol))
        except InvalidArgumentError as exc:
            raise InvalidArgumentError(f"[learning] {exc}") from None


@dataclass(frozen=True)
class Episode:
    """Data rows of one exploration run (row k covers ``[t[k], t[k+1]]``).

    Attributes
    ----------
    t : (N+1,) ; x : (N+1, n) ; u : (N+1, m)
    dxx, ixx : (N, n(n+1)/2)  vech of ``x x'|`` and ``∫x x' dt``
    ixu : (N, nm)              ``∫ x ⊗ u dt``
    ix : (N, n) ; iu : (N, m)  ``∫x dt``, ``∫u dt``
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    dxx: np.ndarray
    ixx: np.ndarray
    ixu: np.ndarray
    ix: np.ndarray
    iu: np.ndarray

    @classmethod
    def _from_core(cls, rows: Any) -> Episode:
        """The one conversion of the core's rows."""
        return cls(rows.t, rows.x, rows.u, rows.dxx, rows.ixx, rows.ixu, rows.ix, rows.iu)

    @property
    def rows(self) -> int:
        return self.dxx.shape[0]

    def select(self, start: int, stop: int) -> Episode:
        """Rows ``start:stop``."""
        return Episode(self.t[start:stop + 1], self.x[start:stop + 1], self.u[start:stop + 1],
                       self.dxx[start:stop], self.ixx[start:stop], self.ixu[start:stop],
                       self.ix[start:stop], self.iu[start:stop])

    def reversed(self, horizon: float) -> Episode:
        """The rows read backwards in time, β = T - t (data of the reversed pair)."""
        return Episode._from_core(_core.rows_from_parts(self.t, self.x, self.u, self.ixx, self.ixu, self.ix, self.iu,
                                                        reverse_horizon=float(horizon)))


@dataclass(frozen=True)
class LearnedRegulator:
    """A regulator learned by policy iteration.

    Attributes
    ----------
    K : (m, n) ; P : (n, n)
        Learned gain and value matrix of the regulator's own (forward or reversed) time.
    iterations, history, rank, condition
        PI diagnostics: solves, relative ‖ΔP‖ per solve, rank[Ixx, Ixu], regressor condition number.
    initial_gain : (m, n) ; initial_gain_source : {"given", "data"}
    window : float
        Physical length of the data used.
    A_estimate, B_estimate : (n, n), (n, m)
        Least-squares frozen pair from ``x(t+δt) - x(t) = A∫x + B∫u`` (in the regulator's time).
    """

    K: np.ndarray
    P: np.ndarray
    iterations: int
    history: np.ndarray
    rank: int
    condition: float
    initial_gain: np.ndarray
    initial_gain_source: str
    window: float
    A_estimate: np.ndarray
    B_estimate: np.ndarray


@dataclass(frozen=True)
class LearningResult:
    """Both learned regulators.

    ``initial`` is learned in forward time; ``terminal`` on the reversed pair,
    so ``terminal.K`` is K_b and ``Pb = -terminal.P`` is the paper's P_b(1) ⪯ 0.
    ``estimates_error`` holds the max-abs errors of the estimated frozen pairs
    against the truth (simulation only).
    """

    initial: LearnedRegulator
    terminal: LearnedRegulator
    episode: Episode
    estimates_error: dict = field(default_factory=dict)

    @property
    def Ka(self) -> np.ndarray:
        return self.initial.K

    @property
    def Kb(self) -> np.ndarray:
        return self.terminal.K

    @property
    def Pa(self) -> np.ndarray:
        return self.initial.P

    @property
    def Pb(self) -> np.ndarray:
        return -self.terminal.P

    def composite_gains(self) -> CompositeGains:
        """:class:`sprl.CompositeGains` from the learned gains and estimated layers (no model)."""
        A1, B1 = -self.terminal.A_estimate, -self.terminal.B_estimate
        return CompositeGains.from_estimates(self.Ka, self.Kb, self.initial.A_estimate, self.initial.B_estimate,
                                             A1, B1, source="learned")


@functools.lru_cache(maxsize=64)
def _sinusoids(seed: int, m: int, sines: int, max_frequency: float) -> tuple[np.ndarray, np.ndarray]:
    # Seeding a Generator costs more than a short episode's whole RK4 run, and
    # sweeps over horizons reuse one seed: cache the (read-only) draws.
    rng = np.random.default_rng(seed)
    freqs = rng.uniform(-max_frequency, max_frequency, (m, sines))
    phases = rng.uniform(0.0, 2 * np.pi, (m, sines))
    freqs.flags.writeable = False
    phases.flags.writeable = False
    return freqs, phases


def _signal(n: int, m: int, opts: LearningOptions):
    freqs, phases = _sinusoids(int(opts.seed), m, int(opts.sines), float(opts.max_frequency))
    return freqs, phases, np.full(m, float(opts.amplitude))


def _gain(value, m: int, n: int, name: str) -> np.ndarray:
    g = as_matrix(value, name, shape=(m, n))
    if not np.all(np.isfinite(g)):
        raise NonFiniteError(f"{name} contains NaN or infinity; pass finite values only")
    return g


def explore(problem: Problem, options: LearningOptions = LearningOptions(), *, t0: float = 0.0,
            t1: float | None = None, x0=None) -> Episode:
    """Runs one exploration episode on the plant (Rust RK4) and returns its rows.

    Parameters
    ----------
    problem : Problem
        Supplies the (black-box) plant; only x and u are recorded.
    options : LearningOptions
    t0, t1 : float
        Physical span (default the whole horizon [0, T]).
    x0 : array (n,), optional
        Start state (default ``problem.x0``).
    """
    n, m = problem.states, problem.inputs
    t1 = problem.horizon if t1 is None else float(t1)
    freqs, phases, amp = _signal(n, m, options)
    ke = np.zeros((m, n)) if options.exploration_gain is None else _gain(options.exploration_gain, m, n, "exploration_gain")
    start = problem.x0 if x0 is None else x0
    rows = problem.core.collect(start, float(t0), t1, interval=float(options.interval), substeps=int(options.substeps),
                                k0=ke, frequencies=freqs, phases=phases, amplitude=amp)
    return Episode._from_core(rows)


def estimate_pair(ep: Episode) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares frozen pair from ``x(t_{k+1}) - x(t_k) = A ∫x dt + B ∫u dt`` over the rows.

    Solved in the Rust core by a column-pivoted QR of the column-scaled
    ``Z = [∫x, ∫u]``.

    Returns
    -------
    A : (n, n) ; B : (n, m)
        All NaN when ``Z`` is numerically rank deficient (fewer than n + m
        rows, or pivot ratio ≤ max(N, n+m)·ε as in ``numpy.linalg.lstsq``):
        the data do not identify the pair.
    """
    n, m = ep.x.shape[1], ep.u.shape[1]
    pair = _core.frozen_pair(ep.x, ep.ix, ep.iu)
    if pair is None:
        return np.full((n, n), np.nan), np.full((n, m), np.nan)
    return pair


def learn_regulator(ep: Episode, Q, R, *, initial_gain=None, options: LearningOptions = LearningOptions()
                    ) -> LearnedRegulator:
    """Off-policy policy iteration on the rows of ``ep`` (Rust core, faer least squares).

    Parameters
    ----------
    ep : Episode
        Rows in the regulator's own time (use :meth:`Episode.reversed` for the terminal regulator).
    Q : (n, n) ; R : (m, m)
    initial_gain : (m, n), optional
        K0; if absent, an LQR design on the least-squares estimate of the frozen pair.

    Raises
    ------
    ExcitationError
        rank[Ixx, Ixu] < n(n+1)/2 + mn.
    DivergenceError
        K0 does not stabilize (P_k indefinite or the regressor singular).
    NoConvergenceError
        ``max_iter`` reached.
    """
    n, m = ep.x.shape[1], ep.u.shape[1]
    Q = as_matrix(Q, "Q", shape=(n, n))
    R = as_matrix(R, "R", shape=(m, m))
    A_est, B_est = estimate_pair(ep)
    if initial_gain is not None:
        k0, source = _gain(initial_gain, m, n, "initial gain K0"), "given"
    else:
        # Deriving K0 needs the pair identified: the rank test first (it names the shortfall).
        _core.require_excitation(ep.ixx, ep.ixu, n, m, rtol=float(options.rank_rtol))
        if not np.all(np.isfinite(A_est)):
            raise ExcitationError("the window's [∫x, ∫u] does not identify the frozen pair, so no K0 can be derived "
                                  "from it; use a longer window or a larger exploration amplitude, or pass K0")
        try:
            k0 = lqr(A_est, B_est, Q, R)[1]
        except AssumptionError as exc:
            raise DivergenceError(f"no stabilizing K0 could be derived from the data ({exc}); pass one explicitly") from None
        source = "data"
    res = _core.policy_iteration(ep.dxx, ep.ixx, ep.ixu, Q, R, k0, tol=float(options.tol),
                                 max_iter=int(options.max_iter), rank_rtol=float(options.rank_rtol))
    window = float(abs(ep.t[-1] - ep.t[0]))
    return LearnedRegulator(res.K, res.P, res.iterations, res.history, res.rank, res.condition, k0, source, window,
                            A_est, B_est)


def _window_rows(problem: Problem, options: LearningOptions, ep: Episode, reverse: bool) -> int:
    """Rows per window: fixed, or Algorithm 1's growing loop."""
    n, m = problem.states, problem.inputs
    total = ep.rows
    if options.window != "auto":
        window = min(DEFAULT_WINDOW, problem.horizon / 2) if options.window is None else float(options.window)
        rows = int(math.floor(window / options.interval + 1e-9))
        if window > problem.horizon * (1 + 1e-12):
            raise InvalidArgumentError(
                f"[learning] window = {options.window} is longer than the horizon T = {problem.horizon:g}; "
                "use a window <= T (or 'auto')")
        return max(1, min(rows, total))
    needed = _core.unknowns(n, m)
    want = int(math.ceil(options.row_margin * needed))
    limit = total if options.max_window is None else min(total, int(options.max_window / options.interval))
    limit = min(limit, max(1, total // 2))  # the two windows must not overlap
    rows = min(max(want, 1), limit)
    while True:
        sel = ep.select(total - rows, total) if reverse else ep.select(0, rows)
        rank, _ = _core.excitation_rank(sel.ixx, sel.ixu, n, m, rtol=options.rank_rtol)
        if rank >= needed and rows >= want:
            return rows
        if rows >= limit:
            # The core's structured error (rank, needed, rows, rtol), naming what to change.
            _core.require_excitation(sel.ixx, sel.ixu, n, m, rtol=options.rank_rtol)
            return rows
        rows = min(limit, rows + max(needed, 10))


def learn_regulators(problem: Problem, options: LearningOptions = LearningOptions()) -> LearningResult:
    """Learns K_a and K_b from one exploration episode, without the model.

    The initial regulator uses the rows of ``[0, t_w]`` with ``Q(0), R(0)``;
    the terminal one the rows of ``[T - t_w, T]`` read backwards with
    ``Q(1), R(1)``. Returns a :class:`LearningResult` that also reports how far
    the estimated frozen pairs are from the truth.
    """
    ep = explore(problem, options)
    rows_a = _window_rows(problem, options, ep, reverse=False)
    rows_b = _window_rows(problem, options, ep, reverse=True)
    _, _, Q0, R0 = problem.at(0.0)
    _, _, Q1, R1 = problem.at(1.0)
    initial = learn_regulator(ep.select(0, rows_a), Q0, R0, initial_gain=options.initial_gain, options=options)
    back = ep.select(ep.rows - rows_b, ep.rows).reversed(problem.horizon)
    terminal = learn_regulator(back, Q1, R1, initial_gain=options.terminal_gain, options=options)
    A0, B0, _, _ = problem.at(0.0)
    A1, B1, _, _ = problem.at(1.0)
    errors = {"A0": float(np.abs(initial.A_estimate - A0).max()), "B0": float(np.abs(initial.B_estimate - B0).max()),
              "A1": float(np.abs(-terminal.A_estimate - A1).max()), "B1": float(np.abs(-terminal.B_estimate - B1).max())}
    return LearningResult(initial, terminal, ep, errors)


def rows_from_samples(t, x, u, *, interval: float | None = None) -> Episode:
    """Data rows from uniformly sampled measurements, by composite Simpson's rule.

    Parameters
    ----------
    t : (k,) ; x : (k, n) ; u : (k, m)
        Samples at a uniform rate h.
    interval : float, optional
        Row length δt; a whole even number of samples steps (default ``2 h``).

    Notes
    -----
    Each row integrates ``x x'``, ``x ⊗ u``, ``x`` and ``u`` with composite
    Simpson's rule, whose error per unit time is ``h⁴/180 max|f''''|``. For an
    exploration at frequency ω the products oscillate at up to 2ω, so the
    relative integral error is about ``(2ωh)⁴/180``: sample at least ~20×
    faster than the fastest probe frequency for 1e-6 (``tests/test_learning.py``
    measures the learned-gain error against the rate).
    """
    from scipy.integrate import simpson  # on first use: scipy.integrate is slow to import

    t = np.asarray(t, float)
    x = np.atleast_2d(np.asarray(x, float))
    u = np.asarray(u, float)
    if u.ndim == 1:
        u = u[:, None]
    if x.ndim == 2 and x.shape[0] != t.size and x.shape[1] == t.size:
        raise ShapeError(f"x has shape {x.shape}; pass one row per sample, shape (len(t), n)")
    if t.ndim != 1 or x.shape[0] != t.size or u.shape[0] != t.size:
        raise ShapeError(f"t {t.shape}, x {x.shape}, u {u.shape}: need (k,), (k, n), (k, m) with the same k")
    for name, v in (("t", t), ("x", x), ("u", u)):
        if not np.all(np.isfinite(v)):
            raise NonFiniteError(f"{name} contains NaN or infinity; remove or interpolate bad samples")
    if t.size < 3:
        raise ShapeError("need at least 3 samples")
    h = (t[-1] - t[0]) / (t.size - 1)
    if not h > 0 or np.abs(np.diff(t) - h).max() > 1e-6 * h:
        raise InvalidArgumentError("samples must be uniformly spaced in increasing time; resample them first")
    per = 2 if interval is None else int(round(float(interval) / h))
    if per < 2 or per % 2 or abs(per * h - (interval or 2 * h)) > 1e-6 * h:
        raise InvalidArgumentError(f"interval must be an even whole number of sample steps (h = {h:g})")
    rows = (t.size - 1) // per
    if rows < 1:
        raise InvalidArgumentError("fewer samples than one interval")
    n, m = x.shape[1], u.shape[1]
    iu_idx = np.triu_indices(n)
    xx = (x[:, :, None] * x[:, None, :])[:, iu_idx[0], iu_idx[1]]
    xu = (x[:, :, None] * u[:, None, :]).reshape(t.size, n * m)
    feats = np.hstack([xx, xu, x, u])
    idx = np.arange(rows)[:, None] * per + np.arange(per + 1)[None, :]
    integ = simpson(feats[idx], dx=h, axis=1)
    nv = n * (n + 1) // 2
    tb = t[np.arange(rows + 1) * per]
    core_rows = _core.rows_from_parts(tb, x[np.arange(rows + 1) * per], u[np.arange(rows + 1) * per],
                                      integ[:, :nv], integ[:, nv:nv + n * m], integ[:, nv + n * m:nv + n * m + n],
                                      integ[:, nv + n * m + n:])
    return Episode._from_core(core_rows)


def learn_from_recorded(t, x, u, Q, R, *, interval: float | None = None, reverse: bool = False,
                        horizon: float | None = None, initial_gain=None,
                        options: LearningOptions = LearningOptions()) -> LearnedRegulator:
    """Learns a regulator from measurements recorded on a real plant.

    Parameters
    ----------
    t, x, u : arrays (k,), (k, n), (k, m)
        Uniformly sampled data (see :func:`rows_from_samples` for the accuracy).
    Q, R : weights of the regulator.
    reverse : bool
        Read the data backwards in time (terminal regulator); needs ``horizon``.
    """
    ep = rows_from_samples(t, x, u, interval=interval)
    if reverse:
        if horizon is None:
            raise InvalidArgumentError("reverse=True needs the horizon T")
        ep = ep.reversed(horizon)
    return learn_regulator(ep, Q, R, initial_gain=initial_gain, options=options)
