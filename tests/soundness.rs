//! Sound or refused: configurations whose answers are known, which an earlier version
//! accepted and answered optimistically (a set claimed safe or reachable that is not), with
//! exit 0 and nothing in the report. Each test reproduces one and failed on that version
//! (commit f513c98, and 7d064c7 for round 2); the second halves of some tests are guards that
//! held there too. (The decomposition property test lives in tests/decomposition.rs.)
#![allow(clippy::needless_range_loop)]

mod common;
use common::{zero_crossings, Lcg};
use hjr::app::config::Config;
use hjr::model::dynamics::{LastAxisTable, RowTerms};
use hjr::model::sets::{BoxSet, InputSet};
use hjr::numerics::field::DisturbanceBounds;
use hjr::{AffineTerms, Dims, Dynamics, DynamicsSpec, Grid, Result, Silent, System};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `x' = a x + u + e d` on a line, `|u| ≤ 1`, `d ∈ [-dist, dist]`, `|x| ≤ 1` (or a target).
fn line(mode: &str, a: f64, dist: f64, grid: (f64, usize), horizon: f64, tolerance: f64) -> String {
    let set = if mode == "viability" { "constraint" } else { "target" };
    let half = if mode == "viability" { 1.0 } else { 0.1 };
    format!(
        r#"
name = "line"
[dynamics]
type = "Linear"
a = [[{a}]]
b = [[1.0]]
e = [[1.0]]
control = {{ type = "Box", lo = [-1.0], hi = [1.0] }}
[disturbance]
type = "Box"
lo = [-{dist}]
hi = [{dist}]
[{set}]
type = "Box"
lo = [-{half}]
hi = [{half}]
[grid]
lo = [-{g}]
hi = [{g}]
shape = [{n}]
[solve]
mode = "{mode}"
horizon = {horizon}
tolerance = {tolerance}
"#,
        g = grid.0,
        n = grid.1
    )
}

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("soundness").join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `text` as a config in `dir` and solves it there with `hjr solve`'s library call.
fn solve_in(dir: &Path, text: &str, overrides: &[&str], warm: Option<&Path>) -> Result<serde_json::Value> {
    let config = dir.join("config.in.toml");
    std::fs::write(&config, text).unwrap();
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let out = dir.join("out");
    hjr::app::run::solve_file(&config, &overrides, &out, warm, &mut Silent)?;
    Ok(serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap())
}

fn values(dir: &Path, name: &str) -> Vec<f64> {
    hjr::app::output::read_npy(&dir.join("out").join(format!("{name}.npy"))).unwrap().1.to_f64()
}

#[test]
fn a_set_whose_zero_level_lies_in_the_boundary_layer_is_not_declared_converged() {
    // |d| = 1.05 beats |u| = 1: nothing is safe. The grid hugs K = [-1, 1], so the whole zero
    // level sits within three nodes of the faces, where the band used to look.
    let text = line("viability", 0.0, 1.05, (1.01, 102), 30.0, 1e-4);
    let (problem, outcome) = common::solve(&text, &[]);
    assert_eq!(problem.grid.len(), 102);
    assert_eq!(outcome.safe_fraction, 0.0, "converged {} at {}", outcome.converged, outcome.horizon);
    // On a roomier grid the same problem empties too (the reference behaviour).
    let (_, roomy) = common::solve(&line("viability", 0.0, 1.05, (1.5, 151), 30.0, 1e-4), &[]);
    assert_eq!(roomy.safe_fraction, 0.0);
}

fn drifts(mode: &str, decompose: Option<bool>) -> String {
    let decompose = decompose.map_or(String::new(), |d| format!("decompose = {d}"));
    let set = if mode == "viability" { "constraint" } else { "target" };
    format!(
        r#"
name = "drifts"
[dynamics]
type = "Linear"
a = [[0.0, 0.0], [0.0, 0.0]]
b = [[1.0, 0.0], [0.0, 1.0]]
control = {{ type = "Box", lo = [1.0, 1.0], hi = [1.0, 1.0] }}
subsystems = [
  {{ name = "x", states = [0], controls = [0] }},
  {{ name = "y", states = [1], controls = [1] }},
]
[{set}]
type = "Box"
lo = [-0.1, -0.1]
hi = [0.1, 0.1]
[grid]
lo = [-2.0, -2.0]
hi = [2.0, 2.0]
shape = [81, 81]
[solve]
mode = "{mode}"
horizon = 1.5
tolerance = 0
{decompose}
"#
    )
}

#[test]
fn decomposition_outside_viability_is_refused_and_not_the_default() {
    // x' = y' = 1 reach the box ±0.1 together only along the diagonal; the product of the
    // subsystems' tubes claims (-1, 0) too, which reaches x = 0 when y has long passed it.
    for mode in ["reach", "avoid", "reach_set"] {
        let e = Config::from_toml(&drifts(mode, Some(true)), &[]).unwrap().jobs().unwrap_err();
        assert_eq!(e.key, "solve.decompose", "{mode}: {e}");
        assert_eq!(e.exit_code(), 2);
    }
    let jobs = Config::from_toml(&drifts("reach", None), &[]).unwrap().jobs().unwrap();
    assert_eq!(jobs.len(), 1, "a tube is solved whole by default");
    let solved =
        hjr::app::run::solve_config(&Config::from_toml(&drifts("reach", None), &[]).unwrap(), &mut Silent).unwrap();
    let (grid, v) = (&solved[0].problem.grid, solved[0].outcome.values.to_f64());
    assert!(grid.interpolate(&v, &[-1.0, 0.0]) > 0.0, "(-1, 0) never reaches the box");
    assert!(grid.interpolate(&v, &[-1.0, -1.0]) <= 0.0, "(-1, -1) does, at t = 1");
    assert!(solved[0].outcome.safe_fraction < 0.05, "tube share {}", solved[0].outcome.safe_fraction);
    // Viability still decomposes by default.
    assert_eq!(Config::from_toml(&drifts("viability", None), &[]).unwrap().jobs().unwrap().len(), 2);
}

