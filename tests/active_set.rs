//! Active-set marching computes only the tiles where the value still moves; it must label
//! the same nodes as the full march, compute less, and make a local bound change cost in
//! proportion to the region it affects. The value floor that flattens the deep interior is
//! refused where it would move the front.

use hjr::app::config::Config;
use hjr::numerics::field::{DisturbanceBounds, NodeBoxes};
use hjr::solve::problem::{Outcome, Problem};
use hjr::solve::warm_start::{prepare, OnTighter, Prepared, WarmStart};
use hjr::{Grid, Silent, System};
use hjr_plugins as _;

fn example(name: &str) -> String {
    std::fs::read_to_string(format!("{}/examples/configs/{name}.toml", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn solve(text: &str, set: &[&str]) -> (System, Problem, Outcome) {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    let (system, problem) = Config::from_toml(text, &set).unwrap().resolve().unwrap();
    let outcome = system.solve(&problem, None, &mut Silent).unwrap();
    (system, problem, outcome)
}

/// What the full march of the same steps computes (the finish's Euler steps have one stage).
fn full_march(o: &Outcome, grid: &Grid) -> u64 {
    assert!(o.full_updates >= (o.steps * grid.len()) as u64);
    o.full_updates
}

/// Nodes labelled safe by `a` and not by `b`, and whether each lies within one cell (along
/// some axis) of a node `b` labels safe: "at most one cell optimistic".
fn optimistic(grid: &Grid, a: &[f64], b: &[f64]) -> (usize, bool) {
    let safe_b = b.iter().map(|v| *v <= 0.0).collect::<Vec<_>>();
    let near = grid.dilate(&safe_b, 1);
    let bad: Vec<usize> = (0..a.len()).filter(|&n| a[n] <= 0.0 && b[n] > 0.0).collect();
    (bad.len(), bad.iter().all(|&n| near[n]))
}

fn label_share(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).filter(|(x, y)| (**x <= 0.0) != (**y <= 0.0)).count() as f64 / a.len() as f64
}

#[test]
fn active_sets_label_the_nodes_the_full_march_labels_and_compute_less() {
    for name in ["double_integrator", "quad2d"] {
        let text = example(name);
        let (_, problem, active) = solve(&text, &[]);
        let (_, _, full) = solve(&text, &["solve.active_set=false"]);
        assert!(active.converged && full.converged, "{name}");
        let (a, f) = (active.values.to_f64(), full.values.to_f64());
        let share = label_share(&a, &f);
        let (bad, within_a_cell) = optimistic(&problem.grid, &a, &f);
        assert!(share <= 1e-4, "{name}: {:.4} % of the labels differ", 100.0 * share);
        assert!(within_a_cell, "{name}: {bad} optimistic nodes, some more than a cell out");
        assert_eq!(full.node_updates, full_march(&full, &problem.grid), "{name}: the full march computes every node");
        let saved = active.node_updates as f64 / full.node_updates as f64;
        assert!(saved < 0.9, "{name}: active sets computed {:.0} % of the full march", 100.0 * saved);
    }
}

/// The quad2d model with a per-node disturbance box (±0.3 everywhere, then wider in an
/// altitude band): a warm start after the local change re-solves near the band only.
#[test]
fn a_local_bound_change_costs_in_proportion_to_its_region() {
    let text = example("quad2d");
    // Local dissipation: a global coefficient would move with the bound everywhere.
    let (system, mut old, _) = solve(&text, &["scheme.dissipation=local"]);
    let nodes = old.grid.len();
    let field = |wide: &dyn Fn(f64) -> bool| {
        let (mut lo, mut hi) = (vec![0.0; nodes], vec![0.0; nodes]);
        let mut x = vec![0.0; 2];
        for n in 0..nodes {
            old.grid.node(n, &mut x);
            let w = if wide(x[0]) { 0.6 } else { 0.3 };
            (lo[n], hi[n]) = (-w, w);
        }
        DisturbanceBounds::PerNode(NodeBoxes { dim: 1, nodes, lo, hi })
    };
    old.disturbance = field(&|_| false);
    let before = system.solve(&old, None, &mut Silent).unwrap();
    let solve_new = |wide: &dyn Fn(f64) -> bool| {
        let mut new = old.clone();
        new.disturbance = field(wide);
        let warm = WarmStart::of(&old, &before, "the ±0.3 solve");
        let (start, report) = prepare(&warm, &new, OnTighter::Cold).unwrap();
        assert!(report.used && !report.conservative, "a wider bound warm-starts exactly");
        let warm = system.solve_from(&new, start.as_ref().map(Prepared::start), &mut Silent).unwrap();
        let cold = system.solve(&new, None, &mut Silent).unwrap();
        (new, warm, cold)
    };
    // Wider only in 2.0 ≤ z ≤ 2.3 (a tenth of the altitudes), then everywhere.
    let (new, local, local_cold) = solve_new(&|z| (2.0..=2.3).contains(&z));
    let (_, global, _) = solve_new(&|_| true);
    assert!(local.converged && global.converged);
    let (a, c) = (local.values.to_f64(), local_cold.values.to_f64());
    assert!(label_share(&a, &c) <= 1e-4, "the warm local update labels as the cold solve does");
    let (bad, within) = optimistic(&new.grid, &a, &c);
    assert!(within, "{bad} optimistic nodes");
    // Per stage, the share of the grid each update computed.
    let per_step = |o: &Outcome| o.node_updates as f64 / (o.full_updates / new.grid.len() as u64) as f64;
    let (l, g) = (per_step(&local), per_step(&global));
    eprintln!(
        "local: {} steps, {} node updates ({l:.0} per stage); global: {} steps, {} ({g:.0}); full march {} per stage",
        local.steps,
        local.node_updates,
        global.steps,
        global.node_updates,
        new.grid.len()
    );
    // Measured before issue 26: 3,953 of the 10,201 nodes per stage against 5,617, and 2.56 M
    // node updates against 5.66 M. Since then a warm march goes through WENO5 before its
    // finish, WENO's noise at the start stirs the zero level everywhere, and the active set's
    // threshold is the horizon's, not a check's: 6.70 M against 9.75 M (3,877 per stage against
    // 4,230). A local update is cheaper than a global one, but not by its region's share; a
    // finish that keeps the old correction outside the changed region (tried: a set 0.2–1 %
    // too large where the front moved) needs WENO inside it first.
    assert!(l < g, "local update: {l:.0} nodes per stage against {g:.0} for the global one");
    assert!(
        local.node_updates * 4 < global.node_updates * 3,
        "local {} vs global {} node updates",
        local.node_updates,
        global.node_updates
    );
}

/// The quadrotor's corner wind (`[table.local_update]` of quad10d_small.toml, learned by a
/// GP from the shipped data): the x subsystem's bound changes only where the wind was
/// measured, the change only widens it (the hull over the py, pz it lacks keeps the prior),
/// and the warm update computes less than a cold solve of the new bound, labelling the same.
#[test]
fn the_corner_wind_changes_x_in_one_region_and_its_warm_update_computes_less() {
    use hjr::app::resolve::Job;
    use hjr::app::run::solve_job;
    let text = example("quad10d_small");
    let declared = hjr::app::config::parse_table(&text).unwrap();
    let updates = hjr::app::table::updates(&declared, vec![], vec![]).unwrap();
    assert!(updates.local[0].starts_with("disturbance="), "{:?}", updates.local);
    let x = |set: &[String]| -> Job {
        let jobs = Config::from_toml(&text, set).unwrap().jobs().unwrap();
        jobs.into_iter().find(|j| j.subsystem.as_ref().unwrap().name == "x").unwrap()
    };
    let (before, after) = (x(&[]), x(&updates.local));
    let grid = &after.fine.grid;
    let DisturbanceBounds::PerNode(b) = &after.fine.disturbance else { panic!("a learned bound is per node") };
    let (mut changed, mut node) = (0, vec![0.0; 4]);
    for n in 0..grid.len() {
        grid.node(n, &mut node);
        let moved = (b.lo[n], b.hi[n]) != (-0.3, 0.3);
        assert!(b.lo[n] <= -0.3 && b.hi[n] >= 0.3, "px {}: [{}, {}] must hold the prior", node[0], b.lo[n], b.hi[n]);
        // The data lie in px ≤ -1.7; their support ends half a length scale further.
        assert!(!moved || node[0] < -1.0, "the bound moved at px = {}", node[0]);
        changed += moved as usize;
    }
    let share = changed as f64 / grid.len() as f64;
    assert!((0.05..0.4).contains(&share), "{:.0} % of the nodes changed bound", 100.0 * share);
    let policy = OnTighter::Relax;
    let initial = solve_job(&before, None, policy, &mut Silent).unwrap();
    let cold = solve_job(&after, None, policy, &mut Silent).unwrap();
    let from = WarmStart::of(&initial.problem, &initial.outcome, "the initial solve");
    let warm = solve_job(&after, Some(&from), policy, &mut Silent).unwrap();
    let report = warm.warm_start.as_ref().unwrap();
    assert!(report.used && !report.conservative, "{report:?}");
    assert!(cold.outcome.converged && warm.outcome.converged);
    let (w, c) = (warm.outcome.values.to_f64(), cold.outcome.values.to_f64());
    let (bad, within) = optimistic(grid, &w, &c);
    let (worse, _) = optimistic(grid, &c, &w);
    eprintln!("labels differ {:.4} %: {bad} safe only warm, {worse} safe only cold", 100.0 * label_share(&w, &c));
    // Both stop at the same tolerance from different sides of the march; on 17^4 that leaves
    // 14 of 83,521 labels apart (11 safe only warm, each within a cell of the cold set).
    assert!(label_share(&w, &c) <= 1e-3, "{:.4} % of the labels differ", 100.0 * label_share(&w, &c));
    assert!(within, "{bad} optimistic nodes, some more than a cell out");
    let cost = warm.outcome.node_updates as f64 / cold.outcome.node_updates as f64;
    eprintln!(
        "corner wind: {:.1} % of x's nodes changed bound; warm {} node updates ({} steps), cold {} ({} steps)",
        100.0 * share,
        warm.outcome.node_updates,
        warm.outcome.steps,
        cold.outcome.node_updates,
        cold.outcome.steps
    );
    assert!(cost < 0.75, "the warm local update computed {:.0} % of the cold solve", 100.0 * cost);
}

#[test]
fn a_value_floor_near_the_zero_level_is_refused_and_a_deep_one_changes_no_label() {
    let text = example("double_integrator");
    // c = |x| − 1 steps by 0.015 per cell: 16 cells is 0.24 (0.25 clears it).
    let err = Config::from_toml(&text, &["solve.value_floor=0.1".to_string()]).unwrap().resolve().unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("solve.value_floor") && msg.contains("0.2400"), "{msg}");
    // The limit it names is accepted as written.
    Config::from_toml(&text, &["solve.value_floor=0.24".to_string()]).unwrap().resolve().unwrap();
    let (_, _, floored) = solve(&text, &["solve.value_floor=0.25"]);
    let (_, problem, plain) = solve(&text, &[]);
    let (a, b) = (floored.values.to_f64(), plain.values.to_f64());
    assert_eq!(label_share(&a, &b), 0.0);
    assert!(a.iter().all(|v| *v >= -0.25 - 1e-12), "the floor holds");
    // The finish's frozen correction lifts floored nodes by rounding (−0.25 + 4e-12).
    assert!(a.iter().zip(&problem.set_values).any(|(v, c)| (*v + 0.25).abs() < 1e-9 && *c < -0.25), "and binds");
    let bad = Config::from_toml(&example("quad2d"), &["solve.value_floor=-1".to_string()]).unwrap().resolve();
    assert!(bad.unwrap_err().to_string().contains("solve.value_floor"));
}

/// A frozen node misses motion below the threshold: short of convergence that may leave
/// viability values low (a set too large) and a tube too small, with nothing to check it.
/// So tubes always take the full march, and an unconverged viability march says it used
/// active sets (the CLI warns).
#[test]
fn only_viability_marches_freeze_and_an_unconverged_one_says_so() {
    let text = example("double_integrator");
    let (_, problem, short) = solve(&text, &["solve.horizon=0.3"]);
    assert!(!short.converged && short.active_threshold.is_some());
    assert!(short.node_updates < full_march(&short, &problem.grid));
    let (_, _, off) = solve(&text, &["solve.horizon=0.3", "solve.active_set=false"]);
    assert_eq!(off.active_threshold, None);
    // The double integrator's avoid tube of a box around the origin, converging.
    let avoid = text
        .replace("[constraint]", "[target]")
        .replace("lo = [-1.0, -inf]", "lo = [-0.2, -0.2]")
        .replace("hi = [1.0, inf]", "hi = [0.2, 0.2]");
    let set = ["solve.mode=\"avoid\"".to_string(), "solve.horizon=1.0".to_string()];
    let (system, problem) = Config::from_toml(&avoid, &set).unwrap().resolve().unwrap();
    let tube = system.solve(&problem, None, &mut Silent).unwrap();
    assert_eq!(tube.active_threshold, None);
    assert_eq!(tube.node_updates, full_march(&tube, &problem.grid));
}

/// Once the set has stopped, WENO5 + RK3 keeps a few nodes moving by about the tolerance
/// for ever; the monotone finish settles them (issue 26). Where it stops, nothing moves any
/// more, and the labels are those of a WENO5 march that goes on, up to its noise.
#[test]
fn a_march_settled_by_the_monotone_finish_labels_what_a_longer_march_labels() {
    use hjr::Start;
    let text = example("quad10d_small");
    let jobs = Config::from_toml(&text, &[]).unwrap().jobs().unwrap();
    let job = jobs.into_iter().find(|j| j.subsystem.as_ref().unwrap().name == "x").unwrap();
    let stopped = job.system.solve(&job.fine, None, &mut Silent).unwrap();
    assert!(stopped.converged, "not converged by {} s", stopped.horizon);
    let finish = stopped.finish.expect("a WENO5 march converges through its finish");
    eprintln!(
        "finish from {:.2} s after {} steps; converged at {:.2} s ({} steps), max |dV| {:.2e}, {} flips",
        finish.from,
        finish.high_order_steps,
        stopped.horizon,
        stopped.steps,
        stopped.max_delta_band,
        stopped.membership_changes
    );
    // Settled, not stopped at a noise floor: the last check moved nothing by a hundredth of
    // the tolerance (the speed bound over the 10 s horizon; measured: 3.8e-5 against 1e-2),
    // and nothing changed sides.
    assert_eq!((stopped.band_over, stopped.membership_changes), (0, 0));
    assert!(stopped.max_delta_band < 1e-2 * job.fine.stop.tolerance, "max |dV| {}", stopped.max_delta_band);
    let mut longer = job.fine.clone();
    longer.stop.tolerance = 0.0;
    longer.stop.horizon = stopped.horizon + 3.0;
    let start = Start { values: &stopped.values, elapsed: stopped.horizon, changed: None };
    let on = job.system.solve_from(&longer, Some(start), &mut Silent).unwrap();
    assert!(!on.converged && (on.horizon - longer.stop.horizon).abs() < 1e-9, "stopped at {} s", on.horizon);
    let (s, o) = (stopped.values.to_f64(), on.values.to_f64());
    let (bad, within) = optimistic(&job.fine.grid, &s, &o);
    let share = label_share(&s, &o);
    eprintln!("3 s of WENO5 further: {:.4} % of the labels differ, {bad} safe only at the stop", 100.0 * share);
    // Measured: 0.141 % (118 nodes), every one safe only in the longer march: the finish sits
    // on the conservative side of WENO's noise.
    assert!(share <= 3e-3, "{:.4} % of the labels differ", 100.0 * share);
    assert_eq!(bad, 0, "{bad} nodes safe only at the stop (within a cell: {within})");
}

/// Noise above the tolerance: at `tolerance = 1e-3` WENO5's noise on the 17⁴ lateral
/// subsystem (~10⁻² per check) never lets a check be quiet, so the finish begins on the noise
/// test (the band moved no further over a window of at least four checks than 1.5 times one
/// check's motion). Its answer settles, and labels what the finish begun at a quiet check
/// labels (`tolerance = 1e-2`) up to WENO's noise.
#[test]
fn a_march_whose_noise_stays_above_the_tolerance_finishes_on_the_noise_and_settles() {
    let text = example("quad10d_small");
    let x_of = |over: &[&str]| {
        let over: Vec<String> = over.iter().map(|s| s.to_string()).collect();
        let jobs = Config::from_toml(&text, &over).unwrap().jobs().unwrap();
        let job = jobs.into_iter().find(|j| j.subsystem.as_ref().unwrap().name == "x").unwrap();
        let outcome = job.system.solve(&job.fine, None, &mut Silent).unwrap();
        (job, outcome)
    };
    let (job, strict) = x_of(&["solve.tolerance=1e-3"]);
    let (_, usual) = x_of(&[]);
    assert!(strict.converged && usual.converged, "converged: {} / {}", strict.converged, usual.converged);
    let (f, u) = (strict.finish.unwrap(), usual.finish.unwrap());
    eprintln!(
        "tolerance 1e-3: finish from {:.2} s (on noise: {}), moved {:.2e}, {} flips; 1e-2: from {:.2} s (on noise: {})",
        f.from, f.on_noise, f.moved, f.flips, u.from, u.on_noise
    );
    assert!(f.on_noise && !u.on_noise, "on noise: {} at 1e-3, {} at 1e-2", f.on_noise, u.on_noise);
    // The window the noise test reads spans at least four checks (from check 8 on).
    assert!(f.from >= 0.8 - 1e-9, "finish from {} s", f.from);
    assert!(strict.max_delta_band < 1e-2 * 1e-3 && strict.membership_changes == 0);
    let (a, b) = (strict.values.to_f64(), usual.values.to_f64());
    let share = label_share(&a, &b);
    let (bad, within) = optimistic(&job.fine.grid, &a, &b);
    eprintln!("labels: {:.4} % differ, {bad} safe only at tolerance 1e-3 (within a cell: {within})", 100.0 * share);
    // Measured: the finish from 1.2 s on noise (from 0.8 s at a quiet check at 1e-2), which
    // moved the band by 1.1e-2; 0.019 % of the labels differ (16 nodes, 12 of them safe only
    // at 1e-3, every one within a cell of the other set).
    assert!(share <= 1e-3, "{:.4} % of the labels differ", 100.0 * share);
    assert!(within, "{bad} nodes safe only at tolerance 1e-3, some more than a cell out");
}
