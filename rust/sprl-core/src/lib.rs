//! sprl-core: the numerical core of sprl, pure Rust with no Python.
//!
//! * [`coeff`]: coefficient functions of normalized time τ = t/T;
//! * [`plant`]: the LTV plant and its allocation-free RK4 step;
//! * [`collect`]: exploration episodes recording δxx, Ixx, Ixu, ∫x, ∫u as
//!   augmented RK4 states, and their time reversal;
//! * [`learn`]: off-policy policy iteration with faer least squares;
//! * [`exact`]: the exact fixed-endpoint optimum by the Riccati dichotomy;
//! * [`sim`]: closed-loop simulation of composite controllers;
//! * [`simd`]: clearing the vector-register state faer's kernels leave behind.
pub mod coeff;
pub mod collect;
pub mod error;
pub mod exact;
pub mod learn;
pub mod plant;
pub mod sim;
pub mod simd;

pub use coeff::Coefficient;
pub use collect::{collect, vech_index, vech_len, Exploration, Rows, Sampling};
pub use error::{Result, SprlError};
pub use exact::{solve_dichotomy, ExactTrajectory};
pub use learn::{excitation_rank, frozen_pair, policy_iteration, PiOptions, PiResult, DEFAULT_RANK_RTOL};
pub use plant::Plant;
pub use nalgebra;
pub use sim::{simulate_feedback, Layer, Trajectory};
