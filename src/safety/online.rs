//! Online updates of a safe set: the current value function and its bound, replaced in the
//! background while control continues.
//!
//! An update runs on its own thread: it computes the new bound (a GP refit and its grid
//! evaluation, whatever the caller hands it), warm-starts the solve from the current value
//! function (`solve::warm_start::prepare`, so a tighter bound follows `on_tighter` and a wider
//! one is exact), and sends the result back; [`OnlineSafety::poll`] swaps it in, one `Arc`
//! store, between two control steps. The control thread never waits for a solve, and an
//! update that fails leaves the current value function in place. Off the critical path the
//! same thread then solves the new bound cold, so warm and cold are timed on the same data.
//!
//! A panic in the update (the caller's bound or the warm solve) is that update's failure: it
//! arrives as [`Event::Failed`] like any other, so a loop that waits for the update in flight
//! hears of it and may ask again. The cold recompute only times the comparison: one that
//! fails sends nothing.

use crate::error::{Error, Result};
use crate::numerics::field::DisturbanceBounds;
use crate::solve::problem::{Problem, Silent};
use crate::solve::system::System;
use crate::solve::warm_start::{prepare, OnTighter, Prepared, WarmReport, WarmStart};
use std::any::Any;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::mpsc::{channel, Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// A value function in force, with the problem (grid, bound) it was solved for.
#[derive(Debug, Clone)]
pub struct Live {
    pub problem: Problem,
    pub values: Vec<f64>,
    /// Counts the updates swapped in (0: the initial solve).
    pub version: usize,
    /// Whether `values` is its problem's converged fixed point: then an update whose bound
    /// equals this one at every node has nothing to solve. A start not known to have
    /// converged is marched on, as any other.
    pub converged: bool,
}

/// How one update went.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateReport {
    /// Why it was asked for (the caller's word: "schedule", "contraction", ...).
    pub trigger: String,
    /// Seconds from the request to the new bound (GP work).
    pub bound_seconds: f64,
    /// Seconds of the warm-started solve.
    pub solve_seconds: f64,
    /// Request to result ready: the latency of the update, GP work included.
    pub latency_seconds: f64,
    pub steps: usize,
    pub converged: bool,
    pub safe_fraction: f64,
    pub warm_start: WarmReport,
}

/// The cold solve of an update's bound, done after the warm one (not on the critical path).
#[derive(Debug, Clone, PartialEq)]
pub struct ColdReport {
    pub trigger: String,
    pub seconds: f64,
    pub steps: usize,
    pub safe_fraction: f64,
}

/// What [`OnlineSafety::poll`] found.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// An update landed and is now live.
    Swapped(UpdateReport),
    /// An update failed; the value function in force stays.
    Failed { trigger: String, error: Error },
    /// An update's set came out empty: no safe set exists under its bound. The value function
    /// in force stays, and its guarantee is broken by the data the bound was learned from;
    /// [`Exhausted::value`] is the march's last value, for a best-effort controller.
    NoSafeSet(Box<Exhausted>),
    /// The cold recompute of a landed update finished.
    Cold(ColdReport),
}

/// An update whose bound leaves no safe set.
#[derive(Debug, Clone)]
pub struct Exhausted {
    pub trigger: String,
    /// What the update reports ([`crate::ErrorKind::NoSafeSet`]: the horizon by which every
    /// node was unsafe, and the bound's extremes).
    pub error: Error,
    pub bound_seconds: f64,
    pub solve_seconds: f64,
    /// Request to the verdict (the first march's end), GP work included.
    pub verdict_seconds: f64,
    /// Request to the best-effort value's being ready (the second march's end).
    pub latency_seconds: f64,
    pub steps: usize,
    /// The horizon the verdict's march reached: the first check where every node was unsafe.
    pub horizon: f64,
    /// The verdict's steps and the best-effort march's, together (`steps`).
    pub best_effort_steps: usize,
    /// The best-effort value on the update's problem (its new bound, uniform steps;
    /// `converged` false): `−T_m(x)`, where `T_m(x)` is the time a worst-case disturbance of
    /// the bound needs to bring the state to within `best_effort_margin` of leaving the
    /// constraint set against the best control (the horizon at which a cold march from `c`
    /// first finds `V > −margin` at `x`; 0 within the margin). Its safety input `u*` climbs
    /// `T_m`: it delays the worst case's approach for as long as the bound lets the controller
    /// know ([`crate::safety::best_effort`] hands the states within the margin to the live
    /// value).
    /// `None` unless [`OnlineSafety::best_effort_margin`] asked for it.
    pub value: Option<Arc<Live>>,
}

