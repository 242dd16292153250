//! The 10-D demonstration: the near-hover quadrotor tracks a 3-D figure-eight under an LQR
//! per subsystem, a least-restrictive filter per subsystem keeps it in the room, a wind
//! starts in one corner, a GP per wind component learns it over position, and the
//! decomposed safety analysis (x, y: 4-D; z: 2-D) is updated in the background, each
//! subsystem warm-started from its own value function.
//!
//! Each subsystem owns one input (`Sx`, `Sy`, `Tz`), its value function, its filter and its
//! contraction: a measurement outside the x subsystem's bound contracts x's level only.
//! Updates are requested for every subsystem at once and run in parallel; with the
//! deterministic clock each lands `steps · seconds_per_step` simulated seconds after its
//! request, with the measured one its measured latency (GP work and solve) after it.

use crate::config::{Clock, Filter, FilterRule, Learning};
use crate::experiment::rk4;
use crate::lqr::{lqr, Lqr};
use crate::wind::CornerWind;
use crate::window::SampleWindow;
use hjr::app::config::Config;
use hjr::gp::model::{Component, GaussianProcessModel, Prior, Support};
use hjr::gp::{GaussianProcess, Samples, Settings};
use hjr::model::disturbance::DisturbanceModel;
use hjr::model::dynamics::Subsystem;
use hjr::model::sets::SetShape;
use hjr::model::shape::Shape;
use hjr::numerics::field::DisturbanceBounds;
use hjr::numerics::rng::SplitMix as Rng;
use hjr::safety::best_effort::{out_of_time, BestEffort, Cause};
use hjr::safety::contraction::Contraction;
use hjr::safety::control::SafetyController;
use hjr::safety::filter::{Filtered, SafetyFilter};
use hjr::safety::measure::DisturbanceMeter;
use hjr::safety::online::{Event, Live, OnlineSafety};
use hjr::{AffineTerms, Error, Problem, Result, System};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// `hjr learn` config of the 10-D demo (`experiment = "quad10d"`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Quad10DConfig {
    pub name: String,
    pub experiment: String,
    /// The safety analysis: a decomposable `hjr solve` config of `NearHoverQuad10D`.
    pub safety: PathBuf,
    #[serde(default)]
    pub safety_set: Vec<String>,
    /// The safety analysis's grid (`grid.shape` of the safety config, all ten axes): the
    /// demo's is small; `--set 'grid.shape=[49, 49, 49, 49, 49, 49, 49, 49, 100, 100]'`
    /// runs the study's.
    #[serde(default)]
    pub grid: Option<GridShape>,
    pub run: Run,
    #[serde(default)]
    pub filter: Filter,
    /// The vertical escape while a lateral bound is broken (none: the figure-eight throughout).
    #[serde(default)]
    pub escape: Option<Escape>,
    pub wind: CornerWind,
    #[serde(default)]
    pub reference: FigureEight,
    #[serde(default)]
    pub controller: LqrWeights,
    #[serde(default)]
    pub learning: Learning,
    #[serde(default)]
    pub gp: GpOptions,
}

/// A failsafe that uses the freedom the decomposition leaves: while the data break a lateral
/// subsystem's bound, the vertical subsystem's nominal input tracks `altitude` at rest
/// instead of the figure-eight. Its own filter still guards it, so z's guarantee is
/// untouched; the lateral subsystems cannot see the altitude (their bound is the worst case
/// over it), so hjr does not know where the wind is weaker: `altitude` is the user's
/// knowledge (in the demo's room the fan stands on the floor).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Escape {
    /// The altitude flown to (m): inside the room, and where z's initial safe set holds the
    /// vehicle at rest with `filter.margin` to spare.
    pub altitude: f64,
    #[serde(default)]
    pub when: EscapeWhen,
}

/// When the escape engages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EscapeWhen {
    /// While x's or y's level is contracted (a measurement left its bound, until an update
    /// that learned it lands) or that subsystem flies best effort.
    #[default]
    Contracted,
    /// Only while x or y flies best effort.
    BestEffort,
    /// Never: the figure-eight throughout (for comparisons).
    Never,
}

impl EscapeWhen {
    fn engages(self, contracted: bool, best_effort: bool) -> bool {
        match self {
            EscapeWhen::Contracted => contracted || best_effort,
            EscapeWhen::BestEffort => best_effort,
            EscapeWhen::Never => false,
        }
    }
}

/// How the wind's GPs (one per component, over `(px, py, pz)`) become each subsystem's bound.
///
/// The figure-eight samples the wind along a path, whose box is mostly unvisited; there the
/// GP's band reverts to its prior `±confidence·σ_f`, and the worst case over the positions a
/// subsystem lacks would find it at every node. So by default the learned bound holds within
/// `support_margin` length scales of a sample and the prior (`learning.prior`) elsewhere —
/// the same assumption the prior makes before any data — the fitted signal variance is at
/// most `max_signal` times the samples' mean square, and no length scale exceeds
/// `max_length` times the samples' extent along its position (a GP that calls a position
/// irrelevant would otherwise carry what it learned along the path to the whole axis).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpOptions {
    #[serde(default = "neighbourhood")]
    pub support: Support,
    #[serde(default = "half")]
    pub support_margin: f64,
    #[serde(default = "ten")]
    pub max_signal: f64,
    /// Length scales at most this multiple of the samples' extent along each position.
    #[serde(default = "one")]
    pub max_length: f64,
    /// Lattice points per length scale over the positions a subsystem lacks (the slack
    /// between them is added to the bound, so coarse stays conservative).
    #[serde(default = "two")]
    pub projection_resolution: f64,
}

impl Default for GpOptions {
    fn default() -> Self {
        GpOptions {
            support: neighbourhood(),
            support_margin: half(),
            max_signal: ten(),
            max_length: one(),
            projection_resolution: two(),
        }
    }
}

