//! `hjr learn` configs: the vehicle's safety analysis (an `hjr solve` config), the run, the
//! filter, the wind, the reference, the controller and how disturbances are learned.

use crate::controller::ControllerSpec;
use crate::reference::Reference;
use crate::wind::Wind;
use hjr::safety::contraction::Release;
use hjr::solve::warm_start::OnTighter;
use hjr::{Error, Result};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnConfig {
    pub name: String,
    /// The safety analysis: an `hjr solve` config in viability mode (path relative to the
    /// working directory), with `--set`-style overrides.
    pub safety: PathBuf,
    #[serde(default)]
    pub safety_set: Vec<String>,
    pub run: Run,
    #[serde(default)]
    pub filter: Filter,
    pub wind: Wind,
    #[serde(default)]
    pub reference: Reference,
    pub controller: Box<dyn ControllerSpec>,
    #[serde(default)]
    pub reward: Reward,
    #[serde(default)]
    pub learning: Learning,
}

/// What a learning controller is paid each control step:
/// `−(tracking·(z − ref)² + velocity·(vz − ref')² + intervention·(u − u_perf)² +
/// override·[the filter overrode])` at the state the step ended in, where `ref'` is the
/// reference's rate of change, `u` what the filter applied and `u_perf` what the controller
/// proposed: the last two terms teach it to stay where the filter leaves it alone.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reward {
    #[serde(default = "unit")]
    pub tracking: f64,
    #[serde(default = "tenth")]
    pub velocity: f64,
    #[serde(default = "unit")]
    pub intervention: f64,
    #[serde(default = "three_tenths", rename = "override")]
    pub overridden: f64,
}

impl Default for Reward {
    fn default() -> Self {
        Reward { tracking: unit(), velocity: tenth(), intervention: unit(), overridden: three_tenths() }
    }
}

impl Reward {
    pub fn of(&self, obs: &crate::controller::Observation, applied: f64, proposed: f64, overridden: bool) -> f64 {
        -(self.tracking * (obs.z - obs.reference).powi(2)
            + self.velocity * (obs.vz - obs.reference_rate).powi(2)
            + self.intervention * (applied - proposed).powi(2)
            + self.overridden * overridden as u8 as f64)
    }
}

fn unit() -> f64 {
    1.0
}
fn three_tenths() -> f64 {
    0.3
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Run {
    /// Simulated seconds.
    pub duration: f64,
    #[serde(default = "hundredth")]
    pub control_period: f64,
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub clock: Clock,
    /// RK4 steps per control period.
    #[serde(default = "four")]
    pub substeps: usize,
    /// The altitude and speed the vehicle starts at.
    #[serde(default = "start")]
    pub start: [f64; 2],
    /// A study that expects violations (a wind stronger than the control): `hjr learn` then
    /// exits 0 with them; otherwise a run with violations exits 1.
    #[serde(default)]
    pub expect_violations: bool,
}

fn hundredth() -> f64 {
    0.01
}
fn four() -> usize {
    4
}
fn start() -> [f64; 2] {
    [1.5, 0.0]
}

/// When an update lands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Clock {
    /// The simulation runs as fast as it can; an update lands `steps · seconds_per_step`
    /// simulated seconds after its request (its work still really runs, and is timed).
    /// Bit-identical runs for a seed.
    #[default]
    Deterministic,
    /// The simulation runs as fast as it can; an update lands its measured latency (GP work
    /// and solve, wall clock) after its request: what this machine would give a robot, on a
    /// grid whose step time no `seconds_per_step` was measured for. Not bit-identical.
    Measured,
    /// Control steps are paced to the wall clock and updates land when they finish, as on a
    /// robot.
    Realtime,
}

impl Clock {
    /// Simulated seconds from an update's request to its landing, for the clocks that do not
    /// pace the loop (`Realtime` lands whenever the update finishes: its latency too).
    pub fn latency(self, update: &hjr::safety::online::UpdateReport, seconds_per_step: f64) -> f64 {
        match self {
            Clock::Deterministic => update.steps as f64 * seconds_per_step,
            Clock::Measured | Clock::Realtime => update.latency_seconds,
        }
    }

