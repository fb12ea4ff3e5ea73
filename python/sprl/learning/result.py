"""Both learned regulators, their composite and its deployable controller."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..composite import CompositeGains, Controller, Form, as_order
from ..display import Tabular
from ..errors import LEARNING_ERRORS, ExcitationError, InvalidArgumentError, SprlError
from ..layers import SIDES, EndCoefficients
from ..saved import save
from .bound import CompositeBound, composite_bound
from .regulator import LearnedRegulator, estimate_parts


@dataclass(frozen=True)
class LearningResult(Tabular):
    """Both learned regulators, or one and the typed error of the other.

    ``initial`` is learned in forward time; ``terminal`` on the reversed pair,
    and both report ``K`` and ``P`` in the paper's forward-time convention:
    ``Ka``/``Pa`` are K_a and P_a(0) ⪰ 0, ``Kb``/``Pb`` (``terminal.K``,
    ``terminal.P``) are K_b and P_b(1) ⪯ 0, as :func:`sprl.terminal_regulator`
    gives them from a model.
    A side the data could not support is ``None`` and its error (an
    :class:`ExcitationError`, :class:`AccuracyError`, ... whose message names
    the side) is ``initial_error`` or ``terminal_error``: :attr:`complete` says
    whether both were learned, and ``Ka``, ``Kb``, the composite and its
    controller raise the failed side's error (never a silent half).
    ``pair_error`` holds the max-abs errors of the estimated frozen pairs
    against the truth (simulation only, learned sides only). ``designs`` are the
    probes of the initial and terminal episodes (:class:`ProbeDesign`), and
    ``growths`` how many times the excitation was doubled.
    """

    initial: LearnedRegulator | None
    terminal: LearnedRegulator | None
    pair_error: dict
    designs: tuple = ()
    growths: int = 0
    horizon: float | None = None
    x0: np.ndarray | None = None
    xT: np.ndarray | None = None
    #: The time of ``x0``: a record's first sample time (0 for simulated episodes).
    t0: float = 0.0
    initial_error: SprlError | None = None
    terminal_error: SprlError | None = None
    #: Each end's weights and their rates in physical time, ``{"initial": (Q, R, Q_rate, R_rate), ...}``
    #: (the learned second-order composite's); None where they are not known (end weights that differ
    #: with no rates given).
    weights: dict | None = None

    def __post_init__(self):
        for side in SIDES:
            if (getattr(self, side) is None) == (getattr(self, f"{side}_error") is None):
                raise InvalidArgumentError(f"a LearningResult's {side} side is a regulator or an error, exactly one")

    def _table(self):
        """One row per side: the learned regulator's, or the side's error."""
        rows = []
        for side in SIDES:
            reg, exc = getattr(self, side), getattr(self, f"{side}_error")
            if reg is not None:
                rows.append([side, *reg._row()])
            else:
                rows.append([side, "—", type(exc).__name__, str(exc)[:120], *[None] * 4])
        return ("side", *LearnedRegulator.TABLE), rows

    @property
    def complete(self) -> bool:
        """Both regulators were learned."""
        return self.initial is not None and self.terminal is not None

    @property
    def errors(self) -> dict:
        """The failed sides' errors by side (empty when :attr:`complete`)."""
        return {side: e for side in SIDES if (e := getattr(self, f"{side}_error")) is not None}

    def regulator(self, side: str) -> LearnedRegulator:
        """The ``"initial"`` or ``"terminal"`` regulator; raises that side's error when it was not learned."""
        if side not in SIDES:
            raise InvalidArgumentError(f"side must be 'initial' or 'terminal', got {side!r}")
        reg = getattr(self, side)
        if reg is None:
            raise getattr(self, f"{side}_error")
        return reg

    @property
    def Ka(self) -> np.ndarray:
        return self.regulator("initial").K

    @property
    def Kb(self) -> np.ndarray:
        return self.regulator("terminal").K

    @property
    def Pa(self) -> np.ndarray:
        return self.regulator("initial").P

    @property
    def Pb(self) -> np.ndarray:
        return self.regulator("terminal").P

    def composite_gains(self, order: int = 1) -> CompositeGains:
        """:class:`sprl.CompositeGains` from the learned gains and estimated layers (no model).

        ``order=2`` corrects each layer from its end's learned pair and drift rates
        (:attr:`LearnedRegulator.rates`) and the weights' rates (:attr:`weights`): the O(ε²) composite.

        Raises
        ------
        ExcitationError
            ``order=2`` and a side's data do not identify its drift rates.
        InvalidArgumentError
            ``order=2`` and the weights' rates are not known.
        """
        order = as_order(order)
        initial, terminal = self.regulator("initial"), self.regulator("terminal")
        A1, B1 = -terminal.A_estimate, -terminal.B_estimate
        ends = None
        A0, B0 = initial.A_estimate, initial.B_estimate
        if order == 2:
            # The rates' pairs throughout: every number of the composite then carries a bound.
            ends = (self._end("initial", initial, 1.0), self._end("terminal", terminal, -1.0))
            (A0, B0), (A1, B1) = (ends[0].A, ends[0].B), (ends[1].A, ends[1].B)
        return CompositeGains.from_estimates(initial.K, terminal.K, A0, B0, A1, B1, source="learned", ends=ends)

    def save(self, path, *, form: str | Form = "feedback", order: int = 1, metadata: dict | None = None):
        """Saves the learned controller in ``form`` and of ``order`` (:meth:`controller`) with what the
        learning measured, under ``metadata["learning"]``: each side's error estimate (every part), window,
        rows, estimator, drift model and drift-rate bounds (:func:`sprl.save`; :func:`sprl.load` reads it
        back as a :class:`sprl.Controller`). Both regulators must have been learned.

        >>> import sprl, tempfile, os
        >>> res = sprl.learn_regulators(sprl.paper_example(epsilon=0.1))
        >>> ctrl = sprl.load(res.save(os.path.join(tempfile.mkdtemp(), "learned"), order=2))
        >>> ctrl.gains.order, ctrl.gains.source
        (2, 'learned')
        """
        notes = {**(metadata or {}), "learning": self._measured()}
        return save(self.controller(form, order=order), path, metadata=notes)

    def _measured(self) -> dict:
        """What the learning measured, per side, as JSON-ready numbers."""
        out = {}
        for side in SIDES:
            reg = self.regulator(side)
            rates = reg.rates
            out[side] = {
                "error_estimate": estimate_parts(reg.error_estimate),
                "window": reg.window,
                "rows": reg.rows,
                "gain": reg.gain,
                "drift": reg.drift,
                "rates": None if rates is None else {"rate_error": rates.rate_error, "pair_error": rates.pair_error},
            }
        return out

    def composite_bound(self, *, form: str = "feedback") -> CompositeBound:
        """The learned second-order composite's error statement: a bound on how far its closed loop is
        from the model's second-order composite's (:func:`sprl.learning.bound.composite_bound`)."""
        return composite_bound(self, form=form)

    def _end(self, side: str, reg: LearnedRegulator, sign: float) -> EndCoefficients:
        """A side's learned end in forward time: the rates' pair (the terminal one un-reversed) and rates
        (the reversed pair's rates are the forward ones), with the weights and their rates."""
        if reg.rates is None:
            raise ExcitationError(
                f"{side} regulator: the data do not identify the drift rates at its end (a quadratic drift "
                "model of the pair is rank deficient on every window): use a longer window (max_window) or more "
                "excitation, or order 1"
            )
        if self.weights is None or self.weights.get(side) is None:
            raise InvalidArgumentError(
                "the weights' rates at the ends are not known (the end weights differ): pass constant Q and R, or "
                "build the composite with CompositeGains.from_estimates(..., ends=...)"
            )
        r = reg.rates
        return EndCoefficients(
            sign * r.A, sign * r.B, *self.weights[side][:2], r.A_rate, r.B_rate, *self.weights[side][2:]
        )

    def controller(
        self,
        form: str | Form = "feedback",
        *,
        order: int = 1,
        horizon: float | None = None,
        x0=None,
        xT=None,
        sample_time: float | None = None,
        t0: float | None = None,
    ) -> Controller:
        """The learned composite as a deployable :class:`sprl.Controller` ``u = c(t, x)``.

        The horizon, endpoints and start time ``t0`` default to those the regulators were learned for (for
        a record, its first sample time: the controller then takes the record's own clock). ``order=2``: the
        second-order composite (:meth:`composite_gains`).
        """
        horizon = self.horizon if horizon is None else horizon
        x0 = self.x0 if x0 is None else x0
        xT = self.xT if xT is None else xT
        if horizon is None or x0 is None or xT is None:
            raise InvalidArgumentError("the controller needs the horizon and both endpoints: pass horizon, x0 and xT")
        return self.composite_gains(order).controller(
            horizon=horizon, x0=x0, xT=xT, form=form, sample_time=sample_time, t0=self.t0 if t0 is None else t0
        )


def learn_sides(learners: dict) -> tuple[dict, dict]:
    """Runs each side's learner (a callable of no arguments) and sorts the outcomes: the regulators, and
    the data's errors (:data:`sprl.errors.LEARNING_ERRORS`), each prefixed with its side's name."""
    learned, failed = {}, {}
    for side, learn in learners.items():
        try:
            learned[side] = learn()
        except LEARNING_ERRORS as exc:
            if exc.args and isinstance(exc.args[0], str):
                exc.args = (f"{side} regulator: {exc.args[0]}", *exc.args[1:])
            # The traceback's frames (and their callers', through f_back) hold the episode, 1.2 GB at n = 40:
            # a kept error (a partial result, the growth round after) must not pin its data. The message is
            # the error's content; raising it again gives the new raise's traceback.
            exc.__traceback__ = None
            failed[side] = exc
    return learned, failed


def both_failed(failed: dict) -> SprlError:
    """The initial side's error, naming the terminal side's too: nothing was learned."""
    exc, other = failed["initial"], failed["terminal"]
    exc.args = (f"{exc.args[0]}; the terminal regulator failed too ({type(other).__name__}: {other})", *exc.args[1:])
    return exc