fn neighbourhood() -> Support {
    Support::Neighbourhood
}
fn half() -> f64 {
    0.5
}
fn ten() -> f64 {
    10.0
}
fn two() -> f64 {
    2.0
}
fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridShape {
    pub shape: Vec<usize>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Run {
    pub duration: f64,
    #[serde(default = "hundredth")]
    pub control_period: f64,
    #[serde(default)]
    pub seed: u64,
    /// `"deterministic"` (updates land `steps · learning.seconds_per_step` after their
    /// request) or `"measured"` (their measured latency after it); not `"realtime"`.
    #[serde(default)]
    pub clock: Clock,
    #[serde(default = "four")]
    pub substeps: usize,
    /// A study that expects violations: `hjr learn` then exits 0 with them.
    #[serde(default)]
    pub expect_violations: bool,
}

fn hundredth() -> f64 {
    0.01
}
fn four() -> usize {
    4
}

/// `p(t) = centre + (size_x sin(ωt + φ_x), size_y sin(2ωt + φ_y), size_z sin(ωt + φ_z))`
/// with `ω = 2π/period`: a figure-eight seen from above, lowest where it starts and highest
/// half a lap later (default phases `φ = (0, 0, −π/2)`). The vehicle starts at rest on `p(0)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FigureEight {
    #[serde(default = "centre")]
    pub centre: [f64; 3],
    #[serde(default = "size")]
    pub size: [f64; 3],
    #[serde(default = "eight_period")]
    pub period: f64,
    /// Added to each axis's argument (rad). The default puts the altitude a quarter lap
    /// behind px, so the path is a closed loop in (px, pz) rather than a line: on a line a GP
    /// over position cannot tell px from pz.
    #[serde(default = "quarter_behind")]
    pub phase: [f64; 3],
}

fn centre() -> [f64; 3] {
    [0.0, 0.0, 1.4]
}
fn size() -> [f64; 3] {
    [1.6, 1.4, 0.5]
}
fn eight_period() -> f64 {
    16.0
}
fn quarter_behind() -> [f64; 3] {
    [0.0, 0.0, -std::f64::consts::FRAC_PI_2]
}

impl Default for FigureEight {
    fn default() -> Self {
        FigureEight { centre: centre(), size: size(), period: eight_period(), phase: quarter_behind() }
    }
}

impl FigureEight {
    /// Position, velocity and acceleration at `t`.
    pub fn at(&self, t: f64) -> [[f64; 3]; 3] {
        let w = 2.0 * std::f64::consts::PI / self.period;
        let harmonic = [1.0, 2.0, 1.0];
        let mut out = [[0.0; 3]; 3];
        for k in 0..3 {
            let (a, f, arg) = (self.size[k], harmonic[k] * w, harmonic[k] * w * t + self.phase[k]);
            out[0][k] = self.centre[k] + a * arg.sin();
            out[1][k] = a * f * arg.cos();
            out[2][k] = -a * f * f * arg.sin();
        }
        out
    }

    fn validate(&self) -> Result<()> {
        if !(self.period.is_finite() && self.period > 0.0) {
            return Err(Error::input("reference.period", format!("expected a period > 0, got {}", self.period)));
        }
        if !self.centre.iter().chain(&self.size).chain(&self.phase).all(|v| v.is_finite()) {
            return Err(Error::input("reference.centre", "expected finite centre, size and phase"));
        }
        Ok(())
    }
}

/// LQR stage weights per subsystem state, by role: the subsystem's first state (a position),
/// its second (a velocity), and the rest (angles, rates); `input` weights its one input.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LqrWeights {
    #[serde(default = "w_position")]
    pub position: f64,
    #[serde(default = "w_velocity")]
    pub velocity: f64,
    #[serde(default = "w_other")]
    pub other: f64,
    #[serde(default = "w_input")]
    pub input: f64,
}

fn w_position() -> f64 {
    4.0
}
fn w_velocity() -> f64 {
    1.0
}
fn w_other() -> f64 {
    0.1
}
fn w_input() -> f64 {
    1.0
}

impl Default for LqrWeights {
    fn default() -> Self {
        LqrWeights { position: w_position(), velocity: w_velocity(), other: w_other(), input: w_input() }
    }
}

impl Quad10DConfig {
    /// Reads a config table with `--set` overrides; every error names its key.
    pub fn from_table(table: toml::Table, overrides: &[String]) -> Result<Quad10DConfig> {
        let config: Quad10DConfig = crate::config::deserialize(table, overrides)?;
        config.validate()?;
        Ok(config)
    }

    fn validate(&self) -> Result<()> {
        let r = &self.run;
        crate::config::validate_timing(r.duration, r.control_period, r.substeps, self.filter.margin)?;
        if r.clock == Clock::Realtime {
            return Err(Error::input(
                "run.clock",
                "the 10-D demo offers \"deterministic\" (updates land steps x learning.seconds_per_step after \
                 their request) or \"measured\" (their measured latency after it), not \"realtime\"",
            ));
        }
        self.wind.validate(r.duration)?;
        self.reference.validate()?;
        if let Some(e) = &self.escape {
            if !e.altitude.is_finite() {
                return Err(Error::input("escape.altitude", format!("expected an altitude in m, got {}", e.altitude)));
            }
        }
        // The engine's own checks, at config time rather than at the first update.
        gp_model(&self.learning, &self.gp, 0, Vec::new())
            .check()
            .map_err(|e| Error { key: format!("gp.{}", e.key), ..e })?;
        let c = &self.controller;
        for (key, w) in [
            ("controller.position", c.position),
            ("controller.velocity", c.velocity),
            ("controller.other", c.other),
            ("controller.input", c.input),
        ] {
            crate::config::positive(key, w)?;
        }
        self.learning.validate()
    }
}

/// One control step of the log.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub t: f64,
    pub x: [f64; 10],
    /// Applied inputs `(Sx, Sy, Tz)`.
    pub u: [f64; 3],
    pub u_perf: [f64; 3],
    pub reference: [f64; 3],
    pub wind: [f64; 3],
    /// Per subsystem (x, y, z): value, level, whether the filter overrode.
    pub value: [f64; 3],
    pub level: [f64; 3],
    pub overridden: [bool; 3],
    /// Per subsystem: whether the step's GP sample left its live bound (and contracted its
    /// level); false on steps without a sample.
    pub outside: [bool; 3],
    /// Per subsystem: the positions the live set `{V ≤ level}` spans along its axis with the
    /// other states as they are (NaN when none).
    pub safe_lo: [f64; 3],
    pub safe_hi: [f64; 3],
    /// Per wind component (dx, dy, dz): the measured disturbance (the meter's moving average)
    /// and the live bound on it at the state, from the subsystem it drives.
    pub d_meas: [f64; 3],
    pub d_lo: [f64; 3],
    pub d_hi: [f64; 3],
    /// Per subsystem: flown in best effort (`hjr::safety::best_effort`), its input the
    /// best-effort value's safety input.
    pub best_effort: [bool; 3],
    /// Whether z's nominal input tracked the escape altitude (`[escape]`) instead of the
    /// figure-eight.
    pub escape: bool,
}

