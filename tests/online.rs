//! Online updates: a new bound is solved in the background from the live value function and
//! swapped in; control never waits, failures keep the old value function, and the cold
//! recompute of the same bound is timed beside the warm one.

mod common;
use hjr::app::config::Config;
use hjr::model::sets::SetShape;
use hjr::numerics::field::{DisturbanceBounds, NodeBoxes};
use hjr::numerics::stencil::GHOST;
use hjr::safety::best_effort::Cause;
use hjr::safety::online::{Event, OnlineSafety};
use hjr::solve::warm_start::{prepare, BoundChange, BoundRecord, OnTighter, WarmStart};
use hjr::{Error, Problem, Silent, System, Values};
use std::time::{Duration, Instant};

/// Far longer than any update here takes (seconds): a stuck worker fails its test at this
/// deadline instead of hanging the run.
const DEADLINE: Duration = Duration::from_secs(120);

fn widened(_: &hjr::Problem) -> hjr::Result<DisturbanceBounds> {
    Ok(DisturbanceBounds::Uniform(SetShape::Box { lo: vec![-0.5], hi: vec![0.5] }))
}

/// Everything the update in flight sends, or a failure if it is still running at the deadline.
fn settle(online: &mut OnlineSafety) -> Vec<Event> {
    let waited = online.wait_timeout(DEADLINE);
    assert!(!waited.timed_out, "the update was still running after {DEADLINE:?}; it had sent {:?}", waited.events);
    waited.events
}

/// The vertical quadrotor on an `n × n` grid, solved for its ±0.3 bound.
fn quad2d(n: usize) -> (System, Problem, Vec<f64>) {
    let shape = vec![format!("grid.shape=[{n},{n}]")];
    let (system, problem) = Config::from_toml(&common::example("quad2d.toml"), &shape).unwrap().resolve().unwrap();
    let initial = system.solve(&problem, None, &mut Silent).unwrap();
    assert!(initial.converged);
    (system, problem, initial.values.to_f64())
}

#[test]
fn an_update_lands_in_the_background_and_equals_the_warm_solve() {
    let (system, problem) = Config::from_toml(&common::example("quad2d.toml"), &[]).unwrap().resolve().unwrap();
    let initial = system.solve(&problem, None, &mut Silent).unwrap();
    let mut online =
        OnlineSafety::new(system.clone(), problem.clone(), initial.values.to_f64(), initial.converged, OnTighter::Cold)
            .unwrap();
    assert!(online.request("schedule", widened));
    assert!(!online.request("again", widened), "one update at a time");
    // The control thread keeps reading the live value function meanwhile.
    let (mut polls, deadline) = (0, Instant::now() + DEADLINE);
    let swapped = loop {
        let events = online.poll();
        if let Some(Event::Swapped(r)) = events.iter().find(|e| matches!(e, Event::Swapped(_))) {
            break r.clone();
        }
        assert!(events.is_empty(), "expected the update to land, got {events:?}");
        assert_eq!(online.live().version, 0);
        assert!(Instant::now() < deadline, "no update landed within {DEADLINE:?} ({polls} polls)");
        polls += 1;
        std::thread::sleep(Duration::from_millis(1));
    };
    eprintln!("landed after {polls} polls: {swapped:?}");
    assert_eq!(online.live().version, 1);
    assert!(swapped.converged && swapped.warm_start.used && !swapped.warm_start.conservative, "{swapped:?}");
    assert!(swapped.latency_seconds >= swapped.solve_seconds);
    // The same warm start done here, synchronously.
    let mut wider = problem.clone();
    wider.disturbance = widened(&problem).unwrap();
    let (start, _) = prepare(&WarmStart::of(&problem, &initial, "here"), &wider, OnTighter::Cold).unwrap();
    let start = start.unwrap();
    let direct = system.solve_from(&wider, Some(start.start()), &mut Silent).unwrap();
    assert_eq!(online.live().values, direct.values.to_f64());
    // Then the cold recompute of the same bound, for the comparison.
    let cold = settle(&mut online).into_iter().find_map(|e| match e {
        Event::Cold(c) => Some(c),
        _ => None,
    });
    let cold = cold.expect("a cold report");
    let reference = system.solve(&wider, None, &mut Silent).unwrap();
    assert_eq!((cold.steps, cold.safe_fraction), (reference.steps, reference.safe_fraction));
    eprintln!(
        "warm {:.3} s ({} steps), cold {:.3} s ({} steps)",
        swapped.solve_seconds, swapped.steps, cold.seconds, cold.steps
    );
}

