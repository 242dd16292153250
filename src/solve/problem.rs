//! A fully resolved problem (grid, model, sets, settings) and what solving it returns.

use crate::numerics::field::DisturbanceBounds;
use crate::numerics::grid::Grid;
use crate::numerics::hamiltonian::{Goal, Players};
use crate::numerics::scalar::{Precision, Values};
use crate::numerics::scheme::SchemeSettings;
use crate::solve::convergence::Comparison;
use serde::{Deserialize, Serialize};

/// What is being computed. Sign conventions: `V ≤ 0` is the computed set in every mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Viability kernel of `K = {c ≤ 0}`: `V ← max(c, V)` after each step; control minimizes,
    /// disturbance maximizes. `V ≤ 0` is the safe set.
    Viability,
    /// Backward reachable tube of a target to avoid: rate clipped with `min(0, H)`; control
    /// maximizes, disturbance minimizes. `V ≤ 0` is where the disturbance can force entry.
    Avoid,
    /// Backward reachable tube the control can reach despite the disturbance: `min(0, H)`;
    /// control minimizes, disturbance maximizes.
    Reach,
    /// Backward reachable set at exactly the horizon (no clipping, no convergence test).
    ReachSet,
    /// Reach-avoid tube: the states from which the control brings the state into the target
    /// (`l ≤ 0`) within the horizon despite the disturbance, never entering the obstacle
    /// (`o ≤ 0`). After each step `V ← max(min(V, l), −o)`; control minimizes, disturbance
    /// maximizes. Converges (an infinite-horizon reach-avoid set) when the set stops growing.
    ReachAvoid,
    /// Forward reachable set: where the state can be at exactly the horizon, starting in the
    /// initial set, under *some* control and *some* disturbance (both players help: an outer
    /// bound of where the system can be). Solved as the reach set of the time-reversed model.
    ForwardSet,
    /// Forward reachable tube: where the state can be at some time within the horizon (the
    /// union of the forward sets). Converges when it stops growing.
    ForwardTube,
}

