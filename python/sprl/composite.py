"""Composite controllers built from the two boundary layers (the paper's
Theorem 2.1), run in closed loop on the true plant.

With ``M_a = A(0) - B(0)K_a`` (Hurwitz) and ``M_b = A(1) - B(1)K_b``
(anti-Hurwitz), the layers are ``x_a(t) = e^{M_a t} a`` and
``x_b(t) = e^{M_b (t - T)} b``; the exact split solves
``a + e^{-M_b T} b = x0`` and ``e^{M_a T} a + b = xT``. The forms are small
frozen classes (:class:`Additive`, :class:`Feedback`, :class:`Switching`,
:class:`Replanned`); each runs as one call into the Rust core.

Gains and layer matrices may come from any source: the model
(:meth:`CompositeGains.from_regulators`) or learning
(:meth:`CompositeGains.from_estimates`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from . import _core
from .errors import InvalidArgumentError, ShapeError
from .exact import ExactSolution
from .layers import Regulator
from .problem import Problem

__all__ = ["CompositeGains", "ClosedLoop", "Metrics", "Form", "Additive", "Feedback", "Switching", "Replanned",
           "FORMS", "as_form", "boundary_split", "simulate_composite", "compare", "switching_time"]


@dataclass(frozen=True)
class Form:
    """How the two layers are combined into one control (base class)."""

    name: ClassVar[str] = ""

    def _run(self, problem: Problem, gains: CompositeGains, *, h: float, steps: int, record_every: int):
        return problem.core.simulate_composite(gains.core, self.name, h=h, steps=steps, record_every=record_every)


@dataclass(frozen=True)
class Additive(Form):
    """Open loop ``u = -K_a x_a(t) - K_b x_b(t)``."""

    name: ClassVar[str] = "additive"


@dataclass(frozen=True)
class Feedback(Form):
    """``u = -K_a x + (K_a - K_b) x_b(t)`` on the measured state: robust to
    disturbances on the forward layer. The default."""

    name: ClassVar[str] = "feedback"


@dataclass(frozen=True)
class Switching(Form):
    """The paper's form, scalar systems only: ``u = -K_a x`` on ``[0, t_c]`` and
    ``u = -K_b x`` on ``[t_c, T]``, where ``x_a(t_c) = x_b(t_c)``."""

    name: ClassVar[str] = "switching"


@dataclass(frozen=True)
class Replanned(Form):
    """The feedback form, re-splitting the measured ``x(t)`` into the two layers
    for the remaining horizon every ``replan_every`` RK4 steps wherever the
    terminal layer is above rounding. Drives the terminal miss far below O(ε).

    Near T the split becomes singular: x_a and x_b become indistinguishable
    (``I - e^{M_a s} e^{-M_b s} ≈ B(K_a - K_b) s`` has rank m to first order).
    By default it stops five RK4 steps before T, or earlier where the split
    would amplify an error in the measured state by more than
    ``sprl._core.MAX_SPLIT_GAIN`` (100; this matters for n > 1, where the
    split's condition grows like s^-(n-1)). A number ``stop_before`` stops it
    in the last ``stop_before`` time units instead."""

    name: ClassVar[str] = "replanned"
    replan_every: int = 1
    stop_before: float | None = None

    def __post_init__(self):
        if isinstance(self.replan_every, bool) or not isinstance(self.replan_every, int) or self.replan_every < 1:
            raise InvalidArgumentError(f"replan_every must be an integer >= 1, got {self.replan_every!r}")

    def _run(self, problem: Problem, gains: CompositeGains, *, h: float, steps: int, record_every: int):
        stop = None if self.stop_before is None else float(self.stop_before)
        return problem.core.simulate_composite(gains.core, self.name, h=h, steps=steps, record_every=record_every,
                                               replan_every=self.replan_every, stop_before=stop)


#: The forms by name, with their default options.
FORMS: dict[str, Form] = {f.name: f for f in (Additive(), Feedback(), Switching(), Replanned())}


def as_form(form: str | Form) -> Form:
    """A :class:`Form` from itself or its name."""
    if isinstance(form, Form):
        return form
    if isinstance(form, str) and form in FORMS:
        return FORMS[form]
    raise InvalidArgumentError(f"form must be one of {tuple(FORMS)} or a Form object, got {form!r}")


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

    Raises
    ------
    ShapeError, NonFiniteError
        On construction, from the core's checks (a learned pair the data could
        not identify is NaN, and so is its layer matrix).
    """

    Ka: np.ndarray
    Kb: np.ndarray
    Ma: np.ndarray
    Mb: np.ndarray
    source: str = "model"
    core: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "core", _core.CompositeGains(self.Ka, self.Kb, self.Ma, self.Mb))

    @classmethod
    def from_regulators(cls, initial: Regulator, terminal: Regulator, *, source: str = "model") -> CompositeGains:
        return cls(initial.K, terminal.K, initial.closed_loop, terminal.closed_loop, source)

    @classmethod
    def from_estimates(cls, Ka, Kb, A0, B0, A1, B1, *, source: str = "learned") -> CompositeGains:
        """From gains and (estimated) frozen pairs ``(A0, B0)`` at τ = 0 and ``(A1, B1)`` at τ = 1."""
        Ka, Kb, A0, B0, A1, B1 = (np.asarray(v, dtype=float) for v in (Ka, Kb, A0, B0, A1, B1))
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
    return gains.core.layer_split(float(horizon), x0, xT)


