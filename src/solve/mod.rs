//! What drives the numerics: a resolved problem, the type-erased system, the march and
//! where convergence is decided, warm starts, and decomposition into subsystems.

pub mod convergence;
pub mod decomposition;
pub(crate) mod march;
pub mod problem;
pub mod system;
pub mod warm_start;