impl Mode {
    pub fn players(self) -> Players {
        match self {
            Mode::Avoid => Players { control: Goal::Maximize, disturbance: Goal::Minimize },
            // The reversed model's reach set with both inputs on the same side: the union over
            // every control and disturbance signal.
            Mode::ForwardSet | Mode::ForwardTube => Players { control: Goal::Minimize, disturbance: Goal::Minimize },
            _ => Players { control: Goal::Minimize, disturbance: Goal::Maximize },
        }
    }
    /// Tubes never let the set shrink: `min(0, H)` (a tube whose target moves, or a forward
    /// tube of a time-varying model, takes `min(V, l)` after each step instead; reach-avoid
    /// always does).
    pub fn clips(self) -> bool {
        matches!(self, Mode::Avoid | Mode::Reach | Mode::ForwardTube)
    }
    /// Which way sampling `c` at the nodes may err for this mode's set (the config table
    /// [`Mode::set_key`]) without making the answer optimistic.
    pub fn set_role(self) -> crate::numerics::sampling::Role {
        use crate::numerics::sampling::Role;
        match self {
            // A target to avoid or a forward initial set must not shrink.
            Mode::Avoid | Mode::ForwardSet | Mode::ForwardTube => Role::MayGrow,
            // A constraint or a target to reach must not grow.
            _ => Role::MayShrink,
        }
    }
    /// Infinite-horizon modes stop early once converged (a time-invariant problem only).
    pub fn converges(self) -> bool {
        !matches!(self, Mode::ReachSet | Mode::ForwardSet)
    }
    /// Forward modes march the time-reversed model from the initial set.
    pub fn forward(self) -> bool {
        matches!(self, Mode::ForwardSet | Mode::ForwardTube)
    }
    /// The config table that defines `c`.
    pub fn set_key(self) -> &'static str {
        match self {
            Mode::Viability => "constraint",
            Mode::ForwardSet | Mode::ForwardTube => "initial",
            _ => "target",
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Mode::Viability => "viability",
            Mode::Avoid => "avoid",
            Mode::Reach => "reach",
            Mode::ReachSet => "reach_set",
            Mode::ReachAvoid => "reach_avoid",
            Mode::ForwardSet => "forward_set",
            Mode::ForwardTube => "forward_tube",
        }
    }
    /// Every mode, in the README's order.
    pub const ALL: [Mode; 7] = [
        Mode::Viability,
        Mode::Avoid,
        Mode::Reach,
        Mode::ReachSet,
        Mode::ReachAvoid,
        Mode::ForwardSet,
        Mode::ForwardTube,
    ];
    /// The mode of a [`Mode::name`].
    pub fn from_name(name: &str) -> Option<Mode> {
        Mode::ALL.into_iter().find(|m| m.name() == name)
    }
    /// What `{V ≤ 0}` is, in words: what reports and figures call the computed set.
    pub fn set_words(self) -> &'static str {
        match self {
            Mode::Viability => "safe set",
            Mode::Avoid => "capture tube",
            Mode::Reach => "reach tube",
            Mode::ReachSet => "reach set",
            Mode::ReachAvoid => "reach-avoid set",
            Mode::ForwardSet => "forward set",
            Mode::ForwardTube => "forward tube",
        }
    }
    /// The same, at more length (figure legends, the README's mode table).
    pub fn set_meaning(self) -> &'static str {
        match self {
            Mode::Viability => "safe set: the control keeps the state in the constraint set forever",
            // Not "the disturbance forces it": a model without a disturbance has capture tubes too.
            Mode::Avoid => "capture tube: no control keeps the state out of the target for the whole horizon",
            Mode::Reach => "reach tube: the control can bring the state into the target within the horizon",
            Mode::ReachSet => "reach set: the control can bring the state into the target at the horizon",
            Mode::ReachAvoid => {
                "reach-avoid set: the control reaches the target within the horizon, never entering the obstacle"
            }
            Mode::ForwardSet => "forward set: where the state can be at the horizon, starting in the initial set",
            Mode::ForwardTube => "forward tube: where the state can be within the horizon, starting in the initial set",
        }
    }
}

/// How the march chooses its time steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeSteps {
    /// One CFL step for the whole grid: time-accurate, so a finite horizon means what it says.
    #[default]
    Uniform,
    /// Each node takes the largest step its own CFL bound allows (pseudo-time). Only the
    /// converged result is meaningful; it is the same fixed point, reached in fewer steps where
    /// the rates vary across the grid. Needs local Lax–Friedrichs dissipation.
    Local,
}

/// When to stop marching backward in time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StopRule {
    /// Largest backward time (seconds).
    pub horizon: f64,
    /// Convergence is tested every `check_every` seconds of horizon.
    pub check_every: f64,
    /// Converged when no band node moved by this much, and no node changed sides, since the
    /// last check and since the window's anchor (see [`StopRule::settled`]); 0 disables.
    pub tolerance: f64,
    /// How a converging march with a non-monotone stencil reaches a fixed point.
    pub finish: Finish,
    /// The nodes near the zero level set where ΔV is measured.
    pub band: crate::solve::convergence::Band,
    /// Uniform or per-node steps; the horizon and the checks count the uniform (smallest) step.
    pub time_steps: TimeSteps,
    /// Active-set marching (converging modes only).
    pub active_set: ActiveSet,
    /// The answer must be the converged one (`solve.infinite_horizon`): a march that stops at
    /// the horizon unconverged is an error.
    pub infinite_horizon: bool,
    /// A time-invariant viability march stops at the first check where every node is unsafe:
    /// `V` only grows with the horizon there, so no longer horizon has a safe set either (the
    /// online update asks for it; a solve of its own marches on to the horizon it was asked).
    pub stop_when_empty: bool,
    /// `Some(m)`: a viability march records per node when `V` first rose above 0 and above
    /// `−m` ([`Outcome::exit_times`], [`Outcome::exit_times_margin`]); two passes over the
    /// grid per step, so only the best-effort march asks.
    pub exit_margin: Option<f64>,
}

