//! An independent, simulation-based check of a computed safe set: sample states from
//! `{V ≤ −margin}`, roll each out under the value function's safety controller against a
//! disturbance policy, and count the trajectories that leave the constraint set. Samples from
//! outside the safe set but inside the constraint set measure the other error: how many
//! states labelled unsafe the controller keeps safe anyway (conservativeness).
//!
//! Sampling is rejection sampling: points uniform in the grid's box, kept when the
//! interpolated `V` is `≤ −margin` (or, for the outside set, `V > 0` and `c ≤ 0`). The draws
//! are uniform over the set, up to the interpolation of `V`.

use crate::error::{Error, Result};
use crate::model::shape::Shape;
use crate::numerics::sampling::value_on_grid;
use crate::safety::control::{DisturbancePolicy, SafetyController, Schedule};
use crate::solve::problem::Problem;
use crate::solve::system::System;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// How to check.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub samples: usize,
    /// Seconds each rollout runs.
    pub horizon: f64,
    pub policy: DisturbancePolicy,
    /// Samples come from `{V ≤ −margin}`.
    pub margin: f64,
    pub seed: u64,
    /// The controller holds `u*` this long; RK4 integrates each period in `substeps` steps.
    pub control_period: f64,
    pub substeps: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            samples: 1000,
            horizon: 10.0,
            policy: DisturbancePolicy::WorstCase,
            margin: 0.0,
            seed: 0,
            control_period: 0.01,
            substeps: 2,
        }
    }
}

/// What the check found for one problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    pub name: String,
    pub samples: usize,
    pub horizon: f64,
    pub policy: String,
    pub margin: f64,
    /// Rollouts from the safe set that left the constraint set.
    pub violations: usize,
    /// When each violating rollout first left it (seconds), in sample order.
    pub first_violation_times: Vec<f64>,
    /// The sample whose rollout came closest to (or went furthest past) the boundary: the
    /// largest `max_t c(x(t))`, and that value.
    pub worst_state: Vec<f64>,
    pub worst_constraint: f64,
    /// Of `outside_samples` states with `V > 0` inside the constraint set, the share the
    /// controller kept inside it for the horizon.
    pub outside_samples: usize,
    pub kept_safe_outside: f64,
    pub seconds: f64,
    /// The subsystem this one is identical to (the job `solve` shares: models agreeing at
    /// every grid node, same grid and bound; and the same values), whose rollouts it shares.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub same_as: Option<String>,
    /// Reach and reach-avoid sets: of the `violations`, the rollouts that never reached the
    /// target within the horizon (the others entered the obstacle first; their entry times
    /// are `first_violation_times`). `None` for a safe set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub missed_target: Option<usize>,
    /// Reach and reach-avoid sets: the solve's horizon, the time the set claims to reach the
    /// target within (a rollout `horizon` beyond it checks less than the claim).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solve_horizon: Option<f64>,
    /// The mode of the set checked (`viability`, `avoid`, `reach`, `reach_avoid`). For an avoid
    /// tube `samples` are drawn outside it, `violations` entered the target within the horizon,
    /// and `kept_safe_outside` is the share of states drawn in the tube that escaped the
    /// disturbance's capturing strategy anyway.
    #[serde(default)]
    pub mode: String,
    /// Reach and reach-avoid sets: the controller followed the value for the time left
    /// (`solve.save_times`), not the value at `t = 0` alone.
    #[serde(default)]
    pub time_indexed: bool,
    /// The first few rollouts from the safe set (states per control period), for plots.
    #[serde(skip)]
    pub example_paths: Vec<Path>,
}

/// How many rollouts a verification keeps for plotting.
const EXAMPLE_PATHS: usize = 8;

