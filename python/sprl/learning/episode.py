"""An episode's data rows (in the core, read out on demand), rows from
recorded samples, and the least-squares frozen pair of a window."""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from .. import _core
from .._arrays import as_number, as_real_array
from ..errors import InvalidArgumentError, NonFiniteError, ShapeError
from .options import ESTIMATORS
from .probe import ProbeDesign


def _block(name: str) -> functools.cached_property:
    """An array of the rows, read out of the core on first use (``learn_regulators`` never reads them)."""

    def get(self):
        return getattr(self.core, name)

    get.__name__ = name
    return functools.cached_property(get)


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
    ``time_reversed`` is True for rows read backwards in time (:meth:`reversed`): a regulator learned on
    them reports ``P`` in forward time (:class:`LearnedRegulator`).
    """

    #: The default of an episode pickled before the attribute existed.
    time_reversed: bool = False

    def __init__(self, core: Any, design: ProbeDesign | None = None, time_reversed: bool = False):
        self.core = core
        self.design = design
        self.time_reversed = bool(time_reversed)

    @classmethod
    def _from_core(cls, rows: Any, design: ProbeDesign | None = None, time_reversed: bool = False) -> Episode:
        """The one wrapper of the core's rows: their arrays are views read on demand, not copies made here."""
        return cls(rows, design, time_reversed)

    t = _block("t")
    x = _block("x")
    u = _block("u")
    dxx = _block("dxx")
    ixx = _block("ixx")
    ixu = _block("ixu")
    ix = _block("ix")
    iu = _block("iu")
    jxx = _block("jxx")
    jxu = _block("jxu")
    jx = _block("jx")
    ju = _block("ju")
    j2xx = _block("j2xx")
    j2xu = _block("j2xu")
    j2x = _block("j2x")
    j2u = _block("j2u")

    def __repr__(self) -> str:
        return f"Episode(rows={self.rows}, states={self.states}, inputs={self.inputs}, estimator={self.estimator!r})"

    @property
    def rows(self) -> int:
        return len(self.core)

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
        return self.core.states

    @property
    def inputs(self) -> int:
        return self.core.inputs

    def select(self, start: int, stop: int) -> Episode:
        """Rows ``start:stop``."""
        return Episode._from_core(self.core.select(int(start), int(stop)), self.design, self.time_reversed)

    def reversed(self, horizon: float, *, within: float | None = None) -> Episode:
        """The rows read backwards in time, β = T - t (data of the reversed pair); T must be a finite
        number at or after the last row's end (else :class:`InvalidArgumentError`). With ``within``,
        only the rows that start within it of T: all a learner limited to windows of ``within`` reads
        (``max_window``), without a reversed copy of the rest."""
        within = None if within is None else as_number(within, "within")
        rows = self.core.reversed(as_number(horizon, "horizon"), within)
        return Episode._from_core(rows, self.design, not self.time_reversed)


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
    The noise level per state is estimated from the samples' sixth
    differences (``Episode.noise``); white noise is assumed, and noise on
    ``u`` is not modelled. Simpson's error per unit time is
    ``h⁴/180 max|f⁗|``. For an exploration at frequency ω the products
    oscillate at up to 2ω, so the relative integral error is about
    ``(2ωh)⁴/180``: sample at least ~20× faster than the fastest probe
    frequency for 1e-6 (``tests/test_learning.py`` measures the learned-gain
    error against the rate). The error estimate measures it: rows of a
    multiple of four steps carry a twin from every other sample (Simpson at
    2h, Richardson), other rows (the noise-robust ones too) a twin with each
    panel's error ``−(h⁵/90) f⁗`` removed (from the nearest samples'
    differences).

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
    # Timestamps carry their own type's rounding (float32, or Unix-epoch times): it sets the spacing tolerance.
    t_eps = (
        float(np.finfo(t.dtype).eps)
        if isinstance(t, np.ndarray) and t.dtype.kind == "f"
        else float(np.finfo(float).eps)
    )
    t = as_real_array(t, "t")
    x = np.atleast_2d(as_real_array(x, "x"))
    u = as_real_array(u, "u")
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
    rounding = 4.0 * t_eps * float(np.abs(t).max())
    if np.all(t == t[0]):
        raise InvalidArgumentError(
            f"every timestamp is {t[0]:.17g}: at that magnitude their type ({t_eps:.1e} precision) cannot tell "
            "the samples apart, or they were not advanced; subtract t[0] in float64 before any conversion"
        )
    if not h > 0:
        raise InvalidArgumentError("samples must be in increasing time (t[-1] > t[0])")
    if rounding > 1e-2 * h:
        raise InvalidArgumentError(
            f"the timestamps' rounding ({rounding:.1e} at |t| up to {np.abs(t).max():.3g} in {t_eps:.1e} precision) "
            f"is above 1 % of the sample step h = {h:.3g}: the sample times are not known well enough; subtract "
            "t[0] in float64 before any conversion to a coarser type"
        )
    off = float(np.abs(np.diff(t) - h).max())
    tol = 1e-6 * h + rounding
    if off > tol:
        raise InvalidArgumentError(
            f"samples must be uniformly spaced in increasing time: a step differs from h = {h:.6g} by {off:.2e}, "
            f"above the tolerance {tol:.2e} (1e-6 h plus the timestamps' rounding); resample them first"
        )
    if interval is not None:
        # At most the record's span (one row): a longer one would overflow the steps per row.
        interval = as_number(interval, "interval", low=0.0, low_open=True, high=float(t[-1] - t[0]))
    per = 2 if interval is None else int(round(interval / h))
    if per < 2 or per % 2 or abs(per * h - (interval or 2 * h)) > 1e-6 * h:
        raise InvalidArgumentError(
            f"interval must be an even whole number of sample steps (h = {h:g}), got {interval:g}"
        )
    _check_estimator(estimator)
    return Episode._from_core(_core.rows_from_samples(x, u, t0=float(t[0]), h=float(h), per=per, estimator=estimator))


def _check_estimator(estimator) -> None:
    if estimator not in ESTIMATORS:
        raise InvalidArgumentError(f"estimator must be one of {', '.join(map(repr, ESTIMATORS))}, got {estimator!r}")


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