/// How a converging march with a non-monotone stencil (ENO, WENO) reaches a fixed point.
///
/// WENO5 + RK3 never settles at kinks of `V`: once the set has stopped, a few nodes keep
/// moving back and forth by ~10⁻² per check and flip at the zero level for as long as the
/// march runs (the quadrotor's x subsystem, 17⁴ to 97⁴), with uniform or local steps and at
/// any CFL number. No stopping rule without a noise allowance ever fires on it, and an
/// allowance also lets a set that is still moving slowly pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Finish {
    /// Once no band node moves by the tolerance in a check — or the band moves back and forth
    /// by more but, over a window of at least four checks, no further than in one check
    /// (noise, not a moving front) — the march continues with the
    /// monotone first-order scheme plus the high-order correction `L_A(W) − L_M(W)` frozen
    /// at that state `W` (a defect correction). A monotone scheme with a fixed source settles
    /// geometrically (measured: ×10⁻³ per 0.3 s of pseudo-time), and its fixed point differs
    /// from `W` by the noise only (the finish marches with forward Euler steps).
    #[default]
    Monotone,
    /// March the configured scheme to the end (it must settle on its own).
    Off,
}

impl Finish {
    pub fn name(self) -> &'static str {
        match self {
            Finish::Monotone => "monotone",
            Finish::Off => "none",
        }
    }
}

impl StopRule {
    /// Whether the comparisons with the last check and with the window's anchor say the set
    /// has stopped:
    /// - in both, no band node moved by `tolerance` or more and no node changed sides;
    /// - at the last check's speed, the band would move by less than `tolerance` over the
    ///   whole horizon (`horizon / check_every` checks): a front creeping by a small fraction
    ///   of the tolerance per check is caught before it has flipped a node or summed to the
    ///   tolerance over the window (a drift of 0.008 per second, 8·10⁻⁴ per check, passes the
    ///   first two tests at the second check).
    ///
    /// No noise is allowed: a scheme that never settles never converges (see [`Finish`]). An
    /// empty band, or a tolerance of 0, never settles.
    ///
    /// `interval`: the backward time the last comparison spans (a check cut short by the
    /// horizon spans less than `check_every`).
    pub fn settled(&self, last: &Comparison, anchor: &Comparison, interval: f64) -> bool {
        let quiet = |c: &Comparison| c.band_nodes > 0 && c.band_over == 0 && c.membership_changes == 0;
        let checks = (self.horizon / interval.min(self.check_every).max(1e-12)).max(1.0);
        self.tolerance > 0.0 && quiet(last) && quiet(anchor) && last.max_delta_band * checks < self.tolerance
    }
}

/// Where a march starts: a value function on the problem's grid and the backward time it
/// has already covered (0 for a start that is not part of this problem's own march).
#[derive(Debug, Clone, Copy)]
pub struct Start<'a> {
    pub values: &'a Values,
    pub elapsed: f64,
    /// The nodes where the problem differs from the one `values` solved (a disturbance bound
    /// that moved there); elsewhere `values` is taken to be at its fixed point, so an
    /// active-set march starts from these nodes grown by the stencil reach. `None`: anywhere.
    pub changed: Option<&'a [bool]>,
}

/// Whether a converging march computes only where the value still moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActiveSet {
    /// Every node, every step.
    Off,
    /// Tiles with a node that moved by more than this in the last step (value units per
    /// step), grown by the stencil reach; every node at the step before each convergence check.
    Threshold(f64),
    /// A threshold of a tenth of `solve.tolerance` spread over the steps between two checks:
    /// a node moving that slowly would take ten checks to move by what a converged band may.
    Auto,
}