#[test]
fn a_failed_update_keeps_the_live_value_function() {
    let (system, problem) =
        Config::from_toml(&common::example("quad2d.toml"), &["grid.shape=[41,41]".into()]).unwrap().resolve().unwrap();
    let values = system.solve(&problem, None, &mut Silent).unwrap().values.to_f64();
    let mut online = OnlineSafety::new(system, problem, values.clone(), true, OnTighter::Cold).unwrap();
    assert!(online.request("contraction", |_| Err(Error::numerical("the GP fit failed from every start"))));
    let events = settle(&mut online);
    assert!(matches!(&events[..], [Event::Failed { trigger, .. }] if trigger == "contraction"), "{events:?}");
    assert_eq!((online.live().version, &online.live().values), (0, &values));
    // The next update can still run.
    assert!(online.request("schedule", widened));
    assert!(settle(&mut online).iter().any(|e| matches!(e, Event::Swapped(_))));
    assert_eq!(online.live().version, 1);
}

/// A march cut off by the horizon lies between the old fixed point and the new one: its set
/// may be larger than the new bound allows, so the update fails and the old one stays.
#[test]
fn an_update_that_does_not_converge_is_not_swapped_in() {
    let (system, problem) =
        Config::from_toml(&common::example("quad2d.toml"), &["grid.shape=[41,41]".into()]).unwrap().resolve().unwrap();
    let values = system.solve(&problem, None, &mut Silent).unwrap().values.to_f64();
    let mut short = problem.clone();
    short.stop.horizon = 0.05;
    let mut online = OnlineSafety::new(system, short, values.clone(), true, OnTighter::Cold).unwrap();
    online.compare_cold = false;
    assert!(online.request("schedule", widened));
    let events = settle(&mut online);
    match &events[..] {
        [Event::Failed { error, .. }] => assert!(error.message.contains("did not converge"), "{}", error.message),
        other => panic!("expected a failed update, got {other:?}"),
    }
    assert_eq!((online.live().version, &online.live().values), (0, &values));
}

/// A refit whose bound equals the one in force at every node (a learned bound that is the
/// prior wherever the data do not reach) has nothing to solve: the value in force is already
/// that problem's converged fixed point, and it lands as it is, without a step. A bound that
/// moves at a single node still marches.
#[test]
fn an_update_whose_bound_did_not_move_lands_without_a_step() {
    let (system, problem) =
        Config::from_toml(&common::example("quad2d.toml"), &["grid.shape=[41,41]".into()]).unwrap().resolve().unwrap();
    let initial = system.solve(&problem, None, &mut Silent).unwrap();
    assert!(initial.converged);
    let values = initial.values.to_f64();
    let nodes = problem.grid.len();
    let per_node = move |wider_at: Option<usize>| {
        move |_: &hjr::Problem| {
            let (mut lo, mut hi) = (vec![-0.3; nodes], vec![0.3; nodes]);
            if let Some(n) = wider_at {
                (lo[n], hi[n]) = (-0.4, 0.4);
            }
            Ok(DisturbanceBounds::PerNode(hjr::numerics::field::NodeBoxes { dim: 1, nodes, lo, hi }))
        }
    };
    // A start not known to have converged is marched on, even for the same bound.
    let mut unknown =
        OnlineSafety::new(system.clone(), problem.clone(), values.clone(), false, OnTighter::Cold).unwrap();
    unknown.compare_cold = false;
    assert!(unknown.request("schedule", per_node(None)));
    match &settle(&mut unknown)[..] {
        [Event::Swapped(r)] => assert!(r.steps > 0, "{r:?}"),
        other => panic!("expected a swapped update, got {other:?}"),
    }
    let mut online = OnlineSafety::new(system, problem, values.clone(), true, OnTighter::Cold).unwrap();
    online.compare_cold = false;
    assert!(online.request("schedule", per_node(None)));
    let same = match &settle(&mut online)[..] {
        [Event::Swapped(r)] => r.clone(),
        other => panic!("expected a swapped update, got {other:?}"),
    };
    assert_eq!((same.steps, same.solve_seconds, same.converged), (0, 0.0, true), "{same:?}");
    assert!(same.warm_start.note.as_deref().is_some_and(|n| n.contains("did not move")), "{same:?}");
    let safe = values.iter().filter(|v| **v <= 0.0).count() as f64 / nodes as f64;
    assert_eq!((online.live().version, &online.live().values, same.safe_fraction), (1, &values, safe));
    // Wider at one node near the set's edge: the march runs.
    let edge = (0..nodes).find(|&n| values[n] <= 0.0).unwrap();
    assert!(online.request("schedule", per_node(Some(edge))));
    match &settle(&mut online)[..] {
        [Event::Swapped(r)] => assert!(r.steps > 0 && r.warm_start.continued_from.is_none(), "{r:?}"),
        other => panic!("expected a swapped update, got {other:?}"),
    }
}

