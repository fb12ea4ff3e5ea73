//! Small dense kernels for the inner loops: column-major slices, no
//! allocation, inlined so that loops over compile-time sizes unroll.

/// `y = M x` for a column-major `rows × x.len()` matrix.
#[inline(always)]
pub(crate) fn matvec(mat: &[f64], rows: usize, x: &[f64], y: &mut [f64]) {
    let (mat, y) = (&mat[..rows * x.len()], &mut y[..rows]);
    let Some((&x0, rest)) = x.split_first() else {
        y.iter_mut().for_each(|v| *v = 0.0);
        return;
    };
    // Start from the first column rather than from zero: `0.0 + a` cannot be
    // folded (signed zeros), and the extra add would sit on the RK4 chain.
    for i in 0..rows {
        y[i] = mat[i] * x0;
    }
    for (c, &xc) in rest.iter().enumerate() {
        let col = &mat[(c + 1) * rows..(c + 2) * rows];
        for i in 0..rows {
            y[i] += col[i] * xc;
        }
    }
}

/// `out = x + alpha * k` over the first `out.len()` entries.
#[inline(always)]
pub(crate) fn axpy(out: &mut [f64], x: &[f64], alpha: f64, k: &[f64]) {
    let n = out.len();
    let (x, k) = (&x[..n], &k[..n]);
    for i in 0..n {
        out[i] = x[i] + alpha * k[i];
    }
}

/// `u = v - K x` with K column-major m × n.
#[inline(always)]
pub(crate) fn control_into(k_gain: &[f64], m: usize, n: usize, x: &[f64], v: &[f64], u: &mut [f64]) {
    let (k_gain, x, v) = (&k_gain[..m * n], &x[..n], &v[..m]);
    for j in 0..m {
        let mut acc = v[j];
        for c in 0..n {
            acc -= k_gain[c * m + j] * x[c];
        }
        u[j] = acc;
    }
}

/// `out = a b` for column-major `rows × inner` and `inner × cols` matrices.
pub(crate) fn matmul(a: &[f64], rows: usize, b: &[f64], inner: usize, out: &mut [f64]) {
    let cols = b.len() / inner.max(1);
    for j in 0..cols {
        matvec(a, rows, &b[j * inner..(j + 1) * inner], &mut out[j * rows..(j + 1) * rows]);
    }
}

/// `x'y`.
#[inline(always)]
pub(crate) fn dot(x: &[f64], y: &[f64]) -> f64 {
    x.iter().zip(y).map(|(a, b)| a * b).sum()
}

/// Solves `A X = B` in place by Gaussian elimination with partial pivoting:
/// `a` is column-major n × n (destroyed), `b` column-major n × k (overwritten
/// with X). Returns false when a pivot is zero or not finite. For the small
/// systems of the layer split, where a factorization object per solve would
/// cost more than the arithmetic.
pub(crate) fn solve_in_place(a: &mut [f64], n: usize, b: &mut [f64]) -> bool {
    let k = b.len() / n.max(1);
    for col in 0..n {
        let (mut piv, mut best) = (col, a[col * n + col].abs());
        for r in col + 1..n {
            let v = a[col * n + r].abs();
            if v > best {
                (piv, best) = (r, v);
            }
        }
        if !(best > 0.0 && best.is_finite()) {
            return false;
        }
        if piv != col {
            for c in 0..n {
                a.swap(c * n + col, c * n + piv);
            }
            for c in 0..k {
                b.swap(c * n + col, c * n + piv);
            }
        }
        let d = a[col * n + col];
        for r in col + 1..n {
            let f = a[col * n + r] / d;
            if f == 0.0 {
                continue;
            }
            for c in col..n {
                a[c * n + r] -= f * a[c * n + col];
            }
            for c in 0..k {
                b[c * n + r] -= f * b[c * n + col];
            }
        }
    }
    for c in 0..k {
        for r in (0..n).rev() {
            let mut v = b[c * n + r];
            for j in r + 1..n {
                v -= a[j * n + r] * b[c * n + j];
            }
            b[c * n + r] = v / a[r * n + r];
        }
    }
    true
}

/// Number of distinct entries of a symmetric n × n matrix.
pub fn vech_len(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Index of entry (i, j) in the row-major upper-triangle vech order
/// (0,0), (0,1), ..., (0,n-1), (1,1), ...; symmetric in (i, j).
#[inline]
pub fn vech_index(n: usize, i: usize, j: usize) -> usize {
    let (i, j) = if i <= j { (i, j) } else { (j, i) };
    i * n - i * (i + 1) / 2 + j
}

/// Inverse of [`vech_index`]: the (i, j), i <= j, of a vech position.
pub fn vech_pair(n: usize, idx: usize) -> (usize, usize) {
    let (mut i, mut start) = (0, 0);
    while idx >= start + (n - i) {
        start += n - i;
        i += 1;
    }
    (i, i + (idx - start))
}

/// The number of unknowns of one policy-iteration solve, and the rank
/// Assumption 3 asks of `[Ixx, Ixu]`: `n(n+1)/2 + mn`.
pub fn unknowns(n: usize, m: usize) -> usize {
    vech_len(n) + n * m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vech_index_and_pair_are_inverse() {
        for n in 1..6 {
            for idx in 0..vech_len(n) {
                let (i, j) = vech_pair(n, idx);
                assert!(i <= j && j < n);
                assert_eq!(vech_index(n, i, j), idx);
                assert_eq!(vech_index(n, j, i), idx);
            }
        }
    }

    #[test]
    fn small_solve_matches_a_known_system() {
        // A = [[0, 2], [1, 1]] needs a pivot swap; X = A^{-1} B.
        let mut a = vec![0.0, 1.0, 2.0, 1.0];
        let mut b = vec![4.0, 3.0, 2.0, 1.0];
        assert!(solve_in_place(&mut a, 2, &mut b));
        let expect = [1.0, 2.0, 0.0, 1.0];
        for (x, e) in b.iter().zip(expect) {
            assert!((x - e).abs() < 1e-15, "{b:?}");
        }
        let mut singular = vec![1.0, 2.0, 2.0, 4.0];
        assert!(!solve_in_place(&mut singular, 2, &mut [1.0, 1.0]));
    }
}