/// Uniform draws in the grid's box accepted by `keep`, from the seeded stream `seed`.
fn draw(
    grid: &crate::numerics::grid::Grid,
    n: usize,
    seed: u64,
    keep: &(dyn Fn(&[f64]) -> bool + Sync),
) -> Vec<Vec<f64>> {
    let d = grid.ndim();
    // Enough tries for sets down to 0.1 % of the box.
    let tries = 1000 * n.max(1);
    let mut rng = crate::numerics::rng::SplitMix(seed);
    let mut out = Vec::with_capacity(n);
    let mut x = vec![0.0; d];
    for _ in 0..tries {
        if out.len() == n {
            break;
        }
        for k in 0..d {
            x[k] = grid.lo()[k] + (grid.hi()[k] - grid.lo()[k]) * rng.uniform();
        }
        if keep(&x) {
            out.push(x.clone());
        }
    }
    out
}

fn policy_name(p: DisturbancePolicy) -> String {
    match p {
        DisturbancePolicy::WorstCase => "worst".into(),
        DisturbancePolicy::Zero => "zero".into(),
        DisturbancePolicy::Random { .. } => "random".into(),
        DisturbancePolicy::Gaussian { .. } => "gaussian".into(),
    }
}

/// What one rollout showed: the first time `c > 0` (if any) and `max_t c`.
type Outcome = (Option<f64>, f64);
/// A rollout's states, one per control period.
type Path = Vec<Vec<f64>>;

/// A function watched along a rollout, of the state and the time (positive: a violation).
type Watched<'a> = &'a (dyn Fn(&[f64], f64) -> f64 + Sync);

/// One rollout watched through `c` (positive: a violation), and its path when `keep_path`.
fn roll(
    controller: &SafetyController,
    c: Watched,
    x0: &[f64],
    settings: &Settings,
    seed: u64,
    keep_path: bool,
) -> Result<(Outcome, Option<Path>)> {
    let policy = settings.policy.reseeded(seed);
    let path = controller.rollout(x0, settings.horizon, settings.control_period, settings.substeps, policy)?;
    Ok((watch_path(&path, c, settings.control_period)?, keep_path.then_some(path)))
}

/// `c` along a path of states one control period apart.
fn watch_path(path: &[Vec<f64>], c: Watched, period: f64) -> Result<Outcome> {
    let mut watch = Watch::default();
    for (i, x) in path.iter().enumerate() {
        let t = i as f64 * period;
        watch.see(c(x, t), t)?;
    }
    Ok(watch.result())
}

/// The verification of rollouts from `starts` with `results` (outside-set figures zero).
fn summarize(
    name: &str,
    starts: &[Vec<f64>],
    results: &[Outcome],
    settings: &Settings,
    clock: Instant,
) -> Verification {
    let (worst_index, worst_constraint) = results
        .iter()
        .enumerate()
        .fold((0, f64::NEG_INFINITY), |(bi, bc), (i, &(_, c))| if c > bc { (i, c) } else { (bi, bc) });
    Verification {
        mode: "viability".to_string(),
        name: name.to_string(),
        samples: starts.len(),
        horizon: settings.horizon,
        policy: policy_name(settings.policy),
        margin: settings.margin,
        violations: results.iter().filter(|(first, _)| first.is_some()).count(),
        first_violation_times: results.iter().filter_map(|(first, _)| *first).collect(),
        worst_state: starts.get(worst_index).cloned().unwrap_or_default(),
        worst_constraint,
        outside_samples: 0,
        kept_safe_outside: 0.0,
        seconds: clock.elapsed().as_secs_f64(),
        same_as: None,
        missed_target: None,
        time_indexed: false,
        solve_horizon: None,
        example_paths: Vec::new(),
    }
}

/// Follows `c` along a rollout: its largest value and when it first went positive.
struct Watch {
    worst: f64,
    first: Option<f64>,
}

impl Default for Watch {
    fn default() -> Self {
        Watch { worst: f64::NEG_INFINITY, first: None }
    }
}