/// Equal reports: the same figures and the same value (its problem is not compared).
impl PartialEq for Exhausted {
    fn eq(&self, other: &Self) -> bool {
        (&self.trigger, &self.error, self.steps, self.horizon)
            == (&other.trigger, &other.error, other.steps, other.horizon)
            && (self.bound_seconds, self.solve_seconds, self.latency_seconds)
                == (other.bound_seconds, other.solve_seconds, other.latency_seconds)
            && self.value.as_ref().map(|v| &v.values) == other.value.as_ref().map(|v| &v.values)
    }
}

/// What [`OnlineSafety::wait_timeout`] took before the update finished or the time ran out.
#[derive(Debug, Clone, PartialEq)]
pub struct Waited {
    /// The events that arrived, taken as [`OnlineSafety::poll`] takes them (a landed update
    /// is live).
    pub events: Vec<Event>,
    /// The time ran out with the update (or its cold recompute) still running: its later
    /// events come to a later `poll` or wait.
    pub timed_out: bool,
}

enum Message {
    Warm(Box<(Live, UpdateReport)>),
    Failed(String, Error),
    Empty(Box<Exhausted>),
    Cold(ColdReport),
}

/// The current value function, and at most one update in flight.
pub struct OnlineSafety {
    system: System,
    live: Arc<Live>,
    policy: OnTighter,
    /// Whether to solve each update cold too (for the comparison).
    pub compare_cold: bool,
    /// Whether an update that finds no safe set also computes the best-effort value
    /// ([`Exhausted::value`], a second march), and how far inside the constraint set (in
    /// `c`'s units) that value counts the state as near leaving. `None`: no best effort.
    pub best_effort_margin: Option<f64>,
    inbox: Option<Receiver<Message>>,
    worker: Option<JoinHandle<()>>,
}

impl OnlineSafety {
    /// Starts from a solved problem (a viability value function on `problem.grid`);
    /// `converged` says whether its march converged (`Outcome::converged`).
    pub fn new(system: System, problem: Problem, values: Vec<f64>, converged: bool, policy: OnTighter) -> Result<Self> {
        if values.len() != problem.grid.len() {
            return Err(Error::input(
                "values",
                format!("expected {} values, got {}", problem.grid.len(), values.len()),
            ));
        }
        // The loop filters toward a set the state may stay in forever: a viability kernel of
        // a time-invariant problem, not a tube, a forward set or a set at one instant.
        if problem.mode != crate::solve::problem::Mode::Viability || problem.time_varying.is_some() {
            let key = match &problem.time_varying {
                Some(tv) if tv.dynamics => "dynamics",
                Some(tv) if tv.set.is_some() => problem.mode.set_key(),
                Some(_) => "obstacle",
                None => "solve.mode",
            };
            return Err(Error::input(
                key,
                format!(
                    "the safe-learning loop keeps the state in a safe set forever: it needs a time-invariant \
                     viability problem, not {} `{}`{}",
                    if problem.time_varying.is_some() { "the time-varying" } else { "mode" },
                    problem.mode.name(),
                    if problem.time_varying.is_some() { " problem" } else { "" }
                ),
            ));
        }
        // Contraction holds the state to `{V ≤ V(x)}` at whatever level the state is at, and
        // the filter steers by `∇V` there; a floor makes every level below `−β` one flat set
        // with `∇V = 0`. The loop's solves run without one.
        if let Some(beta) = problem.value_floor {
            return Err(Error::input(
                "solve.value_floor",
                format!(
                    "the safe-learning loop contracts to sub-level sets at any depth and steers by the value's \
                     gradient there, which a floor at -{beta} flattens; remove solve.value_floor"
                ),
            ));
        }
        Ok(OnlineSafety {
            system,
            live: Arc::new(Live { problem, values, version: 0, converged }),
            policy,
            compare_cold: true,
            best_effort_margin: None,
            inbox: None,
            worker: None,
        })
    }

