//! Small dense kernels for the inner loops: column-major slices, no
//! allocation, inlined so that loops over compile-time sizes unroll.

/// `y = M x` for a column-major `rows × x.len()` matrix. Each `y_i` sums its
/// columns in order, `((m_i0 x_0 + m_i1 x_1) + …)`.
#[inline(always)]
pub(crate) fn matvec(mat: &[f64], rows: usize, x: &[f64], y: &mut [f64]) {
    let (mat, y) = (&mat[..rows * x.len()], &mut y[..rows]);
    if x.is_empty() {
        y.iter_mut().for_each(|v| *v = 0.0);
        return;
    }
    if rows <= SMALL {
        // Compile-time sizes unroll whole (the blocks below cost them 15-25 %).
        for i in 0..rows {
            y[i] = mat[i] * x[0];
        }
        for (c, &xc) in x.iter().enumerate().skip(1) {
            let col = &mat[c * rows..(c + 1) * rows];
            for i in 0..rows {
                y[i] += col[i] * xc;
            }
        }
        return;
    }
    // Blocks of rows summed in registers, 8, then 4, 2, 1: summed column by column through `y`, each
    // column's update would wait on the last one's store (at n = 10 most of an RK4 stage).
    let mut i0 = 0;
    while i0 + 8 <= rows {
        rows_block::<8>(mat, rows, x, i0, y);
        i0 += 8;
    }
    for width in [4, 2, 1] {
        if rows - i0 >= width {
            match width {
                4 => rows_block::<4>(mat, rows, x, i0, y),
                2 => rows_block::<2>(mat, rows, x, i0, y),
                _ => rows_block::<1>(mat, rows, x, i0, y),
            }
            i0 += width;
        }
    }
}

/// Sizes up to this use the plain loops of [`matvec`] and [`control_into`] (the compile-time ones).
const SMALL: usize = 4;

/// Rows `i0..i0 + L` of [`matvec`], from the first column (not from zero: `0.0 + a` cannot be folded,
/// signed zeros, and the extra add would sit on the RK4 chain).
#[inline(always)]
fn rows_block<const L: usize>(mat: &[f64], rows: usize, x: &[f64], i0: usize, y: &mut [f64]) {
    let mut acc = [0.0; L];
    for (a, &m) in acc.iter_mut().zip(&mat[i0..i0 + L]) {
        *a = m * x[0];
    }
    for (c, &xc) in x.iter().enumerate().skip(1) {
        for (a, &m) in acc.iter_mut().zip(&mat[c * rows + i0..c * rows + i0 + L]) {
            *a += m * xc;
        }
    }
    y[i0..i0 + L].copy_from_slice(&acc);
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
    if n <= SMALL {
        for j in 0..m {
            let mut acc = v[j];
            for c in 0..n {
                acc -= k_gain[c * m + j] * x[c];
            }
            u[j] = acc;
        }
        return;
    }
    // Blocks of inputs in registers (K's columns are contiguous in the inputs), each summing the
    // states in order.
    let mut j0 = 0;
    while j0 + 4 <= m {
        inputs_block::<4>(k_gain, m, x, v, j0, u);
        j0 += 4;
    }
    for width in [2, 1] {
        if m - j0 >= width {
            match width {
                2 => inputs_block::<2>(k_gain, m, x, v, j0, u),
                _ => inputs_block::<1>(k_gain, m, x, v, j0, u),
            }
            j0 += width;
        }
    }
}

/// Inputs `j0..j0 + L` of [`control_into`].
#[inline(always)]
fn inputs_block<const L: usize>(k_gain: &[f64], m: usize, x: &[f64], v: &[f64], j0: usize, u: &mut [f64]) {
    let mut acc = [0.0; L];
    acc.copy_from_slice(&v[j0..j0 + L]);
    for (c, &xc) in x.iter().enumerate() {
        for (a, &k) in acc.iter_mut().zip(&k_gain[c * m + j0..c * m + j0 + L]) {
            *a -= k * xc;
        }
    }
    u[j0..j0 + L].copy_from_slice(&acc);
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

    /// The register blocks sum each entry in the plain loops' order: bit for bit, at every size.
    #[test]
    fn blocked_kernels_round_like_the_plain_loops() {
        let value = |i: usize| ((i * 7919 % 1000) as f64 * 0.001 - 0.5) * 10f64.powi((i % 7) as i32 - 3);
        for rows in 1..20 {
            for cols in 1..9 {
                let mat: Vec<f64> = (0..rows * cols).map(value).collect();
                let x: Vec<f64> = (0..cols).map(|c| value(c + 1000)).collect();
                let mut y = vec![0.0; rows];
                matvec(&mat, rows, &x, &mut y);
                for (i, &yi) in y.iter().enumerate() {
                    let mut want = mat[i] * x[0];
                    for c in 1..cols {
                        want += mat[c * rows + i] * x[c];
                    }
                    assert_eq!(yi.to_bits(), want.to_bits(), "matvec {rows} x {cols}, row {i}");
                }
                // K is m × n with m = rows inputs and n = cols states.
                let v: Vec<f64> = (0..rows).map(|j| value(j + 2000)).collect();
                let mut u = vec![0.0; rows];
                control_into(&mat, rows, cols, &x, &v, &mut u);
                for (j, &uj) in u.iter().enumerate() {
                    let mut want = v[j];
                    for c in 0..cols {
                        want -= mat[c * rows + j] * x[c];
                    }
                    assert_eq!(uj.to_bits(), want.to_bits(), "control {rows} x {cols}, input {j}");
                }
            }
        }
    }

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