#[test]
fn the_loop_refuses_sets_the_state_cannot_stay_in() {
    // A reach-avoid set and a time-varying safe set are no places to stay forever.
    let cases = [
        ("reach_avoid.toml", "solve.mode", "mode `reach_avoid`"),
        ("time_varying.toml", "dynamics", "time-varying `reach`"),
    ];
    for (config, key, word) in cases {
        let config = Config::from_toml(&common::example(config), &[]).unwrap();
        let (system, problem) = config.resolve().unwrap();
        let values = vec![0.0; problem.grid.len()];
        let e = OnlineSafety::new(system, problem, values, false, OnTighter::Cold).err().expect("refused");
        assert_eq!(e.key, key, "{e}");
        assert!(e.message.contains(word), "{e}");
    }
}

#[test]
fn wait_timeout_returns_at_its_deadline_while_the_update_runs_on() {
    let (system, problem, values) = quad2d(41);
    let mut online = OnlineSafety::new(system, problem, values.clone(), true, OnTighter::Cold).unwrap();
    let idle = online.wait_timeout(Duration::ZERO);
    assert!(!idle.timed_out && idle.events.is_empty(), "nothing in flight, nothing to wait for: {idle:?}");
    // A bound that waits for the test's word: a worker stuck as long as the test likes.
    let (go, gate) = std::sync::mpsc::channel::<()>();
    assert!(online.request("stuck", move |_| {
        gate.recv().ok();
        Err(Error::numerical("released"))
    }));
    let clock = Instant::now();
    let waited = online.wait_timeout(Duration::from_millis(200));
    assert!(waited.timed_out && waited.events.is_empty(), "{waited:?}");
    assert!(clock.elapsed() >= Duration::from_millis(200), "returned after {:?}", clock.elapsed());
    assert!(online.busy() && online.live().version == 0);
    // Released, it finishes; the next wait takes what it sent.
    go.send(()).unwrap();
    let events = settle(&mut online);
    assert!(matches!(&events[..], [Event::Failed { trigger, .. }] if trigger == "stuck"), "{events:?}");
    assert!(!online.busy());
    assert_eq!((online.live().version, &online.live().values), (0, &values));
}

/// The caller's bound panics on the update's thread (a GP refit that indexes out of range):
/// the update fails like any other, naming its trigger and the panic's message, the value
/// function in force stays, and the next update runs.
#[test]
fn a_panicking_update_reports_failed_and_keeps_the_live_value_function() {
    let (system, problem, values) = quad2d(41);
    let mut online = OnlineSafety::new(system, problem, values.clone(), true, OnTighter::Cold).unwrap();
    let literal = |_: &hjr::Problem| -> hjr::Result<DisturbanceBounds> { panic!("the GP refit indexed out of range") };
    let formatted = |_: &hjr::Problem| -> hjr::Result<DisturbanceBounds> { panic!("{} samples, none finite", 12) };
    let cases: [(&str, Bound, &str); 2] = [
        ("contraction", literal, "the GP refit indexed out of range"),
        ("schedule", formatted, "12 samples, none finite"),
    ];
    for (trigger, bound, message) in cases {
        assert!(online.request(trigger, bound));
        match &settle(&mut online)[..] {
            [Event::Failed { trigger: t, error }] => {
                assert_eq!(t, trigger);
                assert!(error.message.contains("panicked") && error.message.contains(trigger), "{error}");
                assert!(error.message.contains(message), "{error}");
            }
            other => panic!("expected the panic as a failed update, got {other:?}"),
        }
        assert_eq!((online.live().version, &online.live().values), (0, &values));
    }
    assert!(online.request("schedule", widened));
    assert!(settle(&mut online).iter().any(|e| matches!(e, Event::Swapped(_))));
    assert_eq!(online.live().version, 1);
}

fn tight(_: &hjr::Problem) -> hjr::Result<DisturbanceBounds> {
    Ok(DisturbanceBounds::Uniform(SetShape::Box { lo: vec![-0.1], hi: vec![0.1] }))
}

/// Where `calm_above` tightens the bound.
const CALM_FROM_Z: f64 = 2.0;

