//! What a user describes: the system's dynamics and their control-affine terms, input sets,
//! constraint and target shapes, disturbance models, subsystem declarations. Knows nothing
//! of grids or solvers.

pub mod disturbance;
pub mod dynamics;
pub mod sets;
pub mod shape;
