//! System models.
//!
//! [`Dynamics`] is the statically dispatched model the kernels call per grid node.
//! [`DynamicsSpec`] is what a config names (`[dynamics] type = "..."`): a typetag-registered
//! value that builds a [`System`], which erases the model type *once per solve* so the hot
//! path stays monomorphic.

use crate::error::{Error, Result};
use crate::sets::{ConicForm, InputSet, SetShape};
use std::fmt::Debug;
use std::sync::Arc;

/// Dimensions of a model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    pub state: usize,
    pub control: usize,
    pub disturbance: usize,
}

/// Scratch for the control-affine form `f(x,u,d) = f0(x) + G(x) u + H(x) d`.
/// `g` is `state × control`, `h` is `state × disturbance`, both row-major.
#[derive(Debug, Clone)]
pub struct AffineTerms {
    pub dims: Dims,
    pub f0: Vec<f64>,
    pub g: Vec<f64>,
    pub h: Vec<f64>,
}

impl AffineTerms {
    pub fn new(dims: Dims) -> Self {
        AffineTerms {
            dims,
            f0: vec![0.0; dims.state],
            g: vec![0.0; dims.state * dims.control],
            h: vec![0.0; dims.state * dims.disturbance],
        }
    }
    /// Zeroes every term, so models need only write their non-zero entries.
    #[inline]
    pub fn clear(&mut self) {
        self.f0.iter_mut().for_each(|v| *v = 0.0);
        self.g.iter_mut().for_each(|v| *v = 0.0);
        self.h.iter_mut().for_each(|v| *v = 0.0);
    }
    #[inline]
    pub fn set_g(&mut self, row: usize, col: usize, v: f64) {
        self.g[row * self.dims.control + col] = v;
    }
    #[inline]
    pub fn set_h(&mut self, row: usize, col: usize, v: f64) {
        self.h[row * self.dims.disturbance + col] = v;
    }
}

/// A continuous-time model `x' = f(x, u, d)`.
///
/// The grid solver uses the control-affine view ([`Dynamics::affine`]): implement it for
/// every model that has one (the closed-form Hamiltonian depends on it). `rate` defaults
/// to evaluating that form; a model without one overrides `rate` and can still be rolled
/// out, but not solved on a grid.
pub trait Dynamics: Send + Sync + 'static {
    fn dims(&self) -> Dims;
    /// The control set `U` (the disturbance set comes from the disturbance model).
    fn control_set(&self) -> &dyn InputSet;
    /// Writes `f0(x)`, `G(x)`, `H(x)` into `terms` (already cleared) and returns `true`;
    /// returns `false` for a model that is not control-affine.
    fn affine(&self, x: &[f64], terms: &mut AffineTerms) -> bool;
    /// Names of the state coordinates, for reports and plots.
    fn state_names(&self) -> Vec<String> {
        (0..self.dims().state).map(|k| format!("x{k}")).collect()
    }
    /// `f(x, u, d)`; the default evaluates the control-affine form.
    fn rate(&self, x: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) {
        let mut t = AffineTerms::new(self.dims());
        let affine = self.affine(x, &mut t);
        debug_assert!(affine, "a model without the control-affine form must override `rate`");
        let Dims { state, control, disturbance } = t.dims;
        for i in 0..state {
            let gu: f64 = (0..control).map(|j| t.g[i * control + j] * u[j]).sum();
            let hd: f64 = (0..disturbance).map(|j| t.h[i * disturbance + j] * d[j]).sum();
            out[i] = t.f0[i] + gu + hd;
        }
    }
}

/// What a config's `[dynamics]` table deserializes into.
///
/// Implement it for a model with one line: `fn build(&self) -> Result<System> {
/// System::new(self.clone()) }`, under `#[typetag::serde]`.
#[typetag::serde(tag = "type")]
pub trait DynamicsSpec: Debug + Send + Sync {
    fn build(&self) -> Result<System>;
}

/// A model with its type erased once; every operation below runs monomorphic code.
#[derive(Clone)]
pub struct System {
    pub(crate) inner: Arc<dyn crate::problem::ErasedModel>,
}

impl System {
    /// Wraps a model, checking its control set.
    pub fn new<D: Dynamics>(model: D) -> Result<System> {
        let dims = model.dims();
        if dims.state == 0 {
            return Err(Error::input("dynamics", "a model needs at least one state"));
        }
        let control = model.control_set().compile().map_err(|e| e.under("dynamics.control"))?;
        if control.dim() != dims.control {
            return Err(Error::input(
                "dynamics.control",
                format!("expected a set of dimension {} (the model's controls), got {}", dims.control, control.dim()),
            ));
        }
        let conic = model.control_set().conic();
        Ok(System { inner: Arc::new(crate::problem::Model { model, control, conic }) })
    }

    pub fn dims(&self) -> Dims {
        self.inner.dims()
    }
    pub fn state_names(&self) -> Vec<String> {
        self.inner.state_names()
    }
    pub fn control(&self) -> &SetShape {
        self.inner.control()
    }
    /// The control set as a conic program (for Clarabel point queries).
    pub fn control_conic(&self) -> &ConicForm {
        self.inner.control_conic()
    }
    /// Writes the control-affine terms at `x`; `false` if the model has none.
    pub fn affine(&self, x: &[f64], terms: &mut AffineTerms) -> bool {
        self.inner.affine(x, terms)
    }
    /// `f(x, u, d)`.
    pub fn rate(&self, x: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) {
        self.inner.rate(x, u, d, out)
    }
    /// Solves a problem with this model (monomorphic inside), from `start` or from `c`.
    pub fn solve(
        &self,
        problem: &crate::problem::Problem,
        start: Option<&crate::problem::Values>,
        observer: &mut dyn crate::problem::Observer,
    ) -> Result<crate::problem::Outcome> {
        self.inner.solve(problem, start, observer)
    }
}

impl Debug for System {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "System({:?})", self.dims())
    }
}