/// ±0.3 below `z = 2`, ±0.1 from there up: tighter near the ceiling only.
fn calm_above(problem: &hjr::Problem) -> hjr::Result<DisturbanceBounds> {
    let (grid, nodes) = (&problem.grid, problem.grid.len());
    let (mut lo, mut hi, mut x) = (vec![-0.3; nodes], vec![0.3; nodes], [0.0; 2]);
    for n in 0..nodes {
        grid.node(n, &mut x);
        if x[0] >= CALM_FROM_Z {
            (lo[n], hi[n]) = (-0.1, 0.1);
        }
    }
    Ok(DisturbanceBounds::PerNode(NodeBoxes { dim: 1, nodes, lo, hi }))
}

type Bound = fn(&Problem) -> hjr::Result<DisturbanceBounds>;

/// `problem` with the bound `bound` computes.
fn with(problem: &Problem, bound: Bound) -> Problem {
    let mut next = problem.clone();
    next.disturbance = bound(problem).unwrap();
    next
}

/// The online update of `old` (converged for `problem`) to `bound` under `policy`: the value
/// function it swaps in, and its report.
fn updated(
    system: &System,
    problem: &Problem,
    old: &[f64],
    policy: OnTighter,
    bound: Bound,
) -> (Vec<f64>, hjr::safety::online::UpdateReport) {
    let mut online = OnlineSafety::new(system.clone(), problem.clone(), old.to_vec(), true, policy).unwrap();
    online.compare_cold = false;
    assert!(online.request("schedule", bound));
    let report = match &settle(&mut online)[..] {
        [Event::Swapped(r)] => r.clone(),
        other => panic!("expected a swapped update, got {other:?}"),
    };
    assert_eq!(online.live().problem.disturbance, bound(problem).unwrap());
    let w = &report.warm_start;
    assert!(report.converged && w.used, "{report:?}");
    assert_eq!((w.bound_change, w.policy), (BoundChange::Tighter, policy));
    (online.live().values.clone(), report)
}

/// The start `policy` gives a march of `next` from `old`, solved for `problem`, and the
/// values that march converges to: what the online update must equal.
fn marched(system: &System, problem: &Problem, old: &[f64], next: &Problem, policy: OnTighter) -> (Vec<f64>, Vec<f64>) {
    let warm = WarmStart {
        grid: problem.grid.clone(),
        values: Values::F64(old.to_vec()),
        bound: Some(BoundRecord::of_bounds(&problem.disturbance)),
        node_bounds: None,
        fingerprint: Some(problem.fingerprint.clone()),
        horizon: 0.0,
        converged: true,
        source: "here".into(),
    };
    let start = prepare(&warm, next, policy).unwrap().0.expect("a warm start");
    let outcome = system.solve_from(next, Some(start.start()), &mut Silent).unwrap();
    (start.values.to_f64(), outcome.values.to_f64())
}

fn cold(system: &System, problem: &Problem) -> Vec<f64> {
    let outcome = system.solve(problem, None, &mut Silent).unwrap();
    assert!(outcome.converged);
    outcome.values.to_f64()
}

/// "Conservative": never below the exact value function, whose stand-in is the cold solve,
/// converged to `solve.tolerance` (1e-4); the margin allows ten times that.
const CONVERGED_TO: f64 = 1e-3;

/// The most `a` lies below `b` at any node (≤ 0 when `a ≥ b` everywhere).
fn most_below(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(a, b)| b - a).fold(f64::NEG_INFINITY, f64::max)
}

/// Nodes safe under `a` but not under `b`, by more than `margin` in `b`.
fn safe_outside(a: &[f64], b: &[f64], margin: f64) -> usize {
    a.iter().zip(b).filter(|(a, b)| **a <= 0.0 && **b > margin).count()
}

fn safe_count(v: &[f64]) -> usize {
    v.iter().filter(|v| **v <= 0.0).count()
}

/// `keep` marches the new bound from the old fixed point, unchanged, and flags the result
/// conservative: a start `w ≥ c` converges to values at or above the exact ones, so it never
/// claims a state the cold solve of the tighter bound does not.
#[test]
fn keep_after_a_tighter_bound_marches_from_the_old_values_and_stays_conservative() {
    let (system, problem, old) = quad2d(61);
    for bound in [tight as Bound, calm_above] {
        let next = with(&problem, bound);
        let (kept, report) = updated(&system, &problem, &old, OnTighter::Keep, bound);
        let w = &report.warm_start;
        assert!(w.conservative && w.note.as_deref().is_some_and(|n| n.starts_with("kept although")), "{report:?}");
        let (start, direct) = marched(&system, &problem, &old, &next, OnTighter::Keep);
        assert_eq!(start, old, "keep starts from the old values");
        assert_eq!(kept, direct, "the update is that march");
        let cold = cold(&system, &next);
        let below = most_below(&kept, &cold);
        assert!(below <= CONVERGED_TO, "keep lies {below} below the cold solve");
        assert_eq!(safe_outside(&kept, &cold, CONVERGED_TO), 0, "keep claims states the cold solve does not");
        eprintln!(
            "keep: {} safe nodes ({} steps), old {}, cold {}; at most {below:.1e} below cold",
            safe_count(&kept),
            report.steps,
            safe_count(&old),
            safe_count(&cold)
        );
    }
}

