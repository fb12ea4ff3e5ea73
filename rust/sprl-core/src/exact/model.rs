//! The frozen matrices of the Hamiltonian system at one time.
use crate::error::{Result, SprlError};
use crate::problem::LqProblem;
use nalgebra::DMatrix;
use std::borrow::Cow;

/// `A`, `S = B R⁻¹ B'`, `Q` and `R⁻¹ B'` at one time.
#[derive(Clone)]
pub(super) struct Frozen {
    pub a: DMatrix<f64>,
    pub s: DMatrix<f64>,
    pub q: DMatrix<f64>,
    pub ribt: DMatrix<f64>,
}

/// Evaluates [`Frozen`] along the horizon; once if every coefficient is constant.
pub(super) struct Model<'a> {
    problem: &'a LqProblem,
    constant: Option<Frozen>,
}

impl<'a> Model<'a> {
    pub fn new(problem: &'a LqProblem) -> Result<Self> {
        let mut model = Model { problem, constant: None };
        if problem.is_constant() {
            model.constant = Some(model.evaluate(0.0)?);
        }
        Ok(model)
    }

    /// Every coefficient constant (the model is evaluated once).
    pub fn is_constant(&self) -> bool {
        self.constant.is_some()
    }

    pub fn states(&self) -> usize {
        self.problem.states()
    }

    pub fn inputs(&self) -> usize {
        self.problem.inputs()
    }

    /// The model at physical time `t` (borrowed when it is constant).
    pub fn at(&self, t: f64) -> Result<Cow<'_, Frozen>> {
        match &self.constant {
            Some(f) => Ok(Cow::Borrowed(f)),
            None => self.evaluate(t).map(Cow::Owned),
        }
    }

    fn evaluate(&self, t: f64) -> Result<Frozen> {
        let tau = t / self.problem.horizon();
        let a = self.problem.plant.a.eval(tau);
        let b = self.problem.plant.b.eval(tau);
        let q = self.problem.q.eval(tau);
        let r = self.problem.r.eval(tau);
        let chol = r.cholesky().ok_or_else(|| SprlError::NotPositiveDefinite {
            what: "R(tau)".into(),
            detail: format!("Cholesky failed at tau = {tau:.6}"),
        })?;
        let ribt = chol.solve(&b.transpose());
        let s = &b * &ribt;
        Ok(Frozen { a, s, q, ribt })
    }
}
