"""Model-free learning of both boundary-layer regulators (the paper's
Section IV, off-policy policy iteration of Jiang & Jiang 2012), with an
error estimate on every learned gain.

Exploration runs on the plant under the behaviour input
``u = -K_e x + e(t)``, with ``e`` a sum of sinusoids. The initial regulator
is learned from a window ``[0, w]``; the terminal regulator from
``[T - w, T]`` read backwards in time, which is exactly the data of the
reversed pair ``(-A(1), -B(1))``. Within a window the plant drifts; by
default (``drift="auto"``) the regression also models that drift as linear
in time, so the gain it converges to is the endpoint's with an O((w/T)²)
remainder, and the frozen model is kept only where it estimates better. Policy iteration,
the error estimate and the choice of window run in the Rust core.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from . import _core
from ._arrays import as_matrix, as_number, as_vector
from .composite import CompositeGains, Controller, Form
from .errors import (
    AccuracyError,
    ExcitationError,
    InvalidArgumentError,
    NonFiniteError,
    ShapeError,
)
from .plant import Plant
from .problem import Problem

#: The longest default window: beyond it the exploration data grow without
#: telling much more (the automatic window rarely wants it).
DEFAULT_MAX_WINDOW = 100.0

#: The learning policy's options with the core's defaults (one home for each default and range).
CORE_DEFAULTS = _core.LearnOptions()

#: Default bound on the estimated relative gain error (the core's).
DEFAULT_MAX_ERROR = CORE_DEFAULTS.max_error

#: How rows are made from noisy samples (see :func:`rows_from_samples`).
ESTIMATORS = ("auto", "ls", "iv")

#: How probe frequencies are chosen (see :class:`LearningOptions`).
PROBES = ("auto", "uniform", "log")

#: Which gain is returned (see :class:`LearningOptions`).
GAINS = ("auto", "pi", "ce")

#: Length of the pre-run that ``probe = "auto"`` designs the band from, in rows.
PRE_RUN_ROWS = 500

ErrorEstimate = _core.ErrorEstimate

__all__ = ["DEFAULT_MAX_WINDOW", "DEFAULT_MAX_ERROR", "LearningOptions", "Episode", "ErrorEstimate", "WindowTrial",
           "ProbeDesign",
           "LearnedRegulator", "LearningResult", "explore", "learn_regulator", "learn_regulators",
           "learn_from_recorded", "learn_regulators_from_recorded", "rows_from_samples", "estimate_pair"]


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
    window : float or "auto"
        Physical length of each data window. ``"auto"`` (default) tries the
        shortest learnable window (``row_margin`` × the unknowns, in rows)
        doubled up to ``max_window``, and ``max_window``, and keeps the one
        with the smallest estimated gain error: longer windows average out
        row-to-row errors until the plant's drift across them makes the
        estimate rise again.
    max_window : float, optional
        The longest window (default ``min(T/2, 100)``).
    max_error : float
        Largest acceptable estimated relative gain error ``max|K̂ − K|/max|K|``
        (default 1e-2); above it learning raises :class:`sprl.AccuracyError`.
    drift : bool or "auto"
        Model a linear drift of A and B across each window, so that the
        learned gains are the endpoint gains to O((w/T)²) instead of O(w/T).
        ``"auto"`` (default): learn with and without it and keep the drift
        model's gain unless the frozen model's estimate is below a quarter
        of it (the drift model has twice the unknowns: on a plant that
        hardly drifts it costs accuracy).
    interval : float
        δt: one data row per interval.
    substeps : int
        Simulator steps per interval, at least; the step control keeps
        ``h ρ ≤ 0.01`` (ρ the behaviour loop's spectral radius): constant
        coefficients beyond it are integrated exactly with the matrix
        exponential, varying ones get more RK4 substeps.
    sines, amplitude, max_frequency, seed
        Exploration ``e_j(t) = amplitude Σ_l sin(ω_l t + φ_l)``, φ uniform
        in [0, 2π) (seeded). With ``probe = "uniform"`` ω is uniform in
        ``[-max_frequency, max_frequency]`` rad/s.
    probe : {"uniform", "log", "auto"}
        The probe frequencies. ``"uniform"`` (default): ``sines`` frequencies
        uniform in ``±max_frequency``. ``"log"``: ``sines`` log-spaced frequencies
        per input in ``[min_frequency, max_frequency]``, interleaved across
        the inputs (the system-identification standard). ``"auto"``:
        ``"log"`` over the band of the behaviour loop, from a
        short pre-run of the episode: the frozen pair's closed-loop
        eigenvalues λ give ``[0.1 min|λ|, 10 max|λ|]`` (within
        ``[4π/window, max_frequency]``); ``"uniform"`` if the pre-run does
        not identify the pair.
    min_frequency : float
        Lower end of ``probe = "log"`` (rad/s).
    max_growth : int
        :func:`learn_regulators`: when a regulator cannot be learned to
        ``max_error`` (an excitation or accuracy error), explore again with
        twice the sines and amplitude, up to this many times (default 2).
    initial_gain, terminal_gain : array (m, n), optional
        K0 of each policy iteration; derived from the window's data when absent.
    exploration_gain : array (m, n), optional
        Behaviour feedback ``K_e`` during the episode (default 0).
    tol, max_iter
        Policy-iteration stopping test.
    rank_rtol : float
        Relative singular-value floor of the rank test (Assumption 3), 1e-12:
        singular to rounding. When a gain fails ``max_error`` for weak
        excitation the core recounts the rank at the data's own accuracy
        (10× the fit's relative residual), so only directions the data
        cannot resolve count as missing.
    row_margin : float
        ``window = "auto"``: the shortest window has ``row_margin`` times the
        unknowns in rows, in each half.
    estimator : {"auto", "ls", "iv"}
        How rows from noisy samples are made and fitted (see
        :func:`rows_from_samples`): plain least squares, or instrumental
        variables on ramp-weighted, bias-corrected rows; ``"auto"`` (default)
        picks instrumental variables when the estimated noise would bias
        least squares by more than 1e-9. Applies to recorded data and to
        simulated data with ``measurement_noise``.
    gain : {"auto", "pi", "ce"}
        Which gain is returned. ``"pi"``: the paper's off-policy policy
        iteration. ``"ce"``: certainty equivalence, the stabilizing Riccati
        root of the frozen pair least squares fits to the same rows (the pair
        regression is linear in the state, so its condition number is about
        the square root of policy iteration's). ``"auto"`` (default): the one
        with the smaller error estimate. Both are computed either way, and
        each checks the other (see :class:`ErrorEstimate`'s ``disagreement``).
    measurement_noise : float or array (n,), optional
        Simulation studies: white Gaussian noise of this standard deviation
        (per state, in the state's units) added to the recorded states at
        every RK4 step, seeded by ``seed``; the rows are then made from
        those samples (``substeps`` must be even). The behaviour input uses
        the true state.
    """

    window: float | str = "auto"
    max_window: float | None = None
    max_error: float = DEFAULT_MAX_ERROR
    drift: bool | str = "auto"
    interval: float = 0.01
    substeps: int = 10
    sines: int = 100
    amplitude: float = 0.1
    max_frequency: float = 50.0
    seed: int = 0
    initial_gain: np.ndarray | None = None
    terminal_gain: np.ndarray | None = None
    exploration_gain: np.ndarray | None = None
    tol: float = CORE_DEFAULTS.tol
    max_iter: int = CORE_DEFAULTS.max_iter
    rank_rtol: float = CORE_DEFAULTS.rank_rtol
    row_margin: float = CORE_DEFAULTS.row_margin
    estimator: str = "auto"
    measurement_noise: float | np.ndarray | None = None
    probe: str = "uniform"
    min_frequency: float = 0.1
    max_growth: int = 2
    gain: str = CORE_DEFAULTS.gain

    def __post_init__(self):
        self.check()

    def check(self) -> None:
        """Checks option types and the ranges of the options the core never sees.

        Raises
        ------
        InvalidArgumentError
            Naming the option and what it must be. The ranges of the options
            the core consumes (interval, substeps, tol, max_iter, rank_rtol,
            max_error, window, max_window, row_margin) are the core's own.
        """
        def bad(msg):
            raise InvalidArgumentError(f"[learning] {msg}")

        def number(name, **kw):
            try:
                as_number(getattr(self, name), name, **kw)
            except InvalidArgumentError as exc:
                bad(str(exc))
        if self.window != "auto":
            if isinstance(self.window, str):
                bad(f"window must be a positive number or 'auto', got {self.window!r}")
            number("window", low=0.0, low_open=True)
        for k, hi in (("substeps", 2**62), ("sines", _core.MAX_SINES), ("max_iter", 2**62), ("seed", 2**63 - 1),
                      ("max_growth", 64)):
            number(k, low=0, high=hi, integer=True)
        for k in ("interval", "amplitude", "max_frequency", "tol", "rank_rtol", "row_margin", "min_frequency"):
            number(k)
        if not (isinstance(self.max_error, float) and self.max_error == math.inf):
            number("max_error")
        if self.max_window is not None:
            number("max_window")
        if not (isinstance(self.drift, (bool, np.bool_)) or self.drift == "auto"):
            bad(f"drift must be true, false or 'auto', got {self.drift!r}")
        if self.sines < 0:
            bad(f"sines must be >= 0, got {self.sines}")
        if self.seed < 0:
            bad(f"seed must be >= 0, got {self.seed}")
        if self.amplitude < 0 or self.max_frequency < 0:
            bad("amplitude and max_frequency must be >= 0")
        if self.probe not in PROBES:
            bad(f"probe must be one of {', '.join(map(repr, PROBES))}, got {self.probe!r}")
        if not (_is_real(self.min_frequency) and 0 < self.min_frequency <= self.max_frequency):
            bad(f"min_frequency must be a number in (0, max_frequency], got {self.min_frequency!r}")
        if self.gain not in GAINS:
            bad(f"gain must be one of {', '.join(map(repr, GAINS))}, got {self.gain!r}")
        if self.estimator not in ESTIMATORS:
            bad(f"estimator must be one of {', '.join(map(repr, ESTIMATORS))}, got {self.estimator!r}")
        if self.measurement_noise is not None:
            noise = np.asarray(self.measurement_noise)
            if noise.dtype.kind not in "iuf" or noise.ndim > 1 or not np.all(np.isfinite(noise)) or np.any(noise < 0):
                bad(f"measurement_noise must be a number or a 1-D array of numbers >= 0, got {self.measurement_noise!r}")
            if self.substeps % 2:
                bad(f"measurement_noise needs an even substeps (rows are made from the samples), got {self.substeps}")
        try:
            _core.check_sampling(interval=float(self.interval), substeps=int(self.substeps))
            self.learn_options()
        except InvalidArgumentError as exc:
            raise InvalidArgumentError(f"[learning] {exc}") from None

    def learn_options(self, *, max_window: float | None = None) -> Any:
        """The core's learning-policy options (``sprl._core.LearnOptions``): the window, drift models,
        ``max_error`` and the policy-iteration settings; ``max_window`` overrides the option's."""
        window = None if self.window == "auto" else float(self.window)
        longest = self.max_window if max_window is None else max_window
        return _core.LearnOptions(tol=float(self.tol), max_iter=int(self.max_iter), rank_rtol=float(self.rank_rtol),
                                  drift=self.drift if self.drift == "auto" else bool(self.drift),
                                  max_error=float(self.max_error), window=window,
                                  max_window=None if longest is None else float(longest),
                                  row_margin=float(self.row_margin), gain=str(self.gain))