/// `relax` with a state-independent bound: every node is tighter, the start is reset to `c`
/// everywhere, and the update is the cold solve of the new bound, exactly — not flagged.
#[test]
fn relax_after_a_tighter_uniform_bound_equals_the_cold_solve() {
    let (system, problem, old) = quad2d(61);
    let (relaxed, report) = updated(&system, &problem, &old, OnTighter::Relax, tight);
    let w = &report.warm_start;
    assert!(!w.conservative && w.note.as_deref().is_some_and(|n| n.starts_with("reset to c everywhere")), "{report:?}");
    let next = with(&problem, tight);
    assert_eq!(marched(&system, &problem, &old, &next, OnTighter::Relax).0, next.set_values);
    let cold = cold(&system, &next);
    let apart = relaxed.iter().zip(&cold).map(|(r, c)| (r - c).abs()).fold(0.0, f64::max);
    assert!(relaxed == cold, "relax differs from the cold solve by up to {apart}");
    // A tighter bound's set holds the old one (the value function is monotone in the bound),
    // and here it is larger.
    assert_eq!(safe_outside(&old, &relaxed, 0.0), 0);
    assert!(safe_count(&relaxed) > safe_count(&old) + 10, "{} vs {}", safe_count(&relaxed), safe_count(&old));
}

/// `relax` with a bound tighter near the ceiling only: the start is reset to `c` where the
/// bound tightened, grown by the stencil reach, and is the old value function elsewhere; the
/// result is flagged conservative and stays so against the cold solve.
#[test]
fn relax_after_a_bound_tighter_at_some_nodes_resets_only_there_and_stays_conservative() {
    let (system, problem, old) = quad2d(61);
    let next = with(&problem, calm_above);
    let (relaxed, report) = updated(&system, &problem, &old, OnTighter::Relax, calm_above);
    let w = &report.warm_start;
    assert!(w.conservative && w.note.as_deref().is_some_and(|n| n.starts_with("reset to c where")), "{report:?}");
    let (start, direct) = marched(&system, &problem, &old, &next, OnTighter::Relax);
    let grid = &problem.grid;
    let dz = grid.axis_coordinates(0)[1] - grid.axis_coordinates(0)[0];
    let reach = GHOST as f64 * dz * (1.0 + 1e-9);
    let (mut reset, mut kept, mut x) = (0, 0, [0.0; 2]);
    for n in 0..grid.len() {
        grid.node(n, &mut x);
        if x[0] >= CALM_FROM_Z - reach {
            assert_eq!(start[n], next.set_values[n], "reset within the stencil reach of the change (z = {})", x[0]);
            reset += 1;
        } else {
            assert_eq!(start[n], old[n], "kept out of its reach (z = {})", x[0]);
            kept += 1;
        }
    }
    assert!(reset > 0 && kept > 0, "{reset} reset, {kept} kept");
    assert_eq!(relaxed, direct, "the update is the march from that start");
    let cold = cold(&system, &next);
    let below = most_below(&relaxed, &cold);
    assert!(below <= CONVERGED_TO, "relax lies {below} below the cold solve");
    assert_eq!(safe_outside(&relaxed, &cold, CONVERGED_TO), 0, "relax claims states the cold solve does not");
    eprintln!(
        "relax: {reset} nodes reset, {kept} kept; {} safe nodes ({} steps), old {}, cold {}, {} cold-safe missed; \
         at most {below:.1e} below cold",
        safe_count(&relaxed),
        report.steps,
        safe_count(&old),
        safe_count(&cold),
        safe_outside(&cold, &relaxed, 0.0)
    );
}