fn pair(constraint: &str, subsystems: &str) -> String {
    format!(
        r#"
name = "pair"
[dynamics]
type = "Linear"
a = [[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]]
b = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]]
e = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]]
control = {{ type = "Box", lo = [-1.0, -1.0], hi = [1.0, 1.0] }}
subsystems = {subsystems}
[disturbance]
type = "Box"
lo = [-0.2, -0.3]
hi = [0.2, 0.3]
[constraint]
{constraint}
[grid]
lo = [-1.5, -2.5, -1.5, -2.5]
hi = [1.5, 2.5, 1.5, 2.5]
shape = [11, 11, 11, 11]
[solve]
mode = "viability"
horizon = 1.0
tolerance = 0
"#
    )
}

const TWO: &str = r#"[
  { name = "a", states = [0, 1], controls = [0], disturbances = [0] },
  { name = "b", states = [2, 3], controls = [1], disturbances = [1] },
]"#;

#[test]
fn decomposition_refuses_coupling_constraints_and_uncovered_states() {
    let coupled = r#"type = "Intersection"
shapes = [
  { type = "Box", lo = [-1.0, -inf, -0.8, -inf], hi = [1.0, inf, 0.8, inf] },
  { type = "HalfSpace", normal = [1.0, 0.0, 1.0, 0.0], offset = 0.0 },
]"#;
    let e = Config::from_toml(&pair(coupled, TWO), &[]).unwrap().jobs().unwrap_err();
    assert_eq!(e.key, "constraint.shapes[1]", "{e}");
    assert!(e.message.contains("decompose = false"), "{e}");
    // Solved whole, the half-space is there.
    let whole = Config::from_toml(&pair(coupled, TWO), &["solve.decompose=false".into()]).unwrap().jobs().unwrap();
    assert_eq!(whole.len(), 1);
    // Members that each read one subsystem split exactly.
    let split = r#"type = "Intersection"
shapes = [
  { type = "Box", lo = [-1.0, -inf, -inf, -inf], hi = [1.0, inf, inf, inf] },
  { type = "HalfSpace", normal = [0.0, 0.0, 1.0, 0.0], offset = 0.5 },
  { type = "Box", lo = [-inf, -inf, -0.8, -inf], hi = [inf, inf, inf, inf] },
]"#;
    assert_eq!(Config::from_toml(&pair(split, TWO), &[]).unwrap().jobs().unwrap().len(), 2);
    // A state no subsystem holds would lose its constraint.
    let one = r#"[{ name = "a", states = [0, 1], controls = [0], disturbances = [0] }]"#;
    let boxed = r#"type = "Box"
lo = [-1.0, -inf, -0.8, -inf]
hi = [1.0, inf, 0.8, inf]"#;
    let e = Config::from_toml(&pair(boxed, one), &[]).unwrap().jobs().unwrap_err();
    assert_eq!(e.key, "dynamics.subsystems", "{e}");
    assert!(e.message.contains("state 2"), "{e}");
}

#[test]
fn a_tube_warm_start_continues_its_own_march_or_is_dropped() {
    // x' = x + u + d, reach the box ±0.1: the tube is ±0.468 for |d| ≤ 0.5 and ±0.19 for 0.8.
    let xs = |n: usize| (0..n).map(|i| -1.0 + 2.0 * i as f64 / (n - 1) as f64).collect::<Vec<_>>();
    let text = |d: f64, horizon: f64| line("reach", 1.0, d, (1.0, 201), horizon, 0.0);
    let old = scratch("tube_old");
    solve_in(&old, &text(0.5, 3.0), &[], None).unwrap();
    let (cold_dir, warm_dir) = (scratch("tube_cold"), scratch("tube_warm"));
    solve_in(&cold_dir, &text(0.8, 3.0), &[], None).unwrap();
    let report = solve_in(&warm_dir, &text(0.8, 3.0), &[], Some(&old.join("out"))).unwrap();
    let (cold, warm) = (values(&cold_dir, "line"), values(&warm_dir, "line"));
    let (a, b) = (zero_crossings(&xs(201), &cold), zero_crossings(&xs(201), &warm));
    assert!((a[1] - 0.19).abs() < 0.02, "cold crossings {a:?}");
    assert_eq!(a, b, "a start from another bound is dropped: {}", report["problems"][0]["warm_start"]);
    assert_eq!(report["problems"][0]["warm_start"]["used"], false);
    // Keeping it cannot be made sound: refused.
    let e = solve_in(&scratch("tube_keep"), &text(0.8, 3.0), &["solve.on_tighter=\"keep\""], Some(&old.join("out")))
        .unwrap_err();
    assert_eq!((e.key.as_str(), e.exit_code()), ("solve.on_tighter", 2), "{e}");
    // The same problem solved to 1.5 s continues to 3 s: the cold 3 s answer.
    let half = scratch("tube_half");
    solve_in(&half, &text(0.8, 1.5), &[], None).unwrap();
    let cont = scratch("tube_continued");
    let report = solve_in(&cont, &text(0.8, 3.0), &[], Some(&half.join("out"))).unwrap();
    let p = &report["problems"][0];
    assert_eq!(p["warm_start"]["used"], true, "{p}");
    assert!((p["horizon"].as_f64().unwrap() - 3.0).abs() < 1e-9, "{p}");
    let continued = values(&cont, "line");
    let gap = continued.iter().zip(&cold).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    assert!(gap < 1e-6, "continued and cold differ by {gap}");
    // A start that covers more than the horizon asked for, or lies on another grid, is no
    // point on this march: dropped.
    let short = scratch("tube_short");
    let report = solve_in(&short, &text(0.8, 1.5), &[], Some(&cold_dir.join("out"))).unwrap();
    let w = &report["problems"][0]["warm_start"];
    assert_eq!(w["used"], false, "a 3 s tube is not the 1.5 s one: {w}");
    assert!((report["problems"][0]["horizon"].as_f64().unwrap() - 1.5).abs() < 1e-9);
    let finer = scratch("tube_finer");
    let report = solve_in(&finer, &text(0.8, 3.0), &["grid.shape=[401]"], Some(&half.join("out"))).unwrap();
    assert_eq!(report["problems"][0]["warm_start"]["used"], false, "{}", report["problems"][0]);
}