/// Everything a solve needs, resolved and validated.
#[derive(Debug, Clone)]
pub struct Problem {
    pub name: String,
    pub grid: Grid,
    pub mode: Mode,
    pub scheme: SchemeSettings,
    pub stop: StopRule,
    pub precision: Precision,
    pub disturbance: DisturbanceBounds,
    /// `c` (constraint or target) at every node, C order.
    pub set_values: Vec<f64>,
    /// Viability values are clipped at this level, never below the largest `c` on the grid
    /// (see `solve.value_cap`); `None` leaves them unbounded.
    pub value_cap: Option<f64>,
    /// Viability values are clipped from below at `−value_floor` (see `solve.value_floor`):
    /// a flat interior stops moving, so active sets freeze it. `None`: no floor.
    pub value_floor: Option<f64>,
    /// Reach-avoid: the obstacle's `o` at every node (`o ≤ 0` inside it), C order.
    pub obstacle_values: Option<Vec<f64>>,
    /// What changes with time; `None`: a time-invariant problem.
    pub time_varying: Option<TimeVarying>,
    /// How each set was taken at the nodes, for the report (the march samples a moving set
    /// the same way every step).
    pub sampled: Vec<crate::numerics::sampling::SamplingNote>,
    /// Names everything the march reads besides the grid, the disturbance bound and the stop
    /// rule (dynamics, subsystem, `c`'s shape, scheme, precision, mode, cap): two problems
    /// with equal fingerprints and bounds are one march, so a start from one continues the
    /// other, and a warm start's exactness can be judged from the bounds alone.
    pub fingerprint: String,
    /// Times `t` (increasing, in `[0, horizon]`) at which the march keeps `V` besides the
    /// end ([`Outcome::saved`]): a finite-horizon march only.
    pub save_times: Vec<f64>,
}

/// The parts of a problem that change with time. Time `t` runs from 0, the instant the
/// computed set refers to, to the horizon: a backward mode's march at backward time `τ` is
/// at `t = horizon − τ`, a forward mode's at `t = τ`. A time-varying problem's result is the
/// set at `t = 0` for this horizon; it never claims convergence.
#[derive(Debug, Clone)]
pub struct TimeVarying {
    /// The model reads the time ([`crate::model::dynamics::Dynamics::time_varying`]).
    pub dynamics: bool,
    /// The constraint or target, when it moves.
    pub set: Option<std::sync::Arc<dyn crate::model::shape::Shape>>,
    /// The reach-avoid obstacle, when it moves.
    pub obstacle: Option<std::sync::Arc<dyn crate::model::shape::Shape>>,
}

impl Problem {
    /// The time `t` of backward time `tau` on this problem's march.
    pub fn time_at(&self, tau: f64) -> f64 {
        if self.mode.forward() {
            tau
        } else {
            self.stop.horizon - tau
        }
    }
    /// The march's times (backward time `τ` for backward modes) of [`Problem::save_times`],
    /// in the order the march reaches them, each with its index in `save_times`.
    pub(crate) fn save_taus(&self) -> Vec<(f64, usize)> {
        let mut taus: Vec<(f64, usize)> = self
            .save_times
            .iter()
            .enumerate()
            .map(|(i, &t)| (if self.mode.forward() { t } else { (self.stop.horizon - t).max(0.0) }, i))
            .collect();
        taus.sort_by(|a, b| a.0.total_cmp(&b.0));
        taus
    }
    /// `save_times` are values of a march in time from `t = 0` to the horizon: in `[0, horizon]`,
    /// increasing, none before a start that has already marched `elapsed` seconds, and only
    /// for a march that runs to the horizon (uniform steps, no tolerance to stop at). The one
    /// check the config layer (before any work) and the march (for library callers) share.
    pub fn check_save_times(&self, elapsed: f64) -> crate::error::Result<()> {
        use crate::error::Error;
        let (times, key) = (&self.save_times, "solve.save_times");
        if times.is_empty() {
            return Ok(());
        }
        let horizon = self.stop.horizon;
        if let Some(i) = times.iter().position(|t| !(t.is_finite() && (0.0..=horizon).contains(t))) {
            return Err(Error::input(
                format!("{key}[{i}]"),
                format!("expected a time in [0, solve.horizon = {horizon}], got {}", times[i]),
            ));
        }
        if let Some(i) = (1..times.len()).find(|&i| times[i] <= times[i - 1]) {
            return Err(Error::input(format!("{key}[{i}]"), "expected increasing times"));
        }
        // (Coarse-to-fine levels and local steps need a tolerance, so they are refused with it.)
        if (self.converges() && self.stop.tolerance > 0.0) || self.stop.time_steps == TimeSteps::Local {
            return Err(Error::input(
                key,
                "values at chosen times come from a finite-horizon march with uniform steps: set solve.tolerance = 0 \
                 (a converging march stops at its fixed point, which is the value at every earlier time)",
            ));
        }
        if let Some(&(tau, i)) = self.save_taus().first().filter(|(tau, _)| *tau < elapsed * (1.0 - 1e-9)) {
            return Err(Error::input(
                key,
                format!("t = {} lies before the start, which has already marched {elapsed} s (at {tau} s)", times[i]),
            ));
        }
        Ok(())
    }
    /// Whether the march may stop early at a fixed point.
    pub fn converges(&self) -> bool {
        self.mode.converges() && self.time_varying.is_none()
    }
}