#[test]
fn an_update_under_a_bound_beyond_the_control_reports_no_safe_set() {
    // quad2d's thrust nets vz' in [-3.69, 3.78] m/s²: a disturbance of ±4 beats it both ways,
    // so no state can stay in the altitude band. The update says so, and names the bound,
    // instead of reporting a march that did not converge.
    let (system, problem, values) = quad2d(41);
    let mut online = OnlineSafety::new(system, problem, values.clone(), true, OnTighter::Cold).unwrap();
    online.compare_cold = false;
    let storm = |_: &hjr::Problem| Ok(DisturbanceBounds::Uniform(SetShape::Box { lo: vec![-4.0], hi: vec![4.0] }));
    assert!(online.request("contraction", storm));
    match &settle(&mut online)[..] {
        [Event::NoSafeSet(e)] => {
            let error = &e.error;
            assert_eq!(error.kind, hjr::ErrorKind::NoSafeSet, "{error}");
            assert!(error.message.contains("no safe set") && error.message.contains("d in [-4.000, 4.000]"), "{error}");
            // The march stopped at the first check with every node unsafe, well short of the
            // horizon; no best effort was asked for, so no second march ran.
            assert!(e.horizon < 10.0 && e.best_effort_steps == 0 && e.value.is_none(), "{}", e.horizon);
        }
        other => panic!("expected an update reporting no safe set, got {} events", other.len()),
    }
    assert_eq!((online.live().version, &online.live().values), (0, &values));
}

/// What one run of [`track_loop`] did.
#[derive(Debug)]
struct TrackRun {
    first_violation: Option<f64>,
    violations: usize,
    first_no_safe_set: Option<f64>,
    best_effort_steps: usize,
    best_effort_from: Option<(f64, hjr::safety::best_effort::Cause)>,
}

/// A safe-learning loop on a track: `x'' = u + d`, `|u| ≤ 1`, `|x| ≤ 1`, solved for a calm
/// `|d| ≤ 0.1`. The true wind blows right, beating the control beyond `x = 0.87`
/// (`d = 1.5 (x − 0.2)` from 0.2, capped at 1.5), and is calm left of 0.2; at 12 s it
/// strengthens to `5 (x − 0.2)` (beating the control beyond 0.4). A tracking controller
/// swings the cart to ±0.95. The learner cannot localize (like a GP projected over the
/// states a subsystem lacks): its bound is `[−0.1, 3·max d measured]` everywhere, so it
/// leaves no safe set once the cart has met `d > 1/3` (at `x ≈ 0.42`). Updates land as soon as they are
/// solved. Returns what happened in 30 s.
fn track_loop(best_effort: bool) -> TrackRun {
    use hjr::safety::best_effort::{out_of_time, BestEffort};
    use hjr::safety::contraction::{Contraction, Release};
    use hjr::safety::control::SafetyController;
    use hjr::safety::filter::{Filtered, SafetyFilter};
    let shape = ["grid.shape=[61, 61]", "disturbance.lo=[-0.1]", "disturbance.hi=[0.1]"].map(String::from);
    let (system, problem) =
        Config::from_toml(&common::example("double_integrator.toml"), &shape).unwrap().resolve().unwrap();
    let initial = system.solve(&problem, None, &mut Silent).unwrap();
    assert!(initial.converged);
    let mut online =
        OnlineSafety::new(system.clone(), problem, initial.values.to_f64(), true, OnTighter::Relax).unwrap();
    online.compare_cold = false;
    online.best_effort_margin = best_effort.then_some(0.1);
    // At 12 s the wind right of 0.2 rises to the learned bound's worst case.
    let wind = |x: f64, t: f64| ((if t < 12.0 { 1.5 } else { 5.0 }) * (x - 0.2)).clamp(0.0, 1.5);
    let filter = SafetyFilter::switch(0.05);
    let mut contraction = Contraction::default();
    let mut effort = BestEffort::default();
    let (dt, mut x, mut strongest) = (0.01, vec![0.0, 0.0], 0.0f64);
    let mut run = TrackRun {
        first_violation: None,
        violations: 0,
        first_no_safe_set: None,
        best_effort_steps: 0,
        best_effort_from: None,
    };
    for k in 0..3000 {
        let t = k as f64 * dt;
        let live = online.live();
        let safety = SafetyController::new(&system, &live.problem, &live.values);
        let reference = 0.95 * (std::f64::consts::TAU * t / 12.0).sin();
        let u_perf = (4.0 * (reference - x[0]) - 3.0 * x[1]).clamp(-1.0, 1.0);
        let filtered = match effort.input(&system, &x, &live, dt).unwrap() {
            Some(u) => Filtered { u, overridden: true, value: safety.value(&x) },
            None => filter.apply(&safety, contraction.level(), &x, &[u_perf]).unwrap(),
        };
        let d = wind(x[0], t);
        for _ in 0..4 {
            let h = dt / 4.0;
            let (p, v) = (x[0], x[1]);
            let a = |p: f64| filtered.u[0] + wind(p, t);
            // Midpoint steps: the wind field is read where the cart is.
            let (pm, vm) = (p + 0.5 * h * v, v + 0.5 * h * a(p));
            x = vec![p + h * vm, v + h * a(pm)];
        }
        if x[0].abs() > 1.0 {
            run.violations += 1;
            run.first_violation.get_or_insert(t + dt);
        }
        if k % 5 != 0 {
            continue;
        }
        strongest = strongest.max(d);
        let bound = live.problem.disturbance.at_point(&live.problem.grid, &x);
        let outside = contraction.observe(filtered.value, &x, &[d], &bound, 1e-9);
        if best_effort && outside && effort.cause().is_none() && out_of_time(&system, &live, &x, &[d], 0.2, dt).unwrap()
        {
            effort.engage(Cause::OutOfTime, live.clone(), t);
        }
        if outside || k % 500 == 0 {
            let (hi, seen) = ((3.0 * strongest).max(0.1), contraction.observed());
            let learned =
                move |_: &Problem| Ok(DisturbanceBounds::Uniform(SetShape::Box { lo: vec![-0.1], hi: vec![hi] }));
            if online.request("contraction", learned) {
                for event in settle(&mut online) {
                    match event {
                        Event::Swapped(_) => {
                            let live = online.live();
                            let landing = contraction.land(Release::Learned, 0..seen, |xs, d| {
                                live.problem.disturbance.at_point(&live.problem.grid, xs).contains(d, 1e-9)
                            });
                            effort.landed(&live, landing.released);
                        }
                        Event::NoSafeSet(e) => {
                            assert_eq!(e.error.kind, hjr::ErrorKind::NoSafeSet, "{}", e.error);
                            // The best-effort value is −T_m, the worst case's time to push the
                            // cart to within the margin 0.1 of out: from rest at 0, d = hi
                            // against u = −1 pushes it right at hi − 1, so
                            // T_m(0, 0) = √(2·0.9 / (hi − 1)).
                            assert_eq!(e.value.is_some(), best_effort);
                            if let Some(value) = &e.value {
                                let at_rest = -value.problem.grid.interpolate(&value.values, &[0.0, 0.0]);
                                let closed = (1.8 / (hi - 1.0)).sqrt();
                                assert!(
                                    (at_rest - closed).abs() < 0.05 * closed,
                                    "T_m(0, 0) = {at_rest}, closed {closed}"
                                );
                                effort.engage(Cause::NoSafeSet, value.clone(), t);
                            }
                            run.first_no_safe_set.get_or_insert(t);
                        }
                        other => panic!("expected a landing or no safe set, got {other:?}"),
                    }
                }
            }
        }
    }
    (run.best_effort_steps, run.best_effort_from) = (effort.steps, effort.first);
    run
}

