//! Results on disk: `.npy` value files and `report.json`, written to a temporary name and
//! renamed, so an interrupted run never leaves a half-written file.

use crate::error::{Error, Result};
use crate::numerics::grid::Grid;
use crate::numerics::scalar::Values;
use crate::solve::problem::{Outcome, Problem};
use ndarray::{ArrayD, ArrayViewD, IxDyn};
use ndarray_npy::{ReadNpyExt, WriteNpyExt};
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes through `write` into a temporary file beside `path`, then renames it into place.
pub fn write_atomically(path: &Path, write: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>) -> Result<()> {
    let name = path.file_name().ok_or_else(|| Error::io(path, "not a file path"))?.to_string_lossy();
    let tmp: PathBuf = path.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut w = BufWriter::new(File::create(&tmp)?);
        write(&mut w)?;
        w.flush()?;
        w.get_ref().sync_all()?;
        drop(w);
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

/// Writes a value function as a C-order `.npy` of the grid's shape (dtype from the values).
pub fn write_npy(path: &Path, shape: &[usize], values: &Values) -> Result<()> {
    let to_io = |e: ndarray_npy::WriteNpyError| std::io::Error::other(e.to_string());
    let bad_shape = |e: ndarray::ShapeError| Error::io(path, format!("values do not match the shape {shape:?}: {e}"));
    match values {
        Values::F64(v) => {
            let a = ArrayViewD::from_shape(IxDyn(shape), v).map_err(bad_shape)?;
            write_atomically(path, |w| a.write_npy(w).map_err(to_io))
        }
        Values::F32(v) => {
            let a = ArrayViewD::from_shape(IxDyn(shape), v).map_err(bad_shape)?;
            write_atomically(path, |w| a.write_npy(w).map_err(to_io))
        }
    }
}

/// Reads a `.npy` value function (float64 or float32) with its shape.
pub fn read_npy(path: &Path) -> Result<(Vec<usize>, Values)> {
    let open = || File::open(path).map_err(|e| Error::io(path, e));
    if let Ok(a) = ArrayD::<f64>::read_npy(open()?) {
        let shape = a.shape().to_vec();
        return Ok((shape, Values::F64(a.as_standard_layout().iter().cloned().collect())));
    }
    match ArrayD::<f32>::read_npy(open()?) {
        Ok(a) => {
            let shape = a.shape().to_vec();
            Ok((shape, Values::F32(a.as_standard_layout().iter().cloned().collect())))
        }
        Err(e) => {
            Err(Error::input(path.display().to_string(), format!("expected a float64 or float32 .npy file: {e}")))
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridReport {
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub shape: Vec<usize>,
    pub periodic: Vec<usize>,
    /// State names, one per axis.
    #[serde(default)]
    pub axes: Vec<String>,
    /// The nodes' coordinates along each axis (also in `<name>.axis<k>.npy`).
    #[serde(default)]
    pub coordinates: Vec<Vec<f64>>,
}

impl GridReport {
    pub fn new(grid: &Grid, axes: Vec<String>) -> Self {
        GridReport {
            lo: grid.lo().to_vec(),
            hi: grid.hi().to_vec(),
            shape: grid.shape().to_vec(),
            periodic: grid.periodic_axes(),
            axes,
            coordinates: (0..grid.ndim()).map(|k| grid.axis_coordinates(k)).collect(),
        }
    }
    pub fn grid(&self) -> Result<Grid> {
        Grid::new(&self.lo, &self.hi, &self.shape, &self.periodic).map_err(|e| e.under("grid"))
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProblemReport {
    pub name: String,
    pub value_file: String,
    pub grid: GridReport,
    pub mode: String,
    pub converged: bool,
    pub horizon: f64,
    pub steps: usize,
    pub stages_per_step: usize,
    /// Nodes × stages computed, all levels together (`full_updates` for a full march; active
    /// sets compute less).
    #[serde(default)]
    pub node_updates: u64,
    /// What the full march of the same steps computes: stages × nodes of every step, all
    /// levels together.
    #[serde(default)]
    pub full_updates: u64,
    /// `node_updates / full_updates`: the share of the node updates the march computed.
    #[serde(default)]
    pub node_share: f64,
    /// Where a converging march with a non-monotone stencil switched to its settling finish
    /// (`solve.finish`); absent when it did not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub finish: Option<FinishRecord>,
    /// The active-set threshold, when the march used one (see `solve.active_threshold`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub active_threshold: Option<f64>,
    pub seconds: f64,
    /// Of `seconds`, those spent in the Runge–Kutta stages (the kernel, with the active set's
    /// choice of tiles), all levels together; the rest is set-up, probing, convergence checks
    /// and bookkeeping.
    #[serde(default)]
    pub stage_seconds: f64,
    /// What `{V ≤ 0}` is in this mode: `safe set`, `capture tube`, `reach tube`, `reach set`.
    #[serde(default)]
    pub set: String,
    /// The share of the grid's nodes in that set.
    #[serde(default)]
    pub set_fraction: f64,
    /// What changes with time (`dynamics`, the set's table, `obstacle`); empty: nothing. A
    /// time-varying set is the set at `t = 0` for exactly this horizon, never converged.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub time_varying: Vec<String>,
    /// The same share under its first name, which fits viability only (an avoid solve's
    /// `{V ≤ 0}` is the capture tube): kept as an alias of `set_fraction` for this release.
    pub safe_fraction: f64,
    /// `null` when no convergence check ran.
    pub max_delta_band: Option<f64>,
    /// Nodes in the convergence band at the last check (an empty band never converges).
    #[serde(default)]
    pub band_nodes: usize,
    /// Band nodes that moved by `solve.tolerance` or more at the last check (none at
    /// convergence).
    #[serde(default)]
    pub band_over: usize,
    pub membership_changes: usize,
    pub time_step: f64,
    pub precision: String,
    pub scheme: String,
    /// The disturbance bound the problem was solved for (compared by later warm starts).
    #[serde(default)]
    pub disturbance: Option<crate::solve::warm_start::BoundRecord>,
    /// Per refinement level, coarsest first; the last is the config's grid.
    #[serde(default)]
    pub levels: Vec<LevelReport>,
    /// How a warm start was used, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<crate::solve::warm_start::WarmReport>,
    /// The earlier problem this one was identical to (its solution is reused, seconds 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub same_as: Option<String>,
    /// State-dependent bounds: `<name>.bounds.npy`, shape `[2, components, grid...]`
    /// (lower, then upper), read back by warm starts and `hjr verify`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds_file: Option<String>,
    /// `solve.save_times`, and the file holding `V` at each: `<name>.times.npy`, shape
    /// `[times, grid...]`, in the order of `save_times`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub save_times: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub times_file: Option<String>,
    /// One coordinate file per axis, `<name>.axis<k>.npy` (the grid's `coordinates`).
    #[serde(default)]
    pub axis_files: Vec<String>,
    /// Names of the non-periodic axes on whose faces the computed set has nodes: there the
    /// set depends on the extrapolation beyond the grid, not on the dynamics (grow the grid).
    #[serde(default)]
    pub touches_boundary: Vec<String>,
    /// A viability solve whose set came out empty: the bound leaves no safe set (with the
    /// bound's extremes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub no_safe_set: Option<String>,
    /// Every face the set reached at some step of the march, and when it first did. A forward
    /// set or tube that reached a face lost what left through it: it is no outer bound.
    #[serde(default)]
    pub face_contacts: Vec<FaceContactReport>,
    /// Forward modes: whether the set is an outer bound at the nodes (it never reached a face,
    /// and was dilated by `dilated_cells` against the scheme's front error). `null` elsewhere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outer_bound: Option<bool>,
    /// Forward modes: cells the result was dilated by.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub dilated_cells: usize,
    /// What horizon the set answers for: `"infinite horizon"` (converged: the same set for
    /// every longer horizon), `"horizon"` (exactly `horizon` seconds), or `"none"` (local
    /// pseudo-time steps short of convergence: no horizon at all).
    #[serde(default)]
    pub covers: String,
    /// `solve.tolerance`: 0 asks for the set at the horizon, not for convergence.
    #[serde(default)]
    pub tolerance: f64,
    /// `uniform` or `local` (pseudo-time) steps.
    #[serde(default)]
    pub time_steps: crate::solve::problem::TimeSteps,
    /// How each set was taken at the nodes (see `hjr::numerics::sampling`).
    #[serde(default)]
    pub sampling: Vec<crate::numerics::sampling::SamplingNote>,
    /// The level viability values were clipped at (`solve.value_cap`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value_cap: Option<f64>,
    /// The depth viability values were clipped at from below (`solve.value_floor`): levels
    /// below `−value_floor` are flat, and `∇V` there is zero.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value_floor: Option<f64>,
    /// [`Problem::fingerprint`]: equal for problems that differ only in grid, bound and
    /// stop rule (warm starts use it to tell a continuation from another problem).
    #[serde(default)]
    pub fingerprint: Option<String>,
}

impl ProblemReport {
    /// The per-node disturbance bounds this problem was solved for (`<name>.bounds.npy`),
    /// when they were state dependent.
    pub fn read_bounds(&self, dir: &Path, grid: &Grid) -> Result<Option<crate::numerics::field::NodeBoxes>> {
        let Some(file) = &self.bounds_file else { return Ok(None) };
        let path = dir.join(file);
        let (shape, v) = read_npy(&path)?;
        let dim = shape.get(1).copied().unwrap_or(0);
        if shape.len() != grid.ndim() + 2 || shape[0] != 2 || shape[2..] != *grid.shape() {
            return Err(Error::input(
                path.display().to_string(),
                format!("expected bounds of shape [2, components, {:?}], got {shape:?}", grid.shape()),
            ));
        }
        let v = v.to_f64();
        let half = v.len() / 2;
        Ok(Some(crate::numerics::field::NodeBoxes {
            dim,
            nodes: grid.len(),
            lo: v[..half].to_vec(),
            hi: v[half..].to_vec(),
        }))
    }
}

/// A face of the grid the set reached during the march.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaceContactReport {
    /// The axis's name.
    pub axis: String,
    /// `lo` or `hi`.
    pub side: String,
    /// Seconds of the march when the set first reached it (forward modes: `t`; backward
    /// modes: backward time).
    pub first_at: f64,
}

/// `part / whole`, 0 for an empty whole.
pub fn share(part: u64, whole: u64) -> f64 {
    if whole == 0 {
        0.0
    } else {
        part as f64 / whole as f64
    }
}

/// The one CFL number at which TVD-RK3's settled finish was measured on the conservative side
/// of its own noise (at 0.6 it was not: see [`finish_caveat`]).
const VALIDATED_CFL: f64 = 0.75;

/// Why a converging march's settled finish may label a few nodes next to the zero level safe
/// too soon: for every pairing but the measured ones, WENO5 or ENO2 with TVD-RK3 at CFL
/// [`VALIDATED_CFL`]. Measured on the x subsystem of `quad10d_small.toml` (17⁴) by the test of
/// `tests/active_set.rs`: nodes the settled finish labels safe that 3 s more of the same
/// high-order march label unsafe. The counts do not fall with the CFL number (RK3 at 0.6: 2),
/// so no pairing is assumed to pass that was not measured to.
fn finish_caveat(scheme: &crate::numerics::scheme::SchemeSettings) -> Option<String> {
    use crate::numerics::stencil::Spatial;
    use crate::numerics::time_integration::Integrator;
    let measured = scheme.time == Integrator::Rk3
        && (scheme.cfl - VALIDATED_CFL).abs() < 1e-12
        && matches!(scheme.spatial, Spatial::Weno5 | Spatial::Eno2);
    (!measured).then(|| {
        format!(
            "scheme.time = \"{}\" at scheme.cfl = {} with scheme.spatial = \"{}\": a pairing whose settled finish \
             was not measured on the conservative side of its own noise (on quad10d_small's x subsystem, nodes \
             labelled safe that 3 s more of the same march label unsafe: rk2 28, gauss_seidel 7, eno3 4, rk3 at \
             cfl 0.9 4, weno3 2, rk3 at cfl 0.6 2, ssprk43 1; weno5 or eno2 with rk3 at cfl {VALIDATED_CFL}: \
             none), so nodes next to the zero level may be labelled safe too soon; for a converging solve use \
             scheme.time = \"rk3\" with scheme.cfl = {VALIDATED_CFL} and scheme.spatial = \"weno5\"",
            scheme.time.name(),
            scheme.cfl,
            scheme.spatial.name()
        )
    })
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The settling finish of a march (see `solve.finish`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinishRecord {
    /// `"monotone"`: the first-order monotone scheme plus the high-order correction frozen
    /// at the switch.
    pub method: String,
    /// The (pseudo-)time of the switch.
    pub from: f64,
    /// Steps of the configured scheme before it (the rest are forward Euler steps).
    pub high_order_steps: usize,
    /// What began it: `"quiet"` (no band node moved by the tolerance over a check) or
    /// `"noise"` (the band moved back and forth by more, but no further over a window of
    /// checks than over one).
    #[serde(default)]
    pub trigger: String,
    /// Max |ΔV| of a band node from the switch to the end (the frozen correction is exact
    /// at the switch and grows stale with this).
    #[serde(default)]
    pub moved: f64,
    /// Nodes that changed sides from the switch to the end.
    #[serde(default)]
    pub flips: usize,
    /// Set where the configured integrator's settled finish was measured on the optimistic
    /// side of its own noise (see [`finish_caveat`]): why, and what to use instead.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub caveat: Option<String>,
}

/// One level of a coarse-to-fine solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LevelReport {
    pub shape: Vec<usize>,
    pub converged: bool,
    pub horizon: f64,
    pub steps: usize,
    #[serde(default)]
    pub node_updates: u64,
    #[serde(default)]
    pub full_updates: u64,
    pub seconds: f64,
    /// Of `seconds`, those spent in the Runge–Kutta stages (the kernel, with the active set's
    /// choice of tiles); the rest is set-up, probing, convergence checks and bookkeeping.
    #[serde(default)]
    pub stage_seconds: f64,
}

impl ProblemReport {
    pub fn new(problem: &Problem, axes: Vec<String>, outcome: &Outcome) -> Self {
        let s = problem.scheme;
        let touches_boundary = outcome.touches_boundary.iter().map(|&k| axes[k].clone()).collect();
        let face_contacts: Vec<FaceContactReport> = outcome
            .face_contacts
            .iter()
            .map(|c| FaceContactReport {
                axis: axes[c.axis].clone(),
                side: if c.high { "hi" } else { "lo" }.to_string(),
                first_at: c.first_at,
            })
            .collect();
        let forward = problem.mode.forward();
        // One cell of dilation covers the front's lag with WENO5 on every closed form measured;
        // more dissipative stencils lag further (x' = 2 + u + d over 6 s, 161 nodes: first
        // missed 16 reachable nodes, eno2 2), so they are no outer bound.
        // A forward tube that finished marched its last front with the first-order stencil.
        // The closed forms were measured with TVD-RK3: other integrators are not validated.
        let validated_outer = s.spatial.name() == "weno5"
            && s.time == crate::numerics::time_integration::Integrator::Rk3
            && outcome.finish.is_none();
        // After the finish began, an unconverged march is no march of the configured scheme
        // to its horizon: its values answer neither question.
        let covers = match (outcome.converged, problem.stop.time_steps, outcome.finish.is_some()) {
            (true, _, _) => "infinite horizon",
            (false, crate::solve::problem::TimeSteps::Local, _) | (false, _, true) => "none",
            (false, _, false) => "horizon",
        };
        ProblemReport {
            name: problem.name.clone(),
            value_file: format!("{}.npy", problem.name),
            grid: GridReport::new(&problem.grid, axes),
            mode: problem.mode.name().to_string(),
            converged: outcome.converged,
            horizon: outcome.horizon,
            steps: outcome.steps,
            stages_per_step: outcome.stages_per_step,
            node_updates: outcome.node_updates,
            full_updates: outcome.full_updates,
            node_share: share(outcome.node_updates, outcome.full_updates),
            finish: outcome.finish.map(|f| FinishRecord {
                method: problem.stop.finish.name().to_string(),
                from: f.from,
                high_order_steps: f.high_order_steps,
                trigger: if f.on_noise { "noise" } else { "quiet" }.to_string(),
                moved: f.moved,
                flips: f.flips,
                caveat: finish_caveat(&s),
            }),
            active_threshold: outcome.active_threshold,
            seconds: outcome.seconds,
            stage_seconds: outcome.stage_seconds,
            set: problem.mode.set_words().to_string(),
            set_fraction: outcome.safe_fraction,
            time_varying: problem.time_varying.as_ref().map_or_else(Vec::new, |tv| {
                [
                    (tv.dynamics, "dynamics"),
                    (tv.set.is_some(), problem.mode.set_key()),
                    (tv.obstacle.is_some(), "obstacle"),
                ]
                .into_iter()
                .filter(|&(moves, _)| moves)
                .map(|(_, what)| what.to_string())
                .collect()
            }),
            safe_fraction: outcome.safe_fraction,
            max_delta_band: outcome.max_delta_band.is_finite().then_some(outcome.max_delta_band),
            band_nodes: outcome.band_nodes,
            band_over: outcome.band_over,
            membership_changes: outcome.membership_changes,
            time_step: outcome.time_step,
            precision: match outcome.values {
                Values::F64(_) => "f64".into(),
                Values::F32(_) => "f32".into(),
            },
            scheme: format!("LaxFriedrichs/{}/{}/{:?}/cfl={}", s.spatial.name(), s.time.name(), s.dissipation, s.cfl)
                .to_lowercase(),
            disturbance: Some(crate::solve::warm_start::BoundRecord::of_bounds(&problem.disturbance)),
            levels: Vec::new(),
            warm_start: None,
            same_as: None,
            bounds_file: None,
            save_times: problem.save_times.clone(),
            times_file: None,
            axis_files: Vec::new(),
            touches_boundary,
            no_safe_set: (problem.mode == crate::solve::problem::Mode::Viability && outcome.safe_fraction == 0.0).then(
                || format!("no safe set under this bound: every node is unsafe ({})", problem.disturbance.extremes()),
            ),
            outer_bound: forward.then_some(face_contacts.is_empty() && outcome.dilated_cells > 0 && validated_outer),
            face_contacts,
            dilated_cells: outcome.dilated_cells,
            covers: covers.to_string(),
            tolerance: problem.stop.tolerance,
            time_steps: problem.stop.time_steps,
            sampling: problem.sampled.clone(),
            value_cap: problem.value_cap,
            value_floor: problem.value_floor,
            fingerprint: Some(problem.fingerprint.clone()),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub problems: Vec<ProblemReport>,
    pub seconds: f64,
}

impl Report {
    pub fn write(&self, dir: &Path) -> Result<()> {
        let path = dir.join("report.json");
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::io(&path, e))?;
        write_atomically(&path, |w| w.write_all(text.as_bytes()))
    }

    pub fn read(dir: &Path) -> Result<Report> {
        let path = dir.join("report.json");
        let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| Error::input(path.display().to_string(), format!("not a valid hjr report: {e}")))
    }

    /// One problem's entry and its value function, checked against the recorded grid.
    pub fn load(dir: &Path, name: Option<&str>) -> Result<(ProblemReport, Grid, Values)> {
        let report = Report::read(dir)?;
        let names: Vec<&str> = report.problems.iter().map(|p| p.name.as_str()).collect();
        let entry = match name {
            Some(n) => report.problems.iter().find(|p| p.name == n).ok_or_else(|| {
                Error::input("--name", format!("no problem `{n}` in {}; it has: {}", dir.display(), names.join(", ")))
            })?,
            None if report.problems.len() == 1 => &report.problems[0],
            None => {
                return Err(Error::input(
                    "--name",
                    format!("{} holds several problems; pick one of: {}", dir.display(), names.join(", ")),
                ))
            }
        };
        let grid = entry.grid.grid()?;
        let path = dir.join(&entry.value_file);
        let (shape, values) = read_npy(&path)?;
        if shape != grid.shape() {
            return Err(Error::input(
                path.display().to_string(),
                format!("expected shape {:?} (from report.json), got {shape:?}", grid.shape()),
            ));
        }
        Ok((entry.clone(), grid, values))
    }
}