impl Watch {
    fn see(&mut self, c: f64, t: f64) -> Result<()> {
        if !c.is_finite() {
            return Err(Error::numerical("a rollout left the representable range (NaN or inf state)"));
        }
        self.worst = self.worst.max(c);
        if c > 0.0 && self.first.is_none() {
            self.first = Some(t);
        }
        Ok(())
    }
    fn result(&self) -> (Option<f64>, f64) {
        (self.first, self.worst)
    }
}

/// Settings a check can run with.
fn check_settings(settings: &Settings) -> Result<()> {
    if !(settings.horizon >= 0.0 && settings.control_period > 0.0 && settings.margin >= 0.0) {
        return Err(Error::input("verify", "expected --horizon >= 0, a control period > 0 and --margin >= 0"));
    }
    Ok(())
}

/// The start of every check: the settings it can run with, and the mode it checks (`what`
/// names that mode's sets in the refusal). Returns the check's clock.
fn begin(problem: &Problem, settings: &Settings, checks: bool, what: &str) -> Result<Instant> {
    let clock = Instant::now();
    check_settings(settings)?;
    if !checks {
        return Err(Error::input(
            "verify",
            format!("{}: only {what} is checked here, not a {}", problem.name, problem.mode.set_words()),
        ));
    }
    Ok(clock)
}

/// A set that changes with time is checked only with the value for the time left (the
/// solve's `save_times`), and only for its horizon.
fn check_time_varying(problem: &Problem, schedule: &Option<Schedule>, settings: &Settings) -> Result<()> {
    if problem.time_varying.is_none() {
        return Ok(());
    }
    if schedule.is_none() {
        return Err(Error::input(
            "solve.save_times",
            format!(
                "{}: a set that changes with time is checked by simulation with the value for the time left: solve \
                 again with solve.save_times (every control step's worth, e.g. every 0.1 s of the horizon)",
                problem.name
            ),
        ));
    }
    check_within_horizon(problem, settings)
}

/// Rollouts no longer than the solve's horizon: a finite-horizon set claims nothing beyond it.
fn check_within_horizon(problem: &Problem, settings: &Settings) -> Result<()> {
    if settings.horizon > problem.stop.horizon * (1.0 + 1e-9) {
        return Err(Error::input(
            "--horizon",
            format!(
                "{}: the {} claims {} s only (its solve.horizon), got {} s",
                problem.name,
                problem.mode.set_words(),
                problem.stop.horizon,
                settings.horizon
            ),
        ));
    }
    Ok(())
}

/// `settings.samples` draws from `{V ≤ −margin}` (an error when the set is empty).
fn inside_samples(problem: &Problem, values: &[f64], settings: &Settings) -> Result<Vec<Vec<f64>>> {
    let grid = &problem.grid;
    let inside = draw(grid, settings.samples, settings.seed, &|x| grid.interpolate(values, x) <= -settings.margin);
    if inside.is_empty() && settings.samples > 0 {
        return Err(Error::input(
            "--margin",
            format!("{}: the set {{V <= -{}}} is empty", problem.name, settings.margin),
        ));
    }
    Ok(inside)
}