#[test]
fn a_local_step_tube_that_did_not_converge_is_refused() {
    // Local steps run ahead of the clock: cut off by the horizon, a reach tube is too large.
    let text = line("reach", 0.0, 0.5, (1.0, 101), 0.3, 1e-6);
    let mut over = vec!["solve.time_steps=\"local\"".to_string(), "scheme.dissipation=\"local\"".to_string()];
    // Asked for at a finite horizon, the config is refused outright.
    let e = Config::from_toml(&text, &over).unwrap().resolve().unwrap_err();
    assert_eq!((e.key.as_str(), e.exit_code()), ("solve.time_steps", 2), "{e}");
    // Asked for converged, the march that did not converge is refused.
    over.push("solve.infinite_horizon=true".to_string());
    let (system, problem) = Config::from_toml(&text, &over).unwrap().resolve().unwrap();
    let e = system.solve(&problem, None, &mut Silent).unwrap_err();
    assert_eq!((e.key.as_str(), e.exit_code()), ("solve.infinite_horizon", 2), "{e}");
}

#[test]
fn a_tube_start_above_c_is_floored_by_the_target() {
    // The target is in its own tube: a start above c is moved onto c before the first step.
    let text = line("reach", 0.0, 0.5, (1.0, 101), 0.5, 0.0);
    let (system, problem) = Config::from_toml(&text, &[]).unwrap().resolve().unwrap();
    let above = hjr::Values::F64(problem.set_values.iter().map(|c| c + 1.0).collect());
    let v = system.solve(&problem, Some(&above), &mut Silent).unwrap().values.to_f64();
    for (n, (v, c)) in v.iter().zip(&problem.set_values).enumerate() {
        assert!(v <= c, "node {n}: V = {v} above c = {c}");
    }
}

#[test]
fn the_horizon_counts_through_warm_starts_and_refinement_is_refused_for_fixed_horizons() {
    // Drift x' = 1: after 0.5 s the states in the target [-1, 1] came from [-1.5, 0.5].
    let text = r#"
name = "drift"
[dynamics]
type = "Linear"
a = [[0.0]]
b = [[1.0]]
control = { type = "Box", lo = [1.0], hi = [1.0] }
[target]
type = "Box"
lo = [-1.0]
hi = [1.0]
[grid]
lo = [-3.0]
hi = [3.0]
shape = [301]
[solve]
mode = "reach_set"
horizon = 0.5
tolerance = 0
"#;
    let xs: Vec<f64> = (0..301).map(|i| -3.0 + 0.02 * i as f64).collect();
    let quarter = scratch("drift_quarter");
    solve_in(&quarter, text, &["solve.horizon=0.25"], None).unwrap();
    let dir = scratch("drift_continued");
    let report = solve_in(&dir, text, &[], Some(&quarter.join("out"))).unwrap();
    let crossings = zero_crossings(&xs, &values(&dir, "drift"));
    assert!(
        crossings.len() == 2 && (crossings[0] + 1.5).abs() < 0.04 && (crossings[1] - 0.5).abs() < 0.04,
        "crossings {crossings:?}: {}",
        report["problems"][0]
    );
    let e = Config::from_toml(text, &["solve.refine=[[151]]".into()]).unwrap().jobs().unwrap_err();
    assert_eq!(e.key, "solve.refine", "{e}");
    // Viability levels hand on only converged results: a run to the horizon is refused.
    let di = common::example("double_integrator.toml");
    let over = ["solve.refine=[[51,51]]".to_string(), "solve.tolerance=0".to_string()];
    let e = Config::from_toml(&di, &over).unwrap().jobs().unwrap_err();
    assert_eq!(e.key, "solve.refine", "{e}");
}

#[test]
fn a_viability_level_that_did_not_converge_does_not_hand_its_clock_to_the_next() {
    // Refinement continues a converged coarse march; a level cut off by the horizon says
    // nothing about the fine grid's answer at that horizon, so the next level starts over.
    let base = common::example("double_integrator.toml");
    let over = ["grid.shape=[101,101]", "solve.horizon=0.5", "solve.tolerance=1e-4"];
    let refined: Vec<String> = over.iter().map(|s| s.to_string()).chain(["solve.refine=[[51,51]]".into()]).collect();
    let config = Config::from_toml(&base, &refined).unwrap();
    let solved = hjr::app::run::solve_config(&config, &mut Silent).unwrap();
    let (_, cold) = common::solve(&base, &over);
    assert!(!solved[0].levels[0].converged, "the coarse level must not converge for this test");
    assert!(!solved[0].outcome.converged && !cold.converged);
    assert!((solved[0].outcome.horizon - 0.5).abs() < 1e-9);
    assert_eq!(solved[0].outcome.values, cold.values, "the fine level is the cold fine solve to 0.5 s");
}

/// A narrow learned updraft: `dz` over `(px, pz)` is 1.5 m/s² within ~0.1 m of px = 0.375.
fn updraft(x: f64) -> f64 {
    1.5 * (-(x - 0.375).powi(2) / (2.0 * 0.05f64.powi(2))).exp()
}