/// A subsystem's safe set from time `t` on (its initial solve, then each landing): its share
/// of the subsystem's grid (for figures).
#[derive(Debug, Clone, PartialEq)]
pub struct LiveShare {
    pub subsystem: String,
    pub t: f64,
    pub safe_fraction: f64,
}

impl LiveShare {
    fn of(subsystem: &str, live: &Live, t: f64) -> LiveShare {
        let inside = live.values.iter().filter(|&&v| v <= 0.0).count();
        LiveShare {
            subsystem: subsystem.to_string(),
            t,
            safe_fraction: inside as f64 / live.values.len().max(1) as f64,
        }
    }
}

/// One landed (or failed) update of one subsystem.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateRow {
    pub subsystem: String,
    pub trigger: String,
    pub t_start: f64,
    pub t_end: f64,
    pub seconds: f64,
    /// Seconds of the GP fit and the bound on the grid (before the solve).
    pub bound_seconds: f64,
    pub steps: usize,
    pub safe_fraction: f64,
    pub failed: bool,
    /// A failed update whose set came out empty: the learned bound leaves no safe set.
    pub no_safe_set: bool,
    /// Why a failed update failed (empty otherwise).
    pub why: String,
    /// The indices (among all measurements sampled) of the samples the update's GPs were
    /// fitted to, oldest first; empty for a failed one.
    pub data: Vec<usize>,
    /// Of those, how many a window of the newest `learning.max_samples` would have dropped:
    /// pinned, their measurement having left some subsystem's bound with no release since.
    pub pinned: usize,
    /// Whether its landing gave the subsystem's contracted level back.
    pub released: bool,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Control steps that ended outside the constraint set.
    pub violations: usize,
    /// Contractions per subsystem (x, y, z) and in all.
    pub contractions: usize,
    pub contractions_per_subsystem: [usize; 3],
    /// Share of control steps each subsystem's filter overrode.
    pub override_fraction: [f64; 3],
    /// Per subsystem: the most one control period can move its `V` near its set's edge, over
    /// every value function in force (a `filter.margin` below it can let the state cross the
    /// level between two checks).
    pub margin_needed: [f64; 3],
    /// Seconds of the updates' solves (each subsystem's own; they run in parallel), and of
    /// a whole decomposed update (the slowest subsystem of a round).
    pub update_seconds_mean: f64,
    pub update_seconds_max: f64,
    pub updates: usize,
    pub failed_updates: usize,
    /// Subsystem updates whose set came out empty (the learned bound left that subsystem no
    /// safe set), and when the first of them was found.
    pub no_safe_set_updates: usize,
    pub first_no_safe_set_at: Option<f64>,
    /// When the first control step that ended outside the constraint set ended.
    pub first_violation_at: Option<f64>,
    /// Per subsystem, the control steps flown in best effort; when any subsystem first
    /// engaged it, and why (`no_safe_set`, `out_of_time`).
    pub best_effort_steps: [usize; 3],
    pub best_effort_from: Option<f64>,
    pub best_effort_cause: Option<hjr::safety::best_effort::Cause>,
    /// Control steps whose altitude tracked the escape altitude (`[escape]`), and when the
    /// first of them began.
    pub escape_steps: usize,
    pub escape_from: Option<f64>,
    /// Subsystem updates whose bound had not moved at any node: the value in force was
    /// already their fixed point, so they landed without a solver step.
    pub unmoved_updates: usize,
    /// Per subsystem, the updates that landed before the run ended (the rest were solved and
    /// timed, but their landing time lay past `run.duration`).
    pub landed_per_subsystem: [usize; 3],
    /// When updates land: `"deterministic"` or `"measured"`.
    pub clock: Clock,
    /// The most samples the GPs' data held at once past the newest `learning.max_samples`:
    /// those whose measurement had left a subsystem's bound and that no update had released
    /// yet are kept (pinned), so that the update that releases the level has learned them.
    pub pinned_samples_max: usize,
    /// Tracking RMSE (m, 3-D position) before the wind and after it started.
    pub rmse_before_wind: f64,
    pub rmse_after_wind: f64,
    pub steps: usize,
    pub wall_seconds: f64,
}

pub struct Outcome {
    pub steps: Vec<Step>,
    pub updates: Vec<UpdateRow>,
    /// Each subsystem's safe sets flown on: the initial one, then one per landing.
    pub live_shares: Vec<LiveShare>,
    pub summary: Summary,
    /// The constraint's bounds on `(px, py, pz)` (for figures).
    pub room: [(f64, f64); 3],
    pub wind_start: f64,
    pub wind_corner: [f64; 3],
    /// The escape altitude, where `[escape]` can engage (for figures).
    pub escape_altitude: Option<f64>,
}

/// A subsystem's update, solved and waiting for its modelled landing time.
struct Pending {
    lands_at: f64,
    live: Arc<Live>,
    /// The indices of the measurements its GPs' data held.
    data: Vec<usize>,
    /// Its row in the updates.
    row: usize,
    /// The update found no safe set: `live` is its march's last value, for best effort.
    empty: bool,
}

/// One subsystem's share of the loop.
struct Part {
    sub: Subsystem,
    system: System,
    online: OnlineSafety,
    live: Arc<Live>,
    contraction: Contraction,
    /// The figure-eight's axis it tracks (0: x, 1: y, 2: z).
    axis: usize,
    regulator: Lqr,
    /// The input that holds the operating point (least squares of `G u = −f0`).
    hover: f64,
    /// How much the input accelerates the subsystem's velocity (its second state), for the
    /// reference's feedforward; 0 where it acts through other states (the lateral axes).
    accel: f64,
    control: (f64, f64),
    /// An update solved and waiting for its modelled landing time, with the indices of the
    /// measurements its data held and its row.
    pending: Option<Pending>,
    contractions: usize,
    overrides: usize,
    landed: usize,
    margin_needed: f64,
    best_effort: BestEffort,
    /// How long the subsystem's updates take from request to landing: the latest one's (the
    /// initial solve's before any).
    expected_latency: f64,
}

