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

/// Largest state dimension a model may have (grids stop at 6; rollouts of composed systems
/// such as the 10-D quadrotor need more).
pub const MAX_STATE: usize = 12;
/// Largest control or disturbance dimension.
pub const MAX_INPUT: usize = 8;

/// The control-affine form `f(x,u,d) = f0(x) + G(x) u + H(x) d` at one state, in fixed-size
/// arrays so the per-node hot path allocates nothing.
#[derive(Debug, Clone)]
pub struct AffineTerms {
    pub dims: Dims,
    pub f0: [f64; MAX_STATE],
    /// `g[i][j] = ∂f_i/∂u_j`.
    pub g: [[f64; MAX_INPUT]; MAX_STATE],
    /// `h[i][j] = ∂f_i/∂d_j`.
    pub h: [[f64; MAX_INPUT]; MAX_STATE],
}

impl AffineTerms {
    pub fn new(dims: Dims) -> Self {
        AffineTerms { dims, f0: [0.0; MAX_STATE], g: [[0.0; MAX_INPUT]; MAX_STATE], h: [[0.0; MAX_INPUT]; MAX_STATE] }
    }
    /// Zeroes the terms in use, so models need only write their non-zero entries.
    #[inline(always)]
    pub fn clear(&mut self) {
        // Whole fixed-size rows: a few vector stores, never a call to memset.
        for i in 0..self.dims.state {
            self.f0[i] = 0.0;
            self.g[i] = [0.0; MAX_INPUT];
            self.h[i] = [0.0; MAX_INPUT];
        }
    }
    #[inline(always)]
    pub fn set_g(&mut self, row: usize, col: usize, v: f64) {
        self.g[row][col] = v;
    }
    #[inline(always)]
    pub fn set_h(&mut self, row: usize, col: usize, v: f64) {
        self.h[row][col] = v;
    }
}

/// The control-affine terms at every node of one grid row (a line along the last state
/// axis), structure-of-arrays: entry `(k, j)` of `G` for node `i` is `g[(k·m + j)·len + i]`.
/// The kernel zeroes the buffers before each [`Dynamics::affine_row`] call.
#[derive(Debug, Clone)]
pub struct RowTerms {
    pub dims: Dims,
    pub len: usize,
    pub f0: Vec<f64>,
    pub g: Vec<f64>,
    pub h: Vec<f64>,
}

