//! The numerical machinery: scalars and value storage, grids, ghost values at the faces,
//! upwind stencils, schemes and time integration, Hamiltonians (pointwise and per row), the
//! fused Runge–Kutta stage kernel, and per-node fields over a grid.

pub mod boundary;
pub mod field;
pub mod grid;
pub mod hamiltonian;
pub mod hamiltonian_row;
pub(crate) mod kernel;
pub mod scalar;
pub mod scheme;
pub mod stencil;
pub mod time_integration;
