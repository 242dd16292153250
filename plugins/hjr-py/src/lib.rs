//! `hjr._hjr`: the Rust half of the Python package. It solves configs into an output folder
//! (the same code and files as `hjr solve`), loads such a folder, filters inputs with the safety
//! filter of its value functions, and checks it by simulation. `python/hjr/__init__.py` wraps
//! it in the Pythonic API; every user mistake raises `hjr.HjrError` (a `ValueError`) with the
//! core's one-line message and its key, never a panic.

use hjr::app::output::Report;
use hjr::numerics::grid::Grid;
use hjr::safety::control::SafetyController;
use hjr::safety::filter::SafetyFilter as Rule;
use hjr::Values;
use hjr_plugins as _;
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;

create_exception!(
    _hjr,
    HjrError,
    PyValueError,
    "A config, data file or argument hjr cannot use (`key`: what was expected)."
);

/// The core's error as `HjrError`, with its `key`, `message` and `kind`.
fn raise(e: hjr::Error) -> PyErr {
    Python::with_gil(|py| {
        let err = HjrError::new_err(e.to_string());
        let value = err.value(py);
        let _ = value.setattr("key", e.key.clone());
        let _ = value.setattr("message", e.message.clone());
        let _ = value.setattr("kind", format!("{:?}", e.kind).to_lowercase());
        err
    })
}

fn input(key: &str, message: impl Into<String>) -> PyErr {
    raise(hjr::Error::input(key, message.into()))
}

/// Solves a config into `out` (written as `hjr solve` writes it). `text` is the config's TOML
/// (`source` names it in errors); `overrides` are `KEY=VALUE` strings as for `--set`.
#[pyfunction]
#[pyo3(signature = (text, source, overrides, out))]
fn solve_to(py: Python<'_>, text: String, source: String, overrides: Vec<String>, out: PathBuf) -> PyResult<String> {
    let report = py
        .allow_threads(|| hjr::app::run::solve_toml(&text, &source, &overrides, &out, None, &mut hjr::Silent))
        .map_err(raise)?;
    serde_json::to_string(&report).map_err(|e| input("report", e.to_string()))
}

/// A grid and the values on it, in the dtype the solve wrote.
enum Stored {
    F64(Py<PyArrayDyn<f64>>),
    F32(Py<PyArrayDyn<f32>>),
}

/// One solved problem of an output folder.
#[pyclass(module = "hjr._hjr", frozen)]
struct Problem {
    #[pyo3(get)]
    name: String,
    #[pyo3(get)]
    mode: String,
    /// Its entry of `report.json`, as JSON.
    #[pyo3(get)]
    report_json: String,
    /// The full-state indices it reads (all of them for a whole problem).
    #[pyo3(get)]
    states: Vec<usize>,
    grid: Grid,
    values: Stored,
    axes: Vec<Py<PyAny>>,
}

/// `x` as rows of `d` coordinates: a `(d,)` point or an `(n, d)` batch.
fn rows<'a>(x: &'a PyReadonlyArrayDyn<'_, f64>, d: usize, key: &str) -> PyResult<(&'a [f64], bool)> {
    let shape = x.shape();
    let single = shape.len() == 1;
    if !(shape.len() == 1 || shape.len() == 2) || shape[shape.len() - 1] != d {
        return Err(input(
            key,
            format!("expected a point of {d} coordinates or an (n, {d}) batch, got shape {shape:?}"),
        ));
    }
    let slice = x.as_slice().map_err(|_| input(key, "expected a C-contiguous array"))?;
    if let Some(i) = slice.iter().position(|v| !v.is_finite()) {
        return Err(input(key, format!("expected finite coordinates, got {} at flat index {i}", slice[i])));
    }
    Ok((slice, single))
}

impl Problem {
    fn with_values<T>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&[f64]) -> T + Send,
        g: impl FnOnce(&[f32]) -> T + Send,
    ) -> PyResult<T>
    where
        T: Send,
    {
        Ok(match &self.values {
            Stored::F64(a) => {
                let view = a.bind(py).readonly();
                let s = view.as_slice().map_err(|_| input("values", "not contiguous"))?;
                py.allow_threads(|| f(s))
            }
            Stored::F32(a) => {
                let view = a.bind(py).readonly();
                let s = view.as_slice().map_err(|_| input("values", "not contiguous"))?;
                py.allow_threads(|| g(s))
            }
        })
    }
}

