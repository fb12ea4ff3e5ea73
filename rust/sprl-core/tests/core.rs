//! Seeded end-to-end checks of the core against closed forms and a
//! model-based Kleinman iteration. Tolerances are relative to the gain norm.
use sprl_core::nalgebra::DMatrix;
use sprl_core::*;

/// Deterministic pseudo-random numbers (64-bit LCG), so no extra crate is needed.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn exploration(m: usize, n: usize, sines: usize, amp: f64, k0: DMatrix<f64>, seed: u64) -> Exploration {
    let mut rng = Lcg(seed);
    let f = DMatrix::from_fn(m, sines, |_, _| 100.0 * rng.next() - 50.0);
    let p = DMatrix::from_fn(m, sines, |_, _| 2.0 * std::f64::consts::PI * rng.next());
    assert_eq!(k0.shape(), (m, n));
    Exploration::new(k0, f, p, vec![amp; m]).unwrap()
}

fn constant_plant(a: DMatrix<f64>, b: DMatrix<f64>) -> Plant {
    Plant::new(Coefficient::constant(a).unwrap(), Coefficient::constant(b).unwrap(), 10.0).unwrap()
}

/// Solves A'X + XA = -C by the Kronecker system (small n only).
fn lyapunov(a: &DMatrix<f64>, c: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let i = DMatrix::<f64>::identity(n, n);
    let k = a.transpose().kronecker(&i) + i.kronecker(&a.transpose());
    let rhs = DMatrix::from_column_slice(n * n, 1, (-c).as_slice());
    let x = k.lu().solve(&rhs).unwrap();
    DMatrix::from_column_slice(n, n, x.as_slice())
}

/// Model-based Kleinman iteration: the independent truth for the ARE gain.
fn kleinman(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>, k0: DMatrix<f64>) -> DMatrix<f64> {
    let rinv = r.clone().try_inverse().unwrap();
    let mut k = k0;
    for _ in 0..60 {
        let ak = a - b * &k;
        let p = lyapunov(&ak, &(q + k.transpose() * r * &k));
        k = &rinv * b.transpose() * p;
    }
    k
}

fn rel(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    (a - b).abs().max() / b.abs().max()
}

#[test]
fn scalar_gain_matches_closed_form() {
    // a = -1, b = q = r = 1: P = -1 + sqrt(2) = K.
    let plant = constant_plant(DMatrix::from_element(1, 1, -1.0), DMatrix::from_element(1, 1, 1.0));
    let exp = exploration(1, 1, 20, 0.5, DMatrix::zeros(1, 1), 1);
    let rows = collect(&plant, &exp, &[0.5], &Sampling::over(0.0, 2.0, 0.01, 10).unwrap()).unwrap();
    let id = DMatrix::identity(1, 1);
    let res = policy_iteration(&rows.regressors(), &id, &id, &DMatrix::zeros(1, 1), &PiOptions::default()).unwrap();
    let truth = 2f64.sqrt() - 1.0;
    assert!((res.k[(0, 0)] - truth).abs() < 1e-8 * truth, "K = {}", res.k[(0, 0)]);
    assert!((res.p[(0, 0)] - truth).abs() < 1e-8 * truth);
}

#[test]
fn third_order_gain_matches_kleinman_to_1e_7() {
    let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -0.1, -0.5, -0.7]);
    let b = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
    let plant = constant_plant(a.clone(), b.clone());
    let exp = exploration(1, 3, 100, 0.1, DMatrix::zeros(1, 3), 7);
    let rows = collect(&plant, &exp, &[0.0, 0.0, 0.0], &Sampling::over(0.0, 5.0, 0.01, 10).unwrap()).unwrap();
    let (q, r) = (DMatrix::identity(3, 3), DMatrix::identity(1, 1));
    let res = policy_iteration(&rows.regressors(), &q, &r, &DMatrix::zeros(1, 3), &PiOptions::default()).unwrap();
    let truth = kleinman(&a, &b, &q, &r, DMatrix::zeros(1, 3));
    assert!(rel(&res.k, &truth) < 1e-7, "learned {} truth {}", res.k, truth);
    assert_eq!(res.rank, 9);
    assert!(res.history.last().unwrap() <= &res.effective_tol);
}

