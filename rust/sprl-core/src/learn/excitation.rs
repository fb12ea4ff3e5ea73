//! Assumption 3: `rank[Ixx, Ixu] = n(n+1)/2 + mn`.
use super::normalize_columns;
use crate::error::{Result, SprlError};
use crate::explore::Integrals;
use crate::linalg::{unknowns, vech_len};
use faer::{Mat, MatRef};

/// Default rank tolerance: singular to rounding. A direction the data excite
/// only weakly counts toward the rank, and the error estimate says what it
/// costs (the gain is refused by `max_error`, and then the rank is recounted
/// at the data's own accuracy, see `accept`); a fixed 1e-6 refused gains the
/// data determine to 1e-9 (n = 20 from 2000 rows).
pub const DEFAULT_RANK_RTOL: f64 = 1e-12;

/// Singular values of the column-normalized excitation matrix `[Ixx, Ixu]`
/// and its numerical rank at `rtol`.
pub fn excitation_rank(data: &Integrals<'_>, rtol: f64) -> Result<(usize, Vec<f64>)> {
    check_rtol(rtol)?;
    let (n, m) = (data.n, data.m);
    let (nv, nr) = (vech_len(n), data.rows());
    let cols = nv + n * m;
    if nr == 0 {
        return Ok((0, vec![]));
    }
    let mut x =
        Mat::<f64>::from_fn(
            nr,
            cols,
            |r, c| {
                if c < nv {
                    data.ixx[r * nv + c]
                } else {
                    data.ixu[r * n * m + (c - nv)]
                }
            },
        );
    normalize_columns(&mut x);
    // The singular values of the small triangular factor are those of the
    // tall matrix, at a fraction of the cost of its SVD.
    let r = if nr > cols { super::thin_r(x) } else { x };
    rank_of(r.as_ref(), rtol)
}

/// The rank of `[Ixx, Ixu]`, or `RankDeficient` (with rank, needed, rows
/// and rtol) when it falls short of `n(n+1)/2 + mn`.
pub fn require_excitation(data: &Integrals<'_>, rtol: f64) -> Result<usize> {
    let (rank, _) = excitation_rank(data, rtol)?;
    deficient(rank, data, rtol)
}

/// `Ok(rank)` when full, else the structured error.
fn deficient(rank: usize, data: &Integrals<'_>, rtol: f64) -> Result<usize> {
    let needed = unknowns(data.n, data.m);
    if rank < needed {
        Err(SprlError::RankDeficient {
            rank,
            needed,
            rows: data.rows(),
            rtol,
            regressor: crate::error::Regressor::PolicyIteration,
            unexcited: None,
        })
    } else {
        Ok(rank)
    }
}

pub(super) fn check_rtol(rtol: f64) -> Result<()> {
    if rtol.is_finite() && rtol > 0.0 && rtol < 1.0 {
        Ok(())
    } else {
        Err(crate::error::invalid("rank_rtol", format!("must lie in (0, 1), got {rtol}")))
    }
}

/// Singular values of `a` and its numerical rank at relative tolerance `rtol`.
pub(super) fn rank_of(a: MatRef<'_, f64>, rtol: f64) -> Result<(usize, Vec<f64>)> {
    let sv = a
        .singular_values()
        .map_err(|_| SprlError::NonFinite { what: "excitation matrix [Ixx, Ixu] (its SVD did not converge)".into() })?;
    crate::simd::clear_upper_state();
    let top = sv.first().copied().unwrap_or(0.0);
    let rank = if top > 0.0 { sv.iter().filter(|&&s| s > rtol * top).count() } else { 0 };
    Ok((rank, sv))
}
