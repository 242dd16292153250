//! The type-erased model the solver runs ([`System`]) and what a config names to build one
//! ([`DynamicsSpec`]).
//!
//! [`DynamicsSpec`] is a typetag-registered value (`[dynamics] type = "..."`) that builds a
//! [`System`], which erases the model type *once per solve*, so the per-node code stays
//! monomorphic in the model and the precision.

use crate::error::{Error, Result};
use crate::model::dynamics::{AffineTerms, Dims, Dynamics, Subsystem, MAX_INPUT, MAX_STATE};
use crate::model::sets::{ConicForm, SetShape};
use crate::numerics::scalar::{Precision, Values};
use crate::solve::problem::{Observer, Outcome, Problem, Start};
use std::fmt::Debug;
use std::sync::Arc;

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
    inner: Arc<dyn ErasedModel>,
    /// Dedicated (faster) models of the declared subsystems, by index; `None` entries are
    /// projected from this model generically. Either way they are checked against it.
    dedicated: Arc<Vec<Option<System>>>,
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
        Ok(System {
            inner: Arc::new(Model { model: Arc::new(model), control, conic }),
            dedicated: Arc::new(Vec::new()),
        })
    }

    /// This system with dedicated models for its declared subsystems (by index, `None` for
    /// one hjr should project generically), as a model whose subsystems have a faster form
    /// of their own offers them (the quadrotors' lateral and vertical models).
    pub fn with_subsystem_models(mut self, models: Vec<Option<System>>) -> System {
        self.dedicated = Arc::new(models);
        self
    }

    /// The subsystems the model declares.
    pub(crate) fn declared_subsystems(&self) -> Vec<Subsystem> {
        self.inner.declared_subsystems()
    }

    /// The dedicated model of subsystem `index`, if one was given.
    pub(crate) fn dedicated_subsystem(&self, index: usize) -> Option<&System> {
        self.dedicated.get(index).and_then(Option::as_ref)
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
    /// Whether the model reads the time.
    pub fn time_varying(&self) -> bool {
        self.inner.time_varying()
    }
    /// Writes the control-affine terms at `x`; `false` if the model has none.
    pub fn affine(&self, x: &[f64], terms: &mut AffineTerms) -> bool {
        self.inner.affine(x, terms)
    }
    /// `f(x, u, d)`.
    pub fn rate(&self, x: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) {
        self.inner.rate(x, u, d, out)
    }
    /// The control-affine terms at time `t` (a time-invariant model ignores `t`).
    pub fn affine_at(&self, t: f64, x: &[f64], terms: &mut AffineTerms) -> bool {
        self.inner.affine_at(t, x, terms)
    }
    /// `f(t, x, u, d)`: [`System::rate`] for a time-invariant model, the terms at `t`
    /// otherwise (a model that reads the time has the control-affine form); `false` when a
    /// time-varying model gives no terms.
    pub fn rate_at(&self, t: f64, x: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) -> bool {
        if !self.time_varying() {
            self.rate(x, u, d, out);
            return true;
        }
        let mut terms = AffineTerms::new(self.dims());
        if !self.affine_at(t, x, &mut terms) {
            return false;
        }
        let Dims { state, control, disturbance } = terms.dims;
        for (i, o) in out.iter_mut().enumerate().take(state) {
            let gu: f64 = (0..control).map(|j| terms.g[i][j] * u[j]).sum();
            let hd: f64 = (0..disturbance).map(|j| terms.h[i][j] * d[j]).sum();
            *o = terms.f0[i] + gu + hd;
        }
        true
    }
    /// The model's subsystems with a model for each (dedicated or projected), each checked
    /// to be self-contained and to agree with this model. Empty when not decomposable.
    pub fn subsystems(&self) -> Result<Vec<(Subsystem, System)>> {
        crate::solve::decomposition::subsystems(self)
    }
    /// Solves a problem with this model (monomorphic inside), from `start` or from `c`. A
    /// start here is a fresh march: its clock starts at 0 (see [`System::solve_from`]).
    pub fn solve(&self, problem: &Problem, start: Option<&Values>, observer: &mut dyn Observer) -> Result<Outcome> {
        let start = start.map(|values| Start { values, elapsed: 0.0, changed: None });
        self.inner.solve(problem, start, observer)
    }
    /// Solves from a start that has already covered `start.elapsed` of the horizon.
    pub fn solve_from(&self, problem: &Problem, start: Option<Start>, observer: &mut dyn Observer) -> Result<Outcome> {
        self.inner.solve(problem, start, observer)
    }
}

impl Debug for System {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "System({:?})", self.dims())
    }
}

/// The operations a [`System`] offers, with the model type erased.
trait ErasedModel: Send + Sync {
    fn dims(&self) -> Dims;
    fn state_names(&self) -> Vec<String>;
    fn control(&self) -> &SetShape;
    fn control_conic(&self) -> &ConicForm;
    fn affine(&self, x: &[f64], terms: &mut AffineTerms) -> bool;
    fn affine_at(&self, t: f64, x: &[f64], terms: &mut AffineTerms) -> bool;
    fn time_varying(&self) -> bool;
    fn rate(&self, x: &[f64], u: &[f64], d: &[f64], out: &mut [f64]);
    fn solve(&self, problem: &Problem, start: Option<Start>, observer: &mut dyn Observer) -> Result<Outcome>;
    fn declared_subsystems(&self) -> Vec<Subsystem>;
}

struct Model<D> {
    model: Arc<D>,
    control: SetShape,
    conic: ConicForm,
}

impl<D: Dynamics> ErasedModel for Model<D> {
    fn dims(&self) -> Dims {
        self.model.dims()
    }
    fn state_names(&self) -> Vec<String> {
        self.model.state_names()
    }
    fn control(&self) -> &SetShape {
        &self.control
    }
    fn control_conic(&self) -> &ConicForm {
        &self.conic
    }
    fn affine(&self, x: &[f64], terms: &mut AffineTerms) -> bool {
        terms.clear();
        self.model.affine(x, terms)
    }
    fn affine_at(&self, t: f64, x: &[f64], terms: &mut AffineTerms) -> bool {
        terms.clear();
        self.model.affine_at(t, x, terms)
    }
    fn rate(&self, x: &[f64], u: &[f64], d: &[f64], out: &mut [f64]) {
        self.model.rate(x, u, d, out)
    }
    fn time_varying(&self) -> bool {
        self.model.time_varying()
    }
    fn solve(&self, problem: &Problem, start: Option<Start>, observer: &mut dyn Observer) -> Result<Outcome> {
        match problem.precision {
            Precision::F64 => super::march::solve::<D, f64>(&*self.model, &self.control, problem, start, observer),
            Precision::F32 => super::march::solve::<D, f32>(&*self.model, &self.control, problem, start, observer),
        }
    }
    fn declared_subsystems(&self) -> Vec<Subsystem> {
        self.model.subsystems()
    }
}
