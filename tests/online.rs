//! Online updates: a new bound is solved in the background from the live value function and
//! swapped in; control never waits, failures keep the old value function, and the cold
//! recompute of the same bound is timed beside the warm one.

mod common;
use hjr::app::config::Config;
use hjr::model::sets::SetShape;
use hjr::numerics::field::DisturbanceBounds;
use hjr::safety::online::{Event, OnlineSafety};
use hjr::solve::warm_start::{prepare, OnTighter, WarmStart};
use hjr::{Error, Silent};

fn widened(_: &hjr::Problem) -> hjr::Result<DisturbanceBounds> {
    Ok(DisturbanceBounds::Uniform(SetShape::Box { lo: vec![-0.5], hi: vec![0.5] }))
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
    let mut polls = 0;
    let swapped = loop {
        let events = online.poll();
        if let Some(Event::Swapped(r)) = events.iter().find(|e| matches!(e, Event::Swapped(_))) {
            break r.clone();
        }
        assert_eq!(online.live().version, 0);
        polls += 1;
        std::thread::sleep(std::time::Duration::from_millis(1));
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
    let cold = online.wait().into_iter().find_map(|e| match e {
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
    let events = online.wait();
    assert!(matches!(&events[..], [Event::Failed { trigger, .. }] if trigger == "contraction"), "{events:?}");
    assert_eq!((online.live().version, &online.live().values), (0, &values));
    // The next update can still run.
    assert!(online.request("schedule", widened));
    assert!(online.wait().iter().any(|e| matches!(e, Event::Swapped(_))));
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
    let events = online.wait();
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
    match &unknown.wait()[..] {
        [Event::Swapped(r)] => assert!(r.steps > 0, "{r:?}"),
        other => panic!("expected a swapped update, got {other:?}"),
    }
    let mut online = OnlineSafety::new(system, problem, values.clone(), true, OnTighter::Cold).unwrap();
    online.compare_cold = false;
    assert!(online.request("schedule", per_node(None)));
    let same = match &online.wait()[..] {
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
    match &online.wait()[..] {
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
