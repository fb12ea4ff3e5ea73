"""Composite controllers built from the two boundary layers (the paper's
Theorem 2.1), run in closed loop on the true plant.

With ``M_a = A(0) - B(0)K_a`` (Hurwitz) and ``M_b = A(1) - B(1)K_b``
(anti-Hurwitz), the layers are ``x_a(t) = e^{M_a t} a`` and
``x_b(t) = e^{M_b (t - T)} b``; the exact split solves
``a + e^{-M_b T} b = x0`` and ``e^{M_a T} a + b = xT``. The forms are small
frozen classes (:class:`Additive`, :class:`Feedback`, :class:`Switching`,
:class:`Replanned`); each runs as one call into the Rust core.

Gains and layer matrices may come from any source: the model
(:meth:`CompositeGains.from_regulators`, :meth:`CompositeGains.from_problem`)
or learning (:meth:`CompositeGains.from_estimates`).

**Order 2.** With each end's coefficients and their rates
(:class:`sprl.EndCoefficients`), each layer is corrected to first order in ε
(:meth:`CompositeGains.second_order`): the composite is then ``O(ε²)`` off
the optimum instead of ``O(ε)``. The additive and feedback forms support it
(the feedback form applies ``K_a`` to the deviation from the predicted
``x_a + x_b``); the switching and re-planned forms are first-order only.

:class:`Controller` is the same control law outside sprl's simulator,
``u = controller(t, x)`` (:meth:`CompositeGains.controller`). Its forms:

* additive: ``u = -K_a x_a(t) - K_b x_b(t)`` (open loop: ignores x);
* feedback: ``u = -K_a x + (K_a - K_b) x_b(t)`` (the default);
* switching: ``u = -K_a x`` before ``t_c``, ``-K_b x`` after (n = 1);
* replanned: the feedback form, with ``b`` re-split from the measured
  state at every ``replan_every``-th sample time ``t_k = k·sample_time``
  for the remaining horizon, up to ``stop_before`` before T (by default
  where the split would amplify a state error by more than
  ``MAX_SPLIT_GAIN``, and at least five sample times). It carries state
  between calls: sample it at nondecreasing times, as a sampled loop does
  (a hardware loop, or a fixed-step simulation whose intermediate stages
  pass ``sample=False``); :meth:`Controller.reset` starts a new run. Inside
  an adaptive ODE solver, whose trial steps go back in time, use the
  feedback form.
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from . import _core, plotting
from ._arrays import as_matrix, as_number
from .display import Tabular
from .errors import InvalidArgumentError
from .exact import MAX_POINTS, ExactSolution
from .layers import EndCoefficients, Regulator, initial_regulator, terminal_regulator
from .problem import Problem
from .pycontrol import iosystem

__all__ = [
    "CompositeGains",
    "Controller",
    "ClosedLoop",
    "Metrics",
    "Form",
    "Additive",
    "Feedback",
    "Switching",
    "Replanned",
    "FORMS",
    "as_form",
    "as_order",
    "ORDERS",
    "boundary_split",
    "simulate_composite",
    "compare",
    "switching_time",
]


@dataclass(frozen=True)
class Form:
    """How the two layers are combined into one control (base class)."""

    name: ClassVar[str] = ""

    def _options(self) -> dict:
        """The form's options as the core's keywords."""
        return {}

    def _run(self, problem: Problem, gains: CompositeGains, *, step: float | None, points: int):
        return problem.core.simulate_composite(gains.core, self.name, step=step, points=points, **self._options())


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
        every = self.replan_every
        if isinstance(every, bool) or not isinstance(every, int) or not 1 <= every <= 2**62:
            raise InvalidArgumentError(f"replan_every must be an integer from 1 to 2**62, got {self.replan_every!r}")

    def _options(self) -> dict:
        stop = None if self.stop_before is None else float(self.stop_before)
        return {"replan_every": self.replan_every, "stop_before": stop}


#: The forms by name (the core's list, ``sprl._core.FORMS``), with their default options.
FORMS: dict[str, Form] = {f.name: f for f in (Additive(), Feedback(), Switching(), Replanned())}
assert tuple(FORMS) == tuple(_core.FORMS), "the forms are the core's"


#: The composite's orders in ε: the paper's (1) and the corrected one (2).
ORDERS = (1, 2)


def as_order(order) -> int:
    """``order`` checked: 1 or 2."""
    if isinstance(order, bool) or not isinstance(order, numbers.Integral) or order not in ORDERS:
        raise InvalidArgumentError(f"order must be 1 or 2 (an integer), got {order!r}")
    return int(order)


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
    ends : (EndCoefficients, EndCoefficients) or None
        The initial and terminal ends' coefficients and rates a second-order composite is corrected from;
        None for the paper's first-order composite. :attr:`order` is 2 when given.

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
    ends: tuple[EndCoefficients, EndCoefficients] | None = None
    core: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        # The one conversion rule: arrays of real numbers, whatever was passed (lists included).
        for name in ("Ka", "Kb", "Ma", "Mb"):
            object.__setattr__(self, name, as_matrix(getattr(self, name), name))
        ends = self.ends
        if ends is not None:
            if not (isinstance(ends, tuple) and len(ends) == 2 and all(isinstance(e, EndCoefficients) for e in ends)):
                raise InvalidArgumentError(
                    f"ends must be None or a pair (initial, terminal) of sprl.EndCoefficients, got {ends!r}"
                )
            ends = tuple(e.astuple() for e in ends)
        object.__setattr__(self, "core", _core.CompositeGains(self.Ka, self.Kb, self.Ma, self.Mb, ends))

    @property
    def order(self) -> int:
        """1 (the paper's composite, O(ε)) or 2 (corrected from :attr:`ends`, O(ε²))."""
        return 1 if self.ends is None else 2

    @classmethod
    def from_regulators(cls, initial: Regulator, terminal: Regulator, *, source: str = "model") -> CompositeGains:
        """The composite of the model's two :class:`sprl.Regulator` (:func:`sprl.initial_regulator`,
        :func:`sprl.terminal_regulator`): their gains and forward-time closed loops."""
        for name, reg in (("initial", initial), ("terminal", terminal)):
            if not isinstance(reg, Regulator):
                raise InvalidArgumentError(
                    f"from_regulators takes two sprl.Regulator (from initial_regulator and terminal_regulator); "
                    f"the {name} one is {type(reg).__name__}"
                )
        return cls(initial.K, terminal.K, initial.closed_loop, terminal.closed_loop, source)

    @classmethod
    def from_problem(cls, problem: Problem, *, order: int = 1) -> CompositeGains:
        """The model's composite: its boundary-layer regulators, corrected to second order from the
        coefficients' exact rates at both ends when ``order=2``.

        >>> import sprl
        >>> gains = sprl.CompositeGains.from_problem(sprl.paper_example(epsilon=0.1), order=2)
        >>> gains.order
        2
        """
        order = as_order(order)
        gains = cls.from_regulators(initial_regulator(problem), terminal_regulator(problem))
        if order == 1:
            return gains
        return gains.second_order(EndCoefficients.of(problem, "initial"), EndCoefficients.of(problem, "terminal"))

    @classmethod
    def from_estimates(
        cls, Ka, Kb, A0, B0, A1, B1, *, source: str = "learned", ends: tuple | None = None
    ) -> CompositeGains:
        """From gains and (estimated) frozen pairs ``(A0, B0)`` at τ = 0 and ``(A1, B1)`` at τ = 1, and, for
        a second-order composite, the ends' (estimated) coefficients and rates."""
        Ka, Kb, A0, B0, A1, B1 = (np.asarray(v, dtype=float) for v in (Ka, Kb, A0, B0, A1, B1))
        return cls(Ka, Kb, A0 - B0 @ Ka, A1 - B1 @ Kb, source, ends)

    def second_order(self, initial: EndCoefficients, terminal: EndCoefficients) -> CompositeGains:
        """The same gains with each layer corrected to first order in ε from its end's coefficients and
        rates: an ``O(ε²)`` composite (see the module docs).

        Raises
        ------
        AssumptionError
            A corrected layer does not decay (at a short horizon the correction is not small).
        """
        return dataclasses.replace(self, ends=(initial, terminal))

    def controller(
        self,
        *,
        horizon: float,
        x0,
        xT,
        form: str | Form = "feedback",
        sample_time: float | None = None,
        t0: float = 0.0,
    ) -> Controller:
        """A deployable :class:`Controller` ``u = c(t, x)`` for ``horizon`` and the endpoints."""
        return Controller(self, horizon=horizon, x0=x0, xT=xT, form=form, sample_time=sample_time, t0=t0)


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
        return plotting.trajectory(
            self.t,
            getattr(self, what),
            ax=ax,
            label=label or self.form,
            ylabel="state x(t)" if what == "x" else "control u(t)",
            style="--",
        )


#: A composite's cost may exceed the optimum by this many times ε, relative (measured on the test plants:
#: at most 0.22 ε; the O(ε) theory fixes no constant, so the check only catches what no O(ε) can explain).
COST_GAP_PER_EPSILON = 10.0

#: A composite's terminal miss may be this many times ε of the trajectory's scale (measured: at most 0.41 ε).
TERMINAL_MISS_PER_EPSILON = 2.0


@dataclass(frozen=True)
class Metrics(Tabular):
    """A closed loop against the exact optimum on the same grid.

    ``warnings`` names what lies beyond the composite's O(ε) theory: a cost above the optimum by more than
    ``COST_GAP_PER_EPSILON·ε`` (relative), or a terminal miss above ``TERMINAL_MISS_PER_EPSILON·ε`` of the
    optimal trajectory's scale. Empty for a composite that behaves as the theory says.
    """

    cost: float
    optimal_cost: float
    terminal_error: float
    max_state_error: float
    max_control_error: float
    warnings: tuple = ()

    @property
    def relative_cost_gap(self) -> float:
        return (self.cost - self.optimal_cost) / abs(self.optimal_cost)

    def _table(self):
        header = ("cost", "optimal cost", "relative gap", "terminal error", "max |x − x*|", "max |u − u*|", "warnings")
        row = [self.cost, self.optimal_cost, self.relative_cost_gap, self.terminal_error, self.max_state_error]
        return header, [[*row, self.max_control_error, "; ".join(self.warnings) or None]]

    def as_dict(self) -> dict:
        return {
            "cost": self.cost,
            "terminal_error": self.terminal_error,
            "max_state_error": self.max_state_error,
            "max_control_error": self.max_control_error,
            "warnings": list(self.warnings),
        }


def boundary_split(gains: CompositeGains, horizon: float, x0, xT) -> tuple[np.ndarray, np.ndarray]:
    """The exact 2n split ``(a, b) = (x_a(0), x_b(T))`` of the endpoint conditions."""
    return gains.core.layer_split(float(horizon), x0, xT)


def switching_time(gains: CompositeGains, horizon: float, x0, xT) -> float:
    """``t_c`` with ``x_a(t_c) = x_b(t_c)`` (scalar systems only)."""
    return gains.core.switching_time(float(horizon), x0, xT)


def simulate_composite(
    problem: Problem,
    gains: CompositeGains,
    *,
    form: str | Form = "feedback",
    step: float | None = None,
    points: int = 2001,
) -> ClosedLoop:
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
        A uniform RK4 step (rounded so T is a whole number of steps). By default the core's step control:
        ``min(0.01, T/200)``, at most ``RHO_STEP/ρ`` for a time-varying plant whose loop has spectral
        radius ρ, and refined inside each boundary layer while its modes are alive (``h|λ| ≤ RHO_STEP``
        for each mode λ of ``M_a`` near 0 and of ``M_b`` near T), so a fast layer is resolved without a
        fine step everywhere. Constant plants too fast for RK4 at a step are integrated exactly.
    points : int
        About this many samples are recorded per segment of equal steps (the fine layer segments are
        recorded too, so the metrics see the layers).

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
    step = None if step is None else as_number(step, "step", low=0.0, low_open=True)
    points = as_number(points, "points", low=2, high=MAX_POINTS, integer=True)
    out = form._run(problem, gains, step=step, points=points)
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
    if not isinstance(run, ClosedLoop) or not isinstance(exact, ExactSolution):
        raise InvalidArgumentError(
            f"compare(run, exact) takes a ClosedLoop and an ExactSolution, got {type(run).__name__} and "
            f"{type(exact).__name__}"
        )
    if run.x.shape[1] != exact.x.shape[1] or not np.isclose(run.t[-1], exact.t[-1], rtol=1e-12, atol=0.0):
        raise InvalidArgumentError(
            f"compare: the closed loop ({run.x.shape[1]} states to t = {run.t[-1]:g}) and the exact solution "
            f"({exact.x.shape[1]} states to T = {exact.t[-1]:g}) are not of the same problem"
        )
    xs, _, us = exact.at(run.t)
    return Metrics(
        run.cost,
        exact.cost,
        run.terminal_error,
        float(np.abs(run.x - xs).max()),
        float(np.abs(run.u - us).max()),
        _warnings(run, exact),
    )


def _warnings(run: ClosedLoop, exact: ExactSolution) -> tuple[str, ...]:
    """What of ``run`` lies beyond the O(ε) theory (see :class:`Metrics`)."""
    eps = 1.0 / float(exact.t[-1])
    out = []
    gap = (run.cost - exact.cost) / max(abs(exact.cost), np.finfo(float).tiny)
    if not np.isfinite(run.cost) or gap > COST_GAP_PER_EPSILON * eps:
        out.append(
            f"the {run.form} composite's cost {run.cost:.6g} exceeds the optimum {exact.cost:.6g} by "
            f"{gap:.3g} (relative), beyond {COST_GAP_PER_EPSILON:g} eps = {COST_GAP_PER_EPSILON * eps:.3g}"
        )
    scale = float(np.abs(exact.x).max())
    if not np.isfinite(run.terminal_error) or run.terminal_error > TERMINAL_MISS_PER_EPSILON * eps * scale:
        out.append(
            f"the {run.form} composite misses x(T) by {run.terminal_error:.3g}, beyond "
            f"{TERMINAL_MISS_PER_EPSILON:g} eps of the trajectory's scale {scale:.3g}"
        )
    return tuple(out)


class Controller:
    """``u = controller(t, x)``: a composite controller for a horizon and endpoints.

    The control law is the Rust core's, the one :func:`simulate_composite` runs (the same split, stop
    rule and ``replan_every``); it evaluates the layers at any t in their decaying directions.

    Parameters
    ----------
    gains : CompositeGains
    horizon : float
        T.
    x0, xT : array_like, shape (n,)
    form : Form or str
    sample_time : float, optional
        The replanned form's sample period (default ``min(0.01, T/200)``): at or after each multiple of it, a
        call with ``sample=True`` is a measurement, and every ``replan_every``-th one re-splits.
    t0 : float
        The time of ``x(0)``: calls take absolute times in ``[t0, t0 + T]`` (a controller learned from a
        record starting at ``t[0]`` has ``t0 = t[0]``).

    Attributes
    ----------
    gains : CompositeGains
        ``Ka``, ``Kb`` (m, n) and the layer matrices ``Ma``, ``Mb`` (n, n).
    form : Form
    horizon, t0 : float
    x0, xT : (n,)
    a, b : (n,)
        The layer split ``x_a(0)`` and ``x_b(T)`` (``b`` is re-split by the replanned form).
    switching_time : float or None
        ``t_c`` of the switching form.
    sample_time : float
        The replanned form's sample period.
    stop_before : float
        The replanned form's stop: no re-split within this time of T.

    Raises
    ------
    InvalidArgumentError
        A call outside ``[t0, t0 + T]``, a replanned sample earlier than the last one, ``sample_time`` for a
        form other than replanned.
    NonFiniteError
        A NaN or infinite measured state.

    Examples
    --------
    A learned composite, deployed: call it with the measured state at each sample.

    >>> import sprl
    >>> p = sprl.paper_example(epsilon=0.1)
    >>> ctrl = sprl.learn_regulators(p).controller(horizon=p.horizon, x0=p.x0, xT=p.xT)
    >>> ctrl(0.0, p.x0).round(6)
    array([-0.207106])

    In a fixed-step RK4 loop, each step's first stage is the measurement and the others only evaluate
    the law (``sample=False``), as sprl's own simulator does.
    """

    def __init__(
        self,
        gains: CompositeGains,
        *,
        horizon: float,
        x0,
        xT,
        form: str | Form = "feedback",
        sample_time: float | None = None,
        t0: float = 0.0,
    ):
        form = as_form(form)
        horizon = as_number(horizon, "horizon", low=0.0, low_open=True)
        sample = None if sample_time is None else as_number(sample_time, "sample_time", low=0.0, low_open=True)
        self.gains, self.form = gains, form
        self._law = _core.Controller(
            gains.core, form.name, horizon, x0, xT, sample_time=sample, t0=as_number(t0, "t0"), **form._options()
        )

    @classmethod
    def build(
        cls,
        gains: CompositeGains,
        *,
        horizon: float,
        x0,
        xT,
        form: str | Form = "feedback",
        sample_time: float | None = None,
        t0: float = 0.0,
    ) -> Controller:
        """The controller of ``gains`` in ``form`` for ``horizon`` and the endpoints (as the constructor)."""
        return cls(gains, horizon=horizon, x0=x0, xT=xT, form=form, sample_time=sample_time, t0=t0)

    def __reduce__(self):
        # Mid-run too: the replanned form's split and sample clock, the switching form's decision.
        sample_time = self.sample_time if self.form.name == "replanned" else None
        build = {"horizon": self.horizon, "x0": self.x0, "xT": self.xT, "form": self.form, "t0": self.t0}
        return _restore_controller, (self.gains, {**build, "sample_time": sample_time}, self._law.run_state())

    def __repr__(self) -> str:
        return (
            f"Controller(form={self.form.name!r}, horizon={self.horizon:g}, t0={self.t0:g}, "
            f"states={self.gains.Ka.shape[1]}, inputs={self.gains.Ka.shape[0]})"
        )

    horizon = property(lambda self: self._law.horizon, doc="T.")
    t0 = property(lambda self: self._law.t0, doc="The time of x(0).")
    x0 = property(lambda self: self._law.x0, doc="The start state.")
    xT = property(lambda self: self._law.xT, doc="The target.")
    a = property(lambda self: self._law.a, doc="x_a(0).")
    b = property(lambda self: self._law.b, doc="x_b(T), the latest split.")
    switching_time = property(lambda self: self._law.switching_time, doc="t_c of the switching form.")
    sample_time = property(lambda self: self._law.sample_time, doc="The replanned form's sample period.")
    stop_before = property(lambda self: self._law.stop_before, doc="No re-split within this time of T.")
    Ka = property(lambda self: self.gains.Ka)
    Kb = property(lambda self: self.gains.Kb)

    def reset(self) -> None:
        """Starts a new run (the replanned form's split and sample clock)."""
        self._law.reset()

    def x_a(self, t: float) -> np.ndarray:
        """The initial layer ``e^{M_a (t - t0)} a``."""
        return self._law.x_a(float(t))

    def x_b(self, t: float) -> np.ndarray:
        """The terminal layer ``e^{M_b (t - t0 - T)} b`` (with the latest re-split ``b``)."""
        return self._law.x_b(float(t))

    def predict(self, t) -> tuple[np.ndarray, np.ndarray]:
        """The composite's prediction at the times ``t`` (k,): the states ``x̂ = x_a + x_b`` (k, n) and
        the controls ``û`` (k, m) along them (``-K_a x_a - K_b x_b`` at first order). The additive,
        feedback and re-planned forms (before a re-split) apply ``û`` along ``x̂``."""
        return self._law.predict(np.atleast_1d(np.asarray(t, dtype=float)))

    def to_iosystem(self, *, name: str = "sprl_controller") -> Any:
        """This controller as a static python-control I/O system (inputs the states, outputs the controls)
        for ``control.interconnect`` and ``control.input_output_response``; see :func:`sprl.pycontrol.iosystem`."""
        return iosystem(self, name=name)

    def __call__(self, t: float, x: Any, sample: bool = True) -> np.ndarray:
        """The control ``u`` (m,) at time t for the measured state x (n,); ``sample=False`` marks an
        integrator's intermediate stage (the replanned form does not re-split there)."""
        return self._law(as_number(t, "t"), x, bool(sample))


def _restore_controller(gains: CompositeGains, build: dict, state: tuple) -> Controller:
    """A pickled :class:`Controller`: rebuilt from its parameters, then its run state restored."""
    ctrl = Controller(gains, **build)
    ctrl._law.set_run_state(*state)
    return ctrl
