"""Plants: what exploration runs on. The learner reads only the rows an
episode records, never the plant's model.

* :meth:`Plant.from_problem`: the linear plant of a :class:`Problem`.
* :meth:`Plant.from_statespace`: a continuous-time python-control
  ``StateSpace``, or scipy's ``StateSpace`` / ``lti``.
* :meth:`Plant.from_matrices`: ``A(τ)``, ``B(τ)`` in any coefficient form.
* :meth:`Plant.from_function`: any callable ``f(t, x, u) -> dx/dt``, also
  nonlinear, integrated by RK4 with the same row integrals. It is called
  back from Rust at every RK4 stage (four calls per step, plus the
  step-doubling episode at half the step: twelve per step in all); the cost
  per call is that of the Python function plus about 0.2 µs
  (``benches/plant_function.py``: 2.0 µs per call for a 2-state linear
  f whose own cost is 1.85 µs; 90× the core's linear plant). Without a model there is no step
  control: choose ``substeps`` for the plant's fastest mode.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _core
from ._arrays import as_number, statespace_matrices
from .coefficients import as_coefficient
from .errors import InvalidArgumentError
from .problem import Problem

__all__ = ["Plant"]


@dataclass(frozen=True)
class Plant:
    """A plant ``dx/dt = f(t, x, u)`` with ``states`` and ``inputs``.

    Attributes
    ----------
    states, inputs : int
    kind : {"linear", "function"}
    core : sprl._core.Plant or None
        The linear plant (A(τ), B(τ), horizon) in the Rust core.
    function : callable or None
        ``f(t, x, u) -> dx/dt`` of a function plant.
    """

    states: int
    inputs: int
    kind: str
    core: Any = None
    function: Callable | None = None

    @classmethod
    def from_problem(cls, problem: Problem) -> Plant:
        """The linear plant of a problem (today's exploration)."""
        core = problem.core.plant
        return cls(core.states, core.inputs, "linear", core)

    @classmethod
    def from_matrices(cls, A, B, *, horizon: float = 1.0, time: str = "normalized") -> Plant:
        """A linear plant from coefficients of τ = t/T (any form :func:`sprl.as_coefficient` takes).

        ``horizon`` is T, which maps t to τ (irrelevant for constant A and B).

        Returns
        -------
        Plant

        Examples
        --------
        >>> import sprl
        >>> plant = sprl.Plant.from_matrices([[0, 1], [-1, -0.5]], [[0], [1]])
        >>> plant.states, plant.inputs, plant.kind
        (2, 1, 'linear')
        >>> ep = sprl.explore(plant, t1=10.0, x0=[1.0, 0.0])
        >>> ep.rows
        1000
        """
        horizon = as_number(horizon, "horizon", low=0.0, low_open=True)
        a = as_coefficient(A, name="A", horizon=horizon, time=time)
        b = as_coefficient(B, name="B", horizon=horizon, time=time)
        core = _core.Plant(a, b, horizon)
        return cls(core.states, core.inputs, "linear", core)

    @classmethod
    def from_statespace(cls, sys: Any) -> Plant:
        """A continuous-time state-space model: python-control's ``StateSpace``,
        or scipy's ``StateSpace`` or ``lti``. Only A and B are used (the
        learner measures the state).

        Raises
        ------
        InvalidArgumentError
            A discrete-time system, or an object that is not a state-space model.

        Returns
        -------
        Plant

        Examples
        --------
        >>> import numpy as np, scipy.signal, sprl
        >>> sys = scipy.signal.StateSpace([[0, 1], [-1, -0.5]], [[0], [1]], np.eye(2), np.zeros((2, 1)))
        >>> plant = sprl.Plant.from_statespace(sys)
        >>> res = sprl.learn_regulators(plant, Q=np.eye(2), R=1.0, horizon=20.0, x0=[1, 0], xT=[0, 0])
        >>> bool(np.allclose(res.Ka, sprl.lqr(sys.A, sys.B, np.eye(2), 1.0)[0], atol=1e-6))
        True
        """
        A, B = statespace_matrices(sys)
        return cls.from_matrices(A, B)

    @classmethod
    def from_function(cls, f: Callable, *, states: int, inputs: int) -> Plant:
        """A black-box plant ``f(t, x, u) -> dx/dt`` (t float, x (n,), u (m,); returns (n,)).

        The learner calls ``f`` at every stage of the Rust RK4 loop, so a nonlinear
        plant is explored exactly like a linear one; only ``x`` and ``u`` are
        recorded.

        Returns
        -------
        Plant

        Raises
        ------
        InvalidArgumentError
            ``f`` is not callable, or ``states``/``inputs`` are not positive integers.

        Examples
        --------
        A black box that happens to be ``dx/dt = -x + u``: the learned gains equal the
        ARE gains of ``(-1, 1)`` and of the reversed pair ``(1, -1)``.

        >>> import sprl
        >>> plant = sprl.Plant.from_function(lambda t, x, u: -x + u, states=1, inputs=1)
        >>> res = sprl.learn_regulators(plant, Q=1.0, R=1.0, horizon=10.0, x0=[0.5], xT=[0.9])
        >>> round(float(res.Ka[0, 0]), 6), round(float(res.Kb[0, 0]), 6)
        (0.414214, -2.414214)
        >>> round(float(sprl.lqr(1.0, -1.0, 1.0, 1.0)[0][0, 0]), 6)
        -2.414214
        """
        if not callable(f):
            raise InvalidArgumentError(f"f must be callable f(t, x, u) -> dx/dt, got {type(f).__name__}")
        for name, v in (("states", states), ("inputs", inputs)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise InvalidArgumentError(f"{name} must be an integer >= 1, got {v!r}")
        return cls(int(states), int(inputs), "function", None, f)

    def model_at(self, tau: float) -> tuple[np.ndarray, np.ndarray] | None:
        """``(A(τ), B(τ))`` of a linear plant (for comparisons with the truth), else None."""
        if self.core is None:
            return None
        a, b = self.core.coefficients
        return a(np.array([tau]))[0], b(np.array([tau]))[0]

    def _check_span(self, t0: float, t1: float) -> None:
        # A time-varying linear plant is defined for τ = t/T_plant in [0, 1]; past it the coefficients
        # would be extrapolated (a plant built with the default horizon=1 and explored over T = 10).
        if self.core is None or self.core.is_time_invariant:
            return
        T = float(self.core.horizon)
        if t0 < -1e-12 * T or t1 > T * (1 + 1e-9):
            raise InvalidArgumentError(
                f"the plant's coefficients are functions of tau = t/{T:g} on [0, 1], but this run covers t in "
                f"[{t0:g}, {t1:g}]: build the plant with the horizon T you learn over, "
                "Plant.from_matrices(A, B, horizon=T)"
            )

    def _collect(self, x0, t0: float, t1: float, *, pair_only: bool = False, **kw):
        """One episode's rows in the core (see :func:`sprl.explore`); ``pair_only``: the pair regression's
        moments alone (a black-box plant's rows carry every moment)."""
        self._check_span(t0, t1)
        if self.kind == "function":
            return _core.collect_function(self.function, self.states, self.inputs, x0, t0, t1, **kw)
        return self.core.collect(x0, t0, t1, pair_only=pair_only, **kw)

    def _collect_samples(self, x0, t0: float, t1: float, **kw):
        if self.kind == "function":
            raise InvalidArgumentError("measurement_noise needs a linear plant (its samples come from the core)")
        self._check_span(t0, t1)
        return self.core.collect_samples(x0, t0, t1, **kw)
