//! The deployable controller: the [`ControlLaw`] driven by measurements at
//! arbitrary times, with the re-planned form's sample clock.
//!
//! A call with `sample = true` is a measurement: at or after each sample time
//! `k · sample_time` the re-planned form counts a sample and re-splits on
//! every `every`-th (the same rule the simulator applies at its step starts).
//! Calls with `sample = false` only evaluate the law, as an integrator's
//! intermediate stages must: an RK4 loop samples at each step's start and
//! evaluates at its other stages, which is exactly what the simulator does.
//! The switching form switches to `K_b` at a sample at or after `t_c` (in an
//! adaptive solver, whose every call samples, exactly at `t_c`).
use super::law::{check_call, ControlLaw, TIME_RTOL};
use crate::error::{check_positive, invalid, Result};

/// A composite controller `u = c(t, x)` on `[t0, t0 + T]`.
#[derive(Debug, Clone)]
pub struct Controller {
    pub law: ControlLaw,
    /// The re-planned form's sample period.
    pub sample_time: f64,
    /// The time of `x(0)`: calls give absolute times, the law sees `t − t0`.
    pub t0: f64,
    next: f64,
    last: f64,
}

/// What calls change in a [`Controller`]: the sample clock, the latest split
/// `b`, the samples seen and the switching form's decision. With the
/// construction parameters it restores a controller mid-run (pickling).
#[derive(Debug, Clone, PartialEq)]
pub struct RunState {
    pub next: f64,
    pub last: f64,
    pub b: Vec<f64>,
    pub samples: usize,
    pub switched: Option<bool>,
}

impl Controller {
    /// The run's state ([`RunState`]).
    pub fn run_state(&self) -> RunState {
        let (samples, switched) = self.law.sample_state();
        RunState { next: self.next, last: self.last, b: self.law.b().to_vec(), samples, switched }
    }

    /// Continues the run from `state` (one taken from a controller built alike).
    pub fn set_run_state(&mut self, state: &RunState) -> Result<()> {
        crate::error::check_vector("b", &state.b, self.law.b().len())?;
        crate::error::check_finite("b", &state.b)?;
        if state.next.is_nan() || state.last.is_nan() {
            return Err(invalid("run state", "its sample clock is NaN"));
        }
        self.next = state.next;
        self.last = state.last;
        self.law.set_b(&state.b);
        self.law.set_sample_state(state.samples, state.switched);
        Ok(())
    }

    /// `sample_time` applies to the re-planned form only (default `min(0.01, T/200)`).
    pub fn new(law: ControlLaw, sample_time: Option<f64>, t0: f64) -> Result<Self> {
        let replanned = matches!(law.form, super::Form::Replanned { .. });
        if sample_time.is_some() && !replanned {
            return Err(invalid("sample_time", "applies to the re-planned form only (its re-split period)"));
        }
        let sample_time = sample_time.unwrap_or_else(|| super::default_step(law.horizon));
        check_positive("sample_time", sample_time)?;
        if sample_time >= law.horizon {
            return Err(invalid(
                "sample_time",
                format!("must be below the horizon T = {}, got {sample_time}", law.horizon),
            ));
        }
        if !t0.is_finite() {
            return Err(invalid("t0", format!("must be finite, got {t0}")));
        }
        Ok(Controller { law, sample_time, t0, next: 0.0, last: f64::NEG_INFINITY })
    }

    /// Starts a new run.
    pub fn reset(&mut self) {
        self.law.reset();
        self.next = 0.0;
        self.last = f64::NEG_INFINITY;
    }

    /// The control `u` at absolute time `t` for the measured `x`; `sample`
    /// marks `x` as a measurement (see the module docs).
    pub fn control(&mut self, t: f64, x: &[f64], sample: bool, u: &mut [f64]) -> Result<()> {
        let s = t - self.t0;
        check_call(&self.law, s, x)?;
        let tol = TIME_RTOL * self.law.horizon.max(1.0);
        if sample && self.law.form == super::Form::Switching {
            self.law.take_sample(s);
        }
        if sample && matches!(self.law.form, super::Form::Replanned { .. }) {
            if s < self.last - tol {
                return Err(invalid(
                    "re-planned controller",
                    format!(
                        "sampled at t = {t} after t = {}: call it at nondecreasing times (a sampled loop), pass \
                         sample=False for an integrator's intermediate stages, reset() for a new run, or use the \
                         feedback form inside an adaptive solver",
                        self.last + self.t0
                    ),
                ));
            }
            self.last = self.last.max(s);
            if s >= self.next - tol {
                if self.law.take_sample(s) {
                    let b = self.law.resplit(s, x)?;
                    self.law.set_b(&b);
                }
                self.next = ((s / self.sample_time + 1e-9).floor() + 1.0) * self.sample_time;
            }
        }
        self.law.control(s, x, u);
        Ok(())
    }
}