#[pymethods]
impl Problem {
    /// The value function on the grid (the array `hjr solve` wrote, shared, not copied).
    #[getter]
    fn values(&self, py: Python<'_>) -> Py<PyAny> {
        match &self.values {
            Stored::F64(a) => a.clone_ref(py).into_any(),
            Stored::F32(a) => a.clone_ref(py).into_any(),
        }
    }

    /// Each axis's node coordinates.
    #[getter]
    fn axes(&self, py: Python<'_>) -> Vec<Py<PyAny>> {
        self.axes.iter().map(|a| a.clone_ref(py)).collect()
    }

    /// `V` at a point `(d,)` or a batch `(n, d)`, by multilinear interpolation (clamped to the
    /// grid), as the safety controller reads it.
    fn value_at<'py>(&self, py: Python<'py>, x: PyReadonlyArrayDyn<'py, f64>) -> PyResult<Py<PyAny>> {
        let d = self.grid.ndim();
        let (xs, single) = rows(&x, d, "x")?;
        let grid = &self.grid;
        let out: Vec<f64> = self.with_values(
            py,
            |v| xs.par_chunks(d).map(|p| grid.interpolate(v, p)).collect(),
            |v| xs.par_chunks(d).map(|p| grid.interpolate(v, p)).collect(),
        )?;
        Ok(if single {
            out[0].into_pyobject(py)?.into_any().unbind()
        } else {
            out.into_pyarray(py).into_any().unbind()
        })
    }

    /// `∇V` at a point `(d,)` or a batch `(n, d)`: node central differences, interpolated (the
    /// gradient the safety controller uses).
    fn gradient_at<'py>(&self, py: Python<'py>, x: PyReadonlyArrayDyn<'py, f64>) -> PyResult<Py<PyAny>> {
        let d = self.grid.ndim();
        let (xs, single) = rows(&x, d, "x")?;
        let grid = &self.grid;
        let gradient = |p: &[f64], v: &dyn Fn(&[f64], &mut [f64])| {
            let mut g = vec![0.0; d];
            v(p, &mut g);
            g
        };
        let out: Vec<f64> = self.with_values(
            py,
            |v| xs.par_chunks(d).flat_map_iter(|p| gradient(p, &|p, g| grid.gradient_at(v, p, g))).collect(),
            |v| xs.par_chunks(d).flat_map_iter(|p| gradient(p, &|p, g| grid.gradient_at(v, p, g))).collect(),
        )?;
        let shape = if single { vec![d] } else { vec![xs.len() / d, d] };
        let array = ArrayD::from_shape_vec(IxDyn(&shape), out).map_err(|e| input("x", e.to_string()))?;
        Ok(array.into_pyarray(py).into_any().unbind())
    }
}

/// A solved output folder: its problems, and what the filter and `verify` rebuild from its
/// saved config.
#[pyclass(module = "hjr._hjr", frozen)]
struct Solution {
    #[pyo3(get)]
    dir: PathBuf,
    #[pyo3(get)]
    problems: Vec<Py<Problem>>,
    /// The full model's state names.
    #[pyo3(get)]
    state_names: Vec<String>,
    /// The report's JSON.
    #[pyo3(get)]
    report_json: String,
}

fn array_of<T: numpy::Element>(py: Python<'_>, shape: &[usize], values: Vec<T>) -> PyResult<Py<PyArrayDyn<T>>> {
    let array = ArrayD::from_shape_vec(IxDyn(shape), values).map_err(|e| input("values", e.to_string()))?;
    Ok(array.into_pyarray(py).unbind())
}

