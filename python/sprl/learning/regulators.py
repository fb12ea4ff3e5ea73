"""Learning both regulators from exploration of a plant: an episode at each
end, the terminal one read backwards in time, grown when the data fall short."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from .._arrays import as_matrix, as_number, as_vector
from ..errors import AccuracyError, DivergenceError, ExcitationError, InvalidArgumentError
from ..layers import EndCoefficients
from ..plant import Plant
from ..problem import Problem
from .explore import _as_plant, _explore
from .options import DEFAULT_MAX_WINDOW, LearningOptions, as_options
from .regulator import _learn
from .result import SIDES, LearningResult, both_failed, learn_sides


def learn_regulators(
    source: Problem | Plant,
    options: LearningOptions = LearningOptions(),
    *,
    Q=None,
    R=None,
    horizon: float | None = None,
    x0=None,
    xT=None,
    progress: Callable[[str], None] | None = None,
) -> LearningResult:
    """Learns K_a and K_b from exploration data, without the model.

    The initial regulator uses rows from ``[0, w]`` with ``Q(0), R(0)``; the
    terminal one rows from ``[T - w, T]`` read backwards with ``Q(1), R(1)``,
    where ``w ≤ max_window`` (default ``min(T/2, 100)``). When the horizon is
    longer than both windows, the middle is not simulated: the terminal data
    come from a second run of the plant from ``x0`` starting at ``T - w``.
    When a regulator cannot be learned to ``max_error`` (an
    :class:`ExcitationError`, an :class:`AccuracyError`, or a
    :class:`DivergenceError` from a K0 the data designed), its episode is
    explored again with twice the sines and amplitude, up to
    ``options.max_growth`` times. A side that still fails is returned as its
    typed error beside the other regulator (:attr:`LearningResult.complete`
    is then False, and ``Ka`` or ``Kb`` of that side raises it); when both
    fail, the initial side's error is raised, naming the terminal side's.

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
    progress : callable, optional
        Called with a line before each phase (exploration, each side's learning, a retry with more
        excitation): ``sprl solve`` prints them on stderr with the elapsed time.

    Returns
    -------
    LearningResult
        Both regulators (or one and the other's error), how far the estimated
        frozen pairs are from the truth (when the plant has a model), and the
        probes used.

    Examples
    --------
    >>> import sprl
    >>> res = sprl.learn_regulators(sprl.paper_example(epsilon=0.1))
    >>> round(float(res.Ka[0, 0]), 5), round(float(res.Kb[0, 0]), 5)
    (0.41421, -2.76205)
    >>> bool(res.initial.error_estimate.total < 1e-6)
    True
    """
    options = as_options(options)
    plant = _as_plant(source)
    if isinstance(source, Problem):
        if any(v is not None for v in (Q, R, horizon, x0, xT)):
            raise InvalidArgumentError("Q, R, horizon, x0 and xT come from the problem; pass them with a Plant only")
        T, x0, xT = source.horizon, source.x0, source.xT
        _, _, Q0, R0 = source.at(0.0)
        _, _, Q1, R1 = source.at(1.0)
        ends = {side: EndCoefficients.of(source, side) for side in SIDES}
        weights = {side: (e.Q, e.R, e.Q_rate, e.R_rate) for side, e in ends.items()}
    else:
        missing = [k for k, v in (("Q", Q), ("R", R), ("horizon", horizon), ("x0", x0), ("xT", xT)) if v is None]
        if missing:
            raise InvalidArgumentError(f"learning on a Plant needs {', '.join(missing)}")
        T = as_number(horizon, "horizon", low=0.0, low_open=True)
        n, m = plant.states, plant.inputs
        Q0 = Q1 = as_matrix(Q, "Q", shape=(n, n))
        R0 = R1 = as_matrix(R, "R", shape=(m, m))
        # Constant weights: no rates.
        weights = dict.fromkeys(SIDES, (Q0, R0, np.zeros_like(Q0), np.zeros_like(R0)))
        x0, xT = as_vector(x0, "x0", length=n), as_vector(xT, "xT", length=n)
    if options.window == "auto":
        w = min(T / 2, DEFAULT_MAX_WINDOW if options.max_window is None else float(options.max_window))
    else:
        w = float(options.window)
        if w > T * (1 + 1e-12):
            raise InvalidArgumentError(
                f"[learning] window = {options.window} is longer than the horizon "
                f"T = {T:g}; use a window <= T (or 'auto')"
            )
    say = progress or (lambda line: None)
    grown, learned, failed, designs = options, {}, {}, {}
    for growth in range(int(options.max_growth) + 1):
        if growth:
            # More excitation for the sides still missing: twice the sines and the amplitude (the same seed).
            grown = replace(grown, sines=2 * int(grown.sines), amplitude=2 * float(grown.amplitude))
        missing = [s for s in SIDES if s not in learned]
        if growth:
            say(
                f"learning: exploring the {' and '.join(missing)} side again, {grown.sines} sines, amplitude "
                f"{grown.amplitude:g}"
            )
        got, failed, tried = _learn_both(plant, grown, w, T, x0, (Q0, R0, Q1, R1), missing, say)
        learned.update(got)
        designs.update(tried)
        if not failed or not all(_more_excitation_may_help(side, e, options) for side, e in failed.items()):
            break
    if len(failed) == len(SIDES):
        raise both_failed(failed)
    errors = {}
    if isinstance(source, Problem):
        (A0, B0), (A1, B1) = source.at(0.0)[:2], source.at(1.0)[:2]
    elif plant.core is not None:
        # A plant's coefficients are functions of τ = t/T_plant; the endpoints of this horizon.
        (A0, B0), (A1, B1) = plant.model_at(0.0), plant.model_at(min(T / plant.core.horizon, 1.0))
    if isinstance(source, Problem) or plant.core is not None:
        if "initial" in learned:
            errors["A0"] = float(np.abs(learned["initial"].A_estimate - A0).max())
            errors["B0"] = float(np.abs(learned["initial"].B_estimate - B0).max())
        if "terminal" in learned:
            errors["A1"] = float(np.abs(-learned["terminal"].A_estimate - A1).max())
            errors["B1"] = float(np.abs(-learned["terminal"].B_estimate - B1).max())
    return LearningResult(
        learned.get("initial"),
        learned.get("terminal"),
        errors,
        (designs["initial"], designs["terminal"]),
        growth,
        T,
        np.asarray(x0, float),
        np.asarray(xT, float),
        initial_error=failed.get("initial"),
        terminal_error=failed.get("terminal"),
        weights=weights,
    )


def _more_excitation_may_help(side: str, exc: Exception, options: LearningOptions) -> bool:
    """Whether a side's failure is the data's: short excitation, an estimate above ``max_error``, or policy
    iteration diverging from a K0 the data designed (directions the fit's residual hides); a given K0 that
    does not stabilize is the caller's to change."""
    if isinstance(exc, (ExcitationError, AccuracyError)):
        return True
    given = options.initial_gain if side == "initial" else options.terminal_gain
    return isinstance(exc, DivergenceError) and given is None


def _learn_both(plant: Plant, options: LearningOptions, w: float, T: float, x0, weights, sides, say) -> tuple:
    """Explores and learns the regulators of ``sides`` from windows of at most ``w`` time units at each end:
    the regulators and the data's errors by side, and each side's probe design. ``say`` gets a line per
    phase."""
    Q0, R0, Q1, R1 = weights
    core = options.learn_options(max_window=w)
    # Where policy iteration cannot be fitted on a window of w (the core's rule, given at most this many
    # rows), the episodes carry the pair's moments alone: at n = 50, 3 % of the full rows' memory.
    # (capped: a window of more rows than an index holds is the sampling's to refuse, with its own error)
    most_rows = int(min(w / float(options.interval) * (1 + 1e-9), 2.0**62)) + 1
    pair_only = not core.fits_policy_iteration(plant.states, plant.inputs, most_rows)
    if 2 * w < T * (1 - 1e-9):
        say(f"learning: exploring the windows [0, {w:g}] and [{T - w:g}, {T:g}]")
        first = _explore(plant, options, t0=0.0, t1=w, x0=x0, pair_only=pair_only) if "initial" in sides else None
        last = _explore(plant, options, t0=T - w, t1=T, x0=x0, pair_only=pair_only) if "terminal" in sides else None
    else:
        say(f"learning: exploring the whole horizon [0, {T:g}]")
        first = last = _explore(plant, options, t0=0.0, t1=T, x0=x0, pair_only=pair_only)

    def initial():
        say(f"learning: the initial regulator from {first.rows} rows")
        return _learn(first, Q0, R0, options.initial_gain, options, core)

    def terminal():
        # Read backwards from T: the core counts the window's rows from the reversed start.
        say(f"learning: the terminal regulator from {last.rows} rows (reversed time)")
        return _learn(last.reversed(T, within=w), Q1, R1, options.terminal_gain, options, core)

    learners = {"initial": initial, "terminal": terminal}
    learned, failed = learn_sides({s: learners[s] for s in sides})
    episodes = {"initial": first, "terminal": last}
    return learned, failed, {s: episodes[s].design for s in sides}
