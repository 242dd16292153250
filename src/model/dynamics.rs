//! System models: [`Dynamics`], the statically dispatched model the kernels call per grid
//! node, its control-affine terms, and the subsystems it declares. (What a config names and
//! how a model is erased for the solver is `solve::system`.)

use crate::model::sets::InputSet;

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
    /// Zeroes the terms of the current `len` (which may be shorter than the row the buffers
    /// were made for: the kernel computes ranges of a row).
    pub fn clear(&mut self) {
        let Dims { state, control, disturbance } = self.dims;
        self.f0[..state * self.len].fill(0.0);
        self.g[..state * control * self.len].fill(0.0);
        self.h[..state * disturbance * self.len].fill(0.0);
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

/// Values that depend on the last coordinate alone, computed once per solve along the grid's
/// last axis ([`Dynamics::last_axis_table`]), at the nodes of one row range.
#[derive(Debug, Clone, Copy)]
pub struct LastAxisTable<'a> {
    columns: &'a [Vec<f64>],
    start: usize,
    len: usize,
}

impl<'a> LastAxisTable<'a> {
    /// `columns` along the whole axis; this view covers nodes `start..start + len`.
    pub fn new(columns: &'a [Vec<f64>], start: usize, len: usize) -> Self {
        LastAxisTable { columns, start, len }
    }
    /// Column `j` at this range's nodes.
    #[inline(always)]
    pub fn column(&self, j: usize) -> &'a [f64] {
        &self.columns[j][self.start..self.start + self.len]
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
    /// Values that depend on the last coordinate alone (an angle's sine and cosine, say), one
    /// column per quantity along `last` (the grid's whole last axis). The solver computes them
    /// once per solve and hands them to [`Dynamics::affine_row_tabled`]. Default: none.
    fn last_axis_table(&self, _last: &[f64]) -> Vec<Vec<f64>> {
        Vec::new()
    }
    /// [`Dynamics::affine_row`] with the row's part of [`Dynamics::last_axis_table`]: what
    /// the grid solver calls. The default ignores the table.
    fn affine_row_tabled(&self, x: &mut [f64], last: &[f64], _table: LastAxisTable, rows: &mut RowTerms) -> bool {
        self.affine_row(x, last, rows)
    }
    /// Whether the model reads the time (it overrides [`Dynamics::affine_at`] and
    /// [`Dynamics::affine_row_at`]). Default: time-invariant.
    fn time_varying(&self) -> bool {
        false
    }
    /// The terms at time `t` (seconds from the instant the computed set refers to, see the
    /// README's time conventions). The default ignores `t`: a time-invariant model. A
    /// time-varying model overrides this and [`Dynamics::affine_row_at`], returns `true` from
    /// [`Dynamics::time_varying`], and gives its terms at `t = 0` from [`Dynamics::affine`].
    fn affine_at(&self, t: f64, x: &[f64], terms: &mut AffineTerms) -> bool {
        let _ = t;
        self.affine(x, terms)
    }
    /// The times where the model's dependence on time has kinks (the knots of a schedule):
    /// the solver bounds its CFL step there too, not only at the stages' times. Default none.
    fn time_knots(&self) -> Vec<f64> {
        Vec::new()
    }
    /// [`Dynamics::affine_row_tabled`] at time `t`: what the grid solver calls. The default
    /// ignores `t`.
    fn affine_row_at(&self, t: f64, x: &mut [f64], last: &[f64], table: LastAxisTable, rows: &mut RowTerms) -> bool {
        let _ = t;
        self.affine_row_tabled(x, last, table, rows)
    }
    /// Self-contained subsystems this model splits into (decomposition): each one's rates
    /// depend only on its own states, controls and disturbances. Empty: not decomposable.
    fn subsystems(&self) -> Vec<Subsystem> {
        Vec::new()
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
