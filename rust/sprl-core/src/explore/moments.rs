//! A data row's weighted moments of its quadrature points `z_p = (x_p, u_p)`:
//! `Σ_p w_p s_p^j (x⊗x, x⊗u, x, u)` for j = 0, 1, 2, with `w_p` the point's
//! quadrature weight and `s_p` its time since the row's start, by matrix
//! products over chunks of points. Point by point, each product is a
//! level-1 update of every integral; a chunk's products are one faer
//! matrix product, `[w z, w s z, w s² z] · [z, 1]ᵀ`, with faer's run-time
//! SIMD (an n = 20 episode at the defaults 1.9× faster).
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Points per matrix product: a row's RK4 stages at the default 10 substeps (40) and at twice that (a
/// half-step twin's, 80) in one, and bounded memory at any substep count.
const CHUNK: usize = 256;

/// Fewest points per row summed by matrix products: below it a product's set-up costs more than it saves
/// (n = 60, one substep per row: 4 points, 332 µs a step by products, 179 µs one by one; at the default
/// 40 points, 56 µs against 78 µs).
const MIN_PRODUCT_POINTS: usize = 16;

/// A row's moments, accumulated point by point ([`RowMoments::push`]) and read after
/// [`RowMoments::finish`] from `sums`.
pub(crate) struct RowMoments {
    n: usize,
    m: usize,
    /// Whether the points are summed by matrix products (else one by one, into `sums`).
    products: bool,
    /// Whether the quadratic moments are summed (else the pair's alone, one by one).
    quadratic: bool,
    points: usize,
    /// Whether `product` holds a flushed chunk of this row (one by one: whether `sums` holds this row's).
    started: bool,
    /// Column p (3(n + m) long): `[w z_p, w s z_p, w s² z_p]`.
    weighted: Vec<f64>,
    /// Column p (n + m + 1 long): `[z_p, 1]`.
    plain: Vec<f64>,
    /// `weighted · plainᵀ`, 3(n + m) × (n + m + 1), column-major.
    product: Vec<f64>,
    /// Per power j of s: vech(Σ x x') (n(n+1)/2), Σ x u' (n·m, entry a·m + c), Σ x (n), Σ u (m).
    pub sums: [Vec<f64>; 3],
}

impl RowMoments {
    /// Moments of rows of `points_per_row` points (a hint: any number may be pushed); with `quadratic`
    /// false, only Σ x and Σ u (the quadratic parts of `sums` stay zero).
    pub(crate) fn new(n: usize, m: usize, points_per_row: usize, quadratic: bool) -> Self {
        let d = n + m;
        let width = crate::linalg::vech_len(n) + n * m + n + m;
        // The pair's moments alone are a level-1 update per point: no product to amortize.
        let products = quadratic && points_per_row >= MIN_PRODUCT_POINTS;
        let (chunk, square) = if products { (CHUNK, 3 * d * (d + 1)) } else { (0, 0) };
        RowMoments {
            n,
            m,
            products,
            quadratic,
            points: 0,
            started: false,
            weighted: vec![0.0; 3 * d * chunk],
            plain: vec![0.0; (d + 1) * chunk],
            product: vec![0.0; square],
            sums: [vec![0.0; width], vec![0.0; width], vec![0.0; width]],
        }
    }

    /// Adds the point `(x, u)` with weight `w` at time `s` since the row's start.
    #[inline]
    pub(crate) fn push(&mut self, x: &[f64], u: &[f64], w: f64, s: f64) {
        if !self.products {
            if !self.started {
                self.sums.iter_mut().for_each(|sum| sum.fill(0.0));
                self.started = true;
            }
            self.add(x, u, w, s);
            return;
        }
        if self.points == CHUNK {
            self.flush();
        }
        let (n, m) = (self.n, self.m);
        let d = n + m;
        let p = self.points;
        let plain = &mut self.plain[p * (d + 1)..(p + 1) * (d + 1)];
        plain[..n].copy_from_slice(&x[..n]);
        plain[n..d].copy_from_slice(&u[..m]);
        plain[d] = 1.0;
        let weighted = &mut self.weighted[p * 3 * d..(p + 1) * 3 * d];
        for (j, c) in [w, w * s, w * s * s].into_iter().enumerate() {
            for (out, z) in weighted[j * d..(j + 1) * d].iter_mut().zip(&plain[..d]) {
                *out = c * z;
            }
        }
        self.points += 1;
    }

    /// One point's update of every sum (few points per row: a matrix product would cost more to set up).
    fn add(&mut self, x: &[f64], u: &[f64], w: f64, s: f64) {
        let (n, m) = (self.n, self.m);
        let nv = crate::linalg::vech_len(n);
        for (sum, c) in self.sums.iter_mut().zip([w, w * s, w * s * s]) {
            if !self.quadratic {
                let (xs, us) = sum[nv + n * m..].split_at_mut(n);
                xs.iter_mut().zip(&x[..n]).for_each(|(out, &xa)| *out += c * xa);
                us.iter_mut().zip(&u[..m]).for_each(|(out, &uc)| *out += c * uc);
                continue;
            }
            let mut idx = 0;
            for a in 0..n {
                let ca = c * x[a];
                for &xb in &x[a..n] {
                    sum[idx] += ca * xb;
                    idx += 1;
                }
                for (out, &uc) in sum[nv + a * m..nv + (a + 1) * m].iter_mut().zip(&u[..m]) {
                    *out += ca * uc;
                }
                sum[nv + n * m + a] += ca;
            }
            for (out, &uc) in sum[nv + n * m + n..].iter_mut().zip(&u[..m]) {
                *out += c * uc;
            }
        }
    }

