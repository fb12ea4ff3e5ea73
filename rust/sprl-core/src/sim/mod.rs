//! Closed-loop simulation of composite controllers on the true plant:
//! `u = -K x + v(t)` with RK4, the running cost `½∫ x'Qx + u'Ru dt` carried
//! as an augmented state.
//!
//! * here: the RK4 loop, generic over where the feedforward `v` comes from;
//! * `exosystem`: a boundary layer as a linear exosystem walked along the run;
//! * `composite`: the four composite forms (additive, feedback, switching,
//!   re-planned), each one call.
mod composite;
mod exosystem;

pub use composite::{simulate_composite, Form, SimGrid, MAX_SPLIT_GAIN};

use crate::error::{invalid, Result, SprlError};
use crate::linalg::{control_into, dot, matvec};
use crate::plant::{Dynamic, Rk4, RK4_WEIGHTS, STAGE_TIME};
use crate::problem::LqProblem;
use nalgebra::DMatrix;

/// The recorded closed-loop trajectory.
#[derive(Debug, Clone)]
pub struct Trajectory {
    pub t: Vec<f64>,
    /// row-major, len(t) × n
    pub x: Vec<f64>,
    /// row-major, len(t) × m
    pub u: Vec<f64>,
    /// ½∫ x'Qx + u'Ru dt over the whole run.
    pub cost: f64,
}

/// The feedforward `v` of a closed loop.
pub(crate) trait Feedforward {
    /// Writes `v` at `t_k`, `t_k + h/2`, `t_k + h` (point-major, 3 × m) for
    /// step `k`, which starts from the state `x = x(t_k)`.
    fn step(&mut self, k: usize, x: &[f64], v: &mut [f64]) -> Result<()>;
}

/// No feedforward.
pub(crate) struct Zero;

impl Feedforward for Zero {
    fn step(&mut self, _k: usize, _x: &[f64], v: &mut [f64]) -> Result<()> {
        v.iter_mut().for_each(|e| *e = 0.0);
        Ok(())
    }
}

/// A gain that changes at given steps: `(first step, K)`, ascending.
pub(crate) type GainSchedule<'a> = &'a [(usize, &'a DMatrix<f64>)];

/// Runs `grid.steps` RK4 steps from `x0` at `t = 0` under the scheduled
/// gain and the feedforward, recording every `record_every` steps (and the
/// last). A recorded input is the one at the end of the step that reached
/// the recorded point (the left limit at a gain switch or a re-split).
pub(crate) fn run_closed_loop(
    problem: &LqProblem,
    gains: GainSchedule<'_>,
    ff: &mut dyn Feedforward,
    grid: &SimGrid,
) -> Result<Trajectory> {
    let (n, m) = (problem.states(), problem.inputs());
    let (h, steps) = (grid.h, grid.steps);
    let plant = &problem.plant;
    let mut rk = Rk4::new(Dynamic { n, m }, plant, gains[0].1.as_slice());
    let mut active = 0;
    let (mut qbuf, mut rbuf) = (
        [vec![0.0; n * n], vec![0.0; n * n], vec![0.0; n * n]],
        [vec![0.0; m * m], vec![0.0; m * m], vec![0.0; m * m]],
    );
    let (mut qx, mut ru, mut v) = (vec![0.0; n], vec![0.0; m], vec![0.0; 3 * m]);
    let mut x = problem.x0.clone();
    let mut cost = 0.0;
    let cap = steps / grid.record_every + 2;
    let mut out = Trajectory {
        t: Vec::with_capacity(cap),
        x: Vec::with_capacity(cap * n),
        u: Vec::with_capacity(cap * m),
        cost: 0.0,
    };
    let mut u_now = vec![0.0; m];
    let inv_t = 1.0 / problem.horizon();
    for k in 0..steps {
        crate::interrupt::poll_every(k, 1 << 14)?;
        if active + 1 < gains.len() && gains[active + 1].0 == k {
            active += 1;
            rk.set_gain(gains[active].1.as_slice());
        }
        ff.step(k, &x, &mut v)?;
        if k == 0 {
            control_into(gains[active].1.as_slice(), m, n, &x, &v[..m], &mut u_now);
            out.t.push(0.0);
            out.x.extend_from_slice(&x);
            out.u.extend_from_slice(&u_now);
        }
        let t = k as f64 * h;
        for (c, off) in [0.0, 0.5, 1.0].iter().enumerate() {
            problem.q.eval_into((t + off * h) * inv_t, &mut qbuf[c]);
            problem.r.eval_into((t + off * h) * inv_t, &mut rbuf[c]);
        }
        rk.step(plant, t, h, &mut x, [&v[..m], &v[m..2 * m], &v[2 * m..]]);
        for (s, weight) in RK4_WEIGHTS.iter().enumerate() {
            let (xs, us) = rk.stage(s);
            let c = STAGE_TIME[s];
            matvec(&qbuf[c], n, xs, &mut qx);
            matvec(&rbuf[c], m, us, &mut ru);
            cost += 0.5 * weight * h * (dot(xs, &qx) + dot(us, &ru));
        }
        if !x.iter().all(|v| v.is_finite()) {
            return Err(SprlError::NonFinite {
                what: format!("closed-loop state at t = {:.6} (the controller does not keep the plant bounded)", t + h),
            });
        }
        if (k + 1) % grid.record_every == 0 || k + 1 == steps {
            control_into(gains[active].1.as_slice(), m, n, &x, &v[2 * m..], &mut u_now);
            out.t.push(if k + 1 == steps { problem.horizon() } else { (k + 1) as f64 * h });
            out.x.extend_from_slice(&x);
            out.u.extend_from_slice(&u_now);
        }
    }
    out.cost = cost;
    Ok(out)
}

/// `h > 0`, `steps >= 1`, `record_every >= 1`, and `steps h = T`.
pub(crate) fn check_grid(grid: &SimGrid, horizon: f64) -> Result<()> {
    let ok = grid.h.is_finite() && grid.h > 0.0 && grid.steps >= 1 && grid.record_every >= 1;
    if !ok || grid.steps > 100_000_000 || ((grid.steps as f64) * grid.h - horizon).abs() > 1e-9 * horizon {
        return Err(invalid(
            "simulation grid",
            format!(
                "needs a step h > 0 with steps * h = T = {horizon}, 1 to 1e8 steps and record_every >= 1 \
                 (got h = {}, steps = {}, record_every = {})",
                grid.h, grid.steps, grid.record_every
            ),
        ));
    }
    Ok(())
}
