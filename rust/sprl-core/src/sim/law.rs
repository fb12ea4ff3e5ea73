//! The composite control law, once: what the simulator runs and what the
//! deployable controller (the binding's `Controller`) evaluates.
//!
//! With the split `(a, b)` of the endpoint conditions, `x_a(t) = e^{M_a t} a`
//! and `x_b(t) = e^{−M_b (T − t)} b`, both evaluated in their decaying
//! direction (x_b from T backward: forward from 0 it grows like e^{λt} and
//! amplifies rounding by as much):
//!
//! * additive: `u = −K_a x_a(t) − K_b x_b(t)`;
//! * feedback: `u = −K_a x + (K_a − K_b) x_b(t)`;
//! * switching: `u = −K_a x` before `t_c`, `−K_b x` after (n = 1);
//! * re-planned: the feedback form, whose `b` is re-split from the measured
//!   state at every `every`-th sample, `b = W⁻¹(xT − Φ x)` with `Φ = e^{M_a s}`,
//!   `Ψ = e^{−M_b s}`, `W = I − ΦΨ` and s = T − t, while the terminal layer
//!   is above rounding and no later than `stop_before` before T.
//!
//! A second-order composite (`crate::second_order`) replaces each layer by
//! its corrected system `z' = G z`, `x = E z`, `u = −C z`: additive
//! `u = −C_a z_a − C_b z_b`, feedback `u = −K_a x + (K_a E_a − C_a) z_a +
//! (K_a E_b − C_b) z_b` (the additive control plus `K_a` on the deviation from
//! the predicted `x_a + x_b`; at first order the two forms above). The
//! switching and re-planned forms are first-order only.
//!
//! The law evaluates at any t (matrix exponentials of decaying matrices); the
//! simulator tabulates the same quantities on its grid (`tables.rs`).
use super::composite::{Form, DEFAULT_STOP_STEPS, MAX_SPLIT_GAIN};
use crate::error::{check_vector, invalid, Result, SprlError};
use crate::layers::{decay_time, layer_split, switching_time, CompositeGains};
use crate::linalg::solve_in_place;
use nalgebra::DMatrix;

/// Times within this fraction of the horizon count as equal (a stage time
/// computed as t + h, a sample time as k·h).
pub const TIME_RTOL: f64 = 1e-12;

/// The composite control law for one horizon and pair of endpoints, with
/// the re-planned form's state (the current split and the samples seen).
#[derive(Debug, Clone)]
pub struct ControlLaw {
    pub gains: CompositeGains,
    pub form: Form,
    pub horizon: f64,
    pub x0: Vec<f64>,
    pub xt: Vec<f64>,
    /// The split of the endpoint conditions over the whole horizon.
    pub a: Vec<f64>,
    pub b_split: Vec<f64>,
    /// The switching form's `t_c`.
    pub switching_time: Option<f64>,
    /// Re-planned: no re-split within this time of T.
    pub stop_before: f64,
    /// Each layer's decay time (below rounding after it): x_a from 0, x_b back from T.
    pub reach_a: f64,
    pub reach_b: f64,
    b: Vec<f64>,
    samples: usize,
    /// Switching: whether the last sample was at or after `t_c` (None: decide by the time alone).
    switched: Option<bool>,
    /// The form's feedforward maps of the layer states `z_a`, `z_b` (m × dim);
    /// `None` for a map that is zero (the first-order feedback form's `z_a`).
    pub feed_a: Option<DMatrix<f64>>,
    pub feed_b: DMatrix<f64>,
}

impl ControlLaw {
    /// The law of `gains` in `form` over `horizon` from `x0` to `xt`. The
    /// re-planned form's default stop is found on re-split times `sample`
    /// apart (see [`default_stop`]).
    pub fn new(gains: &CompositeGains, form: Form, horizon: f64, x0: &[f64], xt: &[f64], sample: f64) -> Result<Self> {
        let stop = match form {
            Form::Replanned { every, stop_before } => {
                check_replanned(every, stop_before)?;
                match stop_before {
                    Some(s) => s,
                    None => {
                        crate::error::check_positive("sample time", sample)?;
                        default_stop(split_gains(gains, horizon, sample), sample)
                    }
                }
            }
            _ => 0.0,
        };
        Self::with_stop(gains, form, horizon, x0, xt, stop)
    }