impl RowTerms {
    pub fn new(dims: Dims, len: usize) -> Self {
        RowTerms {
            dims,
            len,
            f0: vec![0.0; dims.state * len],
            g: vec![0.0; dims.state * dims.control * len],
            h: vec![0.0; dims.state * dims.disturbance * len],
        }
    }
    pub fn clear(&mut self) {
        self.f0.fill(0.0);
        self.g.fill(0.0);
        self.h.fill(0.0);
    }
    /// `f0_k` along the row.
    #[inline(always)]
    pub fn f0_mut(&mut self, k: usize) -> &mut [f64] {
        &mut self.f0[k * self.len..(k + 1) * self.len]
    }
    /// `G_kj` along the row.
    #[inline(always)]
    pub fn g_mut(&mut self, k: usize, j: usize) -> &mut [f64] {
        let at = (k * self.dims.control + j) * self.len;
        &mut self.g[at..at + self.len]
    }
    /// `H_kj` along the row.
    #[inline(always)]
    pub fn h_mut(&mut self, k: usize, j: usize) -> &mut [f64] {
        let at = (k * self.dims.disturbance + j) * self.len;
        &mut self.h[at..at + self.len]
    }
    #[inline(always)]
    pub fn f0(&self, k: usize) -> &[f64] {
        &self.f0[k * self.len..(k + 1) * self.len]
    }
    #[inline(always)]
    pub fn g(&self, k: usize, j: usize) -> &[f64] {
        let at = (k * self.dims.control + j) * self.len;
        &self.g[at..at + self.len]
    }
    #[inline(always)]
    pub fn h(&self, k: usize, j: usize) -> &[f64] {
        let at = (k * self.dims.disturbance + j) * self.len;
        &self.h[at..at + self.len]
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
    /// The terms at every node of a row: `x` is the state with its last coordinate free,
    /// `last` the last coordinate at each node. The default calls [`Dynamics::affine`] per
    /// node; models override it with elementwise loops (which vectorize) for speed.
    fn affine_row(&self, x: &mut [f64], last: &[f64], rows: &mut RowTerms) -> bool {
        let dims = rows.dims;
        let n = dims.state;
        let mut t = AffineTerms::new(dims);
        for (i, &xl) in last.iter().enumerate() {
            x[n - 1] = xl;
            t.clear();
            if !self.affine(x, &mut t) {
                return false;
            }
            for k in 0..n {
                rows.f0[k * rows.len + i] = t.f0[k];
                for j in 0..dims.control {
                    rows.g[(k * dims.control + j) * rows.len + i] = t.g[k][j];
                }
                for j in 0..dims.disturbance {
                    rows.h[(k * dims.disturbance + j) * rows.len + i] = t.h[k][j];
                }
            }
        }
        true
    }
    /// Self-contained subsystems this model splits into (decomposition): each one's rates
    /// depend only on its own states, controls and disturbances. Empty: not decomposable.
    fn subsystems(&self) -> Vec<Subsystem> {
        Vec::new()
    }
    /// A dedicated (faster) model for subsystem `index`; `None` lets hjr project this model
    /// onto the subsystem generically. Either way hjr checks it against this model.
    fn subsystem_model(&self, _index: usize) -> Option<Result<System>> {
        None
    }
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
            let gu: f64 = (0..control).map(|j| t.g[i][j] * u[j]).sum();
            let hd: f64 = (0..disturbance).map(|j| t.h[i][j] * d[j]).sum();
            out[i] = t.f0[i] + gu + hd;
        }
    }
}

/// One self-contained part of a decomposable model: index sets into the full model's
/// states, controls and disturbances.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Subsystem {
    pub name: String,
    pub states: Vec<usize>,
    #[serde(default)]
    pub controls: Vec<usize>,
    #[serde(default)]
    pub disturbances: Vec<usize>,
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
        if dims.state == 0 || dims.state > MAX_STATE {
            return Err(Error::input("dynamics", format!("a model needs 1 to {MAX_STATE} states, got {}", dims.state)));
        }
        if dims.control > MAX_INPUT || dims.disturbance > MAX_INPUT {
            return Err(Error::input(
                "dynamics",
                format!("a model may have at most {MAX_INPUT} controls and disturbances"),
            ));
        }
        // Keys are relative to `[dynamics]`; the config layer re-roots them.
        let control = model.control_set().compile().map_err(|e| e.under("control"))?;
        if control.dim() != dims.control {
            return Err(Error::input(
                "control",
                format!("expected a set of dimension {} (the model's controls), got {}", dims.control, control.dim()),
            ));
        }
        let conic = model.control_set().conic();
        Ok(System { inner: Arc::new(crate::problem::Model { model: Arc::new(model), control, conic }) })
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
    /// The model's subsystems with a model for each (dedicated or projected), each checked
    /// to be self-contained and to agree with this model. Empty when not decomposable.
    pub fn subsystems(&self) -> Result<Vec<(Subsystem, System)>> {
        crate::decomposition::subsystems(self)
    }
    /// Solves a problem with this model (monomorphic inside), from `start` or from `c`. A
    /// start here is a fresh march: its clock starts at 0 (see [`System::solve_from`]).
    pub fn solve(
        &self,
        problem: &crate::problem::Problem,
        start: Option<&crate::problem::Values>,
        observer: &mut dyn crate::problem::Observer,
    ) -> Result<crate::problem::Outcome> {
        let start = start.map(|values| crate::problem::Start { values, elapsed: 0.0 });
        self.inner.solve(problem, start, observer)
    }
    /// Solves from a start that has already covered `start.elapsed` of the horizon.
    pub fn solve_from(
        &self,
        problem: &crate::problem::Problem,
        start: Option<crate::problem::Start>,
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