    /// The value function in force (cheap: a reference count).
    pub fn live(&self) -> Arc<Live> {
        self.live.clone()
    }

    pub fn system(&self) -> &System {
        &self.system
    }

    /// Whether an update (or its cold recompute) is still running.
    pub fn busy(&self) -> bool {
        self.worker.as_ref().is_some_and(|w| !w.is_finished())
    }

    /// Starts an update in the background: `bound` computes the new bound on the live grid
    /// (it runs on the update's thread, so its cost is part of the latency). Returns `false`
    /// and does nothing while another update is in flight.
    pub fn request<F>(&mut self, trigger: &str, bound: F) -> bool
    where
        F: FnOnce(&Problem) -> Result<DisturbanceBounds> + Send + 'static,
    {
        if self.busy() {
            return false;
        }
        let (send, inbox) = channel();
        let (system, live, policy, cold) = (self.system.clone(), self.live.clone(), self.policy, self.compare_cold);
        let margin = self.best_effort_margin;
        let trigger = trigger.to_string();
        self.inbox = Some(inbox);
        self.worker = Some(std::thread::spawn(move || {
            let clock = Instant::now();
            // Unwind safety: after a panic nothing the update touched is read again (the
            // live value function is shared read-only, and the cold solve runs only after a
            // warm one that returned).
            let warm =
                catch_unwind(AssertUnwindSafe(|| update(&system, &live, policy, &trigger, bound, margin, clock)))
                    .unwrap_or_else(|payload| Err(panicked(&trigger, payload.as_ref())));
            let problem = match warm {
                Ok(Updated::Landed(next, report)) => {
                    let next = *next;
                    let problem = next.problem.clone();
                    if send.send(Message::Warm(Box::new((next, report)))).is_err() {
                        return;
                    }
                    problem
                }
                Ok(Updated::Empty(exhausted)) => {
                    let _ = send.send(Message::Empty(exhausted));
                    return;
                }
                Err(e) => {
                    let _ = send.send(Message::Failed(trigger, e));
                    return;
                }
            };
            if cold {
                let clock = Instant::now();
                if let Ok(outcome) = system.solve(&problem, None, &mut Silent) {
                    let report = ColdReport {
                        trigger,
                        seconds: clock.elapsed().as_secs_f64(),
                        steps: outcome.steps,
                        safe_fraction: outcome.safe_fraction,
                    };
                    let _ = send.send(Message::Cold(report));
                }
            }
        }));
        true
    }

    /// Takes what the update thread has sent since the last call, swapping a landed update
    /// in. Never blocks.
    pub fn poll(&mut self) -> Vec<Event> {
        let mut messages = Vec::new();
        if let Some(inbox) = &self.inbox {
            // Empty or disconnected: nothing more for now.
            while let Ok(message) = inbox.try_recv() {
                messages.push(message);
            }
        }
        messages.into_iter().map(|m| self.take(m)).collect()
    }

    /// Waits for the update in flight (and its cold recompute) and takes its events: for a
    /// deterministic clock, which lands updates at modelled times instead of wall-clock ones.
    /// It blocks as long as the update runs; [`OnlineSafety::wait_timeout`] is the bounded wait.
    pub fn wait(&mut self) -> Vec<Event> {
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
        self.poll()
    }