#[test]
fn reversed_rows_learn_the_terminal_regulator() {
    // Forward plant a = -1.2; reversed pair (1.2, -1): K_b = -1.2 - sqrt(2.44).
    let plant = constant_plant(DMatrix::from_element(1, 1, -1.2), DMatrix::from_element(1, 1, 1.0));
    let exp = exploration(1, 1, 20, 0.5, DMatrix::zeros(1, 1), 3);
    let rows = collect(&plant, &exp, &[0.9], &Sampling::over(8.0, 10.0, 0.01, 10).unwrap()).unwrap();
    let back = rows.reversed(10.0);
    assert_eq!(back.t[0], 0.0);
    assert_eq!(back.x[..1], rows.x[rows.x.len() - 1..]);
    let id = DMatrix::identity(1, 1);
    // K0 must stabilize -A + B K0 = 1.2 + K0: K0 = -3.
    let res = policy_iteration(&back.regressors(), &id, &id, &DMatrix::from_element(1, 1, -3.0), &PiOptions::default())
        .unwrap();
    let truth = -1.2 - 2.44f64.sqrt();
    assert!((res.k[(0, 0)] - truth).abs() < 1e-8 * truth.abs(), "K_b = {}", res.k[(0, 0)]);
}

#[test]
fn rotation_recurrences_match_direct_sines() {
    let plant = constant_plant(DMatrix::from_element(1, 1, -1.0), DMatrix::from_element(1, 1, 1.0));
    let k0 = DMatrix::from_element(1, 1, 0.3);
    let exp = exploration(1, 1, 50, 0.2, k0, 11);
    let rows = collect(&plant, &exp, &[0.1], &Sampling::over(0.0, 20.0, 0.01, 10).unwrap()).unwrap();
    for k in [0, 1, 777, rows.len()] {
        let direct = -0.3 * rows.x[k] + exp.signal(rows.t[k])[0];
        assert!((rows.u[k] - direct).abs() < 1e-12, "row {k}: {} vs {direct}", rows.u[k]);
    }
}

#[test]
fn zero_excitation_is_rank_deficient() {
    let plant = constant_plant(DMatrix::from_element(1, 1, -1.0), DMatrix::from_element(1, 1, 1.0));
    let exp = exploration(1, 1, 10, 0.0, DMatrix::from_element(1, 1, 0.5), 5);
    let rows = collect(&plant, &exp, &[1.0], &Sampling::over(0.0, 2.0, 0.01, 10).unwrap()).unwrap();
    let id = DMatrix::identity(1, 1);
    let err = policy_iteration(&rows.regressors(), &id, &id, &DMatrix::zeros(1, 1), &PiOptions::default()).unwrap_err();
    assert!(matches!(err, SprlError::RankDeficient { needed: 2, .. }), "{err}");
}

#[test]
fn non_stabilizing_k0_diverges() {
    // Open-loop unstable a = 1: K0 = 0 does not stabilize.
    let plant = constant_plant(DMatrix::from_element(1, 1, 1.0), DMatrix::from_element(1, 1, 1.0));
    let exp = exploration(1, 1, 20, 0.5, DMatrix::from_element(1, 1, 3.0), 9);
    let rows = collect(&plant, &exp, &[0.2], &Sampling::over(0.0, 2.0, 0.01, 10).unwrap()).unwrap();
    let id = DMatrix::identity(1, 1);
    let err = policy_iteration(&rows.regressors(), &id, &id, &DMatrix::zeros(1, 1), &PiOptions::default()).unwrap_err();
    assert!(matches!(err, SprlError::Divergence { iteration: 1, .. }), "{err}");
}