/// Reads what `hjr solve` wrote into `dir`.
#[pyfunction]
fn load(py: Python<'_>, dir: PathBuf) -> PyResult<Solution> {
    let report = Report::read(&dir).map_err(raise)?;
    let (config, jobs) = hjr::app::verify_dir::saved_jobs(&dir).map_err(raise)?;
    let state_names = config.dynamics.build().map_err(raise)?.state_names();
    let mut problems = Vec::new();
    for entry in &report.problems {
        let (entry, grid, values) = Report::load(&dir, Some(&entry.name)).map_err(raise)?;
        let states = jobs
            .iter()
            .find(|j| j.fine().name == entry.name)
            .map(|j| j.subsystem.as_ref().map_or_else(|| (0..state_names.len()).collect(), |s| s.states.clone()))
            .unwrap_or_else(|| (0..grid.ndim()).collect());
        let stored = match values {
            Values::F64(v) => Stored::F64(array_of(py, grid.shape(), v)?),
            Values::F32(v) => Stored::F32(array_of(py, grid.shape(), v)?),
        };
        let axes = (0..grid.ndim()).map(|k| grid.axis_coordinates(k).into_pyarray(py).into_any().unbind()).collect();
        let report_json = serde_json::to_string(&entry).map_err(|e| input("report", e.to_string()))?;
        let problem = Problem {
            name: entry.name.clone(),
            mode: entry.mode.clone(),
            report_json,
            states,
            grid,
            values: stored,
            axes,
        };
        problems.push(Py::new(py, problem)?);
    }
    let report_json = serde_json::to_string(&report).map_err(|e| input("report", e.to_string()))?;
    Ok(Solution { dir, problems, state_names, report_json })
}

/// One filtered part: a subsystem (or the whole problem) with its model, problem and values.
struct Part {
    states: Vec<usize>,
    controls: Vec<usize>,
    system: hjr::System,
    problem: hjr::solve::problem::Problem,
    values: Vec<f64>,
}

/// The least-restrictive safety filter of a solved viability folder: per subsystem for a
/// decomposed one (each on its own states and controls, as the command-line loops run it).
#[pyclass(module = "hjr._hjr", frozen)]
struct SafetyFilter {
    parts: Arc<Vec<Part>>,
    rule: Rule,
    #[pyo3(get)]
    state_dim: usize,
    #[pyo3(get)]
    control_dim: usize,
}

#[pymethods]
impl SafetyFilter {
    /// `kind` is `"switch"` (the performance input while `V < level − margin`, else the optimal
    /// safety input) or `"qp"` (else the nearest input that does not let `V` rise).
    #[new]
    #[pyo3(signature = (dir, kind = "switch", margin = 0.0))]
    fn new(py: Python<'_>, dir: PathBuf, kind: &str, margin: f64) -> PyResult<Self> {
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(input("margin", format!("expected a value >= 0, got {margin}")));
        }
        let rule = match kind {
            "switch" => Rule::switch(margin),
            "qp" => Rule::minimally_invasive(margin),
            other => return Err(input("kind", format!("expected \"switch\" or \"qp\", got \"{other}\""))),
        };
        let (config, jobs) = py.allow_threads(|| hjr::app::verify_dir::saved_jobs(&dir)).map_err(raise)?;
        let full = config.dynamics.build().map_err(raise)?;
        let dims = full.dims();
        let mut parts = Vec::new();
        for job in jobs {
            let problem = job.fine().clone();
            if problem.mode != hjr::solve::problem::Mode::Viability || problem.time_varying.is_some() {
                return Err(input(
                    "mode",
                    format!(
                        "a safety filter keeps the state in a safe set: it needs a time-invariant viability solve, not a {}",
                        problem.mode.set_words()
                    ),
                ));
            }
            let (_, _, values) = Report::load(&dir, Some(&problem.name)).map_err(raise)?;
            let (states, controls) = match &job.subsystem {
                Some(s) => (s.states.clone(), s.controls.clone()),
                None => ((0..dims.state).collect(), (0..dims.control).collect()),
            };
            parts.push(Part { states, controls, system: job.system.clone(), problem, values: values.to_f64() });
        }
        Ok(SafetyFilter { parts: Arc::new(parts), rule, state_dim: dims.state, control_dim: dims.control })
    }

    /// Filters `u_nominal` at `x`: one state `(d,)` with `(m,)`, or a batch `(n, d)` with
    /// `(n, m)`. Returns `(u, overridden, value)`: the inputs to apply, whether each differs
    /// from the nominal one, and `V(x)` (decomposed: the largest subsystem value). `level`
    /// is the contracted level `L ≤ 0` the filter keeps `{V ≤ L}` at.
    #[pyo3(signature = (x, u_nominal, level = 0.0))]
    fn filter<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArrayDyn<'py, f64>,
        u_nominal: PyReadonlyArrayDyn<'py, f64>,
        level: f64,
    ) -> PyResult<(Py<PyAny>, Py<PyAny>, Py<PyAny>)> {
        if !(level.is_finite() && level <= 0.0) {
            return Err(input("level", format!("expected a level <= 0, got {level}")));
        }
        let (d, m) = (self.state_dim, self.control_dim);
        let (xs, single) = rows(&x, d, "x")?;
        let (us, single_u) = rows(&u_nominal, m, "u_nominal")?;
        if single != single_u || xs.len() / d != us.len() / m {
            return Err(input(
                "u_nominal",
                format!("expected one input of {m} per state, {} states given", xs.len() / d),
            ));
        }
        let (parts, rule) = (&self.parts, self.rule);
        let filtered: Vec<hjr::Result<(Vec<f64>, bool, f64)>> = py.allow_threads(|| {
            xs.par_chunks(d)
                .zip(us.par_chunks(m))
                .map(|(x, u)| {
                    let mut out = u.to_vec();
                    let (mut overridden, mut value) = (false, f64::NEG_INFINITY);
                    for part in parts.iter() {
                        let safety = SafetyController::new(&part.system, &part.problem, &part.values);
                        let xs: Vec<f64> = part.states.iter().map(|&k| x[k]).collect();
                        let ups: Vec<f64> = part.controls.iter().map(|&k| u[k]).collect();
                        let f = rule.apply(&safety, level, &xs, &ups)?;
                        part.controls.iter().zip(&f.u).for_each(|(&k, &v)| out[k] = v);
                        overridden |= f.overridden;
                        value = value.max(f.value);
                    }
                    Ok((out, overridden, value))
                })
                .collect()
        });
        let n = xs.len() / d;
        let (mut u, mut o, mut v) = (Vec::with_capacity(n * m), Vec::with_capacity(n), Vec::with_capacity(n));
        for r in filtered {
            let (ui, oi, vi) = r.map_err(raise)?;
            u.extend(ui);
            o.push(oi);
            v.push(vi);
        }
        if single {
            return Ok((
                u.into_pyarray(py).into_any().unbind(),
                o[0].into_pyobject(py)?.to_owned().into_any().unbind(),
                v[0].into_pyobject(py)?.into_any().unbind(),
            ));
        }
        let u = ArrayD::from_shape_vec(IxDyn(&[n, m]), u).map_err(|e| input("u_nominal", e.to_string()))?;
        Ok((
            u.into_pyarray(py).into_any().unbind(),
            o.into_pyarray(py).into_any().unbind(),
            v.into_pyarray(py).into_any().unbind(),
        ))
    }
}

