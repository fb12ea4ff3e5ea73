//! Closed-loop simulation of composite controllers on the true plant:
//! `u = -K x + v(t)` with RK4, the running cost `½∫ x'Qx + u'Ru dt` carried
//! as an augmented state.
//!
//! * here: the RK4 loop, generic over where the feedforward `v` comes from;
//! * `law`: the composite control law, once (the deployable controller
//!   evaluates it at any t);
//! * `controller`: the law driven by measurements, with its sample clock;
//! * `grid`: step control, segments of equal steps that resolve each layer;
//! * `tables`: the law's layers on the grid, each in its decaying direction;
//! * `composite`: the four composite forms (additive, feedback, switching,
//!   re-planned), each one call.
mod composite;
mod controller;
mod grid;
mod law;
mod tables;

pub use composite::{composite_grid, simulate_composite, Form, DEFAULT_STOP_STEPS, MAX_SPLIT_GAIN};
pub use controller::{Controller, RunState};
pub use grid::{closed_loop_grid, default_step, Segment, SimGrid};
pub use law::{check_call, check_time, ControlLaw, TIME_RTOL};

use crate::error::{try_with_capacity, Result, SprlError};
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
    /// step `k`, which starts at `t_k` from the state `x = x(t_k)`.
    fn step(&mut self, k: usize, t: f64, x: &[f64], v: &mut [f64]) -> Result<()>;
}

/// No feedforward.
pub(crate) struct Zero;

impl Feedforward for Zero {
    fn step(&mut self, _k: usize, _t: f64, _x: &[f64], v: &mut [f64]) -> Result<()> {
        v.iter_mut().for_each(|e| *e = 0.0);
        Ok(())
    }
}

/// A gain that changes at given steps: `(first step, K)`, ascending.
pub(crate) type GainSchedule<'a> = &'a [(usize, &'a DMatrix<f64>)];

/// Runs the grid's RK4 steps from `x0` at `t = 0` under the scheduled gain
/// and the feedforward, recording at 0, every segment's `record_every`
/// steps and at each segment's end. A recorded input is the one at the end
/// of the step that reached the recorded point (the left limit at a gain
/// switch or a re-split).
pub(crate) fn run_closed_loop(
    problem: &LqProblem,
    gains: GainSchedule<'_>,
    ff: &mut dyn Feedforward,
    grid: &SimGrid,
) -> Result<Trajectory> {
    let (n, m) = (problem.states(), problem.inputs());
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
    let cap: usize = grid.segments.iter().map(|s| s.steps / s.record_every + 1).sum::<usize>() + 1;
    let mut out = Trajectory {
        t: try_with_capacity("the closed loop's times", cap)?,
        x: try_with_capacity("the closed loop's states", cap * n)?,
        u: try_with_capacity("the closed loop's inputs", cap * m)?,
        cost: 0.0,
    };
    let mut u_now = vec![0.0; m];
    let inv_t = 1.0 / problem.horizon();
    let last_segment = grid.segments.len() - 1;
    let mut k = 0;
    for (si, seg) in grid.segments.iter().enumerate() {
        let h = seg.h;
        for i in 0..seg.steps {
            crate::interrupt::poll_every(k, 1 << 14)?;
            if active + 1 < gains.len() && gains[active + 1].0 == k {
                active += 1;
                rk.set_gain(gains[active].1.as_slice());
            }
            let t = seg.t0 + i as f64 * h;
            ff.step(k, t, &x, &mut v)?;
            if k == 0 {
                control_into(gains[active].1.as_slice(), m, n, &x, &v[..m], &mut u_now);
                out.t.push(0.0);
                out.x.extend_from_slice(&x);
                out.u.extend_from_slice(&u_now);
            }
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
                    what: format!(
                        "closed-loop state at t = {:.6} (the controller does not keep the plant bounded)",
                        t + h
                    ),
                });
            }
            let end = i + 1 == seg.steps;
            if (i + 1) % seg.record_every == 0 || end {
                control_into(gains[active].1.as_slice(), m, n, &x, &v[2 * m..], &mut u_now);
                let at_end = end && si == last_segment;
                out.t.push(if at_end { problem.horizon() } else { t + h });
                out.x.extend_from_slice(&x);
                out.u.extend_from_slice(&u_now);
            }
            k += 1;
        }
    }
    out.cost = cost;
    Ok(out)
}