/// How a solve went.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub values: Values,
    pub converged: bool,
    /// Backward time reached.
    pub horizon: f64,
    pub steps: usize,
    /// The configured integrator's stages (the finish's Euler steps have one: see
    /// `full_updates`).
    pub stages_per_step: usize,
    pub seconds: f64,
    /// Seconds spent in Runge–Kutta stages alone (what `hjr bench` divides by node-stages).
    pub stage_seconds: f64,
    /// Fraction of nodes with `V ≤ 0`.
    pub safe_fraction: f64,
    /// Max |ΔV| over the band at the last convergence check (NaN before the first).
    pub max_delta_band: f64,
    /// Nodes in the band at the last check (0: no zero level in sight, never converged).
    pub band_nodes: usize,
    /// Band nodes that moved by `tolerance` or more at the last check.
    pub band_over: usize,
    /// Nodes that changed sides of the zero level at the last check.
    pub membership_changes: usize,
    /// The CFL time step used.
    pub time_step: f64,
    /// Nodes × stages the march actually computed (the full march: steps × stages × nodes).
    pub node_updates: u64,
    /// The per-step threshold of an active-set march (`None`: the full march). Short of
    /// convergence its values may lie below the full march's by the motion frozen nodes
    /// missed (at most this per frozen step): a set possibly larger, which the report flags.
    pub active_threshold: Option<f64>,
    /// Non-periodic axes on whose faces the computed set `{V ≤ 0}` has nodes: there the
    /// answer depends on the ghost extrapolation beyond the grid, not on the dynamics.
    pub touches_boundary: Vec<usize>,
    /// Every face the set `{V ≤ 0}` reached at some step of the march, with when it first did:
    /// a forward set that leaves through a face is lost (nothing flows back in).
    pub face_contacts: Vec<FaceContact>,
    /// What the march computed at full cost: stages × nodes of every step (the share
    /// `node_updates / full_updates` is what an active set saved; the finish's steps have one
    /// stage).
    pub full_updates: u64,
    /// Where a converging march switched to the settling finish ([`Finish::Monotone`]).
    pub finish: Option<FinishReport>,
    /// Forward modes: cells the result was dilated by (the scheme's front error, measured at
    /// under half a cell, would otherwise leave reachable nodes out). 0 elsewhere.
    pub dilated_cells: usize,
    /// `V` at each of [`Problem::save_times`], in that order (empty when none were asked).
    pub saved: Vec<Values>,
    /// With [`StopRule::exit_margin`]: per node, the horizon at which `V` first rose
    /// above 0 (0 where it started above; the horizon reached where it never did). With
    /// uniform steps from `c` it is the time a worst-case disturbance needs to force the state
    /// out of the constraint set against the best control: the best-effort controller
    /// climbs it.
    pub exit_times: Option<Vec<f64>>,
    /// The same for the level `−StopRule::exit_margin`: when a worst case first brings the
    /// state to within the margin of leaving.
    pub exit_times_margin: Option<Vec<f64>>,
}

