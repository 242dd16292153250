//! The numerical machinery: scalars and value storage, grids, ghost values at the faces,
//! upwind stencils, schemes and time integration, Hamiltonians (pointwise and per row), the
//! fused Runge–Kutta stage kernel, per-node fields over a grid, and a seeded generator.

pub mod boundary;
pub mod field;
pub mod grid;
pub mod hamiltonian;
pub mod hamiltonian_row;
pub(crate) mod kernel;
pub mod rng;
pub mod sampling;
pub mod scalar;
pub mod scheme;
pub mod stencil;
pub(crate) mod sweep;
pub mod tiles;
pub mod time_integration;

pub use kernel::{kernel_in_use, set_kernel, KernelBuild};
