"""The learning options: exploration, data windows, the learning policy and
the acceptance bound (the ``[learning]`` table of a problem file). The
learning policy's options are the core's (:meth:`LearningOptions.learn_options`):
their defaults and ranges live there, and these take the defaults from it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _core
from .._arrays import as_number
from ..errors import InvalidArgumentError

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


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_real(v: Any) -> bool:
    return (
        isinstance(v, (int, float, np.integer, np.floating))
        and not isinstance(v, (bool, np.bool_))
        and math.isfinite(float(v))
    )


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
        estimate rise again. The search stops at a window whose gain
        reaches the estimates' rounding floor (1e-12): no longer one can
        be chosen.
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
        each checks the other (see :class:`ErrorEstimate`'s ``disagreement``),
        except that with ``"auto"`` and ``"ce"`` policy iteration is not fitted
        where it cannot be chosen. That covers windows where it trails the CE
        estimate hopelessly, and data too short for its ``row_margin``. In
        those cases CE is checked against its doubled window instead (the
        docs' method page, "PI or CE?").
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
        for k, hi in (
            ("substeps", 2**62),
            ("sines", _core.MAX_SINES),
            ("max_iter", 2**62),
            ("seed", 2**63 - 1),
            ("max_growth", 64),
        ):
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
        if not (_is_real(self.min_frequency) and self.min_frequency > 0):
            bad(f"min_frequency must be a number > 0, got {self.min_frequency!r}")
        if self.min_frequency > self.max_frequency:
            # Either may be the one to change: the default min_frequency is 0.1 rad/s.
            bad(
                f"the probe band is empty: min_frequency = {self.min_frequency:g} exceeds max_frequency = "
                f"{self.max_frequency:g} rad/s; raise max_frequency or lower min_frequency"
            )
        if self.gain not in GAINS:
            bad(f"gain must be one of {', '.join(map(repr, GAINS))}, got {self.gain!r}")
        if self.estimator not in ESTIMATORS:
            bad(f"estimator must be one of {', '.join(map(repr, ESTIMATORS))}, got {self.estimator!r}")
        if self.measurement_noise is not None:
            noise = np.asarray(self.measurement_noise)
            if noise.dtype.kind not in "iuf" or noise.ndim > 1 or not np.all(np.isfinite(noise)) or np.any(noise < 0):
                bad(
                    f"measurement_noise must be a number or a 1-D array of numbers >= 0, got {self.measurement_noise!r}"
                )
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
        return _core.LearnOptions(
            tol=float(self.tol),
            max_iter=int(self.max_iter),
            rank_rtol=float(self.rank_rtol),
            drift=self.drift if self.drift == "auto" else bool(self.drift),
            max_error=float(self.max_error),
            window=window,
            max_window=None if longest is None else float(longest),
            row_margin=float(self.row_margin),
            gain=str(self.gain),
        )


def as_options(options: Any) -> LearningOptions:
    """The one conversion of an ``options`` argument: a :class:`LearningOptions`, a mapping of its
    fields (as a study file's ``[learning]`` table), checked as the constructor checks them, or None
    for the defaults.

    Raises
    ------
    InvalidArgumentError
        Anything else, or a mapping with a key that is not an option.
    """
    if isinstance(options, LearningOptions):
        return options
    if options is None:
        return LearningOptions()
    if isinstance(options, Mapping):
        unknown = sorted(set(map(str, options)) - set(LearningOptions.__dataclass_fields__))
        if unknown:
            raise InvalidArgumentError(
                f"options: unknown keys {unknown}; the fields of sprl.LearningOptions are "
                f"{', '.join(LearningOptions.__dataclass_fields__)}"
            )
        return LearningOptions(**options)
    raise InvalidArgumentError(
        f"options must be a sprl.LearningOptions (or a dict of its fields), got {type(options).__name__}"
    )