#[test]
fn a_loop_whose_wind_beats_the_control_reports_no_safe_set_and_best_effort_takes_over() {
    let today = track_loop(false);
    let effort = track_loop(true);
    eprintln!("flying on the value in force: {today:?}\nbest effort: {effort:?}");
    // Both runs learn that the bound leaves no safe set, at the same update, and say so
    // (the best-effort value's closed form is checked as it arrives).
    assert!(today.first_no_safe_set.is_some() && today.first_no_safe_set == effort.first_no_safe_set);
    assert_eq!((today.best_effort_steps, today.best_effort_from), (0, None));
    // Best effort takes over at the empty update and flies the rest of the run: no update
    // with a safe set lands after it.
    let Some((from, Cause::NoSafeSet)) = effort.best_effort_from else { panic!("{effort:?}") };
    assert_eq!(Some(from), effort.first_no_safe_set);
    // (It engages at the sample after step `from`'s input: every later step is best effort.)
    assert_eq!(effort.best_effort_steps, 3000 - 1 - (from / 0.01).round() as usize, "{effort:?}");
    // The value in force, its level contracted where the bound broke (x ≈ 0.45), holds the
    // cart there, in the wind; when the wind rises to what the bound said it could, the cart
    // is blown out. Best effort climbed the worst case's time to leave and had taken the
    // cart to the calm side, where the stronger wind never reaches it.
    let Some(blown) = today.first_violation else { panic!("expected the value in force to be blown out: {today:?}") };
    assert!(blown > 12.0, "{today:?}");
    assert!(effort.first_violation.map_or(true, |t| t > blown + 5.0), "best effort {effort:?} vs {today:?}");
    assert!(effort.violations * 4 < today.violations, "{effort:?} vs {today:?}");
}