#[test]
fn a_projected_gp_bound_holds_the_learned_maximum_over_the_missing_coordinate() {
    let dir = scratch("updraft");
    let data = dir.join("dz.csv");
    let mut rng = Lcg(17);
    let mut csv = String::from("px,vx,thx,wx,py,vy,thy,wy,pz,vz,d\n");
    for i in 0..360 {
        let px = if i < 240 { rng.uniform(-2.5, 2.5) } else { rng.uniform(0.2, 0.55) };
        let pz = rng.uniform(0.3, 2.9);
        let d = updraft(px) + 0.05 * rng.normal();
        csv += &format!("{px},0,0,0,0,0,0,0,{pz},0,{d}\n");
    }
    std::fs::write(&data, csv).unwrap();
    let text = common::example("quad10d_small.toml").replace(
        "[disturbance]                  # (dx, dy, dz): 3 sigma of sigma^2 = 0.01\ntype = \"Box\"\nlo = [-0.3, -0.3, -0.3]\nhi = [0.3, 0.3, 0.3]",
        &format!(
            "[disturbance]\ntype = \"GaussianProcess\"\nprior = {{ lo = [-0.3, -0.3, -0.3], hi = [0.3, 0.3, 0.3] }}\n\
             components = [{{ component = 2, data = \"{}\", inputs = [0, 8] }}]",
            data.display()
        ),
    );
    let config = Config::from_toml(&text, &[]).unwrap();
    let model = config.disturbance.as_deref().unwrap();
    let ranges: Vec<(f64, f64)> = config.grid.lo.iter().zip(&config.grid.hi).map(|(&l, &h)| (l, h)).collect();
    // The oracle: the same GP's node bounds on a dense (px, pz) grid (px every 5 mm). It fits
    // the GP, which the projection below then finds in the process's cache.
    let dense = Grid::new(&[-3.0, 0.0], &[3.0, 3.2], &[1201, 41], &[]).unwrap();
    let full = DisturbanceBounds::of(&*model.project(&[2], &[0, 8], &ranges).unwrap(), &dense).unwrap();
    let z_grid = Grid::new(&[0.0, -4.0], &[3.2, 4.0], &[41, 41], &[]).unwrap();
    let clock = std::time::Instant::now();
    let z = DisturbanceBounds::of(&*model.project(&[2], &[8, 9], &ranges).unwrap(), &z_grid).unwrap();
    let projection_seconds = clock.elapsed().as_secs_f64();
    let (projected, hdense) = match (&z, &full) {
        (DisturbanceBounds::PerNode(a), DisturbanceBounds::PerNode(b)) => (a, b),
        other => panic!("expected per-node bounds, got {other:?}"),
    };
    let mut worst_gap = f64::INFINITY;
    let mut widest = 0.0f64;
    for k in 0..41 {
        // Largest learned upper bound over px at altitude node k, and the projected one there
        // (every vz node of the z grid holds the same bound).
        let oracle = (0..1201).map(|i| hdense.hi[i * 41 + k]).fold(f64::NEG_INFINITY, f64::max);
        let oracle_lo = (0..1201).map(|i| hdense.lo[i * 41 + k]).fold(f64::INFINITY, f64::min);
        let (lo, hi) = (projected.lo[k * 41], projected.hi[k * 41]);
        assert!(hi >= oracle - 1e-9, "pz node {k}: projected upper bound {hi} below the learned {oracle}");
        assert!(lo <= oracle_lo + 1e-9, "pz node {k}: projected lower bound {lo} above the learned {oracle_lo}");
        worst_gap = worst_gap.min(hi - oracle);
        widest = widest.max(hi - oracle);
    }
    eprintln!(
        "projection: {projection_seconds:.2} s; upper bound above the dense maximum by {worst_gap:.3} to {widest:.3}"
    );
    // The updraft is learned and seen where the data are (0.3 < pz < 2.9).
    assert!(projected.hi[20 * 41] > 1.4, "z bound at pz = 1.6: {}", projected.hi[20 * 41]);
}

#[test]
fn a_value_cap_below_the_largest_c_is_refused_and_the_default_moves_no_label() {
    // Caps of 0.1, 0.02 and 0.005 on the double integrator (max c = 0.5) labelled 7, 149 and
    // 387 unsafe nodes safe.
    let text = common::example("double_integrator.toml");
    for cap in ["0.1", "0.02", "0.005", "0.49"] {
        let e = Config::from_toml(&text, &[format!("solve.value_cap={cap}")]).unwrap().resolve().unwrap_err();
        assert_eq!((e.key.as_str(), e.exit_code()), ("solve.value_cap", 2), "{cap}: {e}");
        assert!(e.message.contains("at least 0.5"), "{e}");
    }
    // The default (max c) and any higher cap label every node as an uncapped solve does.
    let solve = |cap: &str| {
        let over = ["grid.shape=[101,101]".to_string(), format!("solve.value_cap={cap}")];
        let (system, problem) = Config::from_toml(&text, &over).unwrap().resolve().unwrap();
        system.solve(&problem, None, &mut Silent).unwrap().values.to_f64()
    };
    let reference = solve("1e9");
    for cap in ["0.5", "2"] {
        let v = solve(cap);
        let differ = v.iter().zip(&reference).filter(|(a, b)| (**a <= 0.0) != (**b <= 0.0)).count();
        assert_eq!(differ, 0, "cap {cap}: {differ} labels differ from the uncapped solve");
    }
}

/// A model whose fast row path forgot a term: `x1' = x2` pointwise, `0` along rows.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct ForgetfulRows {}

impl Dynamics for ForgetfulRows {
    fn dims(&self) -> Dims {
        Dims { state: 2, control: 1, disturbance: 0 }
    }
    fn control_set(&self) -> &dyn InputSet {
        static U: std::sync::OnceLock<BoxSet> = std::sync::OnceLock::new();
        U.get_or_init(|| BoxSet { lo: vec![-1.0], hi: vec![1.0] })
    }
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        t.f0[0] = x[1];
        t.set_g(1, 0, 1.0);
        true
    }
    fn affine_row(&self, _x: &mut [f64], _last: &[f64], rows: &mut RowTerms) -> bool {
        rows.g_mut(1, 0).fill(1.0);
        true
    }
}

#[typetag::serde]
impl DynamicsSpec for ForgetfulRows {
    fn build(&self) -> Result<System> {
        System::new(self.clone())
    }
}

/// The error of solving the double-integrator example with dynamics `model` (a test model
/// without disturbance) in place of its own.
fn row_check_error(model: &str) -> hjr::Error {
    let text = common::example("double_integrator.toml")
        .replace(
            "type = \"DoubleIntegrator\"\ncontrol = { type = \"Box\", lo = [-1.0], hi = [1.0] }",
            &format!("type = \"{model}\""),
        )
        .replace("[disturbance]\ntype = \"Box\"\nlo = [-0.2]\nhi = [0.2]", "");
    let (system, problem) = Config::from_toml(&text, &["grid.shape=[21,21]".into()]).unwrap().resolve().unwrap();
    system.solve(&problem, None, &mut Silent).unwrap_err()
}

#[test]
fn a_fast_row_path_that_disagrees_with_the_model_is_an_error() {
    let e = row_check_error("ForgetfulRows");
    assert_eq!((e.key.as_str(), e.exit_code()), ("dynamics", 2), "{e}");
    assert!(e.message.contains("ForgetfulRows") && e.message.contains("f0[0]"), "{e}");
}

