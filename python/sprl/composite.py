"""Composite controllers built from the two boundary layers (the paper's
Theorem 2.1), run in closed loop on the true plant.

With ``M_a = A(0) - B(0)K_a`` (Hurwitz) and ``M_b = A(1) - B(1)K_b``
(anti-Hurwitz), the layers are ``x_a(t) = e^{M_a t} a`` and
``x_b(t) = e^{M_b (t - T)} b``; the exact split solves
``a + e^{-M_b T} b = x0`` and ``e^{M_a T} a + b = xT``. Forms:

``"additive"``
    open loop ``u = -K_a x_a(t) - K_b x_b(t)``.
``"feedback"``
    ``u = -K_a x + (K_a - K_b) x_b(t)`` on the measured state.
``"switching"``
    the paper's form (scalar systems only): ``u = -K_a x`` on ``[0, t_c]`` and
    ``u = -K_b x`` on ``[t_c, T]``, where ``x_a(t_c) = x_b(t_c)``.
``"replanned"``
    the feedback form, re-splitting the measured ``x(t)`` into the two layers
    for the remaining horizon every ``replan_every`` steps, until
    ``stop_before`` before T where the split becomes singular.

Gains and layer matrices may come from any source: the model
(:meth:`CompositeGains.from_regulators`) or learning
(:meth:`CompositeGains.from_estimates`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from . import _core
from .errors import InvalidArgumentError, NonFiniteError, ShapeError
from .exact import ExactSolution
from .layers import Regulator
from .problem import Problem

__all__ = ["CompositeGains", "ClosedLoop", "Metrics", "FORMS", "boundary_split", "simulate_composite",
           "compare", "switching_time"]

FORMS = ("additive", "feedback", "switching", "replanned")


@dataclass(frozen=True)
class CompositeGains:
    """Gains and layer matrices of a composite controller.

    Attributes
    ----------
    Ka, Kb : ndarray, shape (m, n)
    Ma, Mb : ndarray, shape (n, n)
        ``A(0) - B(0) K_a`` and ``A(1) - B(1) K_b`` (model or estimates).
    source : str
        ``"model"`` or ``"learned"``.
    """

    Ka: np.ndarray
    Kb: np.ndarray
    Ma: np.ndarray
    Mb: np.ndarray
    source: str = "model"

    @classmethod
    def from_regulators(cls, initial: Regulator, terminal: Regulator, *, source: str = "model") -> "CompositeGains":
        return cls(initial.K, terminal.K, initial.closed_loop, terminal.closed_loop, source)

    @classmethod
    def from_estimates(cls, Ka, Kb, A0, B0, A1, B1, *, source: str = "learned") -> "CompositeGains":
        """From gains and (estimated) frozen pairs ``(A0, B0)`` at τ = 0 and ``(A1, B1)`` at τ = 1.

        Raises
        ------
        NonFiniteError
            Any input is NaN or infinite, e.g. a pair :func:`sprl.estimate_pair`
            could not identify from its rows.
        """
        Ka, Kb, A0, B0, A1, B1 = (np.asarray(v, dtype=float) for v in (Ka, Kb, A0, B0, A1, B1))
        for name, v in (("Ka", Ka), ("Kb", Kb), ("A0", A0), ("B0", B0), ("A1", A1), ("B1", B1)):
            if not np.isfinite(v).all():
                raise NonFiniteError(
                    f"{name} contains NaN or infinity; an estimated frozen pair is NaN when the window's "
                    "[∫x, ∫u] does not identify it: use a longer window or a larger exploration amplitude")
        return cls(Ka, Kb, A0 - B0 @ Ka, A1 - B1 @ Kb, source)


@dataclass(frozen=True)
class ClosedLoop:
    """A closed-loop run on the true plant.

    Attributes
    ----------
    form : str
    t : ndarray, shape (k,)
    x : ndarray, shape (k, n)
    u : ndarray, shape (k, m)
    cost : float
        ``½∫ x'Qx + u'Ru dt`` (an augmented RK4 state).
    terminal_error : float
        ``|x(T) - xT|``.
    """

    form: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    cost: float
    terminal_error: float


@dataclass(frozen=True)
class Metrics:
    """A closed loop against the exact optimum on the same grid."""

    cost: float
    optimal_cost: float
    terminal_error: float
    max_state_error: float
    max_control_error: float

    @property
    def relative_cost_gap(self) -> float:
        return (self.cost - self.optimal_cost) / abs(self.optimal_cost)

    def as_dict(self) -> dict:
        return {"cost": self.cost, "terminal_error": self.terminal_error,
                "max_state_error": self.max_state_error, "max_control_error": self.max_control_error}


def boundary_split(gains: CompositeGains, horizon: float, x0, xT) -> tuple[np.ndarray, np.ndarray]:
    """The exact 2n split ``(a, b) = (x_a(0), x_b(T))`` of the endpoint conditions."""
    n = gains.Ma.shape[0]
    Phi = expm(gains.Ma * horizon)
    Psi = expm(-gains.Mb * horizon)
    M = np.block([[np.eye(n), Psi], [Phi, np.eye(n)]])
    try:
        ab = np.linalg.solve(M, np.concatenate([np.asarray(x0, float), np.asarray(xT, float)]))
    except np.linalg.LinAlgError:
        raise InvalidArgumentError("the boundary split is singular: the horizon is too short for these layers") from None
    return ab[:n], ab[n:]


def switching_time(gains: CompositeGains, horizon: float, x0, xT) -> float:
    """``t_c`` with ``x_a(t_c) = x_b(t_c)`` (scalar systems only)."""
    if gains.Ma.shape != (1, 1):
        raise ShapeError("the switching form x_a(t_c) = x_b(t_c) has a solution only for scalar systems (n = 1); "
                         "use form='feedback' or 'additive' for n > 1")
    a, b = boundary_split(gains, horizon, x0, xT)
    ma, mb = gains.Ma[0, 0], gains.Mb[0, 0]
    if a[0] * b[0] <= 0:
        raise InvalidArgumentError("x_a and x_b have opposite signs, so x_a(t_c) = x_b(t_c) has no solution; "
                                   "use form='feedback'")
    tc = (math.log(b[0] / a[0]) - mb * horizon) / (ma - mb)
    if not 0 < tc < horizon:
        raise InvalidArgumentError(f"the switching time t_c = {tc:.4g} lies outside (0, T); use form='feedback'")
    return float(tc)


def _grid(horizon: float, step: float | None) -> tuple[float, int]:
    h = min(0.01, horizon / 200) if step is None else float(step)
    if not (math.isfinite(h) and h > 0):
        raise InvalidArgumentError(f"step must be finite and > 0, got {step!r}")
    steps = max(1, int(math.ceil(horizon / h - 1e-9)))
    return horizon / steps, steps


def _run(problem: Problem, gain, layers, x0, t0: float, h: float, steps: int, record_every: int) -> dict:
    return _core.simulate_feedback(problem.A.spec, problem.B.spec, problem.Q.spec, problem.R.spec,
                                   problem.horizon, np.asarray(gain, float), layers, np.asarray(x0, float),
                                   float(t0), h, int(steps), int(record_every))


def _join(parts: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    t = np.concatenate([parts[0]["t"]] + [p["t"][1:] for p in parts[1:]])
    x = np.concatenate([parts[0]["x"]] + [p["x"][1:] for p in parts[1:]])
    u = np.concatenate([parts[0]["u"]] + [p["u"][1:] for p in parts[1:]])
    return t, x, u, float(sum(p["cost"] for p in parts))


def simulate_composite(problem: Problem, gains: CompositeGains, *, form: str = "feedback",
                       step: float | None = None, points: int = 2001, replan_every: int = 1,
                       stop_before: float | None = None) -> ClosedLoop:
    """Runs a composite controller in closed loop on the true plant with RK4.

    Parameters
    ----------
    problem : Problem
        Supplies the true plant, weights and endpoints.
    gains : CompositeGains
        From the model or from learning.
    form : {"additive", "feedback", "switching", "replanned"}
    step : float, optional
        RK4 step (default ``min(0.01, T/200)``, rounded so T is a whole number of steps).
    points : int
        About this many samples are recorded.
    replan_every : int
        ``"replanned"``: RK4 steps between re-splits.
    stop_before : float, optional
        ``"replanned"``: no re-split in the last ``stop_before`` of the horizon
        (default ``5 * step``), where the split matrix becomes singular.

    Returns
    -------
    ClosedLoop
    """
    if form not in FORMS:
        raise InvalidArgumentError(f"form must be one of {FORMS}, got {form!r}")
    n, m = problem.states, problem.inputs
    for name, v, shp in (("Ka", gains.Ka, (m, n)), ("Kb", gains.Kb, (m, n)), ("Ma", gains.Ma, (n, n)),
                         ("Mb", gains.Mb, (n, n))):
        if np.shape(v) != shp:
            raise ShapeError(f"{name} has shape {np.shape(v)}, expected {shp}")
    T = problem.horizon
    h, steps = _grid(T, step)
    rec = max(1, steps // max(1, int(points) - 1))
    Ea = expm(gains.Ma * h / 2)
    Eb = expm(-gains.Mb * h / 2)
    zero = np.zeros((m, n))
    if form in ("additive", "feedback"):
        a, b = boundary_split(gains, T, problem.x0, problem.xT)
        if form == "additive":
            layers = [(-gains.Ka, Ea, a, False), (-gains.Kb, Eb, b, True)]
            out = _run(problem, zero, layers, problem.x0, 0.0, h, steps, rec)
        else:
            layers = [(gains.Ka - gains.Kb, Eb, b, True)]
            out = _run(problem, gains.Ka, layers, problem.x0, 0.0, h, steps, rec)
        t, x, u, cost = out["t"], out["x"], out["u"], out["cost"]
    elif form == "switching":
        tc = switching_time(gains, T, problem.x0, problem.xT)
        k = min(max(1, int(round(tc / h))), steps - 1)
        first = _run(problem, gains.Ka, [], problem.x0, 0.0, h, k, rec)
        second = _run(problem, gains.Kb, [], first["x"][-1], k * h, h, steps - k, rec)
        t, x, u, cost = _join([first, second])
    else:
        if int(replan_every) < 1:
            raise InvalidArgumentError("replan_every must be >= 1")
        stop = 5 * h if stop_before is None else float(stop_before)
        # Re-splitting matters only where the terminal layer is non-negligible:
        # before T - 36/min Re eig(M_b) (x_b below e^-36 there) one split serves.
        rate = float(np.linalg.eigvals(gains.Mb).real.min())
        reach = 36.0 / rate if rate > 0 else T
        parts = []
        k, xk = 0, problem.x0
        while k < steps:
            _, b = boundary_split(gains, T - k * h, xk, problem.xT)
            if k == 0 and T - reach > 0:
                seg = max(1, min(steps - k, int((T - reach) / h)))
            else:
                seg = min(int(replan_every), steps - k)
            # No re-split within `stop` of T, where the split matrix becomes singular.
            if T - (k + seg) * h <= stop:
                seg = steps - k
            end = k + seg
            w_end = expm(-gains.Mb * (T - end * h)) @ b  # x_b at the segment end, from this split
            part = _run(problem, gains.Ka, [(gains.Ka - gains.Kb, Eb, w_end, True)], xk, k * h, h, seg, rec)
            parts.append(part)
            k, xk = end, part["x"][-1]
        t, x, u, cost = _join(parts)
        # Segments of one step record every step; thin to about `points` samples, keeping T.
        keep = np.unique(np.concatenate([np.arange(0, t.size, max(1, t.size // max(1, int(points) - 1))), [t.size - 1]]))
        t, x, u = t[keep], x[keep], u[keep]
    return ClosedLoop(form, t, x, u, float(cost), float(np.linalg.norm(x[-1] - problem.xT)))


def compare(run: ClosedLoop, exact: ExactSolution) -> Metrics:
    """Cost, terminal error and the largest state and control errors against the exact optimum on ``run.t``."""
    xs, _, us = exact.at(run.t)
    return Metrics(run.cost, exact.cost, run.terminal_error, float(np.abs(run.x - xs).max()),
                   float(np.abs(run.u - us).max()))