/// Where and how often a march switched to its settling finish.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FinishReport {
    /// Backward (pseudo-)time at the switch.
    pub from: f64,
    /// Steps of the configured scheme before it.
    pub high_order_steps: usize,
    /// Whether it began on noise (the band moving back and forth by the tolerance or more,
    /// no further over a window than in one check) rather than at a quiet check.
    pub on_noise: bool,
    /// The largest change of a band node's value from the state the correction was frozen
    /// at to the march's end: far from that state the frozen correction is stale, and the
    /// answer drifts toward the first-order scheme's (more dissipative) one.
    pub moved: f64,
    /// Nodes that changed sides over the finish.
    pub flips: usize,
}

/// A face of the grid that the computed set reached during the march.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceContact {
    pub axis: usize,
    /// The `hi` face (`false`: the `lo` face).
    pub high: bool,
    /// Seconds of the march at the step that first reached it (forward modes: `t`; backward
    /// modes: backward time).
    pub first_at: f64,
}

/// A progress report at each convergence check.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    pub horizon_reached: f64,
    pub horizon: f64,
    pub steps: usize,
    pub max_delta_band: f64,
    /// How many band nodes moved by the tolerance or more.
    pub band_over: usize,
    pub membership_changes: usize,
    /// Of the changes, how many entered the set.
    pub entered: usize,
    /// The comparison with the window's anchor (converging marches): the anchor's check
    /// number, the largest band motion since it and the nodes that changed sides since it.
    pub window: Option<(usize, f64, usize)>,
    /// The march is in its settling finish.
    pub finishing: bool,
}

/// Watches a solve (progress bars, logs). The default does nothing.
pub trait Observer {
    fn progress(&mut self, _p: &Progress) {}
}

/// An observer that ignores everything.
pub struct Silent;
impl Observer for Silent {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::convergence::Band;

    fn rule(tolerance: f64) -> StopRule {
        StopRule {
            horizon: 1.0,
            check_every: 0.1,
            tolerance,
            finish: Finish::Monotone,
            band: Band::Cells(2),
            time_steps: TimeSteps::Uniform,
            active_set: ActiveSet::Off,
            infinite_horizon: false,
            stop_when_empty: false,
            exit_margin: None,
        }
    }

    fn check(band_over: usize, flips: usize) -> Comparison {
        Comparison { max_delta_band: 1e-5, band_nodes: 100, band_over, membership_changes: flips, entered: 0 }
    }

    #[test]
    fn a_check_settles_only_when_nothing_moved_or_flipped_since_the_last_check_and_the_anchor() {
        let rule = rule(1e-2);
        assert!(rule.settled(&check(0, 0), &check(0, 0), 0.1));
        // A single node at the tolerance, or a single flip, in either comparison keeps it marching.
        assert!(!rule.settled(&check(1, 0), &check(0, 0), 0.1));
        assert!(!rule.settled(&check(0, 1), &check(0, 0), 0.1));
        assert!(!rule.settled(&check(0, 0), &check(1, 0), 0.1));
        assert!(!rule.settled(&check(0, 0), &check(0, 1), 0.1));
        // An empty band, or a tolerance of 0, never settles.
        let empty = Comparison { band_nodes: 0, ..check(0, 0) };
        assert!(!rule.settled(&empty, &check(0, 0), 0.1));
        assert!(!rule.settled(&check(0, 0), &empty, 0.1));
        assert!(!super::tests::rule(0.0).settled(&check(0, 0), &check(0, 0), 0.1));
        // Ten checks in the horizon: a speed of a tenth of the tolerance per check could still
        // move the band by the tolerance; a little less could not.
        let creeping = Comparison { max_delta_band: 1e-3, ..check(0, 0) };
        assert!(!rule.settled(&creeping, &check(0, 0), 0.1));
        let slower = Comparison { max_delta_band: 0.9e-3, ..check(0, 0) };
        assert!(rule.settled(&slower, &check(0, 0), 0.1));
        // The same motion over a check cut to a tenth by the horizon is ten times the speed.
        assert!(!rule.settled(&slower, &check(0, 0), 0.01));
    }
}