def switching_time(gains: CompositeGains, horizon: float, x0, xT) -> float:
    """``t_c`` with ``x_a(t_c) = x_b(t_c)`` (scalar systems only)."""
    return gains.core.switching_time(float(horizon), x0, xT)


def _grid(horizon: float, step: float | None) -> tuple[float, int]:
    h = min(0.01, horizon / 200) if step is None else float(step)
    if not (math.isfinite(h) and h > 0):
        raise InvalidArgumentError(f"step must be finite and > 0, got {step!r}")
    steps = max(1, int(math.ceil(horizon / h - 1e-9)))
    return horizon / steps, steps


def simulate_composite(problem: Problem, gains: CompositeGains, *, form: str | Form = "feedback",
                       step: float | None = None, points: int = 2001) -> ClosedLoop:
    """Runs a composite controller in closed loop on the true plant with RK4.

    Parameters
    ----------
    problem : Problem
        Supplies the true plant, weights and endpoints.
    gains : CompositeGains
        From the model or from learning.
    form : Form or {"additive", "feedback", "switching", "replanned"}
        A form object (e.g. ``Replanned(replan_every=5)``) or its name.
    step : float, optional
        RK4 step (default ``min(0.01, T/200)``, rounded so T is a whole number of steps).
    points : int
        About this many samples are recorded.

    Returns
    -------
    ClosedLoop
    """
    form = as_form(form)
    n, m = problem.states, problem.inputs
    for name, v, shp in (("Ka", gains.Ka, (m, n)), ("Kb", gains.Kb, (m, n)), ("Ma", gains.Ma, (n, n)),
                         ("Mb", gains.Mb, (n, n))):
        if np.shape(v) != shp:
            raise ShapeError(f"{name} has shape {np.shape(v)}, expected {shp}")
    h, steps = _grid(problem.horizon, step)
    rec = max(1, steps // max(1, int(points) - 1))
    out = form._run(problem, gains, h=h, steps=steps, record_every=rec)
    return ClosedLoop(form.name, out.t, out.x, out.u, float(out.cost), float(np.linalg.norm(out.x[-1] - problem.xT)))


def compare(run: ClosedLoop, exact: ExactSolution) -> Metrics:
    """Cost, terminal error and the largest state and control errors against the exact optimum on ``run.t``."""
    xs, _, us = exact.at(run.t)
    return Metrics(run.cost, exact.cost, run.terminal_error, float(np.abs(run.x - xs).max()),
                   float(np.abs(run.u - us).max()))