/// The LQR of a subsystem's model linearized at `op` (central differences of `f0 + G u`).
fn regulator(system: &System, op: &[f64], weights: &LqrWeights, h: f64, key: &str) -> Result<(Lqr, f64, f64)> {
    let dims = system.dims();
    let n = dims.state;
    if dims.control != 1 {
        return Err(Error::input(key, format!("expected one input per subsystem, got {}", dims.control)));
    }
    let terms_at = |x: &[f64]| -> Result<AffineTerms> {
        let mut t = AffineTerms::new(dims);
        if !system.affine(x, &mut t) {
            return Err(Error::input(key, "expected a control-affine model"));
        }
        Ok(t)
    };
    let at_op = terms_at(op)?;
    let g = DVector::from_iterator(n, (0..n).map(|i| at_op.g[i][0]));
    let f0 = DVector::from_iterator(n, (0..n).map(|i| at_op.f0[i]));
    let hover = -g.dot(&f0) / g.norm_squared();
    let mut a = DMatrix::zeros(n, n);
    for k in 0..n {
        let eps = 1e-6 * (1.0 + op[k].abs());
        let (mut plus, mut minus) = (op.to_vec(), op.to_vec());
        plus[k] += eps;
        minus[k] -= eps;
        let (tp, tm) = (terms_at(&plus)?, terms_at(&minus)?);
        for i in 0..n {
            a[(i, k)] = (tp.f0[i] + tp.g[i][0] * hover - tm.f0[i] - tm.g[i][0] * hover) / (2.0 * eps);
        }
    }
    let b = DMatrix::from_column_slice(n, 1, g.as_slice());
    let q = DMatrix::from_diagonal(&DVector::from_iterator(
        n,
        (0..n).map(|i| match i {
            0 => weights.position,
            1 => weights.velocity,
            _ => weights.other,
        }),
    ));
    let r = DMatrix::from_element(1, 1, weights.input);
    let accel = if n > 1 { g[1] } else { 0.0 };
    Ok((lqr(&a, &b, &q, &r, h, key)?, hover, accel))
}

/// The wind's GP model as `[learning]` and `[gp]` set it, with `components`.
fn gp_model(learning: &Learning, options: &GpOptions, seed: u64, components: Vec<Component>) -> GaussianProcessModel {
    GaussianProcessModel {
        prior: Prior { lo: vec![-learning.prior; 3], hi: vec![learning.prior; 3] },
        data: None,
        inputs: None,
        components,
        min_width: learning.min_width,
        support_margin: options.support_margin,
        support: options.support,
        projection_resolution: options.projection_resolution,
        settings: Settings {
            confidence: learning.confidence,
            max_samples: learning.max_samples,
            max_signal: options.max_signal,
            max_length: options.max_length,
            seed,
            ..Settings::default()
        },
    }
}

/// The GP-learned bound of every wind component over position, projected onto `part`'s
/// subsystem (the worst case over the positions it lacks) on its grid.
fn learned_bound(
    samples: &[([f64; 3], [f64; 3])],
    learning: &Learning,
    options: &GpOptions,
    seed: u64,
    sub: &Subsystem,
    ranges: &[(f64, f64)],
    problem: &Problem,
) -> Result<DisturbanceBounds> {
    let mut model = gp_model(learning, options, seed, Vec::new());
    // The loop's window chose the data (pinned samples first, the oldest): the GPs condition
    // on all of them, rather than cutting their own window of the newest.
    model.settings.max_samples = samples.len().max(1);
    for &j in &sub.disturbances {
        let mut s = Samples::new(3);
        for (p, d) in samples {
            s.push(p, d[j], 0.0)?;
        }
        let gp = GaussianProcess::fit(&s, model.settings.clone())?;
        model.components.push(Component::fitted(j, vec![0, 4, 8], Arc::new(gp)));
    }
    let projected = model.project(&sub.disturbances, &sub.states, ranges)?;
    DisturbanceBounds::of(&*projected, &problem.grid)
}

/// The positions along `axis` of `live`'s grid where `V ≤ level` with the subsystem's other
/// states at `state` (NaN when none).
fn safe_span(safety: &SafetyController, state: &[f64], level: f64) -> (f64, f64) {
    let mut x = state.to_vec();
    let inside: Vec<f64> = safety
        .grid
        .axis_coordinates(0)
        .into_iter()
        .filter(|&p| {
            x[0] = p;
            safety.value(&x) <= level
        })
        .collect();
    match (inside.first(), inside.last()) {
        (Some(&lo), Some(&hi)) => (lo, hi),
        _ => (f64::NAN, f64::NAN),
    }
}

/// The full state's positions `(px, py, pz)` and their speeds.
const POSITIONS: [usize; 3] = [0, 4, 8];

/// The figure-eight's axis subsystem `sub` tracks: its first state a position, its second
/// (if any) that position's speed, which the LQR's target sets.
fn tracked_axis(sub: &Subsystem) -> Result<usize> {
    let axis = POSITIONS.iter().position(|&p| p == sub.states[0]);
    match axis {
        Some(a) if sub.states.len() < 2 || sub.states[1] == POSITIONS[a] + 1 => Ok(a),
        _ => Err(Error::input(
            "safety",
            format!(
                "subsystem {}: expected a position (px, py or pz) and its speed as the first states, got states {:?}",
                sub.name, sub.states
            ),
        )),
    }
}