#[test]
fn bad_arguments_are_typed_errors() {
    assert!(matches!(Sampling::over(0.0, 1.0, 0.01, 0), Err(SprlError::InvalidArgument { .. })));
    assert!(matches!(Sampling::over(0.0, 1.0, -0.01, 1), Err(SprlError::InvalidArgument { .. })));
    assert!(matches!(Sampling::over(0.0, 0.001, 0.01, 1), Err(SprlError::InvalidArgument { .. })));
    let plant = constant_plant(DMatrix::from_element(1, 1, -1.0), DMatrix::from_element(1, 1, 1.0));
    let exp = exploration(1, 1, 2, 0.1, DMatrix::zeros(1, 1), 1);
    let s = Sampling::over(0.0, 1.0, 0.01, 2).unwrap();
    assert!(matches!(collect(&plant, &exp, &[f64::NAN], &s), Err(SprlError::NonFinite { .. })));
    assert!(matches!(collect(&plant, &exp, &[1.0, 2.0], &s), Err(SprlError::DimensionMismatch { .. })));
    let rows = collect(&plant, &exploration(1, 1, 20, 0.5, DMatrix::zeros(1, 1), 2), &[0.3], &s).unwrap();
    let id = DMatrix::identity(1, 1);
    let err = policy_iteration(
        &rows.regressors(),
        &id,
        &DMatrix::from_element(1, 1, -1.0),
        &DMatrix::zeros(1, 1),
        &PiOptions::default(),
    );
    assert!(matches!(err, Err(SprlError::NotPositiveDefinite { .. })));
    assert!(Plant::new(
        Coefficient::constant(DMatrix::zeros(2, 2)).unwrap(),
        Coefficient::constant(DMatrix::zeros(3, 1)).unwrap(),
        1.0
    )
    .is_err());
    assert!(Plant::new(
        Coefficient::constant(DMatrix::zeros(1, 1)).unwrap(),
        Coefficient::constant(DMatrix::zeros(1, 1)).unwrap(),
        0.0
    )
    .is_err());
}

#[test]
fn dichotomy_matches_the_scalar_closed_form() {
    // a = -1, b = q = r = 1: P_a = sqrt(2) - 1, P_b = -1 - sqrt(2) for all t, so
    // x_a = e^{-√2 t} a, x_b = e^{√2 (t - T)} b with the 2 × 2 split for (a, b).
    let horizon = 6.0;
    let plant = Plant::new(
        Coefficient::constant(DMatrix::from_element(1, 1, -1.0)).unwrap(),
        Coefficient::constant(DMatrix::from_element(1, 1, 1.0)).unwrap(),
        horizon,
    )
    .unwrap();
    let one = Coefficient::constant(DMatrix::from_element(1, 1, 1.0)).unwrap();
    let s2 = 2f64.sqrt();
    let pa = DMatrix::from_element(1, 1, s2 - 1.0);
    let pb = DMatrix::from_element(1, 1, -1.0 - s2);
    let (x0, xt) = (0.5, 0.9);
    let grid: Vec<f64> = (0..=600).map(|k| k as f64 * horizon / 600.0).collect();
    let problem = LqProblem::new(plant, one.clone(), one, vec![x0], vec![xt]).unwrap();
    let res = solve_dichotomy(&problem, &pa, &pb, &grid, 10).unwrap();
    let e = (-s2 * horizon).exp();
    let b = (xt - e * x0) / (1.0 - e * e);
    let a = x0 - e * b;
    assert!((res.a[0] - a).abs() < 1e-12 && (res.b[0] - b).abs() < 1e-12);
    for (k, &t) in res.t.iter().enumerate() {
        let x = a * (-s2 * t).exp() + b * (s2 * (t - horizon)).exp();
        // RK4 at h = 0.01 on rates √2: global error ~ (√2 h)^4 / 120 ≈ 3e-11.
        assert!((res.x[k] - x).abs() < 1e-9, "t = {t}: {} vs {x}", res.x[k]);
    }
    assert!((res.x[0] - x0).abs() < 1e-14);
    assert!((res.x[res.x.len() - 1] - xt).abs() < 1e-14);
}