/// A model whose per-solve table of the last axis is wrong: `x1' = cos x2` pointwise, the
/// table holds `sin x2`. The rows the kernel reads come through the table, so it is checked.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct WrongTable {}

impl Dynamics for WrongTable {
    fn dims(&self) -> Dims {
        Dims { state: 2, control: 1, disturbance: 0 }
    }
    fn control_set(&self) -> &dyn InputSet {
        static U: std::sync::OnceLock<BoxSet> = std::sync::OnceLock::new();
        U.get_or_init(|| BoxSet { lo: vec![-1.0], hi: vec![1.0] })
    }
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        t.f0[0] = x[1].cos();
        t.set_g(1, 0, 1.0);
        true
    }
    fn last_axis_table(&self, last: &[f64]) -> Vec<Vec<f64>> {
        vec![last.iter().map(|v| v.sin()).collect()]
    }
    fn affine_row_tabled(&self, _x: &mut [f64], _last: &[f64], table: LastAxisTable, rows: &mut RowTerms) -> bool {
        rows.f0_mut(0).copy_from_slice(table.column(0));
        rows.g_mut(1, 0).fill(1.0);
        true
    }
}

#[typetag::serde]
impl DynamicsSpec for WrongTable {
    fn build(&self) -> Result<System> {
        System::new(self.clone())
    }
}

#[test]
fn a_last_axis_table_that_disagrees_with_the_model_is_an_error() {
    let e = row_check_error("WrongTable");
    assert_eq!((e.key.as_str(), e.exit_code()), ("dynamics", 2), "{e}");
    assert!(e.message.contains("WrongTable") && e.message.contains("f0[0]"), "{e}");
}

#[test]
fn reports_say_where_a_set_touches_the_grid_and_when_a_start_was_resampled() {
    // quad2d's safe set reaches vz = ±4 (falling fast near the ceiling is still recoverable).
    let dir = scratch("touches");
    let report = solve_in(&dir, &common::example("quad2d.toml"), &[], None).unwrap();
    assert_eq!(report["problems"][0]["touches_boundary"], serde_json::json!(["vz"]), "{}", report["problems"][0]);
    let di = scratch("touches_di");
    let report = solve_in(&di, &common::example("double_integrator.toml"), &["grid.shape=[51,51]"], None).unwrap();
    assert_eq!(report["problems"][0]["touches_boundary"], serde_json::json!([]));
    // A start resampled from another grid is conservative, not exact.
    let fine = scratch("resampled");
    let over = ["grid.shape=[101,101]", "disturbance.lo=[-0.3]", "disturbance.hi=[0.3]"];
    let report = solve_in(&fine, &common::example("double_integrator.toml"), &over, Some(&di.join("out"))).unwrap();
    let w = &report["problems"][0]["warm_start"];
    assert_eq!((w["resampled"].as_bool(), w["conservative"].as_bool()), (Some(true), Some(true)), "{w}");
}

#[test]
fn verify_checks_the_bounds_that_were_solved_not_a_refit() {
    let dir = scratch("verify_recorded");
    let data = dir.join("wind.csv");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::copy(root.join("examples/data/wind_altitude.csv"), &data).unwrap();
    let text = common::example("quad2d_gp.toml").replace("examples/data/wind_altitude.csv", data.to_str().unwrap());
    let report = solve_in(&dir, &text, &["grid.shape=[51,51]"], None).unwrap();
    // The learned core is absent (the downdraft moves the mean more than the band is wide),
    // never an inverted interval.
    let record = &report["problems"][0]["disturbance"];
    let ordered = |lo: &serde_json::Value| lo[0].as_f64() <= record["core_hi"][0].as_f64();
    assert!(record.get("core_lo").map_or(true, ordered), "{record}");
    // Today's data file is gone: verify still checks what was solved.
    std::fs::remove_file(&data).unwrap();
    let settings = hjr::safety::verify::Settings { samples: 50, horizon: 1.0, margin: 0.064, ..Default::default() };
    let verified = hjr::app::verify_dir::verify_dir(&dir.join("out"), None, &settings).unwrap();
    assert_eq!(verified.problems[0].violations, 0);
}

#[test]
fn a_data_header_of_only_d_var_is_an_error_not_a_panic() {
    let e = hjr::gp::Table::parse("d_var\n0.1\n", "x.csv").unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(e.message.contains("header"), "{e}");
}

// Round 2 (issue 25): each case below answered optimistically with exit 0 at 7d064c7.

/// The rotation `x' = −y, y' = x` from a disc at (0.8, 0) of radius 0.2 on a grid whose face
/// x = −0.5 the disc crosses half-way round.
fn rotation(mode: &str) -> String {
    format!(
        r#"
name = "rotation"
[dynamics]
type = "Linear"
a = [[0.0, -1.0], [1.0, 0.0]]
b = [[0.0], [0.0]]
control = {{ type = "Box", lo = [-1.0], hi = [1.0] }}
names = ["x", "y"]
[initial]
type = "Ball"
center = [0.8, 0.0]
radius = 0.2
[grid]
lo = [-0.5, -1.2]
hi = [1.2, 1.2]
shape = [86, 121]
[solve]
mode = "{mode}"
horizon = 6.283185307179586
tolerance = 0
"#
    )
}

#[test]
fn a_forward_set_that_leaves_through_a_face_says_when_and_where() {
    // Truth: the initial disc (a full turn). What crossed x = -0.5 could not come back.
    let dir = scratch("rotation");
    let report = solve_in(&dir, &rotation("forward_set"), &[], None).unwrap();
    let p = &report["problems"][0];
    let contacts = p["face_contacts"].as_array().unwrap_or_else(|| panic!("no face_contacts in {p}"));
    let lo_x = contacts.iter().find(|c| c["axis"] == "x" && c["side"] == "lo").unwrap_or_else(|| panic!("{p}"));
    // The disc's left edge reaches x = -0.5 when 0.8 cos t - 0.2 = -0.5: t = 1.955 s.
    let first = lo_x["first_at"].as_f64().unwrap();
    assert!((1.8..2.05).contains(&first), "first contact at {first} s");
    assert_eq!(p["outer_bound"], false, "{p}");
    // The final set touches no face: the flag comes from the march, not its last step.
    assert_eq!(p["touches_boundary"], serde_json::json!([]), "{p}");
    // A forward set that stays inside the grid is not flagged.
    let inside = scratch("rotation_inside");
    let report = solve_in(&inside, &rotation("forward_set"), &["solve.horizon=0.5"], None).unwrap();
    let p = &report["problems"][0];
    assert_eq!(p["face_contacts"], serde_json::json!([]), "{p}");
    assert_eq!(p["outer_bound"], true, "{p}");
}

