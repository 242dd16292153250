//! One run of the safe-learning loop on the vertical quadrotor.
//!
//! Each control step (100 Hz by default): the controller proposes a thrust, the safety
//! filter on the live value function passes or corrects it, the simulator integrates the
//! true dynamics with the (hidden) wind for one period, and the loop measures the
//! disturbance from the two states (`hjr::safety::measure`). A measurement outside the
//! live bound contracts the level; GP samples are taken every `sample_every` seconds; an
//! update (GP fit → bound on the grid → warm-started solve) is requested on a schedule and
//! when the level contracts, runs on its own thread, and lands without stopping control.

use crate::config::{Clock, FilterRule, LearnConfig};
use crate::controller::Observation;
use crate::window::SampleWindow;
use hjr::app::config::Config;
use hjr::gp::model::{Component, GaussianProcessModel, Prior, Support};
use hjr::gp::{GaussianProcess, Hyper, Samples, Settings};
use hjr::model::shape::Shape;
use hjr::numerics::field::DisturbanceBounds;
use hjr::numerics::rng::SplitMix as Rng;
use hjr::safety::best_effort::{out_of_time, BestEffort, Cause};
use hjr::safety::contraction::{Contraction, Landing};
use hjr::safety::control::SafetyController;
use hjr::safety::filter::{Filtered, SafetyFilter};
use hjr::safety::measure::DisturbanceMeter;
use hjr::safety::online::{Event, Live, OnlineSafety};
use hjr::{Error, Problem, Result, Silent, System};
use serde::Serialize;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// One control step of the log.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub t: f64,
    pub z: f64,
    pub vz: f64,
    pub reference: f64,
    pub u_perf: f64,
    pub u: f64,
    pub overridden: bool,
    pub value: f64,
    pub level: f64,
    pub d_meas: f64,
    pub d_lo: f64,
    pub d_hi: f64,
    pub wind: f64,
    /// The altitudes the live set `{V ≤ level}` spans at the current vertical speed.
    pub z_safe_lo: f64,
    pub z_safe_hi: f64,
    /// Flown in best effort (`hjr::safety::best_effort`): `u` is the best-effort value's
    /// safety input, whatever the performance input.
    pub best_effort: bool,
}

/// One update of the safe set.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateRow {
    pub t_start: f64,
    pub t_end: f64,
    pub seconds: f64,
    pub method: &'static str,
    pub steps: usize,
    pub safe_fraction: f64,
    pub trigger: String,
    /// Why a failed update failed (empty otherwise).
    pub why: String,
    /// Warm rows: the indices (among all measurements sampled) of the samples the update's
    /// GP was fitted to, oldest first; empty on the others.
    pub data: Vec<usize>,
    /// Of those, how many a window of the newest `learning.max_samples` would have dropped:
    /// pinned, their measurement having left the bound with no release since.
    pub pinned: usize,
    /// Whether its landing gave a contracted level back.
    pub released: bool,
}