/// Whether the demo can fly the safety config's model: the near-hover quadrotor's states
/// (the wind, the figure-eight and the LQRs read positions and speeds by index), a start at
/// rest on the figure-eight's `p(0)` inside the constraint and the grid, and a figure-eight
/// the constraint holds all along (positions and speeds, level attitude).
fn flyable(config: &Quad10DConfig, full: &System, shape: &dyn Shape, ranges: &[(f64, f64)]) -> Result<()> {
    let dims = full.dims();
    if (dims.state, dims.control, dims.disturbance) != (10, 3, 3) {
        return Err(Error::input(
            "safety",
            format!("expected the near-hover quadrotor (10 states, 3 inputs, 3 disturbances), got {dims:?}"),
        ));
    }
    let names = full.state_names();
    let expected = ["px", "vx", "thx", "wx", "py", "vy", "thy", "wy", "pz", "vz"];
    if names != expected {
        return Err(Error::input(
            "safety",
            format!(
                "expected the near-hover quadrotor's states ({}), got ({}) in {}",
                expected.join(", "),
                names.join(", "),
                config.safety.display()
            ),
        ));
    }
    // On the figure-eight at `t`, level, at its speed or at rest.
    let state = |t: f64, moving: bool| {
        let [p, v, _] = config.reference.at(t);
        let mut x = [0.0; 10];
        for k in 0..3 {
            (x[POSITIONS[k]], x[POSITIONS[k] + 1]) = (p[k], if moving { v[k] } else { 0.0 });
        }
        x
    };
    // (A NaN value is outside.)
    let inside = |x: &[f64]| shape.value(x) <= 0.0;
    let start = state(0.0, false);
    let on_grid = start.iter().zip(ranges).all(|(x, &(lo, hi))| (lo..=hi).contains(x));
    if !on_grid || !inside(&start) {
        return Err(Error::input(
            "reference",
            format!(
                "expected the start (at rest on the figure-eight's p(0) = {:?}) inside the constraint set and the \
                 grid of {}",
                [start[0], start[4], start[8]],
                config.safety.display()
            ),
        ));
    }
    let lap = config.reference.period;
    for i in 1..=400 {
        let t = lap * i as f64 / 400.0;
        let x = state(t, true);
        if !inside(&x) {
            return Err(Error::input(
                "reference",
                format!(
                    "expected a figure-eight inside the constraint set of {}: at t = {t:.2} s it asks for position \
                     {:.3?} at speed {:.3?}, outside it",
                    config.safety.display(),
                    [x[0], x[4], x[8]],
                    [x[1], x[5], x[9]]
                ),
            ));
        }
    }
    Ok(())
}