#[test]
fn closed_form_matches_the_scalar_optimum_and_refuses_wrong_roots() {
    // The same scalar problem as above, at a horizon where RK4 would need 1e5 steps: the closed form
    // is the formula itself, to rounding.
    let horizon = 1e3;
    let c = |v: f64| Coefficient::constant(DMatrix::from_element(1, 1, v)).unwrap();
    let problem =
        LqProblem::new(Plant::new(c(-1.0), c(1.0), horizon).unwrap(), c(1.0), c(1.0), vec![0.5], vec![0.9]).unwrap();
    let s2 = 2f64.sqrt();
    let (pa, pb) = (DMatrix::from_element(1, 1, s2 - 1.0), DMatrix::from_element(1, 1, -1.0 - s2));
    let ts = [0.0, 1.0, 500.0, horizon - 2.0, horizon];
    let res = sprl_core::solve_constant(&problem, &pa, &pb, &ts).unwrap();
    for (k, &t) in ts.iter().enumerate() {
        let x = 0.5 * (-s2 * t).exp() + 0.9 * (s2 * (t - horizon)).exp();
        assert!((res.x[k] - x).abs() < 1e-15, "t = {t}: {} vs {x}", res.x[k]);
        let p = (s2 - 1.0) * 0.5 * (-s2 * t).exp() - (1.0 + s2) * 0.9 * (s2 * (t - horizon)).exp();
        assert!((res.u[k] + p).abs() < 1e-15);
    }
    let cost = 0.5 * ((s2 - 1.0) * 0.25 + (1.0 + s2) * 0.81);
    assert!((res.cost - cost).abs() < 1e-14 * cost);
    // Not the roots (the RK4 dichotomy would integrate from them; the closed form cannot), a time-varying
    // problem, and a time outside [0, T] are refused.
    assert!(sprl_core::solve_constant(&problem, &(&pa * 1.01), &pb, &ts).is_err());
    assert!(sprl_core::solve_constant(&problem, &pa, &pb, &[horizon * 1.5]).is_err());
    let varying = Coefficient::polynomial(vec![DMatrix::from_element(1, 1, -1.0), DMatrix::from_element(1, 1, 0.1)]);
    let plant = Plant::new(varying.unwrap(), c(1.0), horizon).unwrap();
    let problem = LqProblem::new(plant, c(1.0), c(1.0), vec![0.5], vec![0.9]).unwrap();
    assert!(sprl_core::solve_constant(&problem, &pa, &pb, &ts).is_err());
}

#[test]
fn composite_forms_are_exact_on_a_scalar_lti_plant() {
    // a = -1, b = q = r = 1: K_a = √2 - 1, K_b = -1 - √2, M_a = -√2, M_b = √2.
    // With the ARE gains the composite of an LTI plant is the optimum itself:
    // x = a e^{-√2 t} + b e^{√2 (t - T)} with the exact 2 × 2 split.
    let horizon = 8.0;
    let plant = Plant::new(
        Coefficient::constant(DMatrix::from_element(1, 1, -1.0)).unwrap(),
        Coefficient::constant(DMatrix::from_element(1, 1, 1.0)).unwrap(),
        horizon,
    )
    .unwrap();
    let one = Coefficient::constant(DMatrix::from_element(1, 1, 1.0)).unwrap();
    let (x0, xt) = (0.5, 0.9);
    let problem = LqProblem::new(plant, one.clone(), one, vec![x0], vec![xt]).unwrap();
    let s2 = 2f64.sqrt();
    let m = |v: f64| DMatrix::from_element(1, 1, v);
    let gains = CompositeGains::new(m(s2 - 1.0), m(-1.0 - s2), m(-s2), m(s2)).unwrap();
    let e = (-s2 * horizon).exp();
    let b = (xt - e * x0) / (1.0 - e * e);
    let a = x0 - e * b;
    let grid = SimGrid::uniform(horizon, 0.01, 800, 10).unwrap();
    for form in [
        Form::Additive,
        Form::Feedback,
        Form::Replanned { every: 1, stop_before: Some(0.05) },
        Form::Replanned { every: 7, stop_before: None },
    ] {
        let run = simulate_composite(&problem, &gains, form, &grid).unwrap();
        for (k, &t) in run.t.iter().enumerate() {
            let x = a * (-s2 * t).exp() + b * (s2 * (t - horizon)).exp();
            // RK4 at h = 0.01 on rates √2: ~(√2 h)^4 / 120 per unit time, 1e-10 at most.
            assert!((run.x[k] - x).abs() < 1e-9, "{form:?} t = {t}: {} vs {x}", run.x[k]);
        }
        let last = *run.x.last().unwrap();
        assert!((last - xt).abs() < 1e-9, "{form:?}: x(T) = {last}");
    }
}