    /// The law with a given re-planned stop (the simulator finds it on its own grid).
    pub(crate) fn with_stop(
        gains: &CompositeGains,
        form: Form,
        horizon: f64,
        x0: &[f64],
        xt: &[f64],
        stop_before: f64,
    ) -> Result<Self> {
        let n = gains.states();
        check_vector("x0", x0, n)?;
        check_vector("xT", xt, n)?;
        form.check_order(gains.order())?;
        let (a, b) = layer_split(gains, horizon, x0, xt)?;
        let (feed_a, feed_b) = feed_maps(gains, form);
        let switching = if form == Form::Switching { Some(switching_time(gains, horizon, x0, xt)?) } else { None };
        Ok(ControlLaw {
            form,
            horizon,
            x0: x0.to_vec(),
            xt: xt.to_vec(),
            b: b.clone(),
            a,
            b_split: b,
            switching_time: switching,
            stop_before,
            reach_a: decay_time(&gains.initial.g, f64::INFINITY),
            reach_b: decay_time(&gains.terminal.g, f64::INFINITY),
            samples: 0,
            switched: None,
            feed_a,
            feed_b,
            gains: gains.clone(),
        })
    }

    /// Starts a new run: the split of the endpoints, no samples seen.
    pub fn reset(&mut self) {
        self.b.clone_from(&self.b_split);
        self.samples = 0;
        self.switched = None;
    }

    /// The current `b = x_b(T)` (re-split by the re-planned form).
    pub fn b(&self) -> &[f64] {
        &self.b
    }

    pub(crate) fn set_b(&mut self, b: &[f64]) {
        self.b.copy_from_slice(b);
    }

    /// The samples seen and the switching form's last decision.
    pub(crate) fn sample_state(&self) -> (usize, Option<bool>) {
        (self.samples, self.switched)
    }

    pub(crate) fn set_sample_state(&mut self, samples: usize, switched: Option<bool>) {
        self.samples = samples;
        self.switched = switched;
    }

    /// Counts a sample (a measured state) at `t`; true when the re-planned
    /// form re-splits there: every `every`-th sample, while the terminal
    /// layer is above rounding and at least `stop_before` before T.
    pub fn take_sample(&mut self, t: f64) -> bool {
        if let Some(tc) = self.switching_time {
            // The switch happens at the first sample at or after t_c (the simulator's step boundary).
            self.switched = Some(t >= tc - TIME_RTOL * self.horizon);
        }
        let Form::Replanned { every, .. } = self.form else { return false };
        let due = self.samples.is_multiple_of(every.max(1));
        self.samples += 1;
        let left = self.horizon - t;
        due && left <= self.reach_b && left >= self.stop_before - TIME_RTOL * self.horizon && left > 0.0
    }

    /// The split of the measured `x` at `t` for the remaining horizon.
    pub fn resplit(&self, t: f64, x: &[f64]) -> Result<Vec<f64>> {
        let n = self.gains.states();
        let s = self.horizon - t;
        let phi = (&self.gains.ma * s).exp();
        let psi = (&self.gains.mb * -s).exp();
        let mut w = DMatrix::<f64>::identity(n, n) - &phi * &psi;
        let mut rhs: Vec<f64> = (0..n).map(|i| self.xt[i] - (0..n).map(|j| phi[(i, j)] * x[j]).sum::<f64>()).collect();
        if !solve_in_place(w.as_mut_slice(), n, &mut rhs) {
            return Err(invalid("re-planned form", format!("the layer split is singular with {s:.3e} left")));
        }
        Ok(rhs)
    }

    /// The initial layer's state `z_a(t) = e^{G_a t} L a` (None once below rounding).
    fn z_a(&self, t: f64) -> Option<nalgebra::DVector<f64>> {
        let layer = &self.gains.initial;
        (t <= self.reach_a).then(|| (&layer.g * t.max(0.0)).exp() * nalgebra::DVector::from_vec(layer.inject(&self.a)))
    }

