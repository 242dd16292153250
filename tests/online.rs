//! Online updates: a new bound is solved in the background from the live value function and
//! swapped in; control never waits, failures keep the old value function, and the cold
//! recompute of the same bound is timed beside the warm one.

mod common;
use hjr::app::config::Config;
use hjr::model::sets::SetShape;
use hjr::numerics::field::{DisturbanceBounds, NodeBoxes};
use hjr::numerics::stencil::GHOST;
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
        [Event::Failed { error, .. }] => {
            assert_eq!(error.kind, hjr::ErrorKind::NoSafeSet, "{error}");
            assert!(error.message.contains("no safe set") && error.message.contains("d in [-4.000, 4.000]"), "{error}");
        }
        other => panic!("expected an update reporting no safe set, got {other:?}"),
    }
    assert_eq!((online.live().version, &online.live().values), (0, &values));
}
