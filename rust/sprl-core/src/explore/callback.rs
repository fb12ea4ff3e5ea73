//! Exploration on a black-box plant `dx/dt = f(t, x, u)` (any function, also
//! nonlinear): classical RK4 on `f` under `u = -K0 x + e(t)`, with the rows'
//! integrals carried by the same stage quadrature as the linear plants'.
//! The learner never sees f; the caller supplies it (the Python binding
//! wraps a Python callable).
use super::multisine::ProbeGrid;
use super::rows::{fill_dxx, Rows};
use super::{Exploration, Sampling, STAGE_OFFSET};
use crate::error::{check_vector, invalid, Result, SprlError};
use crate::linalg::{control_into, vech_len};
use crate::plant::RK4_WEIGHTS;

/// The right-hand side `f(t, x, u, dx)`: writes dx/dt into `dx`.
pub type Dynamics<'f> = dyn FnMut(f64, &[f64], &[f64], &mut [f64]) -> Result<()> + 'f;

/// Simulates one exploration episode of the plant `f` (n states, m inputs)
/// from `x0` and records `sampling.intervals` rows, like
/// [`super::collect`]. The step is `sampling.substeps` per interval as
/// given: without a model there is no step control, so choose it for the
/// plant's fastest mode. An error returned by `f` stops the run.
pub fn collect_function(
    (n, m): (usize, usize),
    f: &mut Dynamics<'_>,
    exploration: &Exploration,
    x0: &[f64],
    sampling: &Sampling,
) -> Result<Rows> {
    if n == 0 || m == 0 {
        return Err(invalid("plant", "needs n >= 1 states and m >= 1 inputs"));
    }
    check_vector("x0", x0, n)?;
    crate::error::check_matrix("K0", &exploration.k0, m, n)?;
    let (rows, s) = (sampling.intervals, sampling.substeps);
    if (rows as f64) * (s as f64) > crate::plant::MAX_STEPS {
        return Err(invalid(
            "substeps",
            format!("{rows} intervals of {s} steps is beyond the budget of {:.0e} steps", crate::plant::MAX_STEPS),
        ));
    }
    super::check_memory(super::rows_bytes(n, m, rows), "the episode's rows")?;
    let h = sampling.interval / s as f64;
    let nv = vech_len(n);
    let mut out = Rows {
        n,
        m,
        t: Vec::with_capacity(rows + 1),
        origin: sampling.t0,
        x: Vec::with_capacity((rows + 1) * n),
        u: Vec::with_capacity((rows + 1) * m),
        dxx: vec![0.0; rows * nv],
        ixx: Vec::new(),
        ixu: Vec::new(),
        ix: Vec::new(),
        iu: Vec::new(),
        jxx: Vec::new(),
        jxu: Vec::new(),
        jx: Vec::new(),
        ju: Vec::new(),
        j2xx: Vec::new(),
        j2xu: Vec::new(),
        j2x: Vec::new(),
        j2u: Vec::new(),
        instruments: None,
        sampled: None,
        simulated: None,
        refined: None,
        refined_factor: super::rows::HALF_STEP_TWIN,
    };
    let mut signal = ProbeGrid::new(exploration, sampling);
    let mut e = vec![0.0; (2 * s + 1) * m];
    let k0 = exploration.k0.as_slice();
    let mut x = x0.to_vec();
    let (mut xs, mut us) = (vec![0.0; n], vec![0.0; m]);
    let mut k: [Vec<f64>; 4] = std::array::from_fn(|_| vec![0.0; n]);
    let mut acc = super::moments::RowMoments::new(n, m, 4 * sampling.substeps, true);
    let stage_f = |f: &mut Dynamics<'_>, t: f64, xs: &[f64], v: &[f64], us: &mut [f64], dx: &mut [f64]| {
        control_into(k0, m, n, xs, v, us);
        f(t, xs, us, dx)?;
        if dx.iter().all(|d| d.is_finite()) {
            Ok(())
        } else {
            Err(SprlError::NonFinite { what: format!("the plant function's dx/dt at t = {t:.6}") })
        }
    };
    for row in 0..=rows {
        let tk = sampling.t0 + row as f64 * sampling.interval;
        signal.row(row, &mut e);
        out.t.push(tk);
        out.x.extend_from_slice(&x);
        control_into(k0, m, n, &x, &e[0..m], &mut us);
        out.u.extend_from_slice(&us);
        if row == rows {
            break;
        }
        for i in 0..s {
            let t = tk + i as f64 * h;
            let v = |c: usize| &e[(2 * i + c) * m..(2 * i + c + 1) * m];
            for stage in 0..4 {
                let (offset, from) = match stage {
                    0 => (0.0, None),
                    1 => (0.5, Some(0)),
                    2 => (0.5, Some(1)),
                    _ => (1.0, Some(2)),
                };
                for a in 0..n {
                    xs[a] = x[a] + from.map_or(0.0, |j: usize| offset * h * k[j][a]);
                }
                let time = [0, 1, 1, 2][stage];
                stage_f(f, t + offset * h, &xs, v(time), &mut us, &mut k[stage])?;
                acc.push(&xs, &us, RK4_WEIGHTS[stage] * h, (i as f64 + STAGE_OFFSET[stage]) * h);
            }
            for a in 0..n {
                x[a] += h / 6.0 * (k[0][a] + 2.0 * (k[1][a] + k[2][a]) + k[3][a]);
            }
        }
        acc.finish();
        acc.append_to(&mut out);
        if !x.iter().all(|v| v.is_finite()) {
            return Err(SprlError::NonFinite {
                what: format!(
                    "simulated state at t = {:.6} (the exploration of the plant function blew up: use a stabilizing \
                     exploration gain, a smaller amplitude, more substeps or a shorter window)",
                    tk + sampling.interval
                ),
            });
        }
    }
    for r in 0..rows {
        let (x0r, x1r) = (&out.x[r * n..(r + 1) * n], &out.x[(r + 1) * n..(r + 2) * n]);
        fill_dxx(n, x0r, x1r, &mut out.dxx[r * nv..(r + 1) * nv]);
    }
    Ok(out)
}