    /// The pending points' product, added to the row's.
    fn flush(&mut self) {
        if self.points == 0 {
            return;
        }
        let d = self.n + self.m;
        let p = self.points;
        let lhs = MatRef::from_column_major_slice(&self.weighted[..3 * d * p], 3 * d, p);
        let rhs = MatRef::from_column_major_slice(&self.plain[..(d + 1) * p], d + 1, p).transpose();
        let dst = MatMut::from_column_major_slice_mut(&mut self.product, 3 * d, d + 1);
        let accum = if self.started { Accum::Add } else { Accum::Replace };
        matmul(dst, accum, lhs, rhs, 1.0, Par::Seq);
        // faer's AVX-512 kernels leave dirty upper register halves for the SSE code after them.
        crate::simd::clear_upper_state();
        (self.started, self.points) = (true, 0);
    }

    /// Completes the row: `sums` holds its moments, and the next point starts a new row.
    pub(crate) fn finish(&mut self) {
        if !self.products {
            if !self.started {
                self.sums.iter_mut().for_each(|sum| sum.fill(0.0));
            }
            self.started = false;
            return;
        }
        self.flush();
        let (n, m) = (self.n, self.m);
        let d = n + m;
        let rows = 3 * d;
        let nv = crate::linalg::vech_len(n);
        for (j, sum) in self.sums.iter_mut().enumerate() {
            let at = |r: usize, c: usize| if self.started { self.product[c * rows + j * d + r] } else { 0.0 };
            let mut idx = 0;
            for a in 0..n {
                for b in a..n {
                    sum[idx] = at(a, b);
                    idx += 1;
                }
                for c in 0..m {
                    sum[nv + a * m + c] = at(a, n + c);
                }
                sum[nv + n * m + a] = at(a, d);
            }
            for c in 0..m {
                sum[nv + n * m + n + c] = at(n + c, d);
            }
        }
        self.started = false;
    }

    /// The finished row's moments per power of s, each split as `sums` is laid out: vech xx', x⊗u, x, u.
    pub(crate) fn parts(&self) -> [[&[f64]; 4]; 3] {
        let (n, m) = (self.n, self.m);
        let nv = crate::linalg::vech_len(n);
        self.sums.each_ref().map(|sum| {
            let (xx, rest) = sum.split_at(nv);
            let (xu, rest) = rest.split_at(n * m);
            let (x, u) = rest.split_at(n);
            [xx, xu, x, u]
        })
    }

    /// Appends the finished row's moments to `out`'s twelve integral blocks.
    pub(crate) fn append_to(&self, out: &mut super::Rows) {
        for (part, blocks) in self.parts().into_iter().zip(out.integral_blocks_mut()) {
            for (src, dst) in part.into_iter().zip(blocks) {
                dst.extend_from_slice(src);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The moments are the point-by-point sums (to rounding), across chunk boundaries; without the
    /// quadratic ones, the pair's are the same sums and the quadratic parts stay zero.
    #[test]
    fn moments_are_the_pointwise_sums() {
        let (n, m) = (4usize, 2usize);
        let nv = crate::linalg::vech_len(n);
        let cases = [1usize, 7, CHUNK, CHUNK + 3, 3 * CHUNK].into_iter().flat_map(|p| [(p, 1), (p, 40)]);
        for ((points, per_row), quadratic) in cases.flat_map(|c| [(c, true), (c, false)]) {
            let mut mo = RowMoments::new(n, m, per_row, quadratic);
            let mut want = [vec![0.0; mo.sums[0].len()], vec![0.0; mo.sums[0].len()], vec![0.0; mo.sums[0].len()]];
            for p in 0..points {
                let x: Vec<f64> = (0..n).map(|i| ((p * 7 + i * 3) as f64 * 0.37).sin()).collect();
                let u: Vec<f64> = (0..m).map(|c| ((p * 5 + c) as f64 * 0.91).cos()).collect();
                let (w, s) = (0.1 + (p % 3) as f64 * 0.05, p as f64 * 0.01);
                mo.push(&x, &u, w, s);
                for (j, want) in want.iter_mut().enumerate() {
                    let c = w * s.powi(j as i32);
                    let mut idx = 0;
                    for a in 0..n {
                        for b in a..n {
                            want[idx] += c * x[a] * x[b];
                            idx += 1;
                        }
                        for k in 0..m {
                            want[nv + a * m + k] += c * x[a] * u[k];
                        }
                        want[nv + n * m + a] += c * x[a];
                    }
                    for k in 0..m {
                        want[nv + n * m + n + k] += c * u[k];
                    }
                }
            }
            mo.finish();
            for (got, want) in mo.sums.iter().zip(&want) {
                let scale = want.iter().fold(0.0f64, |s, v| s.max(v.abs()));
                for (e, (g, w)) in got.iter().zip(want).enumerate() {
                    let w = if quadratic || e >= nv + n * m { *w } else { 0.0 };
                    assert!((g - w).abs() <= 1e-13 * scale, "{points} points, quadratic {quadratic}: {g} vs {w}");
                }
            }
        }
    }
}