#[test]
fn the_terminal_layer_is_propagated_in_its_decaying_direction() {
    // A constant 3-state plant whose terminal layer has eigenvalues 1.005, 1.41 and 4.1: walked forward from
    // t = 0, the fast mode's rounding grew like e^{3.1 T} (issue 25: a miss of 7e21 at T = 40 on a chain).
    // With the ARE gains the composite of an LTI plant is the optimum, so the run must end at xT to RK4
    // accuracy for any T, and the law evaluated at arbitrary times (the deployable controller) must give
    // the inputs the run recorded.
    let a = DMatrix::from_row_slice(3, 3, &[-0.1, 0.2, 0.0, 0.0, -1.0, 0.3, 0.0, 0.0, -4.0]);
    let b = DMatrix::<f64>::identity(3, 3);
    let q = DMatrix::<f64>::identity(3, 3);
    let r = DMatrix::<f64>::identity(3, 3);
    // The ARE gains, by Kleinman's iteration on the exact model from a stabilizing K0.
    let ka = kleinman(&a, &b, &q, &r, DMatrix::zeros(3, 3));
    let kb = kleinman(&(-&a), &(-&b), &q, &r, DMatrix::from_diagonal_element(3, 3, -10.0));
    let gains = CompositeGains::new(ka.clone(), kb.clone(), &a - &b * &ka, &a - &b * &kb).unwrap();
    let xt = [1.0, 0.8, 0.6];
    for horizon in [10.0, 40.0, 400.0] {
        let plant =
            Plant::new(Coefficient::constant(a.clone()).unwrap(), Coefficient::constant(b.clone()).unwrap(), horizon)
                .unwrap();
        let problem = LqProblem::new(
            plant,
            Coefficient::constant(q.clone()).unwrap(),
            Coefficient::constant(r.clone()).unwrap(),
            vec![0.0; 3],
            xt.to_vec(),
        )
        .unwrap();
        let grid = sprl_core::composite_grid(&problem, &gains, Form::Feedback, None, 200).unwrap();
        let run = simulate_composite(&problem, &gains, Form::Feedback, &grid).unwrap();
        let last = &run.x[run.x.len() - 3..];
        let miss = last.iter().zip(&xt).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(miss < 1e-8, "T = {horizon}: miss {miss}");
        let law = sprl_core::ControlLaw::new(&gains, Form::Feedback, horizon, &[0.0; 3], &xt, 0.01).unwrap();
        for (k, &t) in run.t.iter().enumerate().skip(1) {
            let mut u = [0.0; 3];
            law.control(t, &run.x[3 * k..3 * k + 3], &mut u);
            for (i, ui) in u.iter().enumerate() {
                let recorded = run.u[3 * k + i];
                assert!((ui - recorded).abs() < 1e-9 * (1.0 + ui.abs()), "T = {horizon} t = {t}: {ui} vs {recorded}");
            }
        }
    }
}