/// Checks one solved problem: `values` on `problem.grid`, `shape` its constraint `c`. A
/// problem that changes with time needs `schedule` (`V` at the solve's `save_times`): the
/// controller then follows the value for the time left, and `c` is watched at each time.
pub fn verify(
    system: &System,
    problem: &Problem,
    shape: &dyn Shape,
    values: &[f64],
    schedule: Option<Schedule>,
    settings: &Settings,
) -> Result<Verification> {
    let viability = problem.mode == crate::solve::problem::Mode::Viability;
    let clock = begin(problem, settings, viability, "a safe set (viability)")?;
    check_time_varying(problem, &schedule, settings)?;
    let controller = SafetyController::following(system, problem, values, schedule)?;
    let time_indexed = controller.schedule.is_some();
    let grid = &problem.grid;
    let inside = inside_samples(problem, values, settings)?;
    let outside = draw(grid, settings.samples, settings.seed ^ 0xA5A5, &|x| {
        grid.interpolate(values, x) > 0.0 && value_on_grid(grid, shape, x, 0.0) <= 0.0
    });
    // On the grid's topology: a periodic coordinate sees every image of the shape; a moving
    // constraint is read at the rollout's time.
    let c = |x: &[f64], t: f64| value_on_grid(grid, shape, x, t);
    let rolled: Vec<(Outcome, Option<Path>)> = inside
        .par_iter()
        .enumerate()
        .map(|(i, x)| roll(&controller, &c, x, settings, settings.seed.wrapping_add(i as u64), i < EXAMPLE_PATHS))
        .collect::<Result<_>>()?;
    let kept = outside
        .par_iter()
        .enumerate()
        .map(|(i, x)| {
            let seed = settings.seed.wrapping_add(1 << 32).wrapping_add(i as u64);
            roll(&controller, &c, x, settings, seed, false).map(|((first, _), _)| first.is_none())
        })
        .collect::<Result<Vec<bool>>>()?
        .into_iter()
        .filter(|&safe| safe)
        .count();
    let (results, paths): (Vec<Outcome>, Vec<Option<Path>>) = rolled.into_iter().unzip();
    Ok(Verification {
        outside_samples: outside.len(),
        kept_safe_outside: if outside.is_empty() { 0.0 } else { kept as f64 / outside.len() as f64 },
        example_paths: paths.into_iter().flatten().collect(),
        time_indexed,
        ..summarize(&problem.name, &inside, &results, settings, clock)
    })
}

/// How a reach rollout went: when it entered the obstacle (if it did before reaching the
/// target), whether it reached the target, and its score `max(min_t l, max_t −o)` over the
/// path up to the first arrival (`≤ 0`: reached without entering the obstacle).
struct Arrival {
    entered: Option<f64>,
    reached: bool,
    score: f64,
}

fn arrive(
    grid: &crate::numerics::grid::Grid,
    path: &[Vec<f64>],
    target: &dyn Shape,
    obstacle: Option<&dyn Shape>,
    period: f64,
) -> Result<Arrival> {
    let (mut least_l, mut most_g, mut entered) = (f64::INFINITY, f64::NEG_INFINITY, None);
    for (i, x) in path.iter().enumerate() {
        let t = i as f64 * period;
        let (l, g) =
            (value_on_grid(grid, target, x, t), obstacle.map_or(f64::NEG_INFINITY, |o| -value_on_grid(grid, o, x, t)));
        if !l.is_finite() || g.is_nan() {
            return Err(Error::numerical("a rollout left the representable range (NaN or inf state)"));
        }
        most_g = most_g.max(g);
        least_l = least_l.min(l);
        // The obstacle is `o ≤ 0`: touching its boundary counts as entering.
        if g >= 0.0 && entered.is_none() {
            entered = Some(t);
        }
        if l <= 0.0 {
            break;
        }
    }
    Ok(Arrival { entered, reached: least_l <= 0.0, score: least_l.max(most_g) })
}

