//! Helpers shared by the command-line tests: run the binary, find an example, a fresh folder.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `hjr` with `args` from the current directory.
pub fn hjr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hjr")).args(args).output().expect("hjr runs")
}

/// The path of a shipped example config.
pub fn example(name: &str) -> String {
    format!("{}/../../examples/configs/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// An empty scratch folder path under the target directory (removed if it was there).
pub fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}