/// `hjr verify` on a solved folder: returns `verify.json`'s JSON (also written into `dir`).
#[pyfunction]
#[pyo3(signature = (dir, name = None, samples = 1000, horizon = None, disturbance = "worst", margin = 0.0, seed = 0, control_period = 0.01))]
#[allow(clippy::too_many_arguments)]
fn verify(
    py: Python<'_>,
    dir: PathBuf,
    name: Option<String>,
    samples: usize,
    horizon: Option<f64>,
    disturbance: &str,
    margin: f64,
    seed: u64,
    control_period: f64,
) -> PyResult<String> {
    let policy = hjr::safety::control::DisturbancePolicy::named(disturbance, seed, "disturbance").map_err(raise)?;
    if samples == 0 {
        return Err(input("samples", "expected at least 1 rollout, got 0"));
    }
    let horizon = match horizon {
        Some(h) => h,
        None => hjr::app::verify_dir::default_horizon(&dir).map_err(raise)?,
    };
    for (key, v, ok) in [
        ("horizon", horizon, horizon.is_finite() && horizon > 0.0),
        ("margin", margin, margin.is_finite() && margin >= 0.0),
        (
            "control_period",
            control_period,
            control_period.is_finite() && control_period > 0.0 && control_period <= horizon,
        ),
    ] {
        if !ok {
            return Err(input(
                key,
                format!(
                    "expected a positive, finite value (margin may be 0; control_period at most the horizon), got {v}"
                ),
            ));
        }
    }
    let settings =
        hjr::safety::verify::Settings { samples, horizon, policy, margin, seed, control_period, ..Default::default() };
    let report =
        py.allow_threads(|| hjr::app::verify_dir::verify_dir(&dir, name.as_deref(), &settings)).map_err(raise)?;
    serde_json::to_string(&report).map_err(|e| input("verify", e.to_string()))
}

