"""The learned second-order composite's error statement (issue 22): how far it can be from the model's
second-order composite, from the bounds of the learned numbers it is built from.

The learned composite is a function of the gains ``K_a``, ``K_b`` and each end's pair and drift rates
(:class:`sprl.PairRates`); each carries a bound. Two parts:

* ``prediction``: the first-order change of the composite's predicted state ``x̂ = x_a + x_b`` when every
  learned entry moves by its bound (central differences with the bound as the step, summed in absolute
  value over the entries: a bound to first order whatever their signs);
* ``mismatch``: the feedback form's loop answers the learned model's error along the prediction: with
  ``δr(t) ≤ (e_pair + s e_rate)(|x̂|₁ + |û|₁)``, s the time from the nearer end, the deviation is bounded
  by ``∫ g(t − σ) δr(σ) dσ``, where ``g(s) = max‖e^{(A − B K_a) s}‖_∞`` over the learned frozen pairs at
  the two ends.

``total = SAFETY·(prediction + mismatch)`` bounds ``max|x_learned − x_model|`` for the feedback form, the
closed loops of the learned and the model's second-order composites on the true plant. It does not
include the O(ε²) distance of the second-order composite itself from the optimum (the model's, which
no endpoint data estimate): ``sprl.compare`` against the exact solution measures that where a model exists.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ..composite import CompositeGains
from ..display import Tabular
from ..errors import AssumptionError, InvalidArgumentError
from ..layers import EndCoefficients

__all__ = ["CompositeBound", "composite_bound", "SAFETY"]

#: The statement's safety factor on its two first-order parts (the learned gains' is 2 as well).
SAFETY = 2.0

#: Predicted-trajectory samples: uniform over the horizon, and geometric toward each end (the layers).
UNIFORM_POINTS, LAYER_POINTS = 201, 60


@dataclass(frozen=True)
class CompositeBound(Tabular):
    """A bound on ``max_t |x_learned(t) − x_model(t)|`` for the learned second-order composite in the
    feedback form (see :func:`composite_bound` for its two parts).

    Attributes
    ----------
    total : float
        ``SAFETY·(prediction + mismatch)``; infinite when a perturbation within the bounds leaves a layer
        that does not decay (the data do not support the composite).
    prediction, mismatch : float
        The two parts.
    parts : dict
        ``prediction``'s share by learned quantity: ``Ka``, ``Kb``, ``pair_initial``, ``rates_initial``,
        ``pair_terminal``, ``rates_terminal``.
    """

    total: float
    prediction: float
    mismatch: float
    parts: dict

    def _table(self):
        return ("total", "prediction", "mismatch", *self.parts), [
            [self.total, self.prediction, self.mismatch, *self.parts.values()]
        ]


def _times(horizon: float) -> np.ndarray:
    near = np.geomspace(1e-3, 0.5, LAYER_POINTS) * horizon
    return np.unique(np.r_[np.linspace(0.0, horizon, UNIFORM_POINTS), near, horizon - near])


def composite_bound(result, *, form: str = "feedback") -> CompositeBound:
    """The error statement of ``result.composite_gains(order=2)`` in ``form`` (the feedback form only).

    ``prediction`` is the first-order change of the composite's predicted state ``x̂ = x_a + x_b`` when
    every learned entry (the gains, each end's pair and drift rates) moves by its bound, summed in
    absolute value; ``mismatch`` bounds the feedback loop's answer to the learned model's error along the
    prediction. ``total = SAFETY·(prediction + mismatch)`` bounds the distance of the learned closed loop
    from the model's second-order composite's; it does not include the O(ε²) distance of the
    second-order composite itself from the optimum.

    Raises
    ------
    InvalidArgumentError
        Another form (their open loops answer the model's error through the unknown plant).
    ExcitationError, InvalidArgumentError
        As :meth:`LearningResult.composite_gains` with ``order=2``.
    """
    if form != "feedback":
        raise InvalidArgumentError(f"the composite bound is for the feedback form, got {form!r}")
    gains = result.composite_gains(2)  # raises what order 2 raises
    ka, kb = result.initial, result.terminal
    T, x0, xT = result.horizon, result.x0, result.xT
    ts = _times(T)
    ends = list(gains.ends)

    def predict(Ka, Kb, initial: EndCoefficients, terminal: EndCoefficients):
        g = CompositeGains.from_estimates(
            Ka, Kb, initial.A, initial.B, terminal.A, terminal.B, source="learned", ends=(initial, terminal)
        )
        return g.controller(horizon=T, x0=x0, xT=xT, form="additive").predict(ts)

    x_hat, u_hat = predict(gains.Ka, gains.Kb, *ends)
    bounds = {
        "Ka": ka.error_estimate.total * np.abs(ka.K).max(),
        "Kb": kb.error_estimate.total * np.abs(kb.K).max(),
    }
    entries: dict = {}
    for side, reg, i in (("initial", ka, 0), ("terminal", kb, 1)):
        bounds[f"pair_{side}"] = reg.rates.pair_error
        bounds[f"rates_{side}"] = reg.rates.rate_error
        entries[f"pair_{side}"] = [(i, "A"), (i, "B")]
        entries[f"rates_{side}"] = [(i, "A_rate"), (i, "B_rate")]
    parts = {}
    total_sens = np.zeros_like(x_hat)
    try:
        for name in ("Ka", "Kb"):
            base = gains.Ka if name == "Ka" else gains.Kb
            sens = np.zeros_like(x_hat)
            for idx in np.ndindex(base.shape):
                step = np.zeros_like(base)
                step[idx] = bounds[name]
                hi = predict(*((base + step, gains.Kb) if name == "Ka" else (gains.Ka, base + step)), *ends)[0]
                lo = predict(*((base - step, gains.Kb) if name == "Ka" else (gains.Ka, base - step)), *ends)[0]
                sens += 0.5 * np.abs(hi - lo)
            parts[name] = float(sens.max())
            total_sens += sens
        for name, fields in entries.items():
            sens = np.zeros_like(x_hat)
            for i, field in fields:
                base = getattr(ends[i], field)
                for idx in np.ndindex(base.shape):
                    out = []
                    for sign in (1.0, -1.0):
                        moved = base.copy()
                        moved[idx] += sign * bounds[name]
                        changed = list(ends)
                        changed[i] = _replace(ends[i], field, moved)
                        out.append(predict(gains.Ka, gains.Kb, *changed)[0])
                    sens += 0.5 * np.abs(out[0] - out[1])
            parts[name] = float(sens.max())
            total_sens += sens
    except AssumptionError:
        # A layer stops decaying within the bounds: the data do not support the composite.
        inf = float("inf")
        return CompositeBound(inf, inf, inf, {k: parts.get(k, inf) for k in bounds})
    prediction = float(total_sens.max())
    mismatch = _mismatch(ts, x_hat, u_hat, gains, ka.rates, kb.rates, T)
    return CompositeBound(SAFETY * (prediction + mismatch), prediction, mismatch, parts)


def _replace(end: EndCoefficients, field: str, value: np.ndarray) -> EndCoefficients:
    values = {f: getattr(end, f) for f in EndCoefficients.FIELDS}
    values[field] = value
    return EndCoefficients(**values)


def _mismatch(ts, x_hat, u_hat, gains, rates_a, rates_b, T) -> float:
    """``max_t ∫ g(t − σ) δr(σ) dσ`` on the sample times (trapezoid), with the deviation loop's decay
    ``g`` the slower of ``A − B K_a`` at the two learned ends."""
    s = np.minimum(ts, T - ts)
    near_start = ts <= T / 2
    e_pair = np.where(near_start, rates_a.pair_error, rates_b.pair_error)
    e_rate = np.where(near_start, rates_a.rate_error, rates_b.rate_error)
    dr = (e_pair + s * e_rate) * (np.abs(x_hat).sum(axis=1) + np.abs(u_hat).sum(axis=1))
    (A0, B0), (A1, B1) = (gains.ends[0].A, gains.ends[0].B), (gains.ends[1].A, gains.ends[1].B)
    loops = [A0 - B0 @ gains.Ka, A1 - B1 @ gains.Ka]

    # g on a lag grid fine near 0 (its fast modes), interpolated at the samples' lags.
    lags = np.unique(np.r_[0.0, np.geomspace(1e-6 * T, T, 400)])
    g = np.array([max(np.abs(expm(L * d)).sum(axis=1).max() for L in loops) for d in lags])
    worst = 0.0
    for k in range(1, len(ts)):
        f = np.interp(ts[k] - ts[: k + 1], lags, g) * dr[: k + 1]
        worst = max(worst, float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(ts[: k + 1]))))
    return worst
