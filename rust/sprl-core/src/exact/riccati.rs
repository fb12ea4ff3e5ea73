//! RK4 for the differential Riccati equation `-dP/dt = A'P + PA - PSP + Q`,
//! chunk by chunk, and its checkpoints.
use super::model::{Frozen, Model};
use crate::error::{Result, SprlError};
use nalgebra::DMatrix;
use std::borrow::Cow;

/// `dP/dt = -(A'P + PA - PSP + Q)`.
pub(super) fn riccati_rhs(f: &Frozen, p: &DMatrix<f64>) -> DMatrix<f64> {
    let ap = f.a.transpose() * p;
    -(&ap + ap.transpose() - p * &f.s * p + &f.q)
}

/// One RK4 step of the Riccati equation from `t` with signed step `h`;
/// returns P(t + h). The three coefficient evaluations are passed in.
fn riccati_step(fr: [&Frozen; 3], p: &DMatrix<f64>, h: f64) -> DMatrix<f64> {
    let k1 = riccati_rhs(fr[0], p);
    let k2 = riccati_rhs(fr[1], &(p + &k1 * (0.5 * h)));
    let k3 = riccati_rhs(fr[1], &(p + &k2 * (0.5 * h)));
    let k4 = riccati_rhs(fr[2], &(p + &k3 * h));
    let next = p + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    // Keep the iterate exactly symmetric.
    (&next + next.transpose()) * 0.5
}

/// Cubic Hermite midpoint of P between grid values with derivatives.
pub(super) fn hermite_mid(
    p0: &DMatrix<f64>,
    d0: &DMatrix<f64>,
    p1: &DMatrix<f64>,
    d1: &DMatrix<f64>,
    h: f64,
) -> DMatrix<f64> {
    (p0 + p1) * 0.5 + (d0 - d1) * (h / 8.0)
}

/// The model at consecutive grid points (borrowed when it is constant).
pub(super) type ModelAlong<'m> = Vec<Cow<'m, Frozen>>;

/// `P` at grid points `k0..=k1` (ascending index), integrating from `p_start`
/// at `start` (either end) toward the other; with `keep`, also the model at
/// those points (ascending), so the transitions need not evaluate it again.
pub(super) fn riccati_chunk<'m>(
    model: &'m Model<'_>,
    ts: &[f64],
    (k0, k1): (usize, usize),
    start: usize,
    p_start: &DMatrix<f64>,
    keep: bool,
) -> Result<(Vec<DMatrix<f64>>, ModelAlong<'m>)> {
    let len = k1 - k0 + 1;
    let mut out = vec![DMatrix::<f64>::zeros(0, 0); len];
    let mut kept = Vec::with_capacity(if keep { len } else { 0 });
    let forward = start == k0;
    let mut p = p_start.clone();
    out[start - k0] = p.clone();
    let mut k = start;
    let mut f0 = model.at(ts[k])?;
    for _ in 0..len - 1 {
        let next = if forward { k + 1 } else { k - 1 };
        let (t, t1) = (ts[k], ts[next]);
        let fm = model.at(0.5 * (t + t1))?;
        let f1 = model.at(t1)?;
        p = riccati_step([&f0, &fm, &f1], &p, t1 - t);
        if !p.iter().all(|v| v.is_finite()) {
            return Err(SprlError::NonFinite { what: format!("Riccati solution at t = {t1:.6} (use a smaller step)") });
        }
        out[next - k0] = p.clone();
        if keep {
            kept.push(std::mem::replace(&mut f0, f1));
        } else {
            f0 = f1;
        }
        k = next;
    }
    if keep {
        kept.push(f0);
        if !forward {
            kept.reverse();
        }
    }
    Ok((out, kept))
}

/// The grid cut into chunks `[j c, min((j+1) c, N)]`; one chunk when the
/// whole pass is kept.
#[derive(Clone, Copy)]
pub(super) struct Chunks {
    pub steps: usize,
    pub chunk: usize,
}

impl Chunks {
    pub fn count(&self) -> usize {
        self.steps.div_ceil(self.chunk)
    }

    /// Chunk `j` as `(lo, hi)`.
    pub fn bounds(&self, j: usize) -> (usize, usize) {
        (j * self.chunk, ((j + 1) * self.chunk).min(self.steps))
    }

    /// Index of the checkpoint kept at chunk boundary `k`.
    pub fn checkpoint(&self, k: usize) -> usize {
        k.div_ceil(self.chunk).min(self.count())
    }
}

/// P at every chunk boundary, integrating from `p_end` at the start of the
/// pass (t = 0 when `forward`, T otherwise).
pub(super) fn checkpoints(
    model: &Model<'_>,
    ts: &[f64],
    chunks: Chunks,
    forward: bool,
    p_end: &DMatrix<f64>,
) -> Result<Vec<DMatrix<f64>>> {
    let count = chunks.count();
    let mut cps = vec![DMatrix::<f64>::zeros(0, 0); count + 1];
    let order: Vec<usize> = if forward { (0..count).collect() } else { (0..count).rev().collect() };
    let mut p = p_end.clone();
    cps[if forward { 0 } else { count }] = p.clone();
    for j in order {
        crate::interrupt::poll()?;
        let (lo, hi) = chunks.bounds(j);
        let (start, end) = if forward { (lo, hi) } else { (hi, lo) };
        let (vals, _) = riccati_chunk(model, ts, (lo, hi), start, &p, false)?;
        p = vals[end - lo].clone();
        cps[chunks.checkpoint(end)] = p.clone();
    }
    Ok(cps)
}