/// A Gaussian process fitted to measured disturbances (as `hjr gp fit` fits it).
#[pyclass(module = "hjr._hjr", frozen)]
struct Gp {
    gp: Arc<hjr::gp::GaussianProcess>,
    confidence: f64,
    inputs: usize,
    /// What `hjr gp fit` writes to `gp.json`: hyper-parameters, log marginal likelihood, counts.
    #[pyo3(get)]
    report_json: String,
}

/// Fits a GP to the samples of `data` (a CSV: state columns, then `d`, optionally `d_var`)
/// over the state columns `inputs`.
#[pyfunction]
#[pyo3(signature = (data, inputs, confidence = 3.0, covariance = "squared_exponential", mean = "zero", restarts = 4, seed = 0, max_samples = 2000))]
#[allow(clippy::too_many_arguments)]
fn gp_fit(
    py: Python<'_>,
    data: PathBuf,
    inputs: Vec<usize>,
    confidence: f64,
    covariance: &str,
    mean: &str,
    restarts: usize,
    seed: u64,
    max_samples: usize,
) -> PyResult<Gp> {
    use hjr::gp::{GaussianProcess, Settings, Table};
    let named = |key: &str, value: &str, choices: &str| -> PyResult<serde_json::Value> {
        let v = serde_json::Value::String(value.to_string());
        if choices.split(", ").any(|c| c == value) {
            Ok(v)
        } else {
            Err(input(key, format!("expected one of {choices}, got `{value}`")))
        }
    };
    let settings = Settings {
        covariance: serde_json::from_value(named("covariance", covariance, "squared_exponential, matern52")?)
            .map_err(|e| input("covariance", e.to_string()))?,
        mean: serde_json::from_value(named("mean", mean, "zero, constant")?)
            .map_err(|e| input("mean", e.to_string()))?,
        confidence,
        restarts,
        max_samples,
        seed,
        ..Settings::default()
    };
    settings.validate().map_err(raise)?;
    let table = Table::read(&data).map_err(raise)?;
    let samples = table.samples(&inputs, "inputs").map_err(raise)?;
    let clock = std::time::Instant::now();
    let gp = py.allow_threads(|| GaussianProcess::fit(&samples, settings.clone())).map_err(raise)?;
    let report = serde_json::json!({
        "inputs": inputs,
        "input_columns": inputs.iter().map(|&k| table.state_columns[k].clone()).collect::<Vec<_>>(),
        "covariance": settings.covariance,
        "mean": settings.mean,
        "confidence": confidence,
        "hyper": gp.hyper,
        "log_marginal": gp.log_marginal,
        "samples_total": samples.len(),
        "samples": gp.samples().len(),
        "fit_seconds": clock.elapsed().as_secs_f64(),
    });
    Ok(Gp { gp: Arc::new(gp), confidence, inputs: inputs.len(), report_json: report.to_string() })
}

#[pymethods]
impl Gp {
    /// `(mean, std, lo, hi)` at points `(k,)` or `(n, k)` of the GP's inputs: the posterior
    /// mean, the predictive std of a new measurement, and `mean ∓ confidence·std`.
    fn predict<'py>(&self, py: Python<'py>, x: PyReadonlyArrayDyn<'py, f64>) -> PyResult<Vec<Py<PyAny>>> {
        let (xs, _) = rows(&x, self.inputs, "x")?;
        let predictions = py.allow_threads(|| self.gp.predict_batch(xs));
        let mut columns: Vec<Vec<f64>> = (0..4).map(|_| Vec::with_capacity(predictions.len())).collect();
        for p in &predictions {
            let (lo, hi) = p.bounds(self.confidence);
            for (c, v) in columns.iter_mut().zip([p.mean, p.std, lo, hi]) {
                c.push(v);
            }
        }
        Ok(columns.into_iter().map(|c| c.into_pyarray(py).into_any().unbind()).collect())
    }
}

/// The package's version.
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _hjr(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("HjrError", m.py().get_type::<HjrError>())?;
    m.add_class::<Problem>()?;
    m.add_class::<Solution>()?;
    m.add_class::<SafetyFilter>()?;
    m.add_class::<Gp>()?;
    m.add_function(wrap_pyfunction!(gp_fit, m)?)?;
    m.add_function(wrap_pyfunction!(solve_to, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(verify, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