/// The run's figures (`summary.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Summary {
    /// Control steps that ended outside the constraint set.
    pub violations: usize,
    /// When the first control step that ended outside the constraint set ended (none: no
    /// violation).
    pub first_violation_at: Option<f64>,
    /// Updates whose set came out empty (the learned bound left no safe set), and when the
    /// first of them ended.
    pub no_safe_set_updates: usize,
    pub first_no_safe_set_at: Option<f64>,
    /// Control steps flown in best effort, when it first engaged and why (`no_safe_set`,
    /// `out_of_time`), and how many times it engaged.
    pub best_effort_steps: usize,
    pub best_effort_from: Option<f64>,
    pub best_effort_cause: Option<hjr::safety::best_effort::Cause>,
    pub best_effort_engagements: usize,
    pub override_fraction_first_tenth: f64,
    pub override_fraction_last_tenth: f64,
    /// Tracking RMSE over the first and last tenth of training (before the wind shift).
    pub rmse_early: f64,
    pub rmse_late: f64,
    /// Mean seconds of the warm-started and of the cold solves of the same bounds.
    pub update_seconds_warm: f64,
    pub update_seconds_cold: f64,
    /// Median seconds from an update's request to its value function being live (wall clock,
    /// GP work included).
    pub update_latency_median: f64,
    pub updates: usize,
    pub failed_updates: usize,
    pub contractions: usize,
    /// Releases of the level (`learning.release = "learned"`) whose new bound still left
    /// measurements outside, summed over those measurements: the learned bound treats them
    /// as noise. 0 under `"covered"`.
    pub released_uncovered: usize,
    /// The most samples the GP's data held at once past the newest `learning.max_samples`:
    /// those whose measurement had left the bound and that no update had released yet are
    /// kept (pinned), so that the update that releases the level has learned them.
    pub pinned_samples_max: usize,
    /// The most one control period can move `V` near the switch's edge, over every value
    /// function the run flew on: `filter.margin` below it is flagged.
    pub margin_needed: f64,
    pub steps: usize,
    pub wall_seconds: f64,
}

/// Everything a run produced.
pub struct Outcome {
    pub steps: Vec<Step>,
    /// The lowest and highest altitude of the constraint set at rest (for figures).
    pub constraint_altitudes: (f64, f64),
    pub updates: Vec<UpdateRow>,
    /// The safe sets the vehicle flew on: the initial one, then one per landing.
    pub live_sets: Vec<LiveSet>,
    pub summary: Summary,
}

/// A safe set the vehicle flew on from time `t` (for figures): its share of the grid's nodes
/// (`V ≤ 0`) and its disturbance bound along the grid's altitude nodes (at `vz = 0`; the GP
/// reads the altitude).
#[derive(Debug, Clone, PartialEq)]
pub struct LiveSet {
    pub t: f64,
    pub safe_fraction: f64,
    pub z: Vec<f64>,
    pub d_lo: Vec<f64>,
    pub d_hi: Vec<f64>,
}

impl LiveSet {
    fn of(live: &hjr::safety::online::Live, t: f64) -> LiveSet {
        let grid = &live.problem.grid;
        let z = grid.axis_coordinates(0);
        let (d_lo, d_hi) = z
            .iter()
            .map(|&z| {
                let bound = live.problem.disturbance.at_point(grid, &[z, 0.0]);
                (-bound.support_value(&[-1.0]), bound.support_value(&[1.0]))
            })
            .unzip();
        let inside = live.values.iter().filter(|&&v| v <= 0.0).count();
        LiveSet { t, safe_fraction: inside as f64 / live.values.len().max(1) as f64, z, d_lo, d_hi }
    }
}

/// The altitudes of the grid's `z` nodes where `V(z, vz) ≤ level` (NaN when none).
fn safe_altitudes(safety: &SafetyController, vz: f64, level: f64) -> (f64, f64) {
    let zs = safety.grid.axis_coordinates(0);
    let inside: Vec<f64> = zs.into_iter().filter(|&z| safety.value(&[z, vz]) <= level).collect();
    match (inside.first(), inside.last()) {
        (Some(&lo), Some(&hi)) => (lo, hi),
        _ => (f64::NAN, f64::NAN),
    }
}

/// The loop's first value function: a converged viability solve, or an error (one cut off
/// by the horizon may hold states the kernel does not); with its steps and seconds.
pub(crate) fn solve_initial(system: &System, problem: &Problem) -> Result<(Vec<f64>, usize, f64)> {
    let outcome = system.solve(problem, None, &mut Silent)?;
    if !outcome.converged {
        return Err(Error::input(
            "safety",
            format!(
                "{}: the initial safety solve did not converge by solve.horizon = {} ({} steps); its set could be \
                 too large to fly on: raise solve.horizon or solve.tolerance in the safety config",
                problem.name, problem.stop.horizon, outcome.steps
            ),
        ));
    }
    Ok((outcome.values.to_f64(), outcome.steps, outcome.seconds))
}