#[test]
fn row_moments_match_closed_forms_and_reverse_consistently() {
    // a = -1, no input: x(t) = x0 e^{-t}. Over a row [t_k, t_k + d], with τ = t - t_k,
    // ∫ x² = x_k² (1 - e^{-2d})/2, ∫ τ x² = x_k² (1 - (1 + 2d) e^{-2d})/4,
    // ∫ τ² x² = x_k² (2 - (2 + 4d + 4d²) e^{-2d})/8.
    let plant = constant_plant(DMatrix::from_element(1, 1, -1.0), DMatrix::from_element(1, 1, 1.0));
    let exp = exploration(1, 1, 0, 0.0, DMatrix::zeros(1, 1), 1);
    let d = 0.05;
    let rows = collect(&plant, &exp, &[1.0], &Sampling::over(0.0, 1.0, d, 20).unwrap()).unwrap();
    let e2 = (-2.0 * d).exp();
    for k in [0, 7, 19] {
        let xk2 = rows.x[k] * rows.x[k];
        let closed = [
            xk2 * (1.0 - e2) / 2.0,
            xk2 * (1.0 - (1.0 + 2.0 * d) * e2) / 4.0,
            xk2 * (2.0 - (2.0 + 4.0 * d + 4.0 * d * d) * e2) / 8.0,
        ];
        for (what, got, want) in
            [("ixx", rows.ixx[k], closed[0]), ("jxx", rows.jxx[k], closed[1]), ("j2xx", rows.j2xx[k], closed[2])]
        {
            // The moments are augmented RK4 states (4th order in h = 2.5e-3): their error is
            // relative to the integrand's scale ∫x², not to the small τ^j-weighted value (seen
            // below 1e-12 of it). A wrong weighting would be off by O(1) of the value itself.
            assert!((got - want).abs() <= 1e-11 * closed[0], "row {k} {what}: {got} vs {want}");
            assert!((got - want).abs() <= 1e-6 * want, "row {k} {what}: {got} vs {want}");
        }
    }
    // Reading backwards twice is the identity, and the reversed moments are measured from the other end.
    let back = rows.reversed(1.0);
    let again = back.reversed(1.0);
    // (up to the rounding of δt I - J twice: a few ε of δt^j ∫x²).
    for k in 0..rows.len() {
        assert!((again.jxx[k] - rows.jxx[k]).abs() <= 1e-14 * d * rows.ixx[k], "row {k}");
        assert!((again.j2xx[k] - rows.j2xx[k]).abs() <= 1e-14 * d * d * rows.ixx[k], "row {k}");
    }
    // Reversed, row k is measured from its far end: ∫ (d - τ) x² = x_k² (2d - 1 + e^{-2d})/4.
    let (k, kr) = (3, rows.len() - 1 - 3);
    let rev_closed = rows.x[k] * rows.x[k] * (2.0 * d - 1.0 + e2) / 4.0;
    assert!((back.jxx[kr] - rev_closed).abs() <= 1e-10 * rev_closed.abs(), "{} vs {}", back.jxx[kr], rev_closed);
}

#[test]
fn the_drift_model_learns_the_endpoint_gain_of_a_drifting_plant() {
    // a(τ) = -(1 + 0.2τ) on T = 20 (the paper's example), window [0, 2]: the frozen model's
    // gain is biased by the drift (O(w/T) ~ 1e-3), the drift model's is exact to integration error.
    let a =
        Coefficient::polynomial(vec![DMatrix::from_element(1, 1, -1.0), DMatrix::from_element(1, 1, -0.2)]).unwrap();
    let plant = Plant::new(a, Coefficient::constant(DMatrix::from_element(1, 1, 1.0)).unwrap(), 20.0).unwrap();
    let exp = exploration(1, 1, 50, 0.3, DMatrix::zeros(1, 1), 4);
    let rows = collect(&plant, &exp, &[0.5], &Sampling::over(0.0, 2.0, 0.01, 10).unwrap()).unwrap();
    let id = DMatrix::identity(1, 1);
    let truth = 2f64.sqrt() - 1.0;
    let window = Window::new(&rows);
    let frozen =
        policy_iteration(&window.regressors(0), &id, &id, &DMatrix::zeros(1, 1), &PiOptions::default()).unwrap();
    let drift =
        policy_iteration(&window.regressors(1), &id, &id, &DMatrix::zeros(1, 1), &PiOptions::default()).unwrap();
    let (e0, e1) = ((frozen.k[(0, 0)] - truth).abs() / truth, (drift.k[(0, 0)] - truth).abs() / truth);
    assert!(e0 > 1e-4, "the frozen model should show the drift bias, got {e0:e}");
    assert!(e1 < 1e-8, "drift model error {e1:e}");
    assert_eq!(drift.rank, 4);
    // The estimate covers the truth, and the gate refuses a max_error below it.
    let fit = FitOptions { pi: PiOptions::default(), order: 1, pi_hopeless: f64::INFINITY, pi_bar: f64::INFINITY };
    let learned = learn_window(&rows, &id, &id, &DMatrix::zeros(1, 1), &fit).unwrap();
    let err = (learned.pi.k[(0, 0)] - truth).abs() / truth;
    assert!(err <= learned.estimate.total && learned.estimate.total < 1e-6, "{err:e} vs {:?}", learned.estimate);
    let strict = learned.estimate.total / 10.0;
    assert!(matches!(accept(learned, strict, 1e-12), Err(SprlError::Accuracy { .. })));
}