#[test]
fn out_of_time_forecasts_a_held_disturbance_beyond_the_control() {
    use hjr::safety::best_effort::out_of_time;
    let (system, problem, values) = quad2d(41);
    let live = hjr::safety::online::Live { problem, values, version: 0, converged: true };
    // At 1 m and at rest: a held updraft of 5 m/s² beats the thrust (even u = 0 nets
    // +1.31 m/s²) and reaches the ceiling at 2.8 m within √(2·1.8/1.31) = 1.66 s; no input
    // gets it there in 0.2 s (at most 8.78 m/s² up: 0.18 m); a calm one never does.
    assert!(out_of_time(&system, &live, &[1.0, 0.0], &[5.0], 2.0, 0.01).unwrap());
    assert!(!out_of_time(&system, &live, &[1.0, 0.0], &[5.0], 0.2, 0.01).unwrap());
    assert!(!out_of_time(&system, &live, &[1.0, 0.0], &[0.2], 5.0, 0.01).unwrap());
    // Outside the constraint already: out.
    assert!(out_of_time(&system, &live, &[3.0, 0.0], &[0.0], 0.0, 0.01).unwrap());
}

#[test]
fn out_of_time_lets_a_periodic_axis_wrap_but_not_the_others() {
    use hjr::safety::best_effort::out_of_time;
    // A cart on a track (`|x| ≤ 1`) that also spins at 2 rad/s on a periodic angle: the angle
    // passes π within 0.1 s and wraps, which is no exit, where the held push d = 2 beats the
    // control (|u| ≤ 1) and carries the cart out of the track within 2 s.
    let config = r#"
name = "cylinder"
[dynamics]
type = "Expr"
states = ["x", "theta"]
f = [0, 2]
g = [[1], [0]]
e = [[1], [0]]
control = { type = "Box", lo = [-1.0], hi = [1.0] }
[disturbance]
type = "Box"
lo = [-0.5]
hi = [0.5]
[constraint]
type = "Box"
lo = [-1.0, -inf]
hi = [1.0, inf]
[grid]
lo = [-1.5, -3.141592653589793]
hi = [1.5, 3.141592653589793]
shape = [31, 24]
periodic = [1]
[scheme]
spatial = "weno5"
time = "rk3"
[solve]
mode = "viability"
horizon = 5.0
tolerance = 1e-3
"#;
    let (system, problem) = Config::from_toml(config, &[]).unwrap().resolve().unwrap();
    let initial = system.solve(&problem, None, &mut Silent).unwrap();
    assert!(initial.converged);
    let live = hjr::safety::online::Live { problem, values: initial.values.to_f64(), version: 0, converged: true };
    // |x'| = |u + d| ≤ 1.5 within the bound: the safety input holds the cart at 0; the angle
    // leaves [−π, π) many times in 2 s and is back every time.
    assert!(!out_of_time(&system, &live, &[0.0, 3.0], &[0.0], 2.0, 0.01).unwrap());
    assert!(!out_of_time(&system, &live, &[0.0, 3.0], &[0.5], 2.0, 0.01).unwrap());
    // Held at 2, the push beats the control by 1 m/s: out of the track (and the x range) in
    // about 1 s.
    assert!(out_of_time(&system, &live, &[0.0, 3.0], &[2.0], 2.0, 0.01).unwrap());
}

#[test]
fn best_effort_ends_only_when_a_safe_set_that_learned_the_data_lands() {
    use hjr::safety::best_effort::BestEffort;
    use std::sync::Arc;
    let (_, problem, values) = quad2d(21);
    let live = |version| {
        Arc::new(hjr::safety::online::Live {
            problem: problem.clone(),
            values: values.clone(),
            version,
            converged: true,
        })
    };
    let mut effort = BestEffort::default();
    // Out of time: a landing that did not learn the measurements keeps it, on the newer value.
    effort.engage(Cause::OutOfTime, live(0), 1.0);
    assert!(!effort.landed(&live(1), false));
    assert_eq!((effort.cause(), effort.value().map(|v| v.version)), (Some(Cause::OutOfTime), Some(1)));
    assert!(effort.landed(&live(2), true));
    assert_eq!(effort.cause(), None);
    // No safe set: an out-of-time forecast does not replace its better-informed value, and any
    // landing with a safe set ends it.
    effort.engage(Cause::NoSafeSet, live(7), 2.0);
    effort.engage(Cause::OutOfTime, live(3), 2.5);
    assert_eq!((effort.cause(), effort.value().map(|v| v.version)), (Some(Cause::NoSafeSet), Some(7)));
    assert!(effort.landed(&live(4), false));
    assert_eq!((effort.engagements, effort.first), (2, Some((1.0, Cause::OutOfTime))));
    assert!(!effort.landed(&live(5), true), "nothing to end");
}