    /// [`OnlineSafety::wait`], for at most `timeout`: takes what arrives until the update in
    /// flight (and its cold recompute) is done, or until the time runs out, when the update
    /// goes on running and `timed_out` says so. With nothing in flight it returns at once.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Waited {
        let deadline = Instant::now() + timeout;
        let mut messages = Vec::new();
        let mut timed_out = false;
        if let Some(inbox) = &self.inbox {
            loop {
                // A message already sent is taken even when no time is left.
                match inbox.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                    Ok(message) => messages.push(message),
                    // The thread dropped its sender: it has sent all it will.
                    Err(RecvTimeoutError::Disconnected) => break,
                    Err(RecvTimeoutError::Timeout) => {
                        timed_out = true;
                        break;
                    }
                }
            }
        }
        if !timed_out {
            if let Some(worker) = self.worker.take() {
                let _ = worker.join();
            }
        }
        Waited { events: messages.into_iter().map(|m| self.take(m)).collect(), timed_out }
    }

    fn take(&mut self, message: Message) -> Event {
        match message {
            Message::Warm(boxed) => {
                let (mut next, report) = *boxed;
                next.version = self.live.version + 1;
                self.live = Arc::new(next);
                Event::Swapped(report)
            }
            Message::Failed(trigger, error) => Event::Failed { trigger, error },
            Message::Empty(mut exhausted) => {
                if let Some(value) = exhausted.value.as_mut() {
                    Arc::make_mut(value).version = self.live.version;
                }
                Event::NoSafeSet(exhausted)
            }
            Message::Cold(report) => Event::Cold(report),
        }
    }
}

/// The failure an update that panicked reports, with the panic's message when it has one
/// (`panic!` with a literal or a format string).
fn panicked(trigger: &str, payload: &(dyn Any + Send)) -> Error {
    let message =
        payload.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| payload.downcast_ref::<String>().cloned());
    Error::numerical(match message {
        Some(m) => format!("the update `{trigger}` panicked: {m}; the value function in force stays"),
        None => format!("the update `{trigger}` panicked (no message); the value function in force stays"),
    })
}

/// What an update that ran to its end found.
enum Updated {
    Landed(Box<Live>, UpdateReport),
    Empty(Box<Exhausted>),
}