/// `θ' = −1` on the circle [−π, π) with a target `Box` [lo, hi] to avoid, horizon 1.
fn drift_on_circle(lo: f64, hi: f64) -> String {
    format!(
        r#"
name = "circle"
[dynamics]
type = "Linear"
a = [[0.0]]
b = [[0.0]]
c = [-1.0]
control = {{ type = "Box", lo = [-1.0], hi = [1.0] }}
names = ["theta"]
[target]
type = "Box"
lo = [{lo}]
hi = [{hi}]
[grid]
lo = [-3.141592653589793]
hi = [3.141592653589793]
shape = [400]
periodic = [0]
[solve]
mode = "avoid"
horizon = 1.0
tolerance = 0
"#
    )
}

#[test]
fn a_shape_on_a_periodic_axis_is_evaluated_on_the_circle() {
    use std::f64::consts::PI;
    // Past π the target continues at −π: the capture tube is θ ∈ [2.8, 4.5] on the circle.
    let (problem, outcome) = common::solve(&drift_on_circle(2.8, 3.5), &[]);
    let v = outcome.values.to_f64();
    let xs = problem.grid.axis_coordinates(0);
    let unwrap = |x: f64| if x < 0.0 { x + 2.0 * PI } else { x };
    let truth = |x: f64| (2.8..=4.5).contains(&unwrap(x));
    let h = 2.0 * PI / 400.0;
    let near = |x: f64| (unwrap(x) - 2.8).abs() < h || (unwrap(x) - 4.5).abs() < h;
    let optimistic = xs.iter().zip(&v).filter(|(&x, &w)| truth(x) && w > 0.0 && !near(x)).count();
    let wrong = xs.iter().zip(&v).filter(|(&x, &w)| truth(x) != (w <= 0.0) && !near(x)).count();
    assert_eq!((optimistic, wrong), (0, 0), "{} nodes in the tube", v.iter().filter(|w| **w <= 0.0).count());
    // The same target written in (−π, π] coordinates gives the same tube.
    let (_, again) = common::solve(&drift_on_circle(2.8 - 2.0 * PI, 3.5 - 2.0 * PI), &[]);
    let same = again.values.to_f64().iter().zip(&v).filter(|(a, b)| (**a <= 0.0) == (**b <= 0.0)).count();
    assert_eq!(same, 400);
    // A shape longer than a period along the circle is refused, naming it.
    let text = drift_on_circle(2.8, 3.5).replace(
        "[target]\ntype = \"Box\"\nlo = [2.8]\nhi = [3.5]",
        "[target]\ntype = \"HalfSpace\"\nnormal = [1.0]\noffset = 0.0",
    );
    let e = Config::from_toml(&text, &[]).unwrap().resolve().unwrap_err();
    assert_eq!(e.key, "target", "{e}");
    assert!(e.message.contains("period"), "{e}");
}

/// `x' = u`, `|u| ≤ 1`: reach [2, 2.5] from [0, 5] (step 0.01) past a thin obstacle.
fn thin_obstacle(lo: f64, hi: f64) -> String {
    format!(
        r#"
name = "thin"
[dynamics]
type = "Linear"
a = [[0.0]]
b = [[1.0]]
control = {{ type = "Box", lo = [-1.0], hi = [1.0] }}
[target]
type = "Box"
lo = [2.0]
hi = [2.5]
[obstacle]
type = "Box"
lo = [{lo}]
hi = [{hi}]
[grid]
lo = [0.0]
hi = [5.0]
shape = [501]
[solve]
mode = "reach_avoid"
horizon = 5.0
tolerance = 0
"#
    )
}

#[test]
fn a_feature_thinner_than_a_cell_is_refused() {
    // No node lies in [0.503, 0.507]: at the nodes the wall was gone, and [0.01, 0.5] reached
    // the target through it (exit 0).
    let e = Config::from_toml(&thin_obstacle(0.503, 0.507), &[]).unwrap().resolve().unwrap_err();
    assert_eq!(e.key, "obstacle", "{e}");
    assert!(e.message.contains("thinner than a cell") && e.message.contains("refine the grid"), "{e}");
    // Beside thick parts of the same obstacle (which have nodes within a cell of it) the wall
    // is still found, on the edge between the two nodes it passes.
    let masked = thin_obstacle(0.503, 0.507).replace(
        "[obstacle]\ntype = \"Box\"\nlo = [0.503]\nhi = [0.507]",
        "[obstacle]\ntype = \"Union\"\nshapes = [{ type = \"Box\", lo = [0.3], hi = [0.49] }, \
         { type = \"Box\", lo = [0.503], hi = [0.507] }, { type = \"Box\", lo = [0.52], hi = [0.7] }]",
    );
    assert!(masked.contains("Union"));
    let e = Config::from_toml(&masked, &[]).unwrap().resolve().unwrap_err();
    assert_eq!(e.key, "obstacle", "{e}");
    // A wall two nodes lie in holds at the nodes: nothing behind it reaches the target.
    let (problem, outcome) = common::solve(&thin_obstacle(0.485, 0.507), &[]);
    let xs = problem.grid.axis_coordinates(0);
    let v = outcome.values.to_f64();
    assert_eq!(xs.iter().zip(&v).filter(|(&x, &w)| x <= 0.507 && w <= 0.0).count(), 0);
    assert_eq!(xs.iter().zip(&v).filter(|(&x, &w)| x > 0.52 && x < 4.49 && w > 0.0).count(), 0);
    // A viability constraint with a forbidden sliver between nodes is refused too.
    let text = line("viability", 0.0, 0.0, (1.5, 301), 2.0, 0.0).replace(
        "[constraint]\ntype = \"Box\"\nlo = [-1]\nhi = [1]",
        "[constraint]\ntype = \"Intersection\"\nshapes = [{ type = \"Box\", lo = [-1.0], hi = [1.0] }, \
         { type = \"Union\", shapes = [{ type = \"Box\", lo = [-2.0], hi = [0.502] }, \
         { type = \"Box\", lo = [0.508], hi = [2.0] }] }]",
    );
    assert!(text.contains("Intersection"), "{text}");
    let e = Config::from_toml(&text, &[]).unwrap().resolve().unwrap_err();
    assert_eq!(e.key, "constraint", "{e}");
}

