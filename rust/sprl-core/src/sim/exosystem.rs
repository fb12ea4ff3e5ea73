//! A boundary layer as a linear exosystem `w_{j+1} = E w_j` on the RK4
//! half-step grid, contributing `F w` to the feedforward. It starts at
//! half-step `start` (zero before: the layer is below rounding there) and
//! walks forward, so it needs O(1) memory whatever the horizon.
use super::Feedforward;
use crate::error::Result;
use crate::linalg::matvec;
use nalgebra::DMatrix;

pub(super) struct Exosystem {
    /// m × q output and q × q half-step transition, column-major.
    f: DMatrix<f64>,
    e_half: DMatrix<f64>,
    start: usize,
    /// Half-step index of `w`.
    at: usize,
    w: Vec<f64>,
    next: Vec<f64>,
    fw: Vec<f64>,
}

impl Exosystem {
    pub(super) fn new(f: DMatrix<f64>, e_half: DMatrix<f64>, w_start: Vec<f64>, start: usize) -> Self {
        let (q, m) = (w_start.len(), f.nrows());
        Exosystem { f, e_half, start, at: start, w: w_start, next: vec![0.0; q], fw: vec![0.0; m] }
    }

    /// Adds `F w(j)` to `v` (nothing before `start`); `j` must not decrease.
    fn add_at(&mut self, j: usize, v: &mut [f64]) {
        if j < self.start {
            return;
        }
        while self.at < j {
            matvec(self.e_half.as_slice(), self.w.len(), &self.w, &mut self.next);
            std::mem::swap(&mut self.w, &mut self.next);
            self.at += 1;
        }
        matvec(self.f.as_slice(), self.f.nrows(), &self.w, &mut self.fw);
        for (vi, f) in v.iter_mut().zip(&self.fw) {
            *vi += f;
        }
    }
}

/// The sum of several exosystems.
pub(super) struct Exosystems(pub Vec<Exosystem>);

impl Feedforward for Exosystems {
    fn step(&mut self, k: usize, _x: &[f64], v: &mut [f64]) -> Result<()> {
        v.iter_mut().for_each(|e| *e = 0.0);
        let m = v.len() / 3;
        for layer in &mut self.0 {
            for d in 0..3 {
                layer.add_at(2 * k + d, &mut v[d * m..(d + 1) * m]);
            }
        }
        Ok(())
    }
}