    /// The same for an update whose set came out empty: when its verdict is known (its
    /// first march's end) and when its best-effort value is ready (its second march's end).
    pub fn latency_of_empty(self, update: &hjr::safety::online::Exhausted, seconds_per_step: f64) -> (f64, f64) {
        match self {
            Clock::Deterministic => (
                (update.steps - update.best_effort_steps) as f64 * seconds_per_step,
                update.steps as f64 * seconds_per_step,
            ),
            Clock::Measured | Clock::Realtime => (update.verdict_seconds, update.latency_seconds),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Filter {
    #[serde(default)]
    pub rule: FilterRule,
    /// Switch: the filter engages at `V ≥ L − margin`; QP: the band it is active in.
    #[serde(default = "tenth")]
    pub margin: f64,
    /// Fly best effort (`hjr::safety::best_effort`) while the value function in force is
    /// known to be unsound for the data: an update found no safe set, or no update can land
    /// before a measured disturbance carries the state out. `false`: fly on the value in
    /// force with its contracted level whatever the data say (for comparisons; the run
    /// still names the empty sets).
    #[serde(default = "yes")]
    pub best_effort: bool,
}

fn yes() -> bool {
    true
}

impl Default for Filter {
    fn default() -> Self {
        Filter { rule: FilterRule::default(), margin: tenth(), best_effort: true }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FilterRule {
    #[default]
    Switch,
    Qp,
}

fn tenth() -> f64 {
    0.1
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Learning {
    /// Measurements averaged per GP sample (a moving average over control periods).
    #[serde(default = "five")]
    pub window: usize,
    /// Seconds between GP samples.
    #[serde(default = "twentieth")]
    pub sample_every: f64,
    /// Seconds between scheduled updates (besides those a contraction triggers).
    #[serde(default = "ten")]
    pub refit_every: f64,
    /// The GP keeps at most this many of the newest samples.
    #[serde(default = "three_hundred")]
    pub max_samples: usize,
    /// Learned bound: mean ± confidence·std.
    #[serde(default = "three")]
    pub confidence: f64,
    /// The learned interval is never narrower.
    #[serde(default = "tenth")]
    pub min_width: f64,
    /// The bound outside the data (and before any): `[-prior, prior]`.
    #[serde(default = "prior")]
    pub prior: f64,
    /// The GP's hyper-parameters are refitted every this many updates; between, it
    /// re-conditions on the new samples with the last ones.
    #[serde(default = "ten_updates")]
    pub refit_hyper_every: usize,
    /// Warm starts after a tighter bound.
    #[serde(default = "relax")]
    pub on_tighter: OnTighter,
    /// When a landed update gives a contracted level back: `"learned"` (its data held every
    /// measurement that left the bound; the summary counts those its bound still leaves
    /// outside) or `"covered"` (its bound holds them all).
    #[serde(default)]
    pub release: Release,
    /// Deterministic clock: simulated seconds an update's solve takes per time step.
    #[serde(default = "per_step")]
    pub seconds_per_step: f64,
}

impl Default for Learning {
    fn default() -> Self {
        Learning {
            window: five(),
            sample_every: twentieth(),
            refit_every: ten(),
            max_samples: three_hundred(),
            confidence: three(),
            min_width: tenth(),
            prior: prior(),
            refit_hyper_every: ten_updates(),
            on_tighter: relax(),
            release: Release::default(),
            seconds_per_step: per_step(),
        }
    }
}

fn ten_updates() -> usize {
    10
}
fn five() -> usize {
    5
}
fn twentieth() -> f64 {
    0.05
}
fn ten() -> f64 {
    10.0
}
fn three_hundred() -> usize {
    300
}
fn three() -> f64 {
    3.0
}
fn prior() -> f64 {
    0.3
}
fn relax() -> OnTighter {
    OnTighter::Relax
}
fn per_step() -> f64 {
    5e-4
}

/// A config table with `--set` overrides applied, deserialized; errors name the key.
pub(crate) fn deserialize<T: serde::de::DeserializeOwned>(mut table: toml::Table, overrides: &[String]) -> Result<T> {
    hjr::app::config::apply_overrides(&mut table, overrides)?;
    serde_path_to_error::deserialize(toml::Value::Table(table)).map_err(|e| {
        let key = e.path().to_string();
        let key = if key == "." { String::new() } else { key };
        Error::input(key, hjr::app::config::plain_message(e.into_inner().message()))
    })
}

pub(crate) fn positive(key: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::input(key, format!("expected a finite number > 0, got {v}")))
    }
}

/// The checks every loop's `[run]` timing and `[filter]` share.
pub(crate) fn validate_timing(duration: f64, control_period: f64, substeps: usize, margin: f64) -> Result<()> {
    positive("run.duration", duration)?;
    positive("run.control_period", control_period)?;
    if control_period > duration {
        return Err(Error::input("run.control_period", "expected a control period shorter than run.duration"));
    }
    if substeps == 0 {
        return Err(Error::input("run.substeps", "expected at least 1 RK4 step per control period"));
    }
    positive("filter.margin", margin)
}

impl Learning {
    pub(crate) fn validate(&self) -> Result<()> {
        if self.refit_hyper_every == 0 {
            return Err(Error::input("learning.refit_hyper_every", "expected at least 1"));
        }
        if self.window == 0 || self.max_samples < 2 {
            return Err(Error::input("learning.window", "expected window >= 1 and max_samples >= 2"));
        }
        positive("learning.sample_every", self.sample_every)?;
        positive("learning.refit_every", self.refit_every)?;
        positive("learning.confidence", self.confidence)?;
        positive("learning.prior", self.prior)?;
        positive("learning.seconds_per_step", self.seconds_per_step)?;
        if !(self.min_width.is_finite() && self.min_width >= 0.0) {
            return Err(Error::input("learning.min_width", "expected a width >= 0"));
        }
        Ok(())
    }
}

impl LearnConfig {
    /// Reads a config with `--set` overrides; every error names its key.
    pub fn from_file(path: &Path, overrides: &[String]) -> Result<LearnConfig> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let table = hjr::app::config::parse_table(&text).map_err(|mut e| {
            e.key = path.display().to_string();
            e
        })?;
        let config: LearnConfig = deserialize(table, overrides)?;
        config.validate()?;
        Ok(config)
    }

    fn validate(&self) -> Result<()> {
        let r = &self.run;
        validate_timing(r.duration, r.control_period, r.substeps, self.filter.margin)?;
        for (key, w) in [
            ("reward.tracking", self.reward.tracking),
            ("reward.velocity", self.reward.velocity),
            ("reward.intervention", self.reward.intervention),
            ("reward.override", self.reward.overridden),
        ] {
            if !(w.is_finite() && w >= 0.0) {
                return Err(Error::input(key, format!("expected a finite weight >= 0, got {w}")));
            }
        }
        self.wind.validate(r.duration)?;
        // A controller's settings are checked by building one (cheap: no training yet).
        self.controller.build(r.seed)?;
        self.reference.validate()?;
        self.learning.validate()
    }
}
