//! The floating-point types value functions are stored in (f64 by default, f32 on request).

use num_traits::Float;
use serde::{Deserialize, Serialize};

/// A storage scalar for value functions and stencils.
pub trait Real: Float + Send + Sync + Copy + std::fmt::Debug + std::iter::Sum + 'static {
    /// The ε floor of WENO weights `d/(β + ε)²`: `ε²` must stay a normal number, or a
    /// linear region (β = 0) gives ∞/∞ = NaN.
    const TINY: Self;
    /// Whether products of four squared WENO smoothness terms stay normal numbers
    /// (true for f64), which allows the single-division weight formula.
    const WIDE_EXPONENT: bool;
    fn from_f64(v: f64) -> Self;
    fn to_f64_lossy(self) -> f64;
    /// Tags a value function of this precision (a move, no copy).
    fn into_values(v: Vec<Self>) -> Values;
}

impl Real for f64 {
    const TINY: f64 = 1e-70;
    const WIDE_EXPONENT: bool = true;
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn to_f64_lossy(self) -> f64 {
        self
    }
    fn into_values(v: Vec<Self>) -> Values {
        Values::F64(v)
    }
}

impl Real for f32 {
    const TINY: f32 = 1e-18;
    const WIDE_EXPONENT: bool = false;
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    #[inline(always)]
    fn to_f64_lossy(self) -> f64 {
        self as f64
    }
    fn into_values(v: Vec<Self>) -> Values {
        Values::F32(v)
    }
}

/// Storage precision of the value function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    #[default]
    F64,
    F32,
}

/// A value function in the problem's precision.
#[derive(Debug, Clone, PartialEq)]
pub enum Values {
    F64(Vec<f64>),
    F32(Vec<f32>),
}

impl Values {
    pub fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::F32(v) => v.len(),
        }
    }
    /// Frames of one precision, one after another (a leading axis); mixed precisions (which
    /// one march never produces) are widened to f64.
    pub fn stacked(frames: &[Values]) -> Values {
        if let Some(all) = frames
            .iter()
            .map(|f| match f {
                Values::F32(v) => Some(v.as_slice()),
                _ => None,
            })
            .collect::<Option<Vec<_>>>()
        {
            return Values::F32(all.concat());
        }
        Values::F64(frames.iter().flat_map(|f| f.to_f64()).collect())
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The values widened to f64.
    pub fn to_f64(&self) -> Vec<f64> {
        match self {
            Values::F64(v) => v.clone(),
            Values::F32(v) => v.iter().map(|&x| x as f64).collect(),
        }
    }
    pub fn precision(&self) -> Precision {
        match self {
            Values::F64(_) => Precision::F64,
            Values::F32(_) => Precision::F32,
        }
    }
}
