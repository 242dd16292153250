//! Files in, files out: configs and their validation, outputs on disk, the solve front
//! door, the computation table, and verification of an output directory.

pub mod config;
pub mod output;
pub mod resolve;
pub mod run;
pub mod slice;
pub mod table;
pub mod verify_dir;