/// The warm-started update of `live` to the bound `bound` computes.
fn update<F>(
    system: &System,
    live: &Live,
    policy: OnTighter,
    trigger: &str,
    bound: F,
    margin: Option<f64>,
    clock: Instant,
) -> Result<Updated>
where
    F: FnOnce(&Problem) -> Result<DisturbanceBounds>,
{
    let old = &live.problem;
    let disturbance = bound(old)?;
    let bound_seconds = clock.elapsed().as_secs_f64();
    let mut problem = old.clone();
    problem.disturbance = disturbance;
    // An empty set is known at the first check that finds every node unsafe.
    problem.stop.stop_when_empty = true;
    let warm = WarmStart {
        grid: old.grid.clone(),
        values: crate::numerics::scalar::Values::F64(live.values.clone()),
        bound: Some(crate::solve::warm_start::BoundRecord::of_bounds(&old.disturbance)),
        node_bounds: match &old.disturbance {
            DisturbanceBounds::PerNode(b) => Some(b.clone()),
            DisturbanceBounds::Uniform(_) => None,
        },
        fingerprint: Some(old.fingerprint.clone()),
        // A new bound is a fresh march from the old fixed point (its clock starts at 0).
        horizon: 0.0,
        converged: live.converged,
        source: format!("live value function {}", live.version),
    };
    let (start, mut warm_start) = prepare(&warm, &problem, policy)?;
    // The same problem and a bound equal at every node: the value in force is this march's
    // converged fixed point already, and marching on would only stir the scheme's noise
    // until a convergence check passed (one to two checks: 66 to 132 steps at 49^4).
    if live.converged && warm_start.continued_from.is_some() && !warm_start.resampled {
        let values = live.values.clone();
        let safe_fraction = values.iter().filter(|v| **v <= 0.0).count() as f64 / values.len().max(1) as f64;
        warm_start.note = Some("the bound did not move: the value in force is this problem's fixed point".into());
        let report = UpdateReport {
            trigger: trigger.to_string(),
            bound_seconds,
            solve_seconds: 0.0,
            latency_seconds: clock.elapsed().as_secs_f64(),
            steps: 0,
            converged: true,
            safe_fraction,
            warm_start,
        };
        return Ok(Updated::Landed(Box::new(Live { problem, values, version: 0, converged: true }), report));
    }
    let solve_clock = Instant::now();
    let from = start.as_ref().map(Prepared::start);
    let outcome = system.solve_from(&problem, from, &mut Silent)?;
    // Every node unsafe: the march only grows V, so the set of every longer horizon is empty
    // too. The bound leaves no safe set, which is not a convergence failure.
    if problem.mode == crate::solve::problem::Mode::Viability && outcome.safe_fraction == 0.0 {
        let error = Error::no_safe_set(format!(
            "no safe set under this bound: every node is unsafe by {:.3} s of horizon ({} steps); the bound reaches {} \
             (more than the control can reject somewhere the state must pass)",
            outcome.horizon,
            outcome.steps,
            problem.disturbance.extremes()
        ));
        // The best effort climbs the time a worst case needs to force each state out: a cold
        // march from c in uniform (real) time, recording when each node turns unsafe.
        let verdict_seconds = clock.elapsed().as_secs_f64();
        let (value, best_effort_steps) = match margin {
            Some(margin) => {
                let mut timed = problem.clone();
                timed.stop.time_steps = crate::solve::problem::TimeSteps::Uniform;
                timed.stop.exit_margin = Some(margin);
                let exits = system.solve(&timed, None, &mut Silent)?;
                let Some(near) = exits.exit_times_margin else {
                    return Err(Error::numerical("the best-effort march recorded no exit times"));
                };
                timed.stop.stop_when_empty = false;
                let values = near.iter().map(|t| -t).collect();
                (Some(Arc::new(Live { problem: timed, values, version: 0, converged: false })), exits.steps)
            }
            None => (None, 0),
        };
        let (steps, horizon) = (outcome.steps + best_effort_steps, outcome.horizon);
        return Ok(Updated::Empty(Box::new(Exhausted {
            trigger: trigger.to_string(),
            error,
            bound_seconds,
            solve_seconds: solve_clock.elapsed().as_secs_f64(),
            verdict_seconds,
            latency_seconds: clock.elapsed().as_secs_f64(),
            steps,
            horizon,
            best_effort_steps,
            value,
        })));
    }
    // Stopped by the horizon, a viability march lies between the old fixed point and the new
    // one: its set may be larger than the new bound allows. It is not swapped in; the value
    // function in force stays, and so does a contracted level.
    if !outcome.converged {
        return Err(Error::numerical(format!(
            "the update did not converge by solve.horizon = {} ({} steps, safe fraction {:.4}): its set could be \
             too large, so it is not used",
            problem.stop.horizon, outcome.steps, outcome.safe_fraction
        )));
    }
    let solve_seconds = solve_clock.elapsed().as_secs_f64();
    let report = UpdateReport {
        trigger: trigger.to_string(),
        bound_seconds,
        solve_seconds,
        latency_seconds: clock.elapsed().as_secs_f64(),
        steps: outcome.steps,
        converged: outcome.converged,
        safe_fraction: outcome.safe_fraction,
        warm_start,
    };
    problem.stop.stop_when_empty = false;
    let live = Live { problem, values: outcome.values.to_f64(), version: 0, converged: outcome.converged };
    Ok(Updated::Landed(Box::new(live), report))
}
