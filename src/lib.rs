//! # hjr — Hamilton–Jacobi reachability on N-D grids
//!
//! Safe sets (viability kernels), reachable tubes and safety controllers for systems
//! `x' = f(x, u, d)`. A config names its plugins (`type = "..."`); [`run::solve_config`]
//! turns a config into value functions and a report. See README.md for the conventions.

// Numerical loops read best with explicit indices over several parallel arrays.
#![allow(clippy::needless_range_loop)]

pub mod boundary;
pub mod config;
pub mod constraint;
pub mod control;
pub mod convergence;
pub mod decomposition;
pub mod disturbance;
pub mod dynamics;
pub mod error;
pub mod gp;
pub mod grid;
pub mod hamiltonian;
mod kernel;
pub mod output;
pub mod problem;
pub mod run;
pub mod scalar;
pub mod scheme;
pub mod sets;
mod solver;
pub mod stencil;
pub mod table;
pub mod time_integration;
pub mod verify;
pub mod warm_start;

pub use dynamics::{AffineTerms, Dims, Dynamics, DynamicsSpec, System};
pub use error::{Error, ErrorKind, Result};
pub use grid::Grid;
pub use problem::{Mode, Observer, Outcome, Precision, Problem, Progress, Silent, Start, TimeSteps, Values};

/// Re-exported so plugins and user code register with the same typetag version.
pub use typetag;