#[test]
fn local_steps_answer_only_the_converged_tube_and_say_so() {
    // x' = x + u, |u| ≤ 1, reach [-0.1, 0.1]: the 2-s tube is |x| ≤ 1 - 0.9 e^-2 = 0.878, the
    // converged one |x| < 1.
    let text = line("reach", 1.0, 0.0, (1.5, 301), 2.0, 1e-3).replace("e = [[1.0]]\n", "")
        + "time_steps = \"local\"\n[scheme]\ndissipation = \"local\"\n";
    let text = text.replace("[disturbance]\ntype = \"Box\"\nlo = [-0]\nhi = [0]\n", "");
    let e = Config::from_toml(&text, &[]).unwrap().resolve().unwrap_err();
    assert_eq!(e.key, "solve.time_steps", "{e}");
    assert!(e.message.contains("solve.infinite_horizon = true"), "{e}");
    // Asked for explicitly, the converged tube is returned and reported as such.
    let dir = scratch("local_tube");
    let report = solve_in(&dir, &text, &["solve.infinite_horizon=true", "solve.horizon=20"], None).unwrap();
    let p = &report["problems"][0];
    assert_eq!((p["converged"].as_bool(), p["covers"].as_str()), (Some(true), Some("infinite horizon")), "{p}");
    let v = values(&dir, "line");
    let xs: Vec<f64> = (0..301).map(|i| -1.5 + 3.0 * i as f64 / 300.0).collect();
    let ends = zero_crossings(&xs, &v);
    eprintln!("converged tube ends {ends:?}");
    assert!(ends.len() == 2 && ends[1] <= 1.01 && ends[1] > 1.0 - 0.9 * (-2.0f64).exp(), "{ends:?}");
    // With uniform steps the 2-s tube is the closed form.
    let uniform = text.replace("time_steps = \"local\"\n", "").replace("tolerance = 0.001", "tolerance = 0");
    let (problem, outcome) = common::solve(&uniform, &[]);
    let ends = zero_crossings(&problem.grid.axis_coordinates(0), &outcome.values.to_f64());
    let exact = 1.0 - 0.9 * (-2.0f64).exp();
    assert!(ends.len() == 2 && (ends[1] - exact).abs() < 0.02, "{ends:?} vs {exact}");
}

#[test]
fn a_forward_set_is_an_outer_bound_at_the_nodes() {
    // Double integrator x' = v, v' = u, |u| ≤ 1, from the disc of radius 0.3 for 1.5 s. The
    // exact set is convex with support function h(η) = 0.3 |Φᵀη| + ∫₀ᵀ |η₁ s + η₂| ds.
    let text = r#"
name = "di_forward"
[dynamics]
type = "DoubleIntegrator"
control = { type = "Box", lo = [-1.0], hi = [1.0] }
[disturbance]
type = "Box"
lo = [0.0]
hi = [0.0]
[initial]
type = "Ball"
center = [0.0, 0.0]
radius = 0.3
[grid]
lo = [-3.0, -3.0]
hi = [3.0, 3.0]
shape = [201, 201]
[solve]
mode = "forward_set"
horizon = 1.5
tolerance = 0
"#;
    let (problem, outcome) = common::solve(text, &[]);
    let t = 1.5;
    let support = |e: [f64; 2]| {
        // Φ = [[1, t], [0, 1]]: Φᵀη = (η₁, η₁ t + η₂).
        let disc = 0.3 * (e[0] * e[0] + (e[0] * t + e[1]).powi(2)).sqrt();
        let n = 2000;
        let input: f64 =
            (0..n).map(|k| (e[0] * (k as f64 + 0.5) * t / n as f64 + e[1]).abs()).sum::<f64>() * t / n as f64;
        disc + input
    };
    let dirs: Vec<([f64; 2], f64)> = (0..720)
        .map(|k| {
            let a = k as f64 * std::f64::consts::PI / 360.0;
            let e = [a.cos(), a.sin()];
            (e, support(e))
        })
        .collect();
    let v = outcome.values.to_f64();
    let mut x = [0.0; 2];
    let mut missed = 0;
    for n in 0..problem.grid.len() {
        problem.grid.node(n, &mut x);
        // Reachable with a margin of 1e-3 (the directions' own outer error is below it).
        let inside = dirs.iter().all(|(e, h)| e[0] * x[0] + e[1] * x[1] <= h - 1e-3);
        missed += (inside && v[n] > 0.0) as usize;
    }
    assert_eq!(missed, 0, "truly reachable nodes labelled unreachable");
}

#[test]
fn a_forward_set_of_a_stencil_the_dilation_was_not_validated_for_is_no_outer_bound() {
    // x' = 2 + u + d from [0, 1] for 6 s is [3, 22]; first-order Lax–Friedrichs lags further
    // than a cell behind that front (16 reachable nodes missed at 161 nodes).
    let text = line("forward_set", 0.0, 0.5, (25.0, 161), 6.0, 0.0)
        .replace("[target]", "[initial]")
        .replace("lo = [-0.1]\nhi = [0.1]", "lo = [0.0]\nhi = [1.0]")
        .replace("b = [[1.0]]", "b = [[1.0]]\nc = [2.0]");
    for (spatial, outer) in [("first", false), ("weno5", true)] {
        let dir = scratch(&format!("forward_{spatial}"));
        let report = solve_in(&dir, &text, &[&format!("scheme.spatial=\"{spatial}\"")], None).unwrap();
        assert_eq!(report["problems"][0]["outer_bound"], outer, "{spatial}: {}", report["problems"][0]);
    }
}

// Issue 26: stopping rules that passed a set still moving by less than the tolerance per check.