/// Checks an avoid tube (a capture tube) by simulation. States sampled outside it and outside
/// the target (`V ≥ margin`, `l > 0`) are rolled out under the value's controller (the control
/// maximizes `∇V·f`) against the disturbance policy, and must stay out of the target for the
/// rollout's horizon (at most the solve's: the tube claims nothing beyond it); entering it is a
/// violation. States sampled in the tube (`V ≤ −margin`, outside the target) are rolled out
/// against the disturbance's capturing strategy (the worst case from `∇V`), and
/// `kept_safe_outside` is the share that escaped anyway (how conservative the tube is). With a
/// `schedule` both follow the value for the time left.
pub fn verify_avoid(
    system: &System,
    problem: &Problem,
    target: &dyn Shape,
    values: &[f64],
    schedule: Option<crate::safety::control::Schedule>,
    settings: &Settings,
) -> Result<Verification> {
    use crate::solve::problem::Mode;
    let clock = begin(problem, settings, problem.mode == Mode::Avoid, "an avoid tube")?;
    check_within_horizon(problem, settings)?;
    check_time_varying(problem, &schedule, settings)?;
    let controller = SafetyController::following(system, problem, values, schedule)?;
    let time_indexed = controller.schedule.is_some();
    let grid = &problem.grid;
    let outside_target = |x: &[f64]| value_on_grid(grid, target, x, 0.0) > 0.0;
    let escaping = draw(grid, settings.samples, settings.seed, &|x| {
        grid.interpolate(values, x) >= settings.margin && outside_target(x)
    });
    if escaping.is_empty() && settings.samples > 0 {
        return Err(Error::input(
            "--margin",
            format!("{}: no state outside the tube and the target has V >= {}", problem.name, settings.margin),
        ));
    }
    let captured = draw(grid, settings.samples, settings.seed ^ 0xA5A5, &|x| {
        grid.interpolate(values, x) <= -settings.margin && outside_target(x)
    });
    // The target is `l ≤ 0`: watched as `c = −l`, positive inside (a moving one at the
    // rollout's time).
    let inverted = |x: &[f64], t: f64| -value_on_grid(grid, target, x, t);
    let rolled: Vec<(Outcome, Option<Path>)> = escaping
        .par_iter()
        .enumerate()
        .map(|(i, x)| {
            roll(&controller, &inverted, x, settings, settings.seed.wrapping_add(i as u64), i < EXAMPLE_PATHS)
        })
        .collect::<Result<_>>()?;
    let capture = Settings { policy: DisturbancePolicy::WorstCase, ..settings.clone() };
    let escaped = captured
        .par_iter()
        .enumerate()
        .map(|(i, x)| {
            let seed = settings.seed.wrapping_add(1 << 32).wrapping_add(i as u64);
            roll(&controller, &inverted, x, &capture, seed, false).map(|((first, _), _)| first.is_none())
        })
        .collect::<Result<Vec<bool>>>()?
        .into_iter()
        .filter(|&escaped| escaped)
        .count();
    let (results, paths): (Vec<Outcome>, Vec<Option<Path>>) = rolled.into_iter().unzip();
    Ok(Verification {
        mode: Mode::Avoid.name().to_string(),
        outside_samples: captured.len(),
        kept_safe_outside: if captured.is_empty() { 0.0 } else { escaped as f64 / captured.len() as f64 },
        example_paths: paths.into_iter().flatten().collect(),
        solve_horizon: Some(problem.stop.horizon),
        time_indexed,
        ..summarize(&problem.name, &escaping, &results, settings, clock)
    })
}

