//! Closed-loop simulation of `u = -K x + v(t)` on the true plant, where the
//! feedforward `v(t) = Σ F_l w_l(t)` comes from linear exosystems (the
//! boundary layers x_a, x_b of a composite controller). The running cost
//! `½∫ x'Qx + u'Ru dt` is an augmented RK4 state.
use crate::coeff::Coefficient;
use crate::error::{check_finite, Result, SprlError};
use crate::plant::{control_into, dmatrix_check, matvec, Dynamic, Plant, Rk4, RK4_WEIGHTS};
use nalgebra::DMatrix;

/// One exosystem layer `w` sampled on the half-step grid: `w_{j+1} = E w_j`
/// walking forward from `w(t0)`, or, when `backward`, `w_{j-1} = E w_j`
/// walking backward from `w(t1)`. Its contribution to the input is `F w`.
#[derive(Debug, Clone)]
pub struct Layer {
    /// m × q output matrix.
    pub f: DMatrix<f64>,
    /// q × q half-step transition matrix (stable in the walking direction).
    pub e_half: DMatrix<f64>,
    /// w at the walk's start (t0 forward, t1 backward).
    pub w_start: Vec<f64>,
    pub backward: bool,
}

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

/// Simulates `steps` RK4 steps of length `h` from `x0` at `t0`, recording
/// every `record_every` steps (and the last).
#[allow(clippy::too_many_arguments)]
pub fn simulate_feedback(
    plant: &Plant,
    q: &Coefficient,
    r: &Coefficient,
    gain: &DMatrix<f64>,
    layers: &[Layer],
    x0: &[f64],
    t0: f64,
    h: f64,
    steps: usize,
    record_every: usize,
) -> Result<Trajectory> {
    let (n, m) = (plant.states(), plant.inputs());
    dmatrix_check("K", gain, m, n)?;
    crate::error::check_len("x0", x0, n)?;
    check_finite("x0", x0)?;
    plant.check_weights(q, r)?;
    if !(h.is_finite() && h > 0.0) || steps == 0 || record_every == 0 || !t0.is_finite() {
        return Err(SprlError::InvalidArgument {
            what: "simulation grid".into(),
            reason: format!(
                "needs finite t0, step h > 0, steps >= 1 and record_every >= 1 \
                 (got t0 = {t0}, h = {h}, steps = {steps}, record_every = {record_every})"
            ),
        });
    }
    if steps > 100_000_000 {
        return Err(SprlError::InvalidArgument {
            what: "simulation grid".into(),
            reason: format!("{steps} steps is too many; use a larger step"),
        });
    }
    let half_points = 2 * steps + 1;
    let mut v = vec![0.0; half_points * m];
    for (l, layer) in layers.iter().enumerate() {
        let qd = layer.w_start.len();
        dmatrix_check(&format!("layer {l} F"), &layer.f, m, qd)?;
        dmatrix_check(&format!("layer {l} E"), &layer.e_half, qd, qd)?;
        check_finite(&format!("layer {l} w"), &layer.w_start)?;
        let mut w = layer.w_start.clone();
        let mut next = vec![0.0; qd];
        let mut fw = vec![0.0; m];
        for step in 0..half_points {
            let j = if layer.backward { half_points - 1 - step } else { step };
            matvec(layer.f.as_slice(), m, &w, &mut fw);
            for c in 0..m {
                v[j * m + c] += fw[c];
            }
            matvec(layer.e_half.as_slice(), qd, &w, &mut next);
            std::mem::swap(&mut w, &mut next);
        }
    }

    let mut rk = Rk4::new(Dynamic { n, m }, plant, gain.as_slice());
    let mut qbuf = [vec![0.0; n * n], vec![0.0; n * n], vec![0.0; n * n]];
    let mut rbuf = [vec![0.0; m * m], vec![0.0; m * m], vec![0.0; m * m]];
    let mut qx = vec![0.0; n];
    let mut ru = vec![0.0; m];
    let mut x = x0.to_vec();
    let mut cost = 0.0;
    let mut out = Trajectory {
        t: Vec::with_capacity(steps / record_every + 2),
        x: Vec::new(),
        u: Vec::new(),
        cost: 0.0,
    };
    let mut u_now = vec![0.0; m];
    let inv_t = 1.0 / plant.horizon;
    let gain_s = gain.as_slice();
    let mut record = |i: usize, x: &[f64], out: &mut Trajectory| {
        control_into(gain_s, m, n, x, &v[2 * i * m..(2 * i + 1) * m], &mut u_now);
        out.t.push(t0 + i as f64 * h);
        out.x.extend_from_slice(x);
        out.u.extend_from_slice(&u_now);
    };
    record(0, &x, &mut out);
    for i in 0..steps {
        let t = t0 + i as f64 * h;
        for (c, off) in [0.0, 0.5, 1.0].iter().enumerate() {
            q.eval_into((t + off * h) * inv_t, &mut qbuf[c]);
            r.eval_into((t + off * h) * inv_t, &mut rbuf[c]);
        }
        let vs = [
            &v[2 * i * m..(2 * i + 1) * m],
            &v[(2 * i + 1) * m..(2 * i + 2) * m],
            &v[(2 * i + 2) * m..(2 * i + 3) * m],
        ];
        rk.step(plant, t, h, &mut x, vs);
        for (s, weight) in RK4_WEIGHTS.iter().enumerate() {
            let (xs, us) = rk.stage(s);
            let c = [0, 1, 1, 2][s];
            matvec(&qbuf[c], n, xs, &mut qx);
            matvec(&rbuf[c], m, us, &mut ru);
            let xqx: f64 = xs.iter().zip(&qx).map(|(a, b)| a * b).sum();
            let uru: f64 = us.iter().zip(&ru).map(|(a, b)| a * b).sum();
            cost += 0.5 * weight * h * (xqx + uru);
        }
        if !x.iter().all(|v| v.is_finite()) {
            return Err(SprlError::NonFinite {
                what: format!("closed-loop state at t = {:.6} (the controller does not keep the plant bounded)", t + h),
            });
        }
        if (i + 1) % record_every == 0 || i + 1 == steps {
            record(i + 1, &x, &mut out);
        }
    }
    out.cost = cost;
    Ok(out)
}
