"""Exploration: one episode of the plant under the behaviour input
``u = -K_e x + e(t)`` (Rust core), with the probe designed from the options or,
``probe = "auto"``, from a pre-run's estimated loop."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .._arrays import as_matrix
from ..errors import InvalidArgumentError, NonFiniteError
from ..plant import Plant
from ..problem import Problem
from .episode import Episode, estimate_pair, rows_from_samples
from .options import LearningOptions, as_options
from .probe import ProbeDesign, _fixed_design

#: Length of the pre-run that ``probe = "auto"`` designs the band from, in rows.
PRE_RUN_ROWS = 500


def _gain(value, m: int, n: int, name: str) -> np.ndarray:
    g = as_matrix(value, name, shape=(m, n))
    if not np.all(np.isfinite(g)):
        raise NonFiniteError(f"{name} contains NaN or infinity; pass finite values only")
    return g


def explore(
    source: Problem | Plant,
    options: LearningOptions = LearningOptions(),
    *,
    t0: float = 0.0,
    t1: float | None = None,
    x0=None,
) -> Episode:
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
    return _explore(source, options, t0=t0, t1=t1, x0=x0)


def _explore(
    source: Problem | Plant, options: LearningOptions, *, t0: float, t1: float | None, x0, pair_only: bool = False
) -> Episode:
    """:func:`explore`; with ``pair_only``, rows of the pair regression's moments alone (for learning where
    policy iteration cannot be fitted, ``LearnOptions.fits_policy_iteration``)."""
    options = as_options(options)
    plant = _as_plant(source)
    n, m = plant.states, plant.inputs
    if t1 is None or x0 is None:
        if not isinstance(source, Problem):
            raise InvalidArgumentError("exploring a Plant needs the span's end t1 and the start state x0")
        t1 = source.horizon if t1 is None else t1
        x0 = source.x0 if x0 is None else x0
    t1 = float(t1)
    ke = (
        np.zeros((m, n))
        if options.exploration_gain is None
        else _gain(options.exploration_gain, m, n, "exploration_gain")
    )
    design = _design(plant, options, float(t0), t1, x0, ke) if options.probe == "auto" else _fixed_design(options)
    return Episode(_run(plant, options, float(t0), t1, x0, ke, design, pair_only=pair_only).core, design)


def _as_plant(source: Problem | Plant) -> Plant:
    if isinstance(source, Plant):
        return source
    if isinstance(source, Problem):
        return Plant.from_problem(source)
    raise InvalidArgumentError(
        f"expected a sprl.Problem or sprl.Plant, got {type(source).__name__}; for a "
        "python-control or scipy system use sprl.Plant.from_statespace(sys)"
    )


def _run(
    plant: Plant,
    options: LearningOptions,
    t0: float,
    t1: float,
    start,
    ke: np.ndarray,
    design: ProbeDesign,
    *,
    pair_only: bool = False,
) -> Episode:
    n, m = plant.states, plant.inputs
    freqs, phases, amp = design.signal(m)
    kw = dict(
        interval=float(options.interval),
        substeps=int(options.substeps),
        k0=ke,
        frequencies=freqs,
        phases=phases,
        amplitude=amp,
    )
    if options.measurement_noise is None or not np.any(np.asarray(options.measurement_noise) > 0):
        return Episode._from_core(plant._collect(start, t0, t1, pair_only=pair_only, **kw))
    noise = np.broadcast_to(np.asarray(options.measurement_noise, float), (n,))
    t, x, u = plant._collect_samples(start, t0, t1, **kw)
    # Seeded by the exploration's seed and the episode's start (two episodes, two streams).
    rng = np.random.default_rng([int(options.seed), 0x5EED, int(round(t0 * 1e6))])
    x = x + noise * rng.standard_normal(x.shape)
    return rows_from_samples(t, x, u, interval=float(options.interval), estimator=options.estimator)


def _design(plant: Plant, options: LearningOptions, t0: float, t1: float, start, ke: np.ndarray) -> ProbeDesign:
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
    return ProbeDesign(
        "log",
        (low, high),
        int(options.sines),
        float(options.amplitude),
        int(options.seed),
        "pre-run",
        (float(mags.min()), float(mags.max())),
        2 * np.pi / window,
    )