/// Checks a reach or reach-avoid set by simulation: states sampled from `{V ≤ −margin}` are
/// rolled out under the value's controller (the control minimizes `∇V·f`) against the
/// disturbance policy, and must reach the target (`l ≤ 0`) within `settings.horizon`
/// without entering the obstacle (`o ≤ 0`) first, checked once per control period. With a
/// `schedule` (`V` at the solve's `save_times`) the controller follows the value for the time
/// left, which is what reaches the target within the solve's horizon; without one it reads
/// the value at `t = 0` only, which is not time-optimal, and a horizon a little longer than
/// the solve's shows whether the set's states reach the target at all. Of
/// `outside_samples` states outside the set, the target and the obstacle, `kept_safe_outside`
/// is the share that reached it anyway.
pub fn verify_reach(
    system: &System,
    problem: &Problem,
    target: &dyn Shape,
    obstacle: Option<&dyn Shape>,
    values: &[f64],
    schedule: Option<crate::safety::control::Schedule>,
    settings: &Settings,
) -> Result<Verification> {
    use crate::solve::problem::Mode;
    let reach = matches!(problem.mode, Mode::Reach | Mode::ReachAvoid);
    let clock = begin(problem, settings, reach, "a reach or reach-avoid set")?;
    check_time_varying(problem, &schedule, settings)?;
    let controller = SafetyController::following(system, problem, values, schedule)?;
    let time_indexed = controller.schedule.is_some();
    let grid = &problem.grid;
    let inside = inside_samples(problem, values, settings)?;
    let outside = draw(grid, settings.samples, settings.seed ^ 0xA5A5, &|x| {
        grid.interpolate(values, x) > 0.0
            && value_on_grid(grid, target, x, 0.0) > 0.0
            && obstacle.map_or(true, |o| value_on_grid(grid, o, x, 0.0) > 0.0)
    });
    let roll = |x: &Vec<f64>, seed: u64| -> Result<(Arrival, Path)> {
        let policy = settings.policy.reseeded(seed);
        let path = controller.rollout(x, settings.horizon, settings.control_period, settings.substeps, policy)?;
        Ok((arrive(&problem.grid, &path, target, obstacle, settings.control_period)?, path))
    };
    let rolled: Vec<(Arrival, Path)> = inside
        .par_iter()
        .enumerate()
        .map(|(i, x)| roll(x, settings.seed.wrapping_add(i as u64)))
        .collect::<Result<_>>()?;
    let reached_outside = outside
        .par_iter()
        .enumerate()
        .map(|(i, x)| roll(x, settings.seed.wrapping_add(1 << 32).wrapping_add(i as u64)))
        .collect::<Result<Vec<_>>>()?
        .iter()
        .filter(|(a, _)| a.reached && a.entered.is_none())
        .count();
    let failed = |a: &Arrival| !a.reached || a.entered.is_some();
    let results: Vec<Outcome> =
        rolled.iter().map(|(a, _)| (failed(a).then_some(a.entered.unwrap_or(f64::NAN)), a.score)).collect();
    let mut report = summarize(&problem.name, &inside, &results, settings, clock);
    report.first_violation_times = rolled.iter().filter_map(|(a, _)| a.entered).collect();
    report.missed_target = Some(rolled.iter().filter(|(a, _)| !a.reached).count());
    report.solve_horizon = Some(problem.stop.horizon);
    report.time_indexed = time_indexed;
    report.mode = problem.mode.name().to_string();
    report.outside_samples = outside.len();
    report.kept_safe_outside = if outside.is_empty() { 0.0 } else { reached_outside as f64 / outside.len() as f64 };
    report.example_paths = rolled.into_iter().take(EXAMPLE_PATHS).map(|(_, p)| p).collect();
    Ok(report)
}

/// The inputs a forward check drives its rollouts with (both are free in a forward set).
#[derive(Clone, Copy)]
enum ForwardInputs {
    /// Both maximize `∇V·f`: the fastest way out of the set, along its edge.
    Outward,
    Random,
    Gaussian,
}