/// Runs the demo; `progress` is told the simulated time now and then.
pub fn run(config: &Quad10DConfig, progress: &mut dyn FnMut(f64, f64)) -> Result<Outcome> {
    let wall = Instant::now();
    let within =
        |e: Error| Error { message: format!("{} (in the safety config {})", e.message, config.safety.display()), ..e };
    let mut safety_set = config.safety_set.clone();
    if let Some(grid) = &config.grid {
        safety_set.push(format!("grid.shape={:?}", grid.shape));
    }
    let safety = Config::from_file(&config.safety, &safety_set).map_err(|e| {
        if e.key == "grid.shape" {
            Error { message: format!("{} (the learn config's grid.shape)", e.message), ..e }
        } else {
            within(e)
        }
    })?;
    let shape: &dyn Shape = safety
        .constraint
        .as_deref()
        .ok_or_else(|| Error::input("safety", "expected a viability config (with a [constraint])"))?;
    let full = safety.dynamics.build().map_err(within)?;
    let ranges: Vec<(f64, f64)> = safety.grid.lo.iter().zip(&safety.grid.hi).map(|(&l, &h)| (l, h)).collect();
    flyable(config, &full, shape, &ranges)?;
    let escape = config.escape.as_ref().filter(|e| e.when != EscapeWhen::Never);
    if let Some(e) = escape {
        let (lo, hi) = room_extent(shape, 8, &ranges);
        if !(e.altitude > lo && e.altitude < hi) {
            return Err(Error::input(
                "escape.altitude",
                format!("expected an altitude inside the room, between {lo:.3} and {hi:.3} m, got {}", e.altitude),
            ));
        }
    }
    let jobs = safety.jobs().map_err(within)?;
    let (run, learning, wind, reference) = (&config.run, &config.learning, &config.wind, &config.reference);
    let dt = run.control_period;
    let start = reference.at(0.0)[0];
    let mut x0 = [0.0; 10];
    (x0[0], x0[4], x0[8]) = (start[0], start[1], start[2]);
    let mut tracked = [false; 3];
    let mut parts: Vec<Part> = Vec::new();
    let mut solved: Vec<(Vec<f64>, usize, f64)> = Vec::new();
    for (n, job) in jobs.iter().enumerate() {
        let Some(sub) = job.subsystem.clone() else {
            return Err(Error::input("safety", "expected a decomposed safety config (solve.decompose = true)"));
        };
        if sub.controls.len() != 1 || sub.disturbances.len() != 1 {
            return Err(Error::input(
                "safety",
                format!("subsystem {}: expected one input and one disturbance", sub.name),
            ));
        }
        // Identical subsystems (x and y at first) are solved once.
        let twin = (0..n).find(|&i| hjr::app::run::same_job(&jobs[i], job));
        let initial = match twin {
            Some(i) => solved[i].clone(),
            None => crate::experiment::solve_initial(&job.system, &job.fine)?,
        };
        solved.push(initial.clone());
        let (values, initial_steps, initial_seconds) = initial;
        let expected_latency = match run.clock {
            Clock::Deterministic => initial_steps as f64 * learning.seconds_per_step,
            Clock::Measured | Clock::Realtime => initial_seconds,
        };
        let axis = tracked_axis(&sub)?;
        if std::mem::replace(&mut tracked[axis], true) {
            return Err(Error::input("safety", format!("subsystem {}: a second subsystem on the same axis", sub.name)));
        }
        let xs: Vec<f64> = sub.states.iter().map(|&s| x0[s]).collect();
        let at_start = job.fine.grid.interpolate(&values, &xs);
        if at_start > 0.0 {
            return Err(Error::input(
                "reference",
                format!(
                    "expected the start (at rest on the figure-eight's p(0) = {start:?}) inside subsystem {}'s safe \
                     set of {}, but V = {at_start:.4} > 0 there: from there no input keeps the vehicle in the room",
                    sub.name,
                    config.safety.display()
                ),
            ));
        }
        if let (Some(e), 2) = (escape, axis) {
            let mut rest = vec![0.0; sub.states.len()];
            rest[0] = e.altitude;
            let v = job.fine.grid.interpolate(&values, &rest);
            if v > -config.filter.margin {
                return Err(Error::input(
                    "escape.altitude",
                    format!(
                        "expected an altitude where subsystem {}'s initial safe set holds the vehicle at rest with \
                         filter.margin = {} to spare, but V = {v:.4} there at rest: pick one further from the floor \
                         and the ceiling",
                        sub.name, config.filter.margin
                    ),
                ));
            }
        }
        let mut op = vec![0.0; sub.states.len()];
        op[0] = start[axis];
        let key = format!("controller ({})", sub.name);
        let (regulator, hover, accel) = regulator(&job.system, &op, &config.controller, dt, &key)?;
        // The LQR's input is clipped to the control set (the filter passes it unchanged
        // inside the safe set): a box, or it could leave what the safe set was solved for.
        let control = match job.system.control() {
            SetShape::Box { lo, hi } => (lo[0], hi[0]),
            other => {
                return Err(Error::input(
                    "safety",
                    format!(
                        "subsystem {}: expected a box control set (the LQR's input is clipped to it), got {other:?}",
                        sub.name
                    ),
                ))
            }
        };
        let mut online = OnlineSafety::new(job.system.clone(), job.fine.clone(), values, true, learning.on_tighter)?;
        online.compare_cold = false;
        online.best_effort_margin = config.filter.best_effort.then_some(config.filter.margin);
        let live = online.live();
        let margin_needed = crate::experiment::margin_needed(&job.system, &live, config.filter.margin, dt)?;
        parts.push(Part {
            sub,
            system: job.system.clone(),
            accel,
            online,
            live,
            contraction: Contraction::default(),
            axis,
            regulator,
            hover,
            control,
            pending: None,
            contractions: 0,
            overrides: 0,
            landed: 0,
            margin_needed,
            best_effort: BestEffort::default(),
            expected_latency,
        });
    }
    if tracked != [true; 3] {
        return Err(Error::input(
            "safety",
            format!(
                "expected one subsystem per axis (x, y, z) of the figure-eight, got {:?}",
                parts.iter().map(|p| &p.sub.name).collect::<Vec<_>>()
            ),
        ));
    }
    let filter = match config.filter.rule {
        FilterRule::Switch => SafetyFilter::switch(config.filter.margin),
        FilterRule::Qp => SafetyFilter::minimally_invasive(config.filter.margin),
    };
    let mut rng = Rng::new(run.seed ^ 0x10D);
    let mut meter = DisturbanceMeter::new(learning.window)?;
    let mut samples: SampleWindow<([f64; 3], [f64; 3])> = SampleWindow::new(learning.max_samples);
    let mut measured = 0usize;
    let mut x = x0;
    let periods = (run.duration / dt).round() as usize;
    let sample_stride = ((learning.sample_every / dt).round() as usize).max(1);
    let refit_stride = ((learning.refit_every / dt).round() as usize).max(1);
    let (mut log, mut rows): (Vec<Step>, Vec<UpdateRow>) = (Vec::with_capacity(periods), Vec::new());
    let mut violations = 0;
    let mut first_violation: Option<f64> = None;
    let mut round_seconds: Vec<f64> = Vec::new();
    let mut live_shares: Vec<LiveShare> = parts.iter().map(|p| LiveShare::of(&p.sub.name, &p.live, 0.0)).collect();
    let (mut escape_steps, mut escape_from) = (0usize, None);
    for k in 0..periods {
        let t = k as f64 * dt;
        for part in parts.iter_mut() {
            if let Some(p) = part.pending.take_if(|p| t >= p.lands_at) {
                if p.empty {
                    if part.online.best_effort_margin.is_some() {
                        part.best_effort.engage(Cause::NoSafeSet, p.live, t);
                    }
                    continue;
                }
                part.landed += 1;
                let needed = crate::experiment::margin_needed(&part.system, &p.live, config.filter.margin, dt)?;
                part.margin_needed = part.margin_needed.max(needed);
                part.live = p.live;
                live_shares.push(LiveShare::of(&part.sub.name, &part.live, t));
                let live = part.live.clone();
                let landing = part.contraction.land(learning.release, p.data.as_slice(), |xs, d| {
                    live.problem.disturbance.at_point(&live.problem.grid, xs).contains(d, 1e-9)
                });
                rows[p.row].released = landing.released;
                part.best_effort.landed(&part.live, landing.released);
            }
        }
        let [p_ref, v_ref, a_ref] = reference.at(t);
        let mut step_u = [0.0; 3];
        let mut flown_best_effort = [false; 3];
        // The escape, decided on the lateral subsystems' state at the start of the step.
        let escaping = escape.is_some_and(|e| {
            parts
                .iter()
                .filter(|p| p.axis < 2)
                .any(|p| e.when.engages(p.contraction.contracted(), p.best_effort.cause().is_some()))
        });
        if escaping {
            escape_steps += 1;
            escape_from.get_or_insert(t);
        }
        let (mut u_perf, mut value, mut level, mut overridden) = ([0.0; 3], [0.0; 3], [0.0; 3], [false; 3]);
        let (mut safe_lo, mut safe_hi) = ([f64::NAN; 3], [f64::NAN; 3]);
        for (i, part) in parts.iter_mut().enumerate() {
            let xs: Vec<f64> = part.sub.states.iter().map(|&s| x[s]).collect();
            let axis = part.axis;
            let mut target = vec![0.0; xs.len()];
            let mut feedforward = if part.accel != 0.0 { a_ref[axis] / part.accel } else { 0.0 };
            match escape {
                // At rest at the escape altitude: no reference velocity, nothing fed forward.
                Some(e) if escaping && axis == 2 => (target[0], feedforward) = (e.altitude, 0.0),
                _ => {
                    target[0] = p_ref[axis];
                    if target.len() > 1 {
                        target[1] = v_ref[axis];
                    }
                }
            }
            let error = DVector::from_iterator(xs.len(), xs.iter().zip(&target).map(|(a, b)| a - b));
            let u = part.hover + feedforward - (&part.regulator.gain * error)[0];
            let u = u.clamp(part.control.0, part.control.1);
            let safety = SafetyController::new(&part.system, &part.live.problem, &part.live.values);
            flown_best_effort[i] = part.best_effort.cause().is_some();
            let filtered = match part.best_effort.input(&part.system, &xs, &part.live, dt)? {
                Some(b) => Filtered { overridden: (b[0] - u).abs() > 1e-9, u: b, value: safety.value(&xs) },
                None => filter.apply(&safety, part.contraction.level(), &xs, &[u])?,
            };
            let c = part.sub.controls[0];
            step_u[c] = filtered.u[0];
            u_perf[c] = u;
            value[i] = filtered.value;
            level[i] = part.contraction.level();
            overridden[i] = filtered.overridden;
            part.overrides += filtered.overridden as usize;
            (safe_lo[i], safe_hi[i]) = safe_span(&safety, &xs, level[i]);
        }
        let (mean, std) = wind.distribution([x[0], x[4], x[8]], t);
        let gust = mean.map(|m| m + std * rng.normal());
        let before = x;
        for _ in 0..run.substeps {
            rk4(&full, &mut x, &step_u, &gust, dt / run.substeps as f64);
        }
        if !x.iter().all(|v| v.is_finite()) {
            return Err(Error::numerical("the simulated state left the representable range"));
        }
        if shape.value(&x) > 0.0 {
            violations += 1;
            first_violation.get_or_insert(t + dt);
        }
        let d_meas = meter.push(&full, &before, &step_u, &x, dt)?;
        let mid: Vec<f64> = before.iter().zip(&x).map(|(a, b)| 0.5 * (a + b)).collect();
        // Each wind component against the live bound of the subsystem it drives.
        let (mut d_lo, mut d_hi) = ([f64::NAN; 3], [f64::NAN; 3]);
        for part in &parts {
            let xs: Vec<f64> = part.sub.states.iter().map(|&s| mid[s]).collect();
            let bound = part.live.problem.disturbance.at_point(&part.live.problem.grid, &xs);
            for (k, &j) in part.sub.disturbances.iter().enumerate().filter(|(_, &j)| j < 3) {
                let mut e = vec![0.0; part.sub.disturbances.len()];
                e[k] = 1.0;
                d_hi[j] = bound.support_value(&e);
                e[k] = -1.0;
                d_lo[j] = -bound.support_value(&e);
            }
        }
        let mut contracted = false;
        let mut outside = [false; 3];
        if k % sample_stride == 0 && k >= learning.window {
            // Every subsystem observes every sample: the sample's index is each one's
            // measurement index. One that leaves any subsystem's bound is pinned in the
            // window until that subsystem's level is released.
            let index = measured;
            measured += 1;
            for (i, part) in parts.iter_mut().enumerate() {
                debug_assert_eq!(part.contraction.observed(), index);
                let xs: Vec<f64> = part.sub.states.iter().map(|&s| mid[s]).collect();
                let ds: Vec<f64> = part.sub.disturbances.iter().map(|&j| d_meas[j]).collect();
                let bound = part.live.problem.disturbance.at_point(&part.live.problem.grid, &xs);
                if part.contraction.observe(value[i], &xs, &ds, &bound, 1e-9) {
                    part.contractions += 1;
                    contracted = true;
                    outside[i] = true;
                    // Can an update land before this disturbance, held, carries the state
                    // out? The next one starts when the one in flight ends.
                    if config.filter.best_effort && part.best_effort.cause().is_none() {
                        let busy = part.pending.as_ref().map_or(0.0, |p| p.lands_at - t);
                        let within = busy + part.expected_latency;
                        let now: Vec<f64> = part.sub.states.iter().map(|&s| x[s]).collect();
                        if out_of_time(&part.system, &part.live, &now, &ds, within, dt)? {
                            part.best_effort.engage(Cause::OutOfTime, part.live.clone(), t);
                        }
                    }
                }
            }
            let sample = ([mid[0], mid[4], mid[8]], [d_meas[0], d_meas[1], d_meas[2]]);
            samples.push(index, sample, |i| parts.iter().any(|p| p.contraction.awaits_release(i)));
        }
        let scheduled = k > 0 && k % refit_stride == 0;
        let idle = parts.iter().all(|p| p.pending.is_none() && !p.online.busy());
        if (contracted || scheduled) && idle && samples.len() >= 2 {
            let trigger = if contracted { "contraction" } else { "schedule" };
            let mut slowest: f64 = 0.0;
            let snapshot = samples.snapshot();
            // Every subsystem's update starts before any is waited for: they run in parallel.
            for part in parts.iter_mut() {
                let (data, settings, options, seed, sub, ranges) = (
                    snapshot.samples.clone(),
                    learning.clone(),
                    config.gp.clone(),
                    run.seed,
                    part.sub.clone(),
                    ranges.clone(),
                );
                part.online.request(trigger, move |p: &Problem| {
                    learned_bound(&data, &settings, &options, seed, &sub, &ranges, p)
                });
            }
            for part in parts.iter_mut() {
                for event in part.online.wait() {
                    match event {
                        Event::Swapped(r) => {
                            part.expected_latency = run.clock.latency(&r, learning.seconds_per_step);
                            let lands_at = t + part.expected_latency;
                            slowest = slowest.max(r.bound_seconds + r.solve_seconds);
                            rows.push(UpdateRow {
                                subsystem: part.sub.name.clone(),
                                trigger: r.trigger.clone(),
                                t_start: t,
                                t_end: lands_at,
                                seconds: r.solve_seconds,
                                bound_seconds: r.bound_seconds,
                                steps: r.steps,
                                safe_fraction: r.safe_fraction,
                                failed: false,
                                no_safe_set: false,
                                why: String::new(),
                                data: snapshot.indices.clone(),
                                pinned: snapshot.pinned,
                                released: false,
                            });
                            part.pending = Some(Pending {
                                lands_at,
                                live: part.online.live(),
                                data: snapshot.indices.clone(),
                                row: rows.len() - 1,
                                empty: false,
                            });
                        }
                        // The verdict lands when its march would have: best effort waits
                        // for it as the vehicle would.
                        Event::NoSafeSet(e) => {
                            let (verdict, ready) = run.clock.latency_of_empty(&e, learning.seconds_per_step);
                            part.expected_latency = ready;
                            let lands_at = t + ready;
                            rows.push(UpdateRow {
                                subsystem: part.sub.name.clone(),
                                trigger: e.trigger.clone(),
                                t_start: t,
                                // The verdict; best effort begins at `lands_at`, when its value is ready.
                                t_end: t + verdict,
                                seconds: e.solve_seconds,
                                bound_seconds: e.bound_seconds,
                                steps: e.steps,
                                safe_fraction: 0.0,
                                failed: true,
                                no_safe_set: true,
                                why: e.error.to_string(),
                                data: snapshot.indices.clone(),
                                pinned: snapshot.pinned,
                                released: false,
                            });
                            part.pending = Some(Pending {
                                lands_at,
                                // Without best effort the verdict is all that lands.
                                live: e.value.clone().unwrap_or_else(|| part.live.clone()),
                                data: snapshot.indices.clone(),
                                row: rows.len() - 1,
                                empty: true,
                            });
                        }
                        Event::Failed { trigger, error } => {
                            rows.push(UpdateRow {
                                subsystem: part.sub.name.clone(),
                                trigger,
                                t_start: t,
                                t_end: t,
                                seconds: 0.0,
                                bound_seconds: 0.0,
                                steps: 0,
                                safe_fraction: f64::NAN,
                                failed: true,
                                no_safe_set: error.kind == hjr::ErrorKind::NoSafeSet,
                                why: error.to_string(),
                                data: Vec::new(),
                                pinned: 0,
                                released: false,
                            });
                        }
                        Event::Cold(_) => {}
                    }
                }
            }
            round_seconds.push(slowest);
        }
        log.push(Step {
            t,
            x,
            u: step_u,
            u_perf,
            reference: p_ref,
            wind: gust,
            value,
            level,
            overridden,
            outside,
            safe_lo,
            safe_hi,
            d_meas: [d_meas[0], d_meas[1], d_meas[2]],
            d_lo,
            d_hi,
            best_effort: flown_best_effort,
            escape: escaping,
        });
        if k % 100 == 0 {
            progress(t, run.duration);
        }
    }
    let rmse = |steps: &mut dyn Iterator<Item = &Step>| {
        let (sum, n) = steps.fold((0.0, 0usize), |(s, n), st| {
            let e: f64 = [0usize, 4, 8].iter().zip(&st.reference).map(|(&k, r)| (st.x[k] - r).powi(2)).sum();
            (s + e, n + 1)
        });
        if n == 0 {
            f64::NAN
        } else {
            (sum / n as f64).sqrt()
        }
    };
    let per = |f: &dyn Fn(&Part) -> usize| -> [usize; 3] {
        let mut out = [0; 3];
        parts.iter().enumerate().take(3).for_each(|(i, p)| out[i] = f(p));
        out
    };
    let contractions_per_subsystem = per(&|p| p.contractions);
    let overrides = per(&|p| p.overrides);
    let summary = Summary {
        violations,
        contractions: contractions_per_subsystem.iter().sum(),
        contractions_per_subsystem,
        override_fraction: overrides.map(|o| o as f64 / log.len().max(1) as f64),
        margin_needed: {
            let mut out = [0.0; 3];
            parts.iter().enumerate().take(3).for_each(|(i, p)| out[i] = p.margin_needed);
            out
        },
        update_seconds_mean: if round_seconds.is_empty() {
            f64::NAN
        } else {
            round_seconds.iter().sum::<f64>() / round_seconds.len() as f64
        },
        update_seconds_max: round_seconds.iter().copied().fold(f64::NAN, f64::max),
        updates: round_seconds.len(),
        failed_updates: rows.iter().filter(|r| r.failed).count(),
        no_safe_set_updates: rows.iter().filter(|r| r.no_safe_set).count(),
        first_no_safe_set_at: rows.iter().find(|r| r.no_safe_set).map(|r| r.t_end),
        first_violation_at: first_violation,
        best_effort_steps: per(&|p| p.best_effort.steps),
        best_effort_from: parts.iter().filter_map(|p| p.best_effort.first).map(|f| f.0).min_by(f64::total_cmp),
        best_effort_cause: parts
            .iter()
            .filter_map(|p| p.best_effort.first)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|f| f.1),
        escape_steps,
        escape_from,
        unmoved_updates: rows.iter().filter(|r| !r.failed && r.steps == 0).count(),
        landed_per_subsystem: per(&|p| p.landed),
        clock: run.clock,
        pinned_samples_max: samples.pinned_most(),
        rmse_before_wind: rmse(&mut log.iter().filter(|s| s.t < wind.start_time)),
        rmse_after_wind: rmse(&mut log.iter().filter(|s| s.t >= wind.start_time)),
        steps: log.len(),
        wall_seconds: wall.elapsed().as_secs_f64(),
    };
    let room = [0usize, 4, 8].map(|k| room_extent(shape, k, &ranges));
    Ok(Outcome {
        steps: log,
        updates: rows,
        live_shares,
        summary,
        room,
        wind_start: wind.start_time,
        wind_corner: wind.corner,
        escape_altitude: escape.map(|e| e.altitude),
    })
}