#[test]
fn the_policy_checks_stability_and_returns_the_certainty_equivalent_gain() {
    // Issue 25: A = diag(-1, 0.1), B = [1; 1], Q = diag(1, 0): a given K0 = 0 leaves the unweighted +0.1
    // mode unstable, and policy iteration from it returned K = [0.414, 0] (81 % off, estimate 1e-8). The
    // policy refuses K0 on the data's estimated pair; derived from the data, both estimators learn the ARE
    // gain [0.339, 0.275] of this LTI plant.
    let a = DMatrix::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, 0.1]);
    let b = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
    let plant = constant_plant(a.clone(), b.clone());
    let exp = exploration(1, 2, 40, 0.5, DMatrix::zeros(1, 2), 7);
    let rows = collect(&plant, &exp, &[1.0, 1.0], &Sampling::over(0.0, 10.0, 0.01, 10).unwrap()).unwrap();
    let q = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 0.0]);
    let r = DMatrix::identity(1, 1);
    let opts = LearnOptions { max_error: f64::INFINITY, ..LearnOptions::default() };
    let refused = learn_regulator(&rows, &q, &r, Some(&DMatrix::zeros(1, 2)), &opts);
    assert!(matches!(refused, Err(SprlError::Divergence { .. })), "{refused:?}");
    let truth = sprl_core::riccati::care(&a, &b, &q, &r).unwrap().k;
    for gain in [GainChoice::Pi, GainChoice::Ce] {
        let learned = learn_regulator(&rows, &q, &r, None, &LearnOptions { gain, ..opts }).unwrap().best;
        let err = rel(&learned.pi.k, &truth);
        assert!(err <= learned.estimate.total && err < 1e-7, "{gain:?}: {err:e} vs {:?}", learned.estimate);
    }
}

/// A pair prefix holds exactly the pair's part of the full prefix (so a certainty-equivalent fit on it is
/// the full prefix's, bit for bit), carries its refined twin's pair part, and refuses policy iteration's
/// regressors rather than handing it short blocks.
#[test]
fn a_pair_prefix_is_the_prefix_pair_part_and_refuses_policy_iteration() {
    let a = DMatrix::from_row_slice(2, 2, &[-1.0, 0.5, 0.2, -2.0]);
    let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.3]);
    let plant = constant_plant(a, b);
    let exp = exploration(1, 2, 8, 1.0, DMatrix::zeros(1, 2), 5);
    let mut rows = collect(&plant, &exp, &[1.0, -0.5], &Sampling::over(0.0, 4.0, 0.02, 20).unwrap()).unwrap();
    rows.refined = Some(Box::new(rows.clone()));
    let (full, pair) = (rows.prefix(150), rows.pair_prefix(150));
    for (what, p, q) in [
        ("t", &pair.t, &full.t),
        ("x", &pair.x, &full.x),
        ("u", &pair.u, &full.u),
        ("ix", &pair.ix, &full.ix),
        ("iu", &pair.iu, &full.iu),
        ("jx", &pair.jx, &full.jx),
        ("ju", &pair.ju, &full.ju),
        ("j2x", &pair.j2x, &full.j2x),
        ("j2u", &pair.j2u, &full.j2u),
    ] {
        assert_eq!(p, q, "{what}");
    }
    assert_eq!((pair.len(), pair.origin, pair.refined_factor), (150, full.origin, full.refined_factor));
    assert!(pair.ixx.is_empty() && pair.dxx.is_empty() && pair.instruments.is_none());
    let twin = pair.refined.as_ref().expect("the twin's pair part");
    assert_eq!((twin.len(), &twin.ix), (150, &full.refined.as_ref().unwrap().ix));
    // All the rows: borrowed, nothing dropped.
    assert!(matches!(rows.pair_prefix(rows.len()), std::borrow::Cow::Borrowed(_)));
    let refused = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| pair.regressors().dxx.len()));
    assert!(refused.is_err(), "policy iteration's regressors from a pair prefix");
}

