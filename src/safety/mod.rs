//! What uses a solved value function: the safety controller and its rollouts, and the
//! simulation check of a safe set (`verify`).

pub mod control;
pub mod verify;
