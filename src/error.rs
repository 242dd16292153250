//! Errors are values: every mistake a user can make (a config key, a data file, a
//! dimension) becomes an [`Error`] that names where it happened and what was expected.

use std::fmt;
use std::path::Path;

/// What went wrong, coarsely, so callers can map it to an exit status.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// A config key, a command-line value or a data file the user supplied is invalid.
    Input,
    /// Reading or writing a file failed.
    Io,
    /// The numerics broke down (NaN in the value function, an empty set where one is needed).
    Numerical,
    /// The disturbance bound leaves no safe set: a viability solve came out empty (every node
    /// unsafe), so no input keeps the state in the constraint set against that bound.
    NoSafeSet,
}

/// An error with the config key path (or file) it concerns and a human message.
#[derive(Debug, Clone, PartialEq)]
pub struct Error {
    pub kind: ErrorKind,
    /// Dotted config key path (`grid.shape`), a file path, or empty.
    pub key: String,
    pub message: String,
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// A user mistake at a config key path.
    pub fn input(key: impl Into<String>, message: impl Into<String>) -> Self {
        Error { kind: ErrorKind::Input, key: key.into(), message: message.into() }
    }

    pub fn io(path: &Path, err: impl fmt::Display) -> Self {
        Error { kind: ErrorKind::Io, key: path.display().to_string(), message: err.to_string() }
    }

    pub fn numerical(message: impl Into<String>) -> Self {
        Error { kind: ErrorKind::Numerical, key: String::new(), message: message.into() }
    }

    /// A bound under which no safe set exists ([`ErrorKind::NoSafeSet`]).
    pub fn no_safe_set(message: impl Into<String>) -> Self {
        Error { kind: ErrorKind::NoSafeSet, key: String::new(), message: message.into() }
    }

    /// Re-roots the key under `prefix` (`lo` inside `grid` becomes `grid.lo`).
    pub fn under(mut self, prefix: &str) -> Self {
        if !prefix.is_empty() {
            self.key = if self.key.is_empty() { prefix.to_string() } else { format!("{prefix}.{}", self.key) };
        }
        self
    }

    /// Process exit status: 2 for anything the user supplied, 1 for everything else.
    pub fn exit_code(&self) -> i32 {
        match self.kind {
            ErrorKind::Input | ErrorKind::Io => 2,
            ErrorKind::Numerical | ErrorKind::NoSafeSet => 1,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.kind, self.key.is_empty()) {
            (_, true) => write!(f, "{}", self.message),
            (ErrorKind::Io, false) => write!(f, "{}: {}", self.key, self.message),
            (_, false) => write!(f, "`{}`: {}", self.key, self.message),
        }
    }
}

impl std::error::Error for Error {}

/// Small validation helpers shared by config types.
pub(crate) mod check {
    use super::{Error, Result};

    pub fn len(key: &str, got: usize, want: usize, what: &str) -> Result<()> {
        if got == want {
            Ok(())
        } else {
            Err(Error::input(key, format!("expected {want} values ({what}), got {got}")))
        }
    }

    pub fn finite(key: &str, values: &[f64]) -> Result<()> {
        match values.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(i) => Err(Error::input(format!("{key}[{i}]"), format!("expected a finite number, got {}", values[i]))),
        }
    }

    pub fn not_nan(key: &str, values: &[f64]) -> Result<()> {
        match values.iter().position(|v| v.is_nan()) {
            None => Ok(()),
            Some(i) => Err(Error::input(format!("{key}[{i}]"), "expected a number, got NaN")),
        }
    }

    pub fn positive(key: &str, value: f64) -> Result<()> {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(Error::input(key, format!("expected a finite number > 0, got {value}")))
        }
    }

    /// `lo[i] <= hi[i]` (or `<` when `strict`) for every component.
    pub fn ordered(key: &str, lo: &[f64], hi: &[f64], strict: bool) -> Result<()> {
        for (i, (l, h)) in lo.iter().zip(hi).enumerate() {
            if (strict && l >= h) || (!strict && l > h) {
                let rel = if strict { "<" } else { "<=" };
                let at = if key.is_empty() { format!("lo[{i}]") } else { format!("{key}.lo[{i}]") };
                return Err(Error::input(at, format!("expected lo {rel} hi, got lo = {l}, hi = {h}")));
            }
        }
        Ok(())
    }
}
