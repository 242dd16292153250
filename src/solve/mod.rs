//! What drives the numerics: a resolved problem, the type-erased system, the march, the
//! active set it computes, where convergence is decided, warm starts, and decomposition into subsystems.

pub(crate) mod active;
pub mod convergence;
pub mod decomposition;
pub(crate) mod march;
pub mod problem;
pub mod system;
pub mod warm_start;