    /// The terminal layer's state `z_b(t) = e^{G_b (T − t)} L b` with the current b (None once below rounding).
    fn z_b(&self, t: f64) -> Option<nalgebra::DVector<f64>> {
        let s = (self.horizon - t).max(0.0);
        let layer = &self.gains.terminal;
        (s <= self.reach_b).then(|| (&layer.g * s).exp() * nalgebra::DVector::from_vec(layer.inject(&self.b)))
    }

    /// `x_a(t) = E z_a(t)` (first order: `e^{M_a t} a`; zero once below rounding).
    pub fn x_a(&self, t: f64) -> Vec<f64> {
        let e = self.gains.initial.output_map();
        self.z_a(t).map_or_else(|| vec![0.0; self.a.len()], |z| (e * z).as_slice().to_vec())
    }

    /// `x_b(t) = E z_b(t)` (first order: `e^{−M_b (T − t)} b`; zero once below rounding).
    pub fn x_b(&self, t: f64) -> Vec<f64> {
        let e = self.gains.terminal.output_map();
        self.z_b(t).map_or_else(|| vec![0.0; self.b.len()], |z| (e * z).as_slice().to_vec())
    }

    /// The composite's prediction at `t`: the state `x̂ = x_a + x_b` and the
    /// control `û = −C_a z_a − C_b z_b` (first order: `−K_a x_a − K_b x_b`),
    /// which every form but the switching one applies along `x̂`.
    pub fn predicted(&self, t: f64, x: &mut [f64], u: &mut [f64]) {
        let (n, m) = (self.a.len(), self.gains.ka.nrows());
        x[..n].iter_mut().for_each(|v| *v = 0.0);
        u[..m].iter_mut().for_each(|v| *v = 0.0);
        for (z, layer) in [(self.z_a(t), &self.gains.initial), (self.z_b(t), &self.gains.terminal)] {
            let Some(z) = z else { continue };
            let (xs, us) = (layer.output_map() * &z, &layer.c * &z);
            x[..n].iter_mut().zip(xs.iter()).for_each(|(o, v)| *o += v);
            u[..m].iter_mut().zip(us.iter()).for_each(|(o, v)| *o -= v);
        }
    }

    /// The control `u` (m) at `t` for the measured `x` (n); no state changes.
    pub fn control(&self, t: f64, x: &[f64], u: &mut [f64]) {
        let g = &self.gains;
        let m = g.ka.nrows();
        let times = |k: &DMatrix<f64>, v: &[f64], out: &mut [f64], sign: f64| {
            for (i, o) in out.iter_mut().enumerate().take(m) {
                *o += sign * (0..v.len()).map(|j| k[(i, j)] * v[j]).sum::<f64>();
            }
        };
        u[..m].iter_mut().for_each(|v| *v = 0.0);
        match self.form {
            Form::Switching => {
                let after = self.switched.unwrap_or(t >= self.switching_time.unwrap_or(f64::INFINITY));
                times(if after { &g.kb } else { &g.ka }, x, u, -1.0);
            }
            Form::Additive | Form::Feedback | Form::Replanned { .. } => {
                if self.form != Form::Additive {
                    times(&g.ka, x, u, -1.0);
                }
                if let (Some(f), Some(z)) = (&self.feed_a, self.z_a(t)) {
                    times(f, z.as_slice(), u, 1.0);
                }
                if let Some(z) = self.z_b(t) {
                    times(&self.feed_b, z.as_slice(), u, 1.0);
                }
            }
        }
    }
}

/// The feedforward maps of `z_a` and `z_b` for `form` (see the module docs):
/// additive `−C_a`, `−C_b`; feedback `K_a E_a − C_a` (None when zero, as at
/// first order) and `K_a E_b − C_b`. The switching form has none.
pub(crate) fn feed_maps(gains: &CompositeGains, form: Form) -> (Option<DMatrix<f64>>, DMatrix<f64>) {
    let (ia, tb) = (&gains.initial, &gains.terminal);
    match form {
        Form::Additive => (Some(-&ia.c), -&tb.c),
        _ => {
            let fa = &gains.ka * ia.output_map() - &ia.c;
            let fa = (fa.iter().any(|v| *v != 0.0)).then_some(fa);
            (fa, &gains.ka * tb.output_map() - &tb.c)
        }
    }
}

