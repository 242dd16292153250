//! The safe-learning loop around hjr's library pieces: a simulated vehicle flies a
//! reference under a performance controller, a least-restrictive safety filter on the HJ
//! value function overrides it at the safe set's edge, measured disturbances train a GP,
//! and the safe set is updated in the background while the vehicle keeps flying
//! (`hjr learn`). Reference experiment: the vertical quadrotor.

// The vehicle models a safety config names are registered there.
use hjr_plugins as _;

pub mod config;
pub mod controller;
pub mod experiment;
pub mod lqr;
pub mod quad10d;
pub mod reference;
pub mod sac;
pub mod wind;
pub mod window;

pub use config::LearnConfig;
pub use experiment::{run, Summary};