@dataclass(frozen=True, eq=False)
class Episode:
    """Data rows of one exploration run (row k covers ``[t[k], t[k+1]]``).

    Attributes
    ----------
    t, x, u : ndarray, shapes (N+1,), (N+1, n), (N+1, m)
        The samples at the row boundaries.
    dxx, ixx : ndarray, shape (N, n(n+1)/2)
        vech of ``x x'|`` (its change over the row) and of ``∫x x' dt``.
    ixu : ndarray, shape (N, nm)
        ``∫ x ⊗ u dt``.
    ix, iu : ndarray, shapes (N, n), (N, m)
        ``∫x dt`` and ``∫u dt``.
    jxx, jxu, jx, ju : ndarray
        The same integrals weighted by ``t - t_k``.
    j2xx, j2xu, j2x, j2u : ndarray
        And weighted by ``(t - t_k)²``.
    core : sprl._core.Rows
        The rows in the Rust core.

    Rows from samples (:func:`rows_from_samples`) also report ``estimator``
    (``"iv"`` when they carry instruments), ``noise`` (the estimated
    measurement-noise standard deviation per state) and ``ls_bias`` (the
    predicted relative bias of plain least squares on them); simulated rows
    report ``integrator`` and ``substeps`` (the step control's choice).
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    dxx: np.ndarray
    ixx: np.ndarray
    ixu: np.ndarray
    ix: np.ndarray
    iu: np.ndarray
    jxx: np.ndarray
    jxu: np.ndarray
    jx: np.ndarray
    ju: np.ndarray
    j2xx: np.ndarray
    j2xu: np.ndarray
    j2x: np.ndarray
    j2u: np.ndarray
    core: Any
    design: ProbeDesign | None = None

    @classmethod
    def _from_core(cls, rows: Any, design: ProbeDesign | None = None) -> Episode:
        """The one conversion of the core's rows."""
        return cls(rows.t, rows.x, rows.u, **rows.blocks(), core=rows, design=design)

    @property
    def rows(self) -> int:
        return self.dxx.shape[0]

    @property
    def estimator(self) -> str:
        return self.core.estimator

    @property
    def noise(self) -> np.ndarray | None:
        return self.core.noise

    @property
    def ls_bias(self) -> float | None:
        return self.core.ls_bias

    @property
    def integrator(self) -> str | None:
        """Simulated rows: ``"rk4"``, or ``"exponential"`` for constant coefficients too fast for RK4."""
        return self.core.integrator

    @property
    def substeps(self) -> int | None:
        """Simulated rows: steps per interval used (raised for a fast time-varying loop)."""
        return self.core.substeps

    @property
    def states(self) -> int:
        return self.x.shape[1]

    @property
    def inputs(self) -> int:
        return self.u.shape[1]

    def select(self, start: int, stop: int) -> Episode:
        """Rows ``start:stop``."""
        return Episode._from_core(self.core.select(int(start), int(stop)), self.design)

    def reversed(self, horizon: float) -> Episode:
        """The rows read backwards in time, β = T - t (data of the reversed pair)."""
        return Episode._from_core(self.core.reversed(float(horizon)), self.design)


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
class LearnedRegulator:
    """A regulator learned by policy iteration, with its error estimate.

    Attributes
    ----------
    K, P : ndarray, shapes (m, n), (n, n)
        Learned gain and value matrix of the regulator's own (forward or reversed) time.
    error_estimate : ErrorEstimate
        Estimate of ``max|K − K*|/max|K*|`` against the gain that exact data of
        the frozen pair at the window's start (the endpoint) would give:
        ``total = statistical + drift + discretization`` (each part already
        carries a safety factor 2), and at least the fit's first-order bound
        (capped at 1e-8); with ``limited_by`` and ``advice``. The statistical
        part is 6× the largest least-squares standard error of K (row-to-row
        errors: integration error, noise, weak excitation); the drift part
        comes from the change of K when the window is shortened and from the
        next drift order; the discretization part from re-simulating at half
        the step (simulated data). See the how-to on reading the estimates.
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
        The least-squares frozen pair at the window's start (in the
        regulator's time), drift-corrected with ``drift``; NaN if the data
        do not identify it.
    gain : {"pi", "ce"}
        Which estimator gave ``K``: policy iteration or certainty
        equivalence (for ``"ce"``, ``condition``, ``k_std_error`` and
        ``relative_residual`` are the pair regression's).
    alternatives : dict
        Both estimators' :class:`ErrorEstimate` on the returned window and
        drift model, ``{"pi": ..., "ce": ...}``.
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


@dataclass(frozen=True)
class LearningResult:
    """Both learned regulators.

    ``initial`` is learned in forward time; ``terminal`` on the reversed pair,
    so ``terminal.K`` is K_b and ``Pb = -terminal.P`` is the paper's P_b(1) ⪯ 0.
    ``pair_error`` holds the max-abs errors of the estimated frozen pairs
    against the truth (simulation only). ``designs`` are the probes of the
    initial and terminal episodes (:class:`ProbeDesign`), and ``growths``
    how many times the excitation was doubled to reach ``max_error``.
    """

    initial: LearnedRegulator
    terminal: LearnedRegulator
    pair_error: dict
    designs: tuple = ()
    growths: int = 0
    horizon: float | None = None
    x0: np.ndarray | None = None
    xT: np.ndarray | None = None
    #: The time of ``x0``: a record's first sample time (0 for simulated episodes).
    t0: float = 0.0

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

    def controller(self, form: str | Form = "feedback", *, horizon: float | None = None, x0=None, xT=None,
                   sample_time: float | None = None, t0: float | None = None) -> Controller:
        """The learned composite as a deployable :class:`sprl.Controller` ``u = c(t, x)``.

        The horizon, endpoints and start time ``t0`` default to those the regulators were learned for (for
        a record, its first sample time: the controller then takes the record's own clock).
        """
        horizon = self.horizon if horizon is None else horizon
        x0 = self.x0 if x0 is None else x0
        xT = self.xT if xT is None else xT
        if horizon is None or x0 is None or xT is None:
            raise InvalidArgumentError("the controller needs the horizon and both endpoints: pass horizon, x0 and xT")
        return self.composite_gains().controller(horizon=horizon, x0=x0, xT=xT, form=form, sample_time=sample_time,
                                                 t0=self.t0 if t0 is None else t0)


@functools.lru_cache(maxsize=64)
def _sinusoids(seed: int, m: int, sines: int, low: float, high: float, spacing: str, resolution: float = 0.0
               ) -> tuple[np.ndarray, np.ndarray]:
    # Seeding a Generator costs more than a short episode's whole RK4 run, and
    # sweeps over horizons reuse one seed: cache the (read-only) draws.
    rng = np.random.default_rng(seed)
    if spacing == "uniform":
        freqs = rng.uniform(-high, high, (m, sines))
    else:
        # m·sines values, log-spaced but at least `resolution` apart (closer ones are collinear over the
        # window), interleaved: every input spans the band.
        count = m * sines
        ratio = (high / low) ** (1 / max(count - 1, 1))
        grid = [low]
        for _ in range(count - 1):
            grid.append(max(grid[-1] * ratio, grid[-1] + resolution))
        freqs = np.array(grid).reshape(sines, m).T.copy()
    phases = rng.uniform(0.0, 2 * np.pi, (m, sines))
    freqs.flags.writeable = False
    phases.flags.writeable = False
    return freqs, phases


@dataclass(frozen=True)
class ProbeDesign:
    """The exploration signal an episode used: ``spacing`` ("uniform" or
    "log") over ``band`` (rad/s), ``sines`` per input at ``amplitude``, and
    where the band came from (``source``: "options", or "pre-run" with the
    behaviour loop's estimated eigenvalue magnitudes ``loop_band``)."""

    spacing: str
    band: tuple[float, float]
    sines: int
    amplitude: float
    seed: int
    source: str
    loop_band: tuple[float, float] | None = None
    resolution: float = 0.0

    def signal(self, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        freqs, phases = _sinusoids(self.seed, m, self.sines, float(self.band[0]), float(self.band[1]), self.spacing,
                                   float(self.resolution))
        return freqs, phases, np.full(m, float(self.amplitude))


def _fixed_design(opts: LearningOptions) -> ProbeDesign:
    spacing = "log" if opts.probe == "log" else "uniform"
    low = float(opts.min_frequency) if spacing == "log" else 0.0
    return ProbeDesign(spacing, (low, float(opts.max_frequency)), int(opts.sines), float(opts.amplitude),
                       int(opts.seed), "options")


def _signal(n: int, m: int, opts: LearningOptions):
    return _fixed_design(opts).signal(m)


def _gain(value, m: int, n: int, name: str) -> np.ndarray:
    g = as_matrix(value, name, shape=(m, n))
    if not np.all(np.isfinite(g)):
        raise NonFiniteError(f"{name} contains NaN or infinity; pass finite values only")
    return g


def explore(source: Problem | Plant, options: LearningOptions = LearningOptions(), *, t0: float = 0.0,
            t1: float | None = None, x0=None) -> Episode:
    """Runs one exploration episode on the plant (Rust core) and returns its rows.

    Parameters
    ----------
    source : Problem or Plant
        The (black-box) plant to explore; only x and u are recorded.
    options : LearningOptions
        The probe (``sines``, ``amplitude``, ``max_frequency``, ``probe``, ``seed``), the row
        ``interval``, the RK4 ``substeps`` and the ``exploration_gain``.
    t0, t1 : float
        Physical span (default the problem's whole horizon [0, T]; a plant needs t1).
    x0 : array (n,), optional
        Start state (default ``problem.x0``; a plant needs it).

    Returns
    -------
    Episode
        The rows; the probe used is in :attr:`Episode.design`.

    Examples
    --------
    >>> import sprl
    >>> ep = sprl.explore(sprl.paper_example(epsilon=0.1))
    >>> ep.rows, ep.design.sines, ep.ixx.shape
    (1000, 100, (1000, 1))
    """
    plant = _as_plant(source)
    n, m = plant.states, plant.inputs
    if t1 is None or x0 is None:
        if not isinstance(source, Problem):
            raise InvalidArgumentError("exploring a Plant needs the span's end t1 and the start state x0")
        t1 = source.horizon if t1 is None else t1
        x0 = source.x0 if x0 is None else x0
    t1 = float(t1)
    ke = np.zeros((m, n)) if options.exploration_gain is None else _gain(options.exploration_gain, m, n, "exploration_gain")
    design = _design(plant, options, float(t0), t1, x0, ke) if options.probe == "auto" else _fixed_design(options)
    return replace(_run(plant, options, float(t0), t1, x0, ke, design), design=design)


def _as_plant(source: Problem | Plant) -> Plant:
    if isinstance(source, Plant):
        return source
    if isinstance(source, Problem):
        return Plant.from_problem(source)
    raise InvalidArgumentError(f"expected a sprl.Problem or sprl.Plant, got {type(source).__name__}; for a "
                               "python-control or scipy system use sprl.Plant.from_statespace(sys)")


def _run(plant: Plant, options: LearningOptions, t0: float, t1: float, start, ke: np.ndarray,
         design: ProbeDesign) -> Episode:
    n, m = plant.states, plant.inputs
    freqs, phases, amp = design.signal(m)
    kw = dict(interval=float(options.interval), substeps=int(options.substeps), k0=ke, frequencies=freqs,
              phases=phases, amplitude=amp)
    if options.measurement_noise is None or not np.any(np.asarray(options.measurement_noise) > 0):
        return Episode._from_core(plant._collect(start, t0, t1, **kw))
    noise = np.broadcast_to(np.asarray(options.measurement_noise, float), (n,))
    t, x, u = plant._collect_samples(start, t0, t1, **kw)
    # Seeded by the exploration's seed and the episode's start (two episodes, two streams).
    rng = np.random.default_rng([int(options.seed), 0x5EED, int(round(t0 * 1e6))])
    x = x + noise * rng.standard_normal(x.shape)
    return rows_from_samples(t, x, u, interval=float(options.interval), estimator=options.estimator)


def _design(plant: Plant, options: LearningOptions, t0: float, t1: float, start, ke: np.ndarray
            ) -> ProbeDesign:
    """``probe = "auto"``: the log-spaced band of the behaviour loop, from a pre-run (model-free)."""
    uniform = replace(options, probe="uniform")
    fallback = _fixed_design(uniform)
    span = min(t1 - t0, PRE_RUN_ROWS * float(options.interval))
    try:
        pre = _run(plant, replace(uniform, measurement_noise=None), t0, t0 + span, start, ke, fallback)
    except (NonFiniteError, InvalidArgumentError):
        return fallback
    A, B = estimate_pair(pre)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        return fallback
    mags = np.abs(np.linalg.eigvals(A - B @ ke))
    mags = mags[np.isfinite(mags) & (mags > 0)]
    if mags.size == 0:
        return fallback
    window = t1 - t0
    high = float(min(10 * mags.max(), options.max_frequency))
    low = float(min(max(0.1 * mags.min(), 4 * np.pi / window), high))
    return ProbeDesign("log", (low, high), int(options.sines), float(options.amplitude), int(options.seed),
                       "pre-run", (float(mags.min()), float(mags.max())), 2 * np.pi / window)


def estimate_pair(ep: Episode, *, drift: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares frozen pair at the start of the rows.

    Solves ``x(t_{k+1}) - x(t_k) = A ∫x dt + B ∫u dt`` over the rows (with
    ``drift``: ``+ A_1 ∫s x dt + B_1 ∫s u dt``, s the time since the first
    row, so that ``(A, B)`` is the pair at the start rather than an average
    over the rows) by a column-pivoted QR in the Rust core.

    Returns
    -------
    A, B : ndarray, shapes (n, n), (n, m)
        All NaN when the regressor is numerically rank deficient (too few
        rows, or pivot ratio ≤ max(N, p)·ε as in ``numpy.linalg.lstsq``):
        the data do not identify the pair.
    """
    pair = _core.window_pair(ep.core, bool(drift))
    if pair is None:
        return np.full((ep.states, ep.states), np.nan), np.full((ep.states, ep.inputs), np.nan)
    return pair


def learn_regulator(ep: Episode, Q, R, *, initial_gain=None, options: LearningOptions = LearningOptions()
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
    Q, R : array_like, shapes (n, n), (m, m)
        The regulator's weights.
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
    >>> reg = sprl.learn_regulator(ep, np.eye(2), 1.0)
    >>> K, S, E = sprl.lqr(A, B, np.eye(2), 1.0)
    >>> bool(np.max(np.abs(reg.K - K)) <= reg.error_estimate.total * np.max(np.abs(K)))
    True
    """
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
        K=pi.K, P=pi.P, error_estimate=res.estimate, iterations=pi.iterations, history=pi.history, rank=pi.rank,
        condition=pi.condition, k_std_error=pi.k_std_error, relative_residual=pi.relative_residual,
        initial_gain=res.initial_gain, initial_gain_source=res.initial_gain_source, window=res.window,
        rows=res.rows, drift=res.drift, trials=tuple(WindowTrial(*t) for t in res.trials), A_estimate=A_est,
        B_estimate=B_est, gain=res.method, alternatives=dict(res.alternatives))


def learn_regulators(source: Problem | Plant, options: LearningOptions = LearningOptions(), *, Q=None, R=None,
                     horizon: float | None = None, x0=None, xT=None) -> LearningResult:
    """Learns K_a and K_b from exploration data, without the model.

    The initial regulator uses rows from ``[0, w]`` with ``Q(0), R(0)``; the
    terminal one rows from ``[T - w, T]`` read backwards with ``Q(1), R(1)``,
    where ``w ≤ max_window`` (default ``min(T/2, 100)``). When the horizon is
    longer than both windows, the middle is not simulated: the terminal data
    come from a second run of the plant from ``x0`` starting at ``T - w``.
    When a regulator cannot be learned to ``max_error`` (an
    :class:`ExcitationError` or :class:`AccuracyError`), both episodes are
    explored again with twice the sines and amplitude, up to
    ``options.max_growth`` times; then the last error is raised.

    Parameters
    ----------
    source : Problem or Plant
        A problem (its plant, weights, horizon and endpoints), or a
        :class:`sprl.Plant` (python-control or scipy state space, or a
        function ``f(t, x, u)``) with the keywords below.
    options : LearningOptions
        Windows, probe, accuracy target ``max_error`` and policy-iteration settings.
    Q : (n, n), optional
        With a Plant: the state weight of both regulators.
    R : (m, m), optional
        With a Plant: the control weight.
    horizon : float, optional
        With a Plant: T.
    x0, xT : (n,), optional
        With a Plant: the endpoints (x0 starts the episodes; xT is kept for the controller).

    Returns
    -------
    LearningResult
        Both regulators, how far the estimated frozen pairs are from the
        truth (when the plant has a model), and the probes used.

    Examples
    --------
    >>> import sprl
    >>> res = sprl.learn_regulators(sprl.paper_example(epsilon=0.1))
    >>> round(float(res.Ka[0, 0]), 5), round(float(res.Kb[0, 0]), 5)
    (0.41421, -2.76205)
    >>> bool(res.initial.error_estimate.total < 1e-6)
    True
    """
    plant = _as_plant(source)
    if isinstance(source, Problem):
        if any(v is not None for v in (Q, R, horizon, x0, xT)):
            raise InvalidArgumentError("Q, R, horizon, x0 and xT come from the problem; pass them with a Plant only")
        T, x0, xT = source.horizon, source.x0, source.xT
        _, _, Q0, R0 = source.at(0.0)
        _, _, Q1, R1 = source.at(1.0)
    else:
        missing = [k for k, v in (("Q", Q), ("R", R), ("horizon", horizon), ("x0", x0), ("xT", xT)) if v is None]
        if missing:
            raise InvalidArgumentError(f"learning on a Plant needs {', '.join(missing)}")
        T = float(horizon)
        if not (math.isfinite(T) and T > 0):
            raise InvalidArgumentError(f"horizon must be finite and > 0, got {horizon!r}")
        n, m = plant.states, plant.inputs
        Q0 = Q1 = as_matrix(Q, "Q", shape=(n, n))
        R0 = R1 = as_matrix(R, "R", shape=(m, m))
        x0, xT = as_vector(x0, "x0", length=n), as_vector(xT, "xT", length=n)
    if options.window == "auto":
        w = min(T / 2, DEFAULT_MAX_WINDOW if options.max_window is None else float(options.max_window))
    else:
        w = float(options.window)
        if w > T * (1 + 1e-12):
            raise InvalidArgumentError(f"[learning] window = {options.window} is longer than the horizon "
                                       f"T = {T:g}; use a window <= T (or 'auto')")
    grown = options
    for growth in range(int(options.max_growth) + 1):
        try:
            initial, terminal, designs = _learn_both(plant, grown, w, T, x0, (Q0, R0, Q1, R1))
            break
        except (ExcitationError, AccuracyError):
            if growth == options.max_growth:
                raise
            # More excitation: twice the sines and the amplitude (the same seed).
            grown = replace(grown, sines=2 * int(grown.sines), amplitude=2 * float(grown.amplitude))
    errors = {}
    if isinstance(source, Problem):
        (A0, B0), (A1, B1) = source.at(0.0)[:2], source.at(1.0)[:2]
    elif plant.core is not None:
        # A plant's coefficients are functions of τ = t/T_plant; the endpoints of this horizon.
        (A0, B0), (A1, B1) = plant.model_at(0.0), plant.model_at(min(T / plant.core.horizon, 1.0))
    if isinstance(source, Problem) or plant.core is not None:
        errors = {"A0": float(np.abs(initial.A_estimate - A0).max()), "B0": float(np.abs(initial.B_estimate - B0).max()),
                  "A1": float(np.abs(-terminal.A_estimate - A1).max()),
                  "B1": float(np.abs(-terminal.B_estimate - B1).max())}
    return LearningResult(initial, terminal, errors, designs, growth, T, np.asarray(x0, float), np.asarray(xT, float))


def _learn_both(plant: Plant, options: LearningOptions, w: float, T: float, x0, weights) -> tuple:
    """Explores and learns both regulators from windows of at most ``w`` time units at each end."""
    Q0, R0, Q1, R1 = weights
    if 2 * w < T * (1 - 1e-9):
        first = explore(plant, options, t1=w, x0=x0)
        last = explore(plant, options, t0=T - w, t1=T, x0=x0)
    else:
        first = last = explore(plant, options, t1=T, x0=x0)
    core = options.learn_options(max_window=w)
    initial = _learn(first, Q0, R0, options.initial_gain, options, core)
    # Read backwards from T: the core counts the window's rows from the reversed start.
    terminal = _learn(last.reversed(T), Q1, R1, options.terminal_gain, options, core)
    return initial, terminal, (first.design, last.design)


def rows_from_samples(t, x, u, *, interval: float | None = None, estimator: str = "auto") -> Episode:
    """Data rows from uniformly sampled measurements (Rust core).

    Parameters
    ----------
    t, x, u : array_like, shapes (k,), (k, n), (k, m)
        Samples at a uniform rate h. ``u`` is the input applied to the plant.
    interval : float, optional
        Row length δt; a whole even number of sample steps (default ``2 h``).
    estimator : {"auto", "ls", "iv"}
        ``"ls"``: each row integrates ``x x'``, ``x ⊗ u``, ``x`` and ``u``
        (and the same weighted by the time since the row's start, and by its
        square) over ``[t_k, t_{k+1}]`` with composite Simpson's rule, and
        ``δxx`` is the difference of two single samples: exact for clean
        data, but biased under measurement noise (errors in variables, about
        ``Var(noise of δxx)/Var(δxx)``). ``"iv"``: noise-robust rows for
        instrumental variables: a trapezoidal row weight that ramps over
        ``interval/h − 4`` samples around each boundary (so ``δxx`` is a
        difference of ramp averages), the noise's mean ``σ² ∫φ`` removed
        from ``∫ x x'``, and instruments over the samples between the ramps.
        ``"auto"`` (default): ``"iv"`` when the predicted least-squares bias
        (from the estimated noise, :attr:`Episode.ls_bias`) exceeds 1e-9.

    Notes
    -----
    The noise level per state is estimated from the samples' fourth
    differences (``Episode.noise``); white noise is assumed, and noise on
    ``u`` is not modelled. Simpson's error per unit time is
    ``h⁴/180 max|f⁗|``. For an exploration at frequency ω the products
    oscillate at up to 2ω, so the relative integral error is about
    ``(2ωh)⁴/180``: sample at least ~20× faster than the fastest probe
    frequency for 1e-6 (``tests/test_learning.py`` measures the learned-gain
    error against the rate).

    Returns
    -------
    Episode
        ``rows`` data rows, the noise estimate ``noise`` (n,), ``ls_bias`` and the ``estimator`` used.

    Raises
    ------
    ShapeError, NonFiniteError
        Inconsistent shapes, NaN or infinite samples.
    InvalidArgumentError
        A non-uniform ``t``, or an ``interval`` that is not an even number of steps.

    Examples
    --------
    >>> import numpy as np, sprl
    >>> from scipy.integrate import solve_ivp
    >>> t = np.linspace(0.0, 10.0, 5001)
    >>> probe = lambda s: 0.1 * (np.sin(3 * s) + np.sin(7.3 * s) + np.cos(1.1 * s))
    >>> run = solve_ivp(lambda s, x: -x + probe(s), (0.0, 10.0), [0.5], t_eval=t, rtol=1e-12, atol=1e-12)
    >>> x, u = run.y.T, probe(t)[:, None]
    >>> ep = sprl.rows_from_samples(t, x, u)
    >>> ep.rows, ep.estimator, bool(ep.noise[0] < 1e-9)
    (2500, 'ls', True)
    """
    t = np.asarray(t, float)
    x = np.atleast_2d(np.asarray(x, float))
    u = np.asarray(u, float)
    if u.ndim == 1:
        u = u[:, None]
    if x.ndim == 2 and x.shape[0] != t.size and x.shape[1] == t.size:
        raise ShapeError(f"x has shape {x.shape}; pass one row per sample, shape (len(t), n)")
    if t.ndim != 1 or x.ndim != 2 or u.ndim != 2 or x.shape[0] != t.size or u.shape[0] != t.size:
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
    _check_estimator(estimator)
    return Episode._from_core(_core.rows_from_samples(x, u, t0=float(t[0]), h=float(h), per=per, estimator=estimator))


def _check_estimator(estimator) -> None:
    if estimator not in ESTIMATORS:
        raise InvalidArgumentError(f"estimator must be one of {', '.join(map(repr, ESTIMATORS))}, got {estimator!r}")


def learn_from_recorded(t, x, u, Q, R, *, interval: float | None = None, reverse: bool = False,
                        horizon: float | None = None, initial_gain=None, estimator: str | None = None,
                        options: LearningOptions = LearningOptions()) -> LearnedRegulator:
    """Learns a regulator from measurements recorded on a real plant.

    Parameters
    ----------
    t, x, u : arrays (k,), (k, n), (k, m)
        Uniformly sampled data (see :func:`rows_from_samples` for the accuracy).
    Q, R : array_like, shapes (n, n), (m, m)
        Weights of the regulator.
    reverse : bool
        Read the data backwards in time (terminal regulator); needs ``horizon``.
    estimator : {"auto", "ls", "iv"}, optional
        How noisy samples are handled (default ``options.estimator``); see
        :func:`rows_from_samples`.

    interval : float, optional
        Row length δt (default two sample steps).
    horizon : float, optional
        T, for ``reverse``.
    initial_gain : (m, n), optional
        K0 (default: LQR on the data's least-squares frozen pair).
    options : LearningOptions
        ``window``, ``max_error`` and the policy-iteration settings.

    Returns
    -------
    LearnedRegulator

    Raises
    ------
    ShapeError, NonFiniteError, InvalidArgumentError
        Inconsistent or non-finite samples, a non-uniform ``t``.
    ExcitationError, DivergenceError, NoConvergenceError, AccuracyError
        As :func:`learn_regulator`.

    Examples
    --------
    A record of ``dx/dt = -x + u`` under a three-sine probe (here simulated):

    >>> import numpy as np, sprl
    >>> from scipy.integrate import solve_ivp
    >>> t = np.linspace(0.0, 10.0, 5001)
    >>> probe = lambda s: 0.1 * (np.sin(3 * s) + np.sin(7.3 * s) + np.cos(1.1 * s))
    >>> run = solve_ivp(lambda s, x: -x + probe(s), (0.0, 10.0), [0.5], t_eval=t, rtol=1e-12, atol=1e-12)
    >>> x, u = run.y.T, probe(t)[:, None]
    >>> reg = sprl.learn_from_recorded(t, x, u, 1.0, 1.0)
    >>> round(float(reg.K[0, 0]), 6), bool(reg.error_estimate.total < 1e-6)
    (0.414214, True)
    """
    ep = rows_from_samples(t, x, u, interval=interval, estimator=options.estimator if estimator is None else estimator)
    if reverse:
        if horizon is None:
            raise InvalidArgumentError("reverse=True needs the horizon T")
        ep = ep.reversed(horizon)
    return learn_regulator(ep, Q, R, initial_gain=initial_gain, options=options)


def learn_regulators_from_recorded(t, x, u, *, Q=None, R=None, Q0=None, R0=None, Q1=None, R1=None,
                                   window: float | str | None = None, interval: float | None = None,
                                   estimator: str | None = None, xT=None,
                                   options: LearningOptions = LearningOptions()) -> LearningResult:
    """Learns both regulators from one recorded run over ``[t[0], t[-1]]``.

    The initial regulator is learned from the start of the record, the
    terminal one from its end read backwards in time (the horizon is the
    record's span from ``t[0]``).

    Parameters
    ----------
    t, x, u : arrays (k,), (k, n), (k, m)
        Uniform samples of the run (see :func:`rows_from_samples`).
    Q, R : array_like, shapes (n, n), (m, m), optional
        Weights for both regulators.
    Q0, R0, Q1, R1 : array_like, optional
        Or the initial (``Q0, R0``) and terminal (``Q1, R1``) regulators' own.
    window : float or "auto", optional
        Length of each regulator's data (default ``options.window``; "auto"
        chooses it, up to half the record).
    interval, estimator : optional
        As in :func:`learn_from_recorded`.
    xT : (n,), optional
        The target, for :meth:`LearningResult.controller` (default the last sample).

    Returns
    -------
    LearningResult
        With ``pair_error`` empty (there is no model to compare with).

    Examples
    --------
    >>> import numpy as np, sprl
    >>> from scipy.integrate import solve_ivp
    >>> t = np.linspace(0.0, 10.0, 5001)
    >>> probe = lambda s: 0.1 * (np.sin(3 * s) + np.sin(7.3 * s) + np.cos(1.1 * s))
    >>> run = solve_ivp(lambda s, x: -x + probe(s), (0.0, 10.0), [0.5], t_eval=t, rtol=1e-12, atol=1e-12)
    >>> x, u = run.y.T, probe(t)[:, None]
    >>> res = sprl.learn_regulators_from_recorded(t, x, u, Q=1.0, R=1.0)
    >>> round(float(res.Ka[0, 0]), 6), round(float(res.Kb[0, 0]), 6)
    (0.414214, -2.414214)
    """
    def pick(both, one, name):
        if one is None and both is None:
            raise InvalidArgumentError(f"pass {name[0]} (for both regulators) or {name}")
        return both if one is None else one
    Q0, R0 = pick(Q, Q0, "Q0"), pick(R, R0, "R0")
    Q1, R1 = pick(Q, Q1, "Q1"), pick(R, R1, "R1")
    est = options.estimator if estimator is None else estimator
    ep = rows_from_samples(t, x, u, interval=interval, estimator=est)
    t = np.asarray(t, float)
    T = float(t[-1] - t[0])
    if window is not None:
        options = replace(options, window=window)
    # Each regulator's data: at most half the record from its end (the core counts the rows).
    span = float(ep.t[-1] - ep.t[0])
    if options.window != "auto" and float(options.window) > span * (1 + 1e-9):
        raise InvalidArgumentError(f"window = {options.window} is longer than the record ({span:g})")
    half = span / 2 if options.max_window is None else min(span / 2, float(options.max_window))
    core = options.learn_options(max_window=half)
    initial = _learn(ep, Q0, R0, options.initial_gain, options, core)
    # Read backwards from the last boundary (β = t_end - t: only time differences matter to the rows).
    terminal = _learn(ep.reversed(float(ep.t[-1])), Q1, R1, options.terminal_gain, options, core)
    x = np.atleast_2d(np.asarray(x, float))
    goal = x[-1] if xT is None else xT
    return LearningResult(initial, terminal, {}, (), 0, T, x[0], np.asarray(goal, float), t0=float(t[0]))