/// [`collect_function`] with the same episode at half the step attached as
/// `refined` (the step-doubling part of the error estimate, [`super::twin_sampling`]).
pub fn collect_function_refined(
    dims: (usize, usize),
    f: &mut Dynamics<'_>,
    exploration: &Exploration,
    x0: &[f64],
    sampling: &Sampling,
) -> Result<Rows> {
    let mut rows = collect_function(dims, f, exploration, x0, sampling)?;
    // A callback's smoothness is unknown (a nonlinear or switched f): the twin at half the step.
    let (twin, factor) = super::twin_sampling(sampling, false);
    rows.refined = Some(Box::new(collect_function(dims, f, exploration, x0, &twin)?));
    rows.refined_factor = factor;
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coeff::Coefficient;
    use crate::plant::Plant;
    use nalgebra::DMatrix;

    /// A linear function plant gives the linear plant's rows (RK4 both; the
    /// linear path's affine map reorders the arithmetic only).
    #[test]
    fn a_linear_function_is_the_linear_plant() {
        let (n, m) = (2, 1);
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, -0.4]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let k0 = DMatrix::from_row_slice(1, 2, &[0.1, 0.2]);
        let freq = DMatrix::from_fn(m, 7, |_, l| 3.0 * (l as f64 + 1.0));
        let exp = Exploration::new(k0, freq, DMatrix::from_element(m, 7, 0.3), vec![0.5]).unwrap();
        let sampling = Sampling::over(0.0, 2.0, 0.01, 10).unwrap();
        let plant =
            Plant::new(Coefficient::constant(a.clone()).unwrap(), Coefficient::constant(b.clone()).unwrap(), 10.0)
                .unwrap();
        let linear = super::super::collect(&plant, &exp, &[1.0, 0.0], &sampling).unwrap();
        let mut f = |_t: f64, x: &[f64], u: &[f64], dx: &mut [f64]| {
            dx[0] = x[1];
            dx[1] = -x[0] - 0.4 * x[1] + u[0];
            Ok(())
        };
        let function = collect_function((n, m), &mut f, &exp, &[1.0, 0.0], &sampling).unwrap();
        for (what, l, g) in
            [("x", &linear.x, &function.x), ("ixx", &linear.ixx, &function.ixx), ("j2xu", &linear.j2xu, &function.j2xu)]
        {
            let scale = l.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            let diff = l.iter().zip(g).fold(0.0f64, |s, (p, q)| s.max((p - q).abs()));
            assert!(diff <= 1e-12 * scale, "{what}: {diff:e} of {scale:e}");
        }
    }

    #[test]
    fn an_error_from_the_function_stops_the_run() {
        let k0 = DMatrix::zeros(1, 1);
        let exp = Exploration::new(k0, DMatrix::from_element(1, 1, 1.0), DMatrix::zeros(1, 1), vec![1.0]).unwrap();
        let sampling = Sampling::over(0.0, 1.0, 0.1, 2).unwrap();
        let mut calls = 0;
        let mut f = |_t: f64, _x: &[f64], _u: &[f64], _dx: &mut [f64]| {
            calls += 1;
            if calls > 3 {
                Err(invalid("plant function", "raised"))
            } else {
                Ok(())
            }
        };
        assert!(collect_function((1, 1), &mut f, &exp, &[0.0], &sampling).is_err());
        let mut nan = |_t: f64, _x: &[f64], _u: &[f64], dx: &mut [f64]| {
            dx[0] = f64::NAN;
            Ok(())
        };
        assert!(matches!(
            collect_function((1, 1), &mut nan, &exp, &[0.0], &sampling),
            Err(SprlError::NonFinite { .. })
        ));
    }
}
