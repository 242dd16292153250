//! What uses a solved value function: the safety controller and its rollouts, and the
//! simulation check of a safe set (`verify`).

pub mod best_effort;
pub mod contraction;
pub mod control;
pub mod filter;
pub mod measure;
pub mod online;
pub mod verify;