/// The extent of the constraint set along state `k` with the other states at the middle of
/// the grid's range, sampled finely over it; the grid's range where that misses the set.
fn room_extent(shape: &dyn Shape, k: usize, ranges: &[(f64, f64)]) -> (f64, f64) {
    let mut x: Vec<f64> = ranges.iter().map(|&(lo, hi)| 0.5 * (lo + hi)).collect();
    let (lo, hi) = ranges[k];
    let inside: Vec<f64> = (0..=4000)
        .map(|i| lo + (hi - lo) * i as f64 / 4000.0)
        .filter(|&p| {
            x[k] = p;
            shape.value(&x) <= 0.0
        })
        .collect();
    match (inside.first(), inside.last()) {
        (Some(&a), Some(&b)) => (a, b),
        _ => (lo, hi),
    }
}

/// Whether a config table is the 10-D demo's (`experiment = "quad10d"`).
pub fn is_quad10d(table: &toml::Table) -> bool {
    table.get("experiment").and_then(|v| v.as_str()) == Some("quad10d")
}

/// The config's path-relative reading, for the CLI.
pub fn read(path: &Path, overrides: &[String]) -> Result<Quad10DConfig> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let table = hjr::app::config::parse_table(&text)?;
    Quad10DConfig::from_table(table, overrides)
}
