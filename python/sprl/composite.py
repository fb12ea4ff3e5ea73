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

:class:`Controller` is the same control law outside sprl's simulator,
``u = controller(t, x)`` (:meth:`CompositeGains.controller`). Its forms:

* additive: ``u = -K_a x_a(t) - K_b x_b(t)`` (open loop: ignores x);
* feedback: ``u = -K_a x + (K_a - K_b) x_b(t)`` (the default);
* switching: ``u = -K_a x`` before ``t_c``, ``-K_b x`` after (n = 1);
* replanned: the feedback form, with ``b`` re-split from the measured
  state at every sample time ``t_k = k·sample_time`` for the remaining
  horizon, up to ``stop_before`` (default five sample times) before T. It
  carries state between calls: call it at nondecreasing times, as a
  sampled loop does (a hardware loop, or a fixed-step simulation);
  :meth:`Controller.reset` starts a new run. Inside an adaptive ODE
  solver, whose trial steps go back in time, use the feedback form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from scipy.linalg import expm

from . import _core, plotting
from ._arrays import as_vector
from .errors import InvalidArgumentError, ShapeError
from .exact import ExactSolution
from .layers import Regulator
from .problem import Problem

__all__ = ["CompositeGains", "Controller", "ClosedLoop", "Metrics", "Form", "Additive", "Feedback", "Switching", "Replanned",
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

    Examples
    --------
    >>> import sprl
    >>> p = sprl.paper_example(epsilon=0.1)
    >>> gains = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    >>> gains.Ka, gains.Mb
    (array([[0.41421356]]), array([[1.56204994]]))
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

    def controller(self, *, horizon: float, x0, xT, form: str | Form = "feedback",
                   sample_time: float | None = None) -> Controller:
        """A deployable :class:`Controller` ``u = c(t, x)`` for ``horizon`` and the endpoints."""
        return Controller.build(self, horizon=horizon, x0=x0, xT=xT, form=form, sample_time=sample_time)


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

    def plot(self, ax=None, *, what: str = "x", label: str | None = None):
        """Draws ``x(t)`` (``what="x"``) or ``u(t)`` (``"u"``) on a matplotlib Axes (a new one if None)."""
        if what not in ("x", "u"):
            raise InvalidArgumentError(f"what must be 'x' or 'u', got {what!r}")
        return plotting.trajectory(self.t, getattr(self, what), ax=ax, label=label or self.form,
                                   ylabel="state x(t)" if what == "x" else "control u(t)", style="--")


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


def _grid(problem: Problem, gains: CompositeGains, step: float | None) -> tuple[float, int]:
    """The closed loop's RK4 grid: ``min(0.01, T/200)``, and for a time-varying plant at most
    ``RHO_STEP/ρ`` with ρ the largest spectral radius of ``A(τ) - B(τ)K`` for K in (0, K_a, K_b)
    (constant plants too fast for RK4 take the exact step in the core)."""
    horizon = problem.horizon
    h = min(0.01, horizon / 200) if step is None else float(step)
    if not (math.isfinite(h) and h > 0):
        raise InvalidArgumentError(f"step must be finite and > 0, got {step!r}")
    plant = problem.core.plant
    if step is None and not plant.is_time_invariant:
        zero = np.zeros_like(gains.Ka)
        rho = max(plant.loop_spectral_radius(k, 0.0, horizon) for k in (zero, gains.Ka, gains.Kb))
        if rho > 0:
            h = min(h, _core.RHO_STEP / rho)
    steps = max(1, int(math.ceil(horizon / h - 1e-9)))
    if steps > _core.MAX_STEPS:
        raise InvalidArgumentError(f"the closed loop needs {steps:.2e} RK4 steps of {h:.2e} over T = {horizon:g}, "
                                   f"beyond the budget of {_core.MAX_STEPS:.0e}: shorten the horizon, or pass a larger "
                                   "step if the plant allows it")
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
        RK4 step (default ``min(0.01, T/200)``, and at most ``0.01/ρ`` for a time-varying plant whose loop has
        spectral radius ρ; rounded so T is a whole number of steps). Constant plants too fast for RK4 at
        the step are integrated exactly.
    points : int
        About this many samples are recorded.

    Returns
    -------
    ClosedLoop

    Raises
    ------
    InvalidArgumentError
        An unknown form, a step that is not positive or too many steps.
    ShapeError
        Gains that do not fit the problem.

    Examples
    --------
    The composite is O(ε) from the optimum; re-planning removes the terminal miss:

    >>> import sprl
    >>> p = sprl.paper_example(epsilon=0.1)
    >>> gains = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    >>> exact = sprl.solve_exact(p)
    >>> m = sprl.compare(sprl.simulate_composite(p, gains, form="feedback"), exact)
    >>> f"{m.max_state_error:.1e}, {m.terminal_error:.1e}"
    '2.1e-03, 1.8e-03'
    >>> m = sprl.compare(sprl.simulate_composite(p, gains, form=sprl.Replanned(replan_every=5)), exact)
    >>> f"{m.terminal_error:.0e}"
    '7e-06'
    """
    form = as_form(form)
    n, m = problem.states, problem.inputs
    for name, v, shp in (("Ka", gains.Ka, (m, n)), ("Kb", gains.Kb, (m, n)), ("Ma", gains.Ma, (n, n)),
                         ("Mb", gains.Mb, (n, n))):
        if np.shape(v) != shp:
            raise ShapeError(f"{name} has shape {np.shape(v)}, expected {shp}")
    h, steps = _grid(problem, gains, step)
    rec = max(1, steps // max(1, int(points) - 1))
    out = form._run(problem, gains, h=h, steps=steps, record_every=rec)
    return ClosedLoop(form.name, out.t, out.x, out.u, float(out.cost), float(np.linalg.norm(out.x[-1] - problem.xT)))


def compare(run: ClosedLoop, exact: ExactSolution) -> Metrics:
    """Cost, terminal error and the largest state and control errors against the exact optimum on ``run.t``.

    Parameters
    ----------
    run : ClosedLoop
    exact : ExactSolution
        Interpolated (cubic Hermite) onto ``run.t``.

    Returns
    -------
    Metrics
        ``cost``, ``optimal_cost``, ``terminal_error = |x(T) − xT|``,
        ``max_state_error = max_t |x(t) − x*(t)|`` and ``max_control_error``.

    Examples
    --------
    >>> import sprl
    >>> p = sprl.paper_example(epsilon=0.1)
    >>> gains = sprl.CompositeGains.from_regulators(sprl.initial_regulator(p), sprl.terminal_regulator(p))
    >>> m = sprl.compare(sprl.simulate_composite(p, gains), sprl.solve_exact(p))
    >>> f"{m.relative_cost_gap:.1e}"
    '3.8e-03'
    """
    xs, _, us = exact.at(run.t)
    return Metrics(run.cost, exact.cost, run.terminal_error, float(np.abs(run.x - xs).max()),
                   float(np.abs(run.u - us).max()))


@dataclass(frozen=True)
class Controller:
    """``u = controller(t, x)``: a composite controller for a horizon and endpoints.

    Attributes
    ----------
    gains : CompositeGains
        ``Ka``, ``Kb`` (m, n) and the layer matrices ``Ma``, ``Mb`` (n, n).
    form : Form
    horizon : float
    x0, xT : (n,)
    a, b : (n,)
        The layer split ``x_a(0)`` and ``x_b(T)`` (``b`` is re-split by the replanned form).
    switching_time : float or None
        ``t_c`` of the switching form.
    sample_time : float or None
        The replanned form's re-split period.

    Examples
    --------
    A learned composite, deployed: call it with the measured state at each sample.

    >>> import sprl
    >>> p = sprl.paper_example(epsilon=0.1)
    >>> ctrl = sprl.learn_regulators(p).controller(horizon=p.horizon, x0=p.x0, xT=p.xT)
    >>> ctrl(0.0, p.x0).round(6)
    array([-0.207106])
    """

    gains: CompositeGains
    form: Form
    horizon: float
    x0: np.ndarray
    xT: np.ndarray
    a: np.ndarray
    b: np.ndarray
    switching_time: float | None = None
    sample_time: float | None = None
    _state: dict = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def build(cls, gains: CompositeGains, *, horizon: float, x0, xT, form: str | Form = "feedback",
              sample_time: float | None = None) -> Controller:
        """The controller of ``gains`` in ``form`` for ``horizon`` and the endpoints.

        ``sample_time`` (replanned form only, default ``min(0.01, T/200)``) is
        the period of the re-split.
        """
        form = as_form(form)
        T = float(horizon)
        if not (math.isfinite(T) and T > 0):
            raise InvalidArgumentError(f"horizon must be finite and > 0, got {horizon!r}")
        n = gains.Ka.shape[1]
        x0v, xTv = as_vector(x0, "x0", length=n), as_vector(xT, "xT", length=n)
        a, b = boundary_split(gains, T, x0v, xTv)
        tc = switching_time(gains, T, x0v, xTv) if form.name == "switching" else None
        if isinstance(form, Replanned):
            sample_time = min(0.01, T / 200) if sample_time is None else float(sample_time)
            if not (math.isfinite(sample_time) and 0 < sample_time < T):
                raise InvalidArgumentError(f"sample_time must be in (0, T), got {sample_time!r}")
        elif sample_time is not None:
            raise InvalidArgumentError("sample_time applies to the replanned form only")
        ctrl = cls(gains, form, T, x0v, xTv, np.asarray(a), np.asarray(b), tc, sample_time)
        ctrl.reset()
        return ctrl

    @property
    def Ka(self) -> np.ndarray:
        return self.gains.Ka

    @property
    def Kb(self) -> np.ndarray:
        return self.gains.Kb

    def reset(self) -> None:
        """Starts a new run (the replanned form's re-split state)."""
        self._state.update(b=np.array(self.b), next_sample=0.0, last_t=-math.inf)

    def x_a(self, t: float) -> np.ndarray:
        """The initial layer ``e^{M_a t} a``."""
        return expm(self.gains.Ma * float(t)) @ self.a

    def x_b(self, t: float) -> np.ndarray:
        """The terminal layer ``e^{M_b (t - T)} b`` (with the latest re-split ``b``)."""
        return expm(self.gains.Mb * (float(t) - self.horizon)) @ self._state["b"]

    def __call__(self, t: float, x: Any) -> np.ndarray:
        """The control ``u`` (m,) at time t for the measured state x (n,)."""
        t = float(t)
        x = np.asarray(x, dtype=float)
        n = self.gains.Ka.shape[1]
        if x.shape != (n,):
            raise ShapeError(f"x has shape {x.shape}, expected ({n},)")
        Ka, Kb = self.gains.Ka, self.gains.Kb
        name = self.form.name
        if name == "additive":
            return -Ka @ self.x_a(t) - Kb @ self.x_b(t)
        if name == "switching":
            return -(Ka if t < self.switching_time else Kb) @ x
        if name == "replanned":
            self._replan(t, x)
        return -Ka @ x + (Ka - Kb) @ self.x_b(t)

    def _replan(self, t: float, x: np.ndarray) -> None:
        st = self._state
        if t < st["last_t"]:
            raise InvalidArgumentError(
                f"the replanned controller was called at t = {t:g} after t = {st['last_t']:g}: call it at "
                "nondecreasing times (a sampled loop), reset() for a new run, or use the feedback form")
        st["last_t"] = t
        stop = self.form.stop_before if self.form.stop_before is not None else 5 * self.sample_time
        if t + 1e-12 < st["next_sample"] or self.horizon - t <= stop:
            return
        # Re-split the measured state for the remaining horizon: x = x_a + x_b(t), xT = e^{M_a s} x_a + b.
        s = self.horizon - t
        _, b = boundary_split(self.gains, s, x, self.xT)
        st["b"] = np.asarray(b)
        st["next_sample"] = (math.floor(t / self.sample_time + 1e-9) + 1) * self.sample_time