/// Where policy iteration cannot be fitted (`fits_policy_iteration`), an episode of the pair's moments
/// alone learns what the full episode does: its pair blocks are the full ones' (to the rounding of a
/// pointwise sum against a matrix product), the learned gain and estimate match, and a request for PI's
/// gain is refused with a typed error, not a panic.
#[test]
fn pair_moments_alone_learn_what_the_full_rows_do_where_pi_is_not_fitted() {
    use sprl_core::explore::{collect_moments, Moments};
    use sprl_core::learn::fits_policy_iteration;
    let (n, m) = (6usize, 2usize);
    let mut rng = Lcg(11);
    let a = DMatrix::from_fn(n, n, |i, j| (rng.next() - 0.5) / (n as f64).sqrt() - if i == j { 1.5 } else { 0.0 });
    let b = DMatrix::from_fn(n, m, |_, _| rng.next() - 0.5);
    let plant = constant_plant(a.clone(), b.clone());
    let exp = exploration(m, n, 40, 1.0, DMatrix::zeros(m, n), 3);
    let opts = LearnOptions { max_error: f64::INFINITY, ..LearnOptions::default() };
    // PI's first frozen window is 132 rows (33 unknowns, 2 rows each in each half): it needs twice that.
    assert!(!fits_policy_iteration(n, m, 263, &opts) && fits_policy_iteration(n, m, 264, &opts));
    let sampling = Sampling::over(0.0, 2.5, 0.01, 10).unwrap();
    let x0 = vec![1.0; n];
    let full = collect(&plant, &exp, &x0, &sampling).unwrap();
    let pair = collect_moments(&plant, &exp, &x0, &sampling, Moments::Pair).unwrap();
    assert!(full.has_quadratic() && !pair.has_quadratic() && pair.ixx.is_empty() && pair.dxx.is_empty());
    assert_eq!((&pair.t, &pair.x, &pair.u), (&full.t, &full.x, &full.u));
    for (what, p, f) in [("ix", &pair.ix, &full.ix), ("iu", &pair.iu, &full.iu), ("jx", &pair.jx, &full.jx)] {
        let scale = f.iter().fold(0.0f64, |s, v| s.max(v.abs()));
        let diff = p.iter().zip(f).fold(0.0f64, |s, (p, f)| s.max((p - f).abs()));
        // 40 points a row summed in another order: a few ε of the block's scale.
        assert!(p.len() == f.len() && diff <= 1e-14 * scale, "{what}: {diff:e} of {scale:e}");
    }
    let q = DMatrix::identity(n, n);
    let r = DMatrix::identity(m, m);
    let from_full = learn_regulator(&full, &q, &r, None, &opts).unwrap();
    let from_pair = learn_regulator(&pair, &q, &r, None, &opts).unwrap();
    assert!(from_full.trials.iter().all(|t| t.method == Method::CertaintyEquivalence), "PI is not fitted here");
    let (kf, kp) = (&from_full.best.pi.k, &from_pair.best.pi.k);
    assert!(rel(kp, kf) < 1e-12, "{:e}", rel(kp, kf));
    let (ef, ep) = (from_full.best.estimate.total, from_pair.best.estimate.total);
    let truth = sprl_core::riccati::care(&a, &b, &q, &r).unwrap().k;
    assert!(rel(kp, &truth) <= ep && (ep / ef - 1.0).abs() < 0.5, "{ep:e} vs {ef:e}");
    let refused = learn_regulator(&pair, &q, &r, None, &LearnOptions { gain: GainChoice::Pi, ..opts });
    assert!(matches!(refused, Err(SprlError::InvalidArgument { .. })), "{refused:?}");
}
