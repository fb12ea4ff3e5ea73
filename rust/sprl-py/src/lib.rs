//! Thin pyo3 bindings of sprl-core, imported as `sprl._core`: convert numpy
//! arrays, call the core with the GIL released, map each core error variant
//! to one `sprl.errors` class. No numerics live here; one file per concept.
//!
//! The model crosses once, as a frozen `LqProblem` that Python keeps on its
//! `Problem`; results come back as frozen classes with named fields.
use pyo3::prelude::*;

mod coefficient;
mod controller;
mod convert;
mod errors;
mod explore;
mod learn;
mod options;
mod problem;
mod riccati;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::init(m.py())?;
    m.add_class::<coefficient::PyCoefficient>()?;
    m.add_class::<problem::PyLqProblem>()?;
    m.add_class::<problem::PyExactTrajectory>()?;
    m.add_class::<problem::PyTrajectory>()?;
    m.add_class::<controller::PyCompositeGains>()?;
    m.add_class::<controller::PyController>()?;
    m.add_function(wrap_pyfunction!(controller::solve_split, m)?)?;
    m.add_function(wrap_pyfunction!(controller::layer_correction, m)?)?;
    m.add_class::<explore::PyPlant>()?;
    m.add_class::<explore::PyRows>()?;
    m.add_function(wrap_pyfunction!(explore::rows_from_samples, m)?)?;
    m.add_function(wrap_pyfunction!(explore::collect_function, m)?)?;
    m.add_class::<learn::PyPiResult>()?;
    m.add_class::<learn::PyErrorEstimate>()?;
    m.add_class::<learn::PyLearned>()?;
    m.add_class::<options::PyLearnOptions>()?;
    m.add_function(wrap_pyfunction!(learn::learn_regulator, m)?)?;
    m.add_function(wrap_pyfunction!(learn::window_pair, m)?)?;
    m.add_function(wrap_pyfunction!(learn::policy_iteration, m)?)?;
    m.add_function(wrap_pyfunction!(learn::require_excitation, m)?)?;
    m.add_function(wrap_pyfunction!(learn::frozen_pair, m)?)?;
    m.add_function(wrap_pyfunction!(learn::check_sampling, m)?)?;
    m.add_function(wrap_pyfunction!(learn::unknowns, m)?)?;
    m.add_function(wrap_pyfunction!(riccati::polish_care, m)?)?;
    m.add("LAYER_CUTOFF", sprl_core::LAYER_CUTOFF)?;
    m.add("ARE_RESIDUAL", sprl_core::riccati::ARE_RESIDUAL)?;
    m.add("MAX_SPLIT_GAIN", sprl_core::sim::MAX_SPLIT_GAIN)?;
    m.add("RHO_STEP", sprl_core::plant::RHO_STEP)?;
    m.add("FORMS", sprl_core::Form::NAMES)?;
    m.add("SECOND_ORDER_FORMS", sprl_core::Form::SECOND_ORDER)?;
    m.add("MAX_STEPS", sprl_core::plant::MAX_STEPS)?;
    m.add("MAX_EXACT_STEPS", sprl_core::exact::MAX_EXACT_STEPS)?;
    m.add("RHO_TAUS", sprl_core::exact::RHO_TAUS)?;
    m.add("MAX_SINES", sprl_core::explore::MAX_SINES)?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    // Long core loops poll for Ctrl-C (with the GIL released they cannot see it otherwise).
    sprl_core::interrupt::set_check(errors::signals_pending);
    Ok(())
}
