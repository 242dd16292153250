//! Reference plugins for hjr: validation systems with known answers and the quadrotor
//! models of the seed paper.
//!
//! Linking this crate registers its types with typetag; binaries that load configs must
//! link it (`use hjr_plugins as _;`).

pub mod air3d;
pub mod double_integrator;
pub mod expr;
pub mod linear;
pub mod quadrotor;

pub use air3d::Air3D;
pub use double_integrator::DoubleIntegrator;
pub use expr::Expr;
pub use linear::Linear;
pub use quadrotor::{NearHoverQuad10D, QuadVertical2D};