/// One classical Runge–Kutta step of `h` seconds of the true dynamics.
pub(crate) fn rk4(system: &System, x: &mut [f64], u: &[f64], d: &[f64], h: f64) {
    let n = x.len();
    let rate = |y: &[f64]| {
        let mut out = vec![0.0; n];
        system.rate(y, u, d, &mut out);
        out
    };
    let k1 = rate(x);
    let y: Vec<f64> = (0..n).map(|i| x[i] + 0.5 * h * k1[i]).collect();
    let k2 = rate(&y);
    let y: Vec<f64> = (0..n).map(|i| x[i] + 0.5 * h * k2[i]).collect();
    let k3 = rate(&y);
    let y: Vec<f64> = (0..n).map(|i| x[i] + h * k3[i]).collect();
    let k4 = rate(&y);
    (0..n).for_each(|i| x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
}

/// The hyper-parameters of the last full fit, and how many updates have re-used them.
type HyperStore = Arc<Mutex<Option<(Hyper, usize)>>>;

/// The GP-learned bound on `problem`'s grid from `samples` (altitude, measured `d`). The
/// hyper-parameters are refitted every `refit_hyper_every` updates (and at the first);
/// between, the GP re-conditions on the new samples with the last ones (`O(n³)` once, no
/// likelihood search): the update's latency is then the solve's, not the fit's.
fn learned_bound(
    samples: &[(f64, f64)],
    learning: &crate::config::Learning,
    seed: u64,
    hyper: &HyperStore,
    problem: &Problem,
) -> Result<DisturbanceBounds> {
    let mut s = Samples::new(1);
    for &(z, d) in samples {
        s.push(&[z], d, 0.0)?;
    }
    // The loop's window chose the data (pinned samples first, the oldest): the GP conditions
    // on all of them, rather than cutting its own window of the newest.
    let settings =
        Settings { confidence: learning.confidence, max_samples: samples.len().max(1), seed, ..Settings::default() };
    // One update runs at a time, so holding the store through the fit blocks no one; a fit
    // that panicked left the store as it was, so a poisoned lock is still good.
    let mut store = hyper.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let gp = match store.clone() {
        Some((h, used)) if used < learning.refit_hyper_every => {
            *store = Some((h.clone(), used + 1));
            GaussianProcess::with_hyper(&s, settings.clone(), h)?
        }
        _ => {
            let gp = GaussianProcess::fit(&s, settings.clone())?;
            *store = Some((gp.hyper.clone(), 1));
            gp
        }
    };
    drop(store);
    let model = GaussianProcessModel {
        prior: Prior { lo: vec![-learning.prior], hi: vec![learning.prior] },
        data: None,
        inputs: None,
        components: vec![Component::fitted(0, vec![0], Arc::new(gp))],
        min_width: learning.min_width,
        support_margin: 0.5,
        support: Support::Box,
        projection_resolution: 32.0,
        settings,
    };
    DisturbanceBounds::of(&model, &problem.grid)
}

/// An update that has been solved and waits for its modelled landing time.
struct Pending {
    lands_at: f64,
    live: Arc<Live>,
    /// The indices of the measurements the update's GP data held.
    data: Vec<usize>,
    /// Its warm row in the ledger.
    row: usize,
    /// The update found no safe set: `live` is its march's last value, for best effort.
    empty: bool,
}

/// How far one control period can move `V` where the switch is about to engage (grid nodes
/// with `−2·margin ≤ V ≤ 0`): a margin below it can let the state cross the level between
/// two checks.
pub(crate) fn margin_needed(system: &System, live: &Live, margin: f64, dt: f64) -> Result<f64> {
    let safety = SafetyController::new(system, &live.problem, &live.values);
    let grid = &live.problem.grid;
    let mut x = vec![0.0; grid.ndim()];
    let mut most: f64 = 0.0;
    for (n, &v) in live.values.iter().enumerate() {
        if (-2.0 * margin..=0.0).contains(&v) {
            grid.node(n, &mut x);
            most = most.max(safety.value_rate_bound(&x)? * dt);
        }
    }
    Ok(most)
}

/// Whether the loop can fly the safety config's model: the vertical vehicle `(z, vz)` its
/// wind, reference and controllers are written for, a control set that holds the thrusts
/// `[0, 1]` its controllers propose (the filter passes them unchanged inside the set), a
/// start inside the constraint and the grid, and a reference the constraint allows at rest.
fn flyable(config: &LearnConfig, system: &System, problem: &Problem, shape: &dyn Shape) -> Result<()> {
    let dims = system.dims();
    if (dims.state, dims.control, dims.disturbance) != (2, 1, 1) {
        return Err(Error::input(
            "safety",
            format!("expected a vertical vehicle (2 states, 1 control, 1 disturbance), got {dims:?}"),
        ));
    }
    let names = system.state_names();
    if names != ["z", "vz"] {
        return Err(Error::input(
            "safety",
            format!(
                "expected the vertical vehicle's states (z, vz), which the loop's wind, reference and controllers \
                 read as altitude and vertical speed; {} has ({})",
                config.safety.display(),
                names.join(", ")
            ),
        ));
    }
    if !(system.control().contains(&[0.0], 1e-9) && system.control().contains(&[1.0], 1e-9)) {
        return Err(Error::input(
            "safety",
            format!(
                "expected a control set that holds the thrusts 0 to 1 the loop's controllers propose, got {:?}",
                system.control()
            ),
        ));
    }
    let start = config.run.start;
    let grid = &problem.grid;
    let on_grid = (0..2).all(|k| (grid.lo()[k]..=grid.hi()[k]).contains(&start[k]));
    if !on_grid || shape.value(&start) > 0.0 {
        return Err(Error::input(
            "run.start",
            format!(
                "expected a start inside the constraint set and the grid of {}, got {start:?}",
                config.safety.display()
            ),
        ));
    }
    for (key, z) in [("reference.low", config.reference.low), ("reference.high", config.reference.high)] {
        if !(z.is_finite() && shape.value(&[z, 0.0]) <= 0.0) {
            return Err(Error::input(
                key,
                format!(
                    "expected an altitude the constraint set of {} holds at rest, got {z}",
                    config.safety.display()
                ),
            ));
        }
    }
    Ok(())
}

/// Whether `live`'s bound holds the disturbance `d` measured at `x`.
fn covers(live: &Live, x: &[f64], d: &[f64]) -> bool {
    live.problem.disturbance.at_point(&live.problem.grid, x).contains(d, 1e-9)
}

/// Runs the loop. `progress` is told the simulated time now and then.
pub fn run(config: &LearnConfig, progress: &mut dyn FnMut(f64, f64)) -> Result<Outcome> {
    let wall = Instant::now();
    let within = |e: Error| {
        if e.key.is_empty() || e.key == config.safety.display().to_string() {
            Error { key: "safety".into(), message: format!("{}: {}", config.safety.display(), e.message), ..e }
        } else {
            Error { message: format!("{} (in the safety config {})", e.message, config.safety.display()), ..e }
        }
    };
    let safety = Config::from_file(&config.safety, &config.safety_set).map_err(within)?;
    let shape: &dyn Shape = safety
        .constraint
        .as_deref()
        .ok_or_else(|| Error::input("safety", "expected a viability config (with a [constraint])"))?;
    let (system, problem) = safety.resolve().map_err(within)?;
    flyable(config, &system, &problem, shape)?;
    let (values, initial_steps, initial_seconds) = solve_initial(&system, &problem)?;
    let at_start = problem.grid.interpolate(&values, &config.run.start);
    if at_start > 0.0 {
        return Err(Error::input(
            "run.start",
            format!(
                "expected a start inside the safe set of {}, but V({:?}) = {at_start:.4} > 0: from there no input \
                 keeps the vehicle in the constraint set",
                config.safety.display(),
                config.run.start
            ),
        ));
    }
    let mut online = OnlineSafety::new(system.clone(), problem.clone(), values, true, config.learning.on_tighter)?;
    online.best_effort_margin = config.filter.best_effort.then_some(config.filter.margin);
    let mut live = online.live();
    let mut live_sets = vec![LiveSet::of(&live, 0.0)];
    let mut needed = margin_needed(&system, &live, config.filter.margin, config.run.control_period)?;
    let filter = match config.filter.rule {
        FilterRule::Switch => SafetyFilter::switch(config.filter.margin),
        FilterRule::Qp => SafetyFilter::minimally_invasive(config.filter.margin),
    };
    let (run, learning, wind) = (&config.run, &config.learning, &config.wind);
    let mut controller = config.controller.build(run.seed)?;
    let mut rng = Rng::new(run.seed ^ 0x57_1D);
    let mut meter = DisturbanceMeter::new(learning.window)?;
    let mut contraction = Contraction::default();
    let mut contractions = 0usize;
    let mut samples: SampleWindow<(f64, f64)> = SampleWindow::new(learning.max_samples);
    let mut pending: Option<Pending> = None;
    let mut in_flight: Option<(Vec<usize>, usize)> = None; // realtime: solving, on these data (and pinned)
    let mut log = Vec::new();
    let mut ledger = Ledger::default();
    let dt = run.control_period;
    let periods = (run.duration / dt).round() as usize;
    let sample_stride = ((learning.sample_every / dt).round() as usize).max(1);
    let refit_stride = ((learning.refit_every / dt).round() as usize).max(1);
    let mut x = run.start.to_vec();
    let mut violations = 0;
    let mut first_violation: Option<f64> = None;
    let hyper: HyperStore = Arc::new(Mutex::new(None));
    let mut best_effort = BestEffort::default();
    // How long an update takes from request to landing: the latest one's, the initial
    // solve's before any.
    let mut expected_latency = match run.clock {
        Clock::Deterministic => initial_steps as f64 * learning.seconds_per_step,
        Clock::Measured | Clock::Realtime => initial_seconds,
    };
    for k in 0..periods {
        let t = k as f64 * dt;
        // Updates land: modelled time (deterministic) or whenever they finish (realtime).
        if let Some(p) = pending.take_if(|p| t >= p.lands_at) {
            if p.empty {
                if online.best_effort_margin.is_some() {
                    best_effort.engage(Cause::NoSafeSet, p.live, t);
                }
            } else {
                live = p.live;
                live_sets.push(LiveSet::of(&live, t));
                needed = needed.max(margin_needed(&system, &live, config.filter.margin, dt)?);
                let landing = contraction.land(learning.release, p.data.as_slice(), |x, d| covers(&live, x, d));
                ledger.landed(p.row, landing);
                best_effort.landed(&live, landing.released);
            }
        }
        if run.clock == Clock::Realtime {
            for event in online.poll() {
                // A failed update ends too: the loop may request the next one.
                let swapped = matches!(event, Event::Swapped(_));
                let ended = swapped || matches!(event, Event::Failed { .. } | Event::NoSafeSet(_));
                if let Event::NoSafeSet(e) = &event {
                    expected_latency = e.latency_seconds;
                    if let Some(value) = &e.value {
                        best_effort.engage(Cause::NoSafeSet, value.clone(), t);
                    }
                }
                if let Event::Swapped(r) = &event {
                    expected_latency = r.latency_seconds;
                }
                let (data, pinned) = if ended { in_flight.take().unwrap_or_default() } else { Default::default() };
                let row = ledger.rows.len();
                ledger.record(event, t);
                // The swap's own event lands it, with the data of the update in flight (a cold
                // recompute's report may come in the same poll, before or after it).
                if swapped {
                    live = online.live();
                    live_sets.push(LiveSet::of(&live, t));
                    needed = needed.max(margin_needed(&system, &live, config.filter.margin, dt)?);
                    let landing = contraction.land(learning.release, data.as_slice(), |x, d| covers(&live, x, d));
                    ledger.fitted(row, data, pinned);
                    ledger.landed(row, landing);
                    best_effort.landed(&live, landing.released);
                }
            }
        }
        let reference = config.reference.at(t);
        let safety_now = SafetyController::new(&system, &live.problem, &live.values);
        let obs = Observation { z: x[0], vz: x[1], reference, reference_rate: config.reference.rate(t) };
        let u_perf = controller.act(&obs)?;
        let flown_best_effort = best_effort.cause().is_some();
        let filtered = match best_effort.input(&system, &x, &live, dt)? {
            Some(u) => Filtered { overridden: (u[0] - u_perf).abs() > 1e-9, u, value: safety_now.value(&x) },
            None => filter.apply(&safety_now, contraction.level(), &x, &[u_perf])?,
        };
        let (mean, std) = wind.distribution(x[0], t);
        let gust = mean + std * rng.normal();
        let before = x.clone();
        for _ in 0..run.substeps {
            rk4(&system, &mut x, &filtered.u, &[gust], dt / run.substeps as f64);
        }
        if !x.iter().all(|v| v.is_finite()) {
            return Err(Error::numerical("the simulated state left the representable range"));
        }
        if shape.value(&x) > 0.0 {
            violations += 1;
            first_violation.get_or_insert(t + dt);
        }
        let d_meas = meter.push(&system, &before, &filtered.u, &x, dt)?[0];
        let mid: Vec<f64> = before.iter().zip(&x).map(|(a, b)| 0.5 * (a + b)).collect();
        let bound = live.problem.disturbance.at_point(&live.problem.grid, &mid);
        let (d_lo, d_hi) = match &bound {
            hjr::model::sets::SetShape::Box { lo, hi } => (lo[0], hi[0]),
            other => (-other.support_value(&[-1.0]), other.support_value(&[1.0])),
        };
        let next = Observation {
            z: x[0],
            vz: x[1],
            reference: config.reference.at(t + dt),
            reference_rate: config.reference.rate(t + dt),
        };
        let reward = config.reward.of(&next, filtered.u[0], u_perf, filtered.overridden);
        controller.learn(&obs, filtered.u[0], reward, &next)?;
        let mut trigger = None;
        if k % sample_stride == 0 && k >= learning.window {
            // The sample and the measurement share their index; one that leaves the bound is
            // pinned in the window until a landing releases it.
            let index = contraction.observed();
            if contraction.observe(filtered.value, &mid, &[d_meas], &bound, 1e-9) {
                contractions += 1;
                trigger = Some("contraction");
                // Can an update land before this disturbance, held, carries the state out?
                // The next one starts when the one in flight ends.
                if config.filter.best_effort && best_effort.cause().is_none() {
                    let busy = pending
                        .as_ref()
                        .map_or(if in_flight.is_some() { expected_latency } else { 0.0 }, |p| p.lands_at - t);
                    let within = busy + expected_latency;
                    if out_of_time(&system, &live, &x, &[d_meas], within, dt)? {
                        best_effort.engage(Cause::OutOfTime, live.clone(), t);
                    }
                }
            }
            samples.push(index, (mid[0], d_meas), |i| contraction.awaits_release(i));
        }
        if trigger.is_none() && k > 0 && k % refit_stride == 0 {
            trigger = Some("schedule");
        }
        let idle = pending.is_none() && in_flight.is_none() && !online.busy();
        if let (Some(trigger), true, true) = (trigger, idle, samples.len() >= 2) {
            let snapshot = samples.snapshot();
            let fitted = (snapshot.indices, snapshot.pinned);
            let (data, settings, seed, store) = (snapshot.samples, learning.clone(), run.seed, hyper.clone());
            online.compare_cold = true;
            if online.request(trigger, move |p: &Problem| learned_bound(&data, &settings, seed, &store, p)) {
                ledger.requested.push((trigger.to_string(), t));
                match run.clock {
                    Clock::Deterministic | Clock::Measured => {
                        let mut landing = None;
                        let mut verdict_at = None;
                        for event in online.wait() {
                            match &event {
                                Event::Swapped(r) => {
                                    let latency = run.clock.latency(r, learning.seconds_per_step);
                                    expected_latency = latency;
                                    landing = Some((t + latency, ledger.rows.len(), online.live(), false));
                                }
                                // The verdict lands when its march would have: best effort
                                // waits for it as the vehicle would.
                                Event::NoSafeSet(e) => {
                                    let (verdict, ready) = run.clock.latency_of_empty(e, learning.seconds_per_step);
                                    expected_latency = ready;
                                    verdict_at = Some(t + verdict);
                                    // Without best effort the verdict is all that lands.
                                    let value = e.value.clone().unwrap_or_else(|| live.clone());
                                    landing = Some((t + ready, ledger.rows.len(), value, true));
                                }
                                _ => {}
                            }
                            ledger.record(event, t);
                        }
                        if let Some((lands_at, row, live, empty)) = landing {
                            // An empty update's row ends at its verdict; best effort begins
                            // when its value is ready.
                            ledger.rows[row].t_end = verdict_at.unwrap_or(lands_at);
                            let (data, pinned) = fitted;
                            if !empty {
                                ledger.fitted(row, data.clone(), pinned);
                            }
                            pending = Some(Pending { lands_at, live, data, row, empty });
                        }
                    }
                    Clock::Realtime => in_flight = Some(fitted),
                }
            }
        }
        let (z_safe_lo, z_safe_hi) = safe_altitudes(&safety_now, x[1], contraction.level());
        log.push(Step {
            t,
            z: x[0],
            vz: x[1],
            reference,
            u_perf,
            u: filtered.u[0],
            overridden: filtered.overridden,
            value: filtered.value,
            level: contraction.level(),
            d_meas,
            d_lo,
            d_hi,
            wind: gust,
            z_safe_lo,
            z_safe_hi,
            best_effort: flown_best_effort,
        });
        if run.clock == Clock::Realtime {
            let ahead = (t + dt) - wall.elapsed().as_secs_f64();
            if ahead > 0.0 {
                std::thread::sleep(std::time::Duration::from_secs_f64(ahead));
            }
        }
        if k % 500 == 0 {
            progress(t, run.duration);
        }
    }
    for event in online.wait() {
        ledger.record(event, run.duration);
    }
    ledger.pinned_most = samples.pinned_most();
    let mut summary =
        summarize(&log, wind.shift_time, violations, &ledger, contractions, needed, wall.elapsed().as_secs_f64());
    summary.first_violation_at = first_violation;
    summary.best_effort_steps = best_effort.steps;
    (summary.best_effort_from, summary.best_effort_cause) =
        best_effort.first.map_or((None, None), |(t, c)| (Some(t), Some(c)));
    summary.best_effort_engagements = best_effort.engagements;
    let inside: Vec<f64> = (0..=2000)
        .map(|i| problem.grid.lo()[0] + (problem.grid.hi()[0] - problem.grid.lo()[0]) * i as f64 / 2000.0)
        .filter(|&z| shape.value(&[z, 0.0]) <= 0.0)
        .collect();
    let constraint_altitudes =
        (inside.first().copied().unwrap_or(f64::NAN), inside.last().copied().unwrap_or(f64::NAN));
    Ok(Outcome { steps: log, constraint_altitudes, updates: ledger.rows, live_sets, summary })
}

/// The updates of a run: when each was requested, its rows, and the figures the summary
/// averages.
#[derive(Default)]
struct Ledger {
    requested: Vec<(String, f64)>,
    rows: Vec<UpdateRow>,
    latencies: Vec<f64>,
    warm: Vec<f64>,
    cold: Vec<f64>,
    failed: usize,
    /// The rows of the updates whose set came out empty.
    empty_rows: Vec<usize>,
    /// Measurements outside the old bound that a landing's release left outside the new one.
    released_uncovered: usize,
    pinned_most: usize,
}

impl Ledger {
    /// Logs what `event` reports, as of simulated time `t`.
    fn record(&mut self, event: Event, t: f64) {
        let (trigger, seconds, method, steps, safe_fraction, why) = match event {
            Event::Swapped(r) => {
                self.latencies.push(r.latency_seconds);
                self.warm.push(r.solve_seconds);
                (r.trigger, r.latency_seconds, "warm", r.steps, r.safe_fraction, String::new())
            }
            Event::Cold(c) => {
                self.cold.push(c.seconds);
                (c.trigger, c.seconds, "cold", c.steps, c.safe_fraction, String::new())
            }
            Event::Failed { trigger, error } => {
                self.failed += 1;
                (trigger, 0.0, "failed", 0, f64::NAN, error.to_string())
            }
            Event::NoSafeSet(e) => {
                self.failed += 1;
                self.empty_rows.push(self.rows.len());
                (e.trigger, e.latency_seconds, "failed", e.steps, 0.0, e.error.to_string())
            }
        };
        let t_start = self.requested.iter().rev().find(|(name, _)| *name == trigger).map_or(t, |(_, at)| *at);
        self.rows.push(UpdateRow {
            t_start,
            t_end: t,
            seconds,
            method,
            steps,
            safe_fraction,
            trigger,
            why,
            data: Vec::new(),
            pinned: 0,
            released: false,
        });
    }

    /// The data warm row `row`'s GP was fitted to, and how many of them were pinned.
    fn fitted(&mut self, row: usize, data: Vec<usize>, pinned: usize) {
        (self.rows[row].data, self.rows[row].pinned) = (data, pinned);
    }

    /// Warm row `row`'s update landed with `landing`.
    fn landed(&mut self, row: usize, landing: Landing) {
        self.rows[row].released = landing.released;
        self.released_uncovered += landing.uncovered;
    }
}

fn summarize(
    log: &[Step],
    shift_time: f64,
    violations: usize,
    ledger: &Ledger,
    contractions: usize,
    needed: f64,
    wall_seconds: f64,
) -> Summary {
    let training: Vec<&Step> = log.iter().filter(|s| s.t < shift_time).collect();
    let tenth = (training.len() / 10).max(1);
    let (first, last) = (&training[..tenth.min(training.len())], &training[training.len().saturating_sub(tenth)..]);
    let share = |s: &[&Step]| s.iter().filter(|s| s.overridden).count() as f64 / s.len().max(1) as f64;
    let rmse =
        |s: &[&Step]| (s.iter().map(|s| (s.z - s.reference).powi(2)).sum::<f64>() / s.len().max(1) as f64).sqrt();
    let mean = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
    let mut sorted = ledger.latencies.clone();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let median = if n == 0 { f64::NAN } else { 0.5 * (sorted[(n - 1) / 2] + sorted[n / 2]) };
    Summary {
        violations,
        override_fraction_first_tenth: share(first),
        override_fraction_last_tenth: share(last),
        rmse_early: rmse(first),
        rmse_late: rmse(last),
        update_seconds_warm: mean(&ledger.warm),
        update_seconds_cold: mean(&ledger.cold),
        update_latency_median: median,
        updates: ledger.warm.len(),
        failed_updates: ledger.failed,
        no_safe_set_updates: ledger.empty_rows.len(),
        first_no_safe_set_at: ledger.empty_rows.iter().map(|&r| ledger.rows[r].t_end).min_by(f64::total_cmp),
        best_effort_steps: 0,
        best_effort_from: None,
        best_effort_cause: None,
        best_effort_engagements: 0,
        first_violation_at: None,
        contractions,
        released_uncovered: ledger.released_uncovered,
        pinned_samples_max: ledger.pinned_most,
        margin_needed: needed,
        steps: log.len(),
        wall_seconds,
    }
}