/// `every >= 1` and a finite `stop_before >= 0` when given.
pub(crate) fn check_replanned(every: usize, stop_before: Option<f64>) -> Result<()> {
    if every == 0 || stop_before.is_some_and(|s| !(s.is_finite() && s >= 0.0)) {
        return Err(invalid("re-planned form", "needs replan_every >= 1 and a finite stop_before >= 0"));
    }
    Ok(())
}

/// `(s, ‖W(s)⁻¹Φ(s)‖₁)` at `s = r·sample`, r = 1, 2, ... while the terminal
/// layer is above rounding (products of the decaying one-sample matrices).
fn split_gains(gains: &CompositeGains, horizon: f64, sample: f64) -> Vec<(f64, f64)> {
    let n = gains.states();
    let reach = decay_time(&(-&gains.mb), horizon).min(horizon);
    let (e_a, e_b) = ((&gains.ma * sample).exp(), (&gains.mb * -sample).exp());
    let (mut phi, mut psi) = (e_a.clone(), e_b.clone());
    let mut out = Vec::new();
    let mut r = 1usize;
    while (r as f64) * sample <= reach * (1.0 + TIME_RTOL) {
        out.push((r as f64 * sample, split_gain(&phi, &psi, n)));
        phi = &phi * &e_a;
        psi = &psi * &e_b;
        r += 1;
        if r > 100_000_000 {
            break;
        }
    }
    out
}

/// `‖W⁻¹Φ‖₁` for `W = I − ΦΨ`; infinite when W is singular.
pub(crate) fn split_gain(phi: &DMatrix<f64>, psi: &DMatrix<f64>, n: usize) -> f64 {
    let mut w = DMatrix::<f64>::identity(n, n) - phi * psi;
    let mut rhs = phi.clone();
    if !solve_in_place(w.as_mut_slice(), n, rhs.as_mut_slice()) {
        return f64::INFINITY;
    }
    rhs.column_iter().map(|c| c.iter().map(|v| v.abs()).sum::<f64>()).fold(0.0, f64::max)
}

/// The re-planned form's default stop from the split's gains `(s, gain)` at the
/// re-split times (ascending s): just beyond the farthest s where the split
/// would amplify a state error by more than [`MAX_SPLIT_GAIN`], and at least
/// [`DEFAULT_STOP_STEPS`] re-split periods `sample`.
pub(crate) fn default_stop(gains: Vec<(f64, f64)>, sample: f64) -> f64 {
    let worst = gains.iter().rposition(|&(_, g)| g.is_nan() || g > MAX_SPLIT_GAIN);
    let beyond = worst.map_or(0.0, |i| gains.get(i + 1).map_or(f64::INFINITY, |&(s, _)| s));
    beyond.max(DEFAULT_STOP_STEPS as f64 * sample + 0.5 * sample)
}

/// The law's domain: `t ∈ [0, T]` (to [`TIME_RTOL`]) and a finite state of length n.
pub fn check_call(law: &ControlLaw, t: f64, x: &[f64]) -> Result<()> {
    check_time(law, t)?;
    check_vector("the measured state x", x, law.gains.states()).map_err(|e| match e {
        SprlError::NonFinite { .. } => {
            SprlError::NonFinite { what: format!("the measured state x at t = {t} (a failed sensor?)") }
        }
        other => other,
    })
}

/// `t ∈ [0, T]` (to [`TIME_RTOL`]): where the law, its layers and its prediction are defined.
pub fn check_time(law: &ControlLaw, t: f64) -> Result<()> {
    let tol = TIME_RTOL * law.horizon.max(1.0);
    if !(t.is_finite() && t >= -tol && t <= law.horizon + tol) {
        return Err(invalid(
            "controller time",
            format!(
                "t = {t} is outside the controller's horizon [0, {}] (measured from its start t0); a composite is \
                 defined on its horizon only: build a controller for the horizon you run",
                law.horizon
            ),
        ));
    }
    Ok(())
}