/// Checks a forward set or tube by simulation. The set claims to hold every state the model
/// can reach from `[initial]` under *some* control and disturbance (an outer bound), so states
/// sampled from `{c_initial ≤ −margin}` are rolled out under inputs the check chooses:
/// `worst` drives both outward (they maximize `∇V·f`, of the value at the rollout's time when
/// the solve kept it with `save_times`, which holds trajectories on the set's edge), `random`
/// and `gaussian` draw both from their sets each control period. A forward set must hold each
/// rollout's end (at exactly the solve's horizon), and its state at every saved time that falls
/// on a control period's tick; a tube must hold every state of the rollout. A state outside the
/// grid's box is outside the set. `worst_constraint` is the largest `V` a rollout met where it
/// was checked: a little below 0 for a tight set.
pub fn verify_forward(
    system: &System,
    problem: &Problem,
    initial: &dyn Shape,
    values: &[f64],
    schedule: Option<Schedule>,
    settings: &Settings,
) -> Result<Verification> {
    use crate::numerics::hamiltonian::{Goal, Players};
    use crate::solve::problem::Mode;
    let clock = begin(problem, settings, problem.mode.forward(), "a forward set or tube")?;
    let horizon = problem.stop.horizon;
    let ticks = (settings.horizon / settings.control_period).round();
    if (ticks * settings.control_period - settings.horizon).abs() > 1e-9 * settings.horizon.max(1.0) {
        return Err(Error::input(
            "--control-period",
            format!(
                "{}: expected a control period that divides the rollout's {} s, got {} s",
                problem.name, settings.horizon, settings.control_period
            ),
        ));
    }
    if problem.mode == Mode::ForwardSet && (settings.horizon - horizon).abs() > 1e-9 * horizon.max(1.0) {
        return Err(Error::input(
            "--horizon",
            format!(
                "{}: a forward set holds the states at exactly its solve.horizon = {horizon} s, got {} s",
                problem.name, settings.horizon
            ),
        ));
    }
    check_within_horizon(problem, settings)?;
    let policy = match settings.policy {
        DisturbancePolicy::WorstCase => ForwardInputs::Outward,
        DisturbancePolicy::Random { .. } => ForwardInputs::Random,
        DisturbancePolicy::Gaussian { .. } => ForwardInputs::Gaussian,
        DisturbancePolicy::Zero => {
            return Err(Error::input(
                "--disturbance",
                "a forward set's control and disturbance are both free: check it with worst (both outward), \
                 random or gaussian, not zero",
            ))
        }
    };
    let grid = &problem.grid;
    let starts =
        draw(grid, settings.samples, settings.seed, &|x| value_on_grid(grid, initial, x, 0.0) <= -settings.margin);
    if starts.is_empty() && settings.samples > 0 {
        return Err(Error::input(
            "--margin",
            format!("{}: no state of the grid's box has c_initial <= -{}", problem.name, settings.margin),
        ));
    }
    let mut controller = SafetyController::following(system, problem, values, schedule)?;
    controller.players = Players { control: Goal::Maximize, disturbance: Goal::Maximize };
    let time_indexed = controller.schedule.is_some();
    let period = settings.control_period;
    // The value a state at time `t` is checked against: `None` where nothing is claimed.
    let last = ticks as usize;
    let tolerance = 1e-9 * horizon.max(1.0);
    let frame_at = |t: f64| {
        controller
            .schedule
            .as_ref()
            .and_then(|s| s.times.iter().position(|&ts| (ts - t).abs() <= tolerance).map(|k| s.frames[k]))
    };
    let outside_box = |x: &[f64]| {
        (0..grid.ndim())
            .filter(|&k| !grid.is_periodic(k))
            .map(|k| (grid.lo()[k] - x[k]).max(x[k] - grid.hi()[k]))
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let checked = |i: usize, x: &[f64]| -> Option<f64> {
        let t = i as f64 * period;
        let at_end =
            if problem.mode == Mode::ForwardTube || i == last { Some(grid.interpolate(values, x)) } else { None };
        // The start lies in `[initial]` by construction: saved times are checked after it.
        let saved = frame_at(t).filter(|_| i > 0).map(|f| grid.interpolate(f, x));
        let v = match (at_end, saved) {
            (Some(a), Some(b)) => Some(a.max(b)),
            (a, b) => a.or(b),
        }?;
        Some(v.max(outside_box(x)))
    };
    let rolled: Vec<(Outcome, Path)> = starts
        .par_iter()
        .enumerate()
        .map(|(i, x0)| -> Result<(Outcome, Path)> {
            let seed = settings.seed.wrapping_add(i as u64);
            let mut rng = crate::numerics::rng::SplitMix(seed);
            let mut choose = |s: f64, x: &[f64]| -> Result<(Vec<f64>, Vec<f64>)> {
                let bound = problem.disturbance.at_point(grid, x);
                Ok(match policy {
                    ForwardInputs::Outward => controller.optimal_inputs_at(x, Some(s))?,
                    ForwardInputs::Random => (rng.sample(system.control()), rng.sample(&bound)),
                    ForwardInputs::Gaussian => (rng.gaussian(system.control()), rng.gaussian(&bound)),
                })
            };
            let path = crate::safety::control::rollout_with(
                system,
                x0,
                settings.horizon,
                period,
                settings.substeps,
                &mut choose,
            )?;
            let mut watch = Watch::default();
            for (k, x) in path.iter().enumerate() {
                if let Some(v) = checked(k, x) {
                    watch.see(v, k as f64 * period)?;
                }
            }
            Ok((watch.result(), path))
        })
        .collect::<Result<_>>()?;
    let results: Vec<Outcome> = rolled.iter().map(|(o, _)| *o).collect();
    let mut report = summarize(&problem.name, &starts, &results, settings, clock);
    report.mode = problem.mode.name().to_string();
    if matches!(policy, ForwardInputs::Outward) {
        report.policy = "outward".to_string();
    }
    report.solve_horizon = Some(horizon);
    report.time_indexed = time_indexed;
    report.example_paths = rolled.into_iter().take(EXAMPLE_PATHS).map(|(_, p)| p).collect();
    Ok(report)
}

/// A decomposed problem checked whole: each sample's subsystem states are drawn from that
/// subsystem's `{V_i ≤ −margin}` (so the full state lies in `{max_i V_i ≤ −margin}`), and
/// the *full* model is rolled out with every subsystem's controller (and worst disturbance)
/// acting on its own coordinates — evidence that the subsystems really are self-contained.
pub fn verify_joint(
    name: &str,
    full: &System,
    parts: &[(crate::model::dynamics::Subsystem, SafetyController)],
    shape: &dyn Shape,
    settings: &Settings,
) -> Result<Verification> {
    let clock = Instant::now();
    let dims = full.dims();
    let mut draws = Vec::with_capacity(parts.len());
    for (i, (sub, c)) in parts.iter().enumerate() {
        let d = draw(c.grid, settings.samples, settings.seed.wrapping_add(7 * i as u64), &|x| {
            c.value(x) <= -settings.margin
        });
        if d.len() < settings.samples {
            return Err(Error::input(
                "--margin",
                format!("subsystem {}: too few states with V <= -{}", sub.name, settings.margin),
            ));
        }
        draws.push(d);
    }
    let starts: Vec<Vec<f64>> = (0..settings.samples)
        .map(|j| {
            let mut x = vec![0.0; dims.state];
            for ((sub, _), d) in parts.iter().zip(&draws) {
                for (k, &s) in sub.states.iter().enumerate() {
                    x[s] = d[j][k];
                }
            }
            x
        })
        .collect();
    let periods = (settings.horizon / settings.control_period).round() as usize;
    let h = settings.control_period / settings.substeps as f64;
    let results: Vec<Outcome> = starts
        .par_iter()
        .enumerate()
        .map(|(j, x0)| -> Result<Outcome> {
            let mut rng = crate::numerics::rng::SplitMix(settings.seed.wrapping_add(j as u64));
            let mut x = x0.clone();
            let (mut u, mut d) = (vec![0.0; dims.control], vec![0.0; dims.disturbance]);
            let mut rk4 = crate::safety::control::Rk4::new(dims.state);
            let mut watch = Watch::default();
            watch.see(shape.value(&x), 0.0)?;
            for p in 1..=periods {
                for (sub, c) in parts {
                    let xs: Vec<f64> = sub.states.iter().map(|&s| x[s]).collect();
                    let (us, ds) = c.optimal_inputs(&xs)?;
                    let ds = settings.policy.pick(ds, || c.disturbance.at_point(c.grid, &xs), &mut rng);
                    sub.controls.iter().zip(&us).for_each(|(&k, &v)| u[k] = v);
                    sub.disturbances.iter().zip(&ds).for_each(|(&k, &v)| d[k] = v);
                }
                for _ in 0..settings.substeps {
                    rk4.step(&mut |_, y: &[f64], out: &mut [f64]| full.rate(y, &u, &d, out), 0.0, &mut x, h);
                }
                watch.see(shape.value(&x), p as f64 * settings.control_period)?;
            }
            Ok(watch.result())
        })
        .collect::<Result<_>>()?;
    Ok(summarize(name, &starts, &results, settings, clock))
}
