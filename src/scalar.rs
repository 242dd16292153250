//! The floating-point types value functions are stored in (f64 by default, f32 on request).

use num_traits::Float;

/// A storage scalar for value functions and stencils.
pub trait Real: Float + Send + Sync + Copy + std::fmt::Debug + std::iter::Sum + 'static {
    const NAME: &'static str;
    /// Smallest ε that keeps WENO weights finite in this precision.
    const TINY: Self;
    fn from_f64(v: f64) -> Self;
    fn to_f64_lossy(self) -> f64;
}

impl Real for f64 {
    const NAME: &'static str = "f64";
    const TINY: f64 = 1e-99;
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn to_f64_lossy(self) -> f64 {
        self
    }
}

impl Real for f32 {
    const NAME: &'static str = "f32";
    const TINY: f32 = 1e-30;
    #[inline(always)]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    #[inline(always)]
    fn to_f64_lossy(self) -> f64 {
        self as f64
    }
}
