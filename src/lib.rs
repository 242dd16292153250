//! # hjr — Hamilton–Jacobi reachability on N-D grids
//!
//! Safe sets (viability kernels), reachable tubes and safety controllers for systems
//! `x' = f(x, u, d)`. A config names its plugins (`type = "..."`);
//! [`app::run::solve_config`] turns a config into value functions and a report. See
//! README.md for the conventions.
//!
//! The crate is layered; each folder imports only from the ones above it in this list
//! (and from `error`), which `tests/layers.rs` keeps so:
//!
//! ```text
//! model/     what a user describes: dynamics, input sets, shapes, disturbance models
//! numerics/  scalars, grids, boundaries, stencils, schemes, Hamiltonians, the RK kernel, fields
//! gp/        Gaussian-process disturbance models (a model::disturbance::DisturbanceModel)
//! solve/     problems, the type-erased system, the march, convergence, warm starts, decomposition
//! safety/    what uses a solved value: the safety controller and rollouts, verification
//! app/       files in, files out: configs, outputs, the front door, the table
//! ```

// Numerical loops read best with explicit indices over several parallel arrays.
#![allow(clippy::needless_range_loop)]

pub mod error;

pub mod model;

pub mod numerics;

pub mod gp;

pub mod solve;

pub mod safety;

pub mod app;

pub use error::{Error, ErrorKind, Result};
pub use model::dynamics::{AffineTerms, Dims, Dynamics};
pub use numerics::grid::Grid;
pub use numerics::scalar::{Precision, Values};
pub use solve::problem::{Mode, Observer, Outcome, Problem, Progress, Silent, Start, TimeSteps};
pub use solve::system::{DynamicsSpec, System};

/// Re-exported so plugins and user code register with the same typetag version.
pub use typetag;
