"""Learning from measurements recorded on a real plant: one regulator, or
both from the two ends of one record."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .._arrays import as_matrix
from ..errors import InvalidArgumentError
from .episode import rows_from_samples
from .options import LearningOptions, as_options
from .regulator import LearnedRegulator, _learn, keyword_weights, learn_regulator
from .result import SIDES, LearningResult, both_failed, learn_sides


def learn_from_recorded(
    t,
    x,
    u,
    *args,
    Q=None,
    R=None,
    interval: float | None = None,
    reverse: bool = False,
    horizon: float | None = None,
    initial_gain=None,
    estimator: str | None = None,
    options: LearningOptions = LearningOptions(),
) -> LearnedRegulator:
    """Learns a regulator from measurements recorded on a real plant.

    Parameters
    ----------
    t, x, u : arrays (k,), (k, n), (k, m)
        Uniformly sampled data (see :func:`rows_from_samples` for the accuracy).
    *args : (Q, R), deprecated
        The weights positionally, as before: a ``FutureWarning``; pass ``Q=`` and ``R=``.
    Q, R : array_like, shapes (n, n), (m, m)
        Weights of the regulator, by keyword as in every learning entry point.
    reverse : bool
        Read the data backwards in time (terminal regulator); needs ``horizon``.
    estimator : {"auto", "ls", "iv"}, optional
        Deprecated: pass ``options=LearningOptions(estimator=...)`` (one way to say it).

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
    >>> reg = sprl.learn_from_recorded(t, x, u, Q=1.0, R=1.0)
    >>> round(float(reg.K[0, 0]), 6), bool(reg.error_estimate.total < 1e-6)
    (0.414214, True)
    """
    Q, R = keyword_weights("learn_from_recorded", args, Q, R)
    options = _estimator_keyword(options, estimator)
    ep = rows_from_samples(t, x, u, interval=interval, estimator=options.estimator)
    if reverse:
        if horizon is None:
            raise InvalidArgumentError("reverse=True needs the horizon T")
        ep = ep.reversed(horizon)
    return learn_regulator(ep, Q=Q, R=R, initial_gain=initial_gain, options=options)


def learn_regulators_from_recorded(
    t,
    x,
    u,
    *,
    Q=None,
    R=None,
    Q0=None,
    R0=None,
    Q1=None,
    R1=None,
    window: float | str | None = None,
    interval: float | None = None,
    estimator: str | None = None,
    xT=None,
    options: LearningOptions = LearningOptions(),
) -> LearningResult:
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
    interval : optional
        As in :func:`learn_from_recorded`.
    estimator : optional
        Deprecated: pass ``options=LearningOptions(estimator=...)``.
    xT : (n,), optional
        The target, for :meth:`LearningResult.controller` (default the last sample).

    Returns
    -------
    LearningResult
        With ``pair_error`` empty (there is no model to compare with). A
        regulator the record cannot support is returned as its typed error
        beside the other (as in :func:`learn_regulators`); when both fail, the
        initial side's error is raised.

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
    options = _estimator_keyword(options, estimator)
    ep = rows_from_samples(t, x, u, interval=interval, estimator=options.estimator)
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
    # The terminal side reads no row beyond its longest window: only those are reversed (a copy).
    reach = half if options.window == "auto" else max(half, float(options.window))
    learned, failed = learn_sides(
        {
            "initial": lambda: _learn(ep, Q0, R0, options.initial_gain, options, core),
            # Read backwards from the last boundary (β = t_end - t: only time differences matter to the rows).
            "terminal": lambda: _learn(
                ep.reversed(float(ep.t[-1]), within=reach), Q1, R1, options.terminal_gain, options, core
            ),
        }
    )
    if len(failed) == len(SIDES):
        raise both_failed(failed)
    x = np.atleast_2d(np.asarray(x, float))
    goal = x[-1] if xT is None else xT
    return LearningResult(
        learned.get("initial"),
        learned.get("terminal"),
        {},
        (),
        0,
        T,
        x[0],
        np.asarray(goal, float),
        t0=float(t[0]),
        initial_error=failed.get("initial"),
        terminal_error=failed.get("terminal"),
        weights=_constant_weights(Q0, R0, Q1, R1, ep.states, ep.inputs),
    )


def _constant_weights(Q0, R0, Q1, R1, n: int, m: int) -> dict | None:
    """The ends' weights with zero rates when they are the same at both ends (constant weights); None when
    they differ, since their rates are then unknown."""
    Q0, Q1 = as_matrix(Q0, "Q0", shape=(n, n)), as_matrix(Q1, "Q1", shape=(n, n))
    R0, R1 = as_matrix(R0, "R0", shape=(m, m)), as_matrix(R1, "R1", shape=(m, m))
    if not (np.array_equal(Q0, Q1) and np.array_equal(R0, R1)):
        return None
    return dict.fromkeys(SIDES, (Q0, R0, np.zeros_like(Q0), np.zeros_like(R0)))


def _estimator_keyword(options: LearningOptions, estimator: str | None) -> LearningOptions:
    """The options (checked by :func:`as_options`) with a (deprecated) ``estimator=`` keyword folded in:
    one way to say it."""
    options = as_options(options)
    if estimator is None:
        return options
    import warnings

    warnings.warn("estimator= is deprecated; pass options=LearningOptions(estimator=...)", FutureWarning, stacklevel=3)
    return replace(options, estimator=estimator)
