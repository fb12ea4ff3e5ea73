"""Both learned regulators, their composite and its deployable controller."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..composite import CompositeGains, Controller, Form
from ..errors import InvalidArgumentError
from .regulator import LearnedRegulator


@dataclass(frozen=True)
class LearningResult:
    """Both learned regulators.

    ``initial`` is learned in forward time; ``terminal`` on the reversed pair,
    so ``terminal.K`` is K_b and ``Pb = -terminal.P`` is the paper's P_b(1) ⪯ 0.
    ``pair_error`` holds the max-abs errors of the estimated frozen pairs
    against the truth (simulation only). ``designs`` are the probes of the
    initial and terminal episodes (:class:`ProbeDesign`), and ``growths``
    how many times the excitation was doubled to reach ``max_error``.
    """

    initial: LearnedRegulator
    terminal: LearnedRegulator
    pair_error: dict
    designs: tuple = ()
    growths: int = 0
    horizon: float | None = None
    x0: np.ndarray | None = None
    xT: np.ndarray | None = None
    #: The time of ``x0``: a record's first sample time (0 for simulated episodes).
    t0: float = 0.0

    @property
    def Ka(self) -> np.ndarray:
        return self.initial.K

    @property
    def Kb(self) -> np.ndarray:
        return self.terminal.K

    @property
    def Pa(self) -> np.ndarray:
        return self.initial.P

    @property
    def Pb(self) -> np.ndarray:
        return -self.terminal.P

    def composite_gains(self) -> CompositeGains:
        """:class:`sprl.CompositeGains` from the learned gains and estimated layers (no model)."""
        A1, B1 = -self.terminal.A_estimate, -self.terminal.B_estimate
        return CompositeGains.from_estimates(
            self.Ka, self.Kb, self.initial.A_estimate, self.initial.B_estimate, A1, B1, source="learned"
        )

    def controller(
        self,
        form: str | Form = "feedback",
        *,
        horizon: float | None = None,
        x0=None,
        xT=None,
        sample_time: float | None = None,
        t0: float | None = None,
    ) -> Controller:
        """The learned composite as a deployable :class:`sprl.Controller` ``u = c(t, x)``.

        The horizon, endpoints and start time ``t0`` default to those the regulators were learned for (for
        a record, its first sample time: the controller then takes the record's own clock).
        """
        horizon = self.horizon if horizon is None else horizon
        x0 = self.x0 if x0 is None else x0
        xT = self.xT if xT is None else xT
        if horizon is None or x0 is None or xT is None:
            raise InvalidArgumentError("the controller needs the horizon and both endpoints: pass horizon, x0 and xT")
        return self.composite_gains().controller(
            horizon=horizon, x0=x0, xT=xT, form=form, sample_time=sample_time, t0=self.t0 if t0 is None else t0
        )
