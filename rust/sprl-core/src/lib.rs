//! sprl-core: the numerical core of sprl, pure Rust with no Python.
//!
//! * [`coeff`]: coefficient functions of normalized time τ = t/T;
//! * [`plant`]: the LTV plant and its allocation-free RK4 step;
//! * [`problem`]: the validated fixed-endpoint LQ problem (plant, weights, endpoints);
//! * [`explore`]: exploration episodes recording δxx, Ixx, Ixu, ∫x, ∫u as
//!   augmented RK4 states, their time reversal, and the regressor view;
//! * [`learn`]: off-policy policy iteration with faer least squares, the
//!   rank test, the least-squares frozen pair;
//! * [`exact`]: the exact fixed-endpoint optimum by the Riccati dichotomy;
//! * [`layers`]: the boundary layers' split of the endpoint conditions and reach;
//! * [`second_order`]: the layers' first corrections, for the O(ε²) composite;
//! * [`sim`]: closed-loop runs of the composite controllers;
//! * [`linalg`]: small dense kernels and the vech layout;
//! * [`memory`]: what the machine has left, checked before large buffers;
//! * [`simd`]: clearing the vector-register state faer's kernels leave behind.
pub mod coeff;
pub mod error;
pub mod exact;
pub mod explore;
pub mod interrupt;
pub mod layers;
pub mod learn;
pub mod linalg;
pub mod memory;
pub mod plant;
pub mod problem;
pub mod riccati;
pub mod second_order;
pub mod sim;
pub mod simd;

pub use coeff::Coefficient;
pub use error::{Regressor, Result, SprlError};
pub use exact::{
    endpoint_roots, exact_grid, layer_decay, solve_constant, solve_dichotomy, solve_layered, EndpointRoots,
    ExactTrajectory,
};
pub use explore::{
    collect, collect_function, collect_function_refined, collect_samples, noise_level, rows_from_samples, DriftBlocks,
    Dynamics, Estimator, Exploration, Integrals, Regressors, RowIntegrals, Rows, Sampling,
};
pub use layers::{layer_split, solve_split, switching_time, CompositeGains, LAYER_CUTOFF};
pub use learn::{
    accept, excitation_rank, frozen_pair, learn_regulator, learn_window, policy_iteration, require_excitation, Drift,
    ErrorEstimate, FitOptions, GainChoice, GainSource, LearnOptions, Learned, Learning, Limit, Method, PiOptions,
    PiResult, Trial, Window, WindowChoice, DEFAULT_RANK_RTOL, RANK_NOISE_FACTOR,
};
pub use linalg::{unknowns, vech_index, vech_len};
pub use nalgebra;
pub use plant::Plant;
pub use problem::LqProblem;
pub use second_order::{EndCoefficients, LayerSystem};
pub use sim::{closed_loop_grid, composite_grid, simulate_composite, ControlLaw, Form, Segment, SimGrid, Trajectory};