/// `x' = d` with `|d_i| ≤ 0.016` on a disc of radius 0.035 at (0.003, 0.002), 201² on
/// [−1, 1]², tolerance 10⁻²: the disturbance shrinks the disc by ~0.016–0.023 per second, and
/// the set is empty from ~2.2 s on. The old rule (max |ΔV| below the tolerance and no flip
/// since the last check) "converged" at 0.1 s with 35 safe nodes.
#[test]
fn a_small_set_shrinking_by_less_than_the_tolerance_per_check_is_not_converged() {
    let text = r#"
name = "creep"
[dynamics]
type = "Linear"
a = [[0.0, 0.0], [0.0, 0.0]]
b = [[0.0], [0.0]]
e = [[1.0, 0.0], [0.0, 1.0]]
control = { type = "Box", lo = [-1.0], hi = [1.0] }
names = ["x", "y"]
[disturbance]
type = "Box"
lo = [-0.016, -0.016]
hi = [0.016, 0.016]
[constraint]
type = "Ball"
center = [0.003, 0.002]
radius = 0.035
[grid]
lo = [-1.0, -1.0]
hi = [1.0, 1.0]
shape = [201, 201]
[solve]
mode = "viability"
horizon = 4.0
tolerance = 1e-2
"#;
    let (_, outcome) = common::solve(text, &[]);
    let safe = (outcome.safe_fraction * 201.0 * 201.0).round();
    eprintln!("converged {} at {} s, {safe} safe nodes", outcome.converged, outcome.horizon);
    assert!(!outcome.converged, "converged at {} s with {safe} safe nodes", outcome.horizon);
    assert_eq!(outcome.safe_fraction, 0.0, "the disc is gone by 2.2 s");
    // Asked for the converged answer, it is an error, not a set.
    let config = Config::from_toml(text, &["solve.infinite_horizon=true".to_string()]).unwrap();
    let (system, problem) = config.resolve().unwrap();
    let e = system.solve(&problem, None, &mut Silent).unwrap_err();
    assert_eq!(e.exit_code(), 2);
}

/// A slow outward drift `x' = d`, `|d| ≤ 0.008`, on the contiguous axis, `K = {|x| ≤ 1}`,
/// beside a fast periodic axis `θ' = u`, `|u| ≤ 10`, that makes the CFL step small: the set
/// shrinks by 8·10⁻⁴ per check (a node flips every ~19 checks) and is empty from 125 s on.
/// Before the window and the speed bound the active set froze the drift, below its threshold,
/// and the march "converged" at 0.2 s.
#[test]
fn a_slow_drift_beside_a_fast_axis_is_not_frozen_into_convergence() {
    let text = r#"
name = "drift"
[dynamics]
type = "Linear"
a = [[0.0, 0.0], [0.0, 0.0]]
b = [[1.0], [0.0]]
e = [[0.0], [1.0]]
control = { type = "Box", lo = [-10.0], hi = [10.0] }
names = ["theta", "x"]
[disturbance]
type = "Box"
lo = [-0.008]
hi = [0.008]
[constraint]
type = "Box"
lo = [-inf, -1.0]
hi = [inf, 1.0]
[grid]
lo = [-3.141592653589793, -1.5]
hi = [3.141592653589793, 1.5]
shape = [32, 101]
periodic = [0]
[solve]
mode = "viability"
horizon = 6.0
tolerance = 1e-2
"#;
    for active in ["true", "false"] {
        let (problem, outcome) = common::solve(text, &[&format!("solve.active_set={active}")]);
        eprintln!("active set {active}: converged {} at {} s", outcome.converged, outcome.horizon);
        assert!(!outcome.converged, "active set {active}: converged at {} s", outcome.horizon);
        // At the horizon the set is |x| <= 1 - 0.008 * 6: no node with |x| > 0.952 is safe.
        let v = outcome.values.to_f64();
        let mut x = [0.0; 2];
        for (n, &value) in v.iter().enumerate() {
            problem.grid.node(n, &mut x);
            assert!(value > 0.0 || x[1].abs() <= 0.952 + 1e-9, "x = {x:?} safe at the horizon (V = {value})");
        }
    }
}

#[test]
fn an_integrator_whose_finish_sits_on_the_optimistic_side_of_its_noise_is_flagged() {
    // Every converging pairing measured but WENO5 or ENO2 with TVD-RK3 at CFL 0.75 left a few
    // nodes labelled safe by its settled finish that more of the same march labels unsafe
    // (docs/modes.md): the report says so for those and for every pairing not measured, and
    // so does `hjr solve`.
    let text = common::example("quad2d.toml");
    let caveat = |name: &str, overrides: &[&str]| {
        let report = solve_in(&scratch(name), &text, overrides, None).unwrap();
        let problem = &report["problems"][0];
        assert!(problem["finish"].is_object(), "{name}: a WENO5 march converges through its finish");
        problem["finish"]["caveat"].as_str().map(str::to_string)
    };
    assert_eq!(caveat("finish_rk3", &[]), None);
    assert_eq!(caveat("finish_eno2", &["scheme.spatial=\"eno2\""]), None);
    for (name, overrides, says) in [
        ("finish_rk2", &["scheme.time=\"rk2\""][..], "scheme.time = \"rk2\""),
        ("finish_ssprk43", &["scheme.time=\"ssprk43\""][..], "scheme.time = \"ssprk43\""),
        ("finish_cfl", &["scheme.cfl=0.9"][..], "at scheme.cfl = 0.9"),
        // A smaller CFL number is no safer (measured: 2 nodes at 0.6), nor is another stencil.
        ("finish_small_cfl", &["scheme.cfl=0.6"][..], "at scheme.cfl = 0.6"),
        ("finish_weno3", &["scheme.spatial=\"weno3\""][..], "with scheme.spatial = \"weno3\""),
        (
            "finish_swept",
            &["scheme.dissipation=\"local\"", "solve.time_steps=\"local\"", "scheme.time=\"gauss_seidel\""][..],
            "\"gauss_seidel\"",
        ),
    ] {
        let caveat = caveat(name, overrides).unwrap_or_else(|| panic!("{name}: no caveat"));
        assert!(caveat.contains(says) && caveat.contains("use scheme.time = \"rk3\""), "{name}: {caveat}");
    }
}
