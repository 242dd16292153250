//! Decomposition: the value of a system made of self-contained subsystems is the max of the
//! subsystem values, checked against a solve of the whole system on its full grid.
#![allow(clippy::needless_range_loop)]

mod common;
use hjr::app::config::Config;
use hjr::app::run::solve_config;
use hjr::numerics::grid::Grid;
use hjr::solve::decomposition::combined_value;
use hjr::Silent;
use hjr_plugins as _;
use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};

/// Two double integrators side by side, as one 4-D linear system.
fn two_integrators(coupling: f64, decompose: bool) -> String {
    integrators_with(coupling, decompose, "[-1.0, -inf, -0.8, -inf]", "[1.0, inf, 0.8, inf]")
}

fn integrators_with(coupling: f64, decompose: bool, lo: &str, hi: &str) -> String {
    format!(
        r#"
name = "pair"
[dynamics]
type = "Linear"
a = [[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, {coupling}, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]]
b = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]]
e = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 1.0]]
control = {{ type = "Box", lo = [-1.0, -1.0], hi = [1.0, 1.0] }}
subsystems = [
  {{ name = "a", states = [0, 1], controls = [0], disturbances = [0] }},
  {{ name = "b", states = [2, 3], controls = [1], disturbances = [1] }},
]
[disturbance]
type = "Box"
lo = [-0.2, -0.3]
hi = [0.2, 0.3]
[constraint]
type = "Box"
lo = {lo}
hi = {hi}
[grid]
lo = [-1.5, -2.5, -1.5, -2.5]
hi = [1.5, 2.5, 1.5, 2.5]
shape = [25, 25, 25, 25]
[scheme]
spatial = "eno2"
[solve]
mode = "viability"
horizon = 4.0
tolerance = 0
decompose = {decompose}
"#
    )
}

#[test]
fn the_decomposed_value_is_the_max_of_the_subsystem_values() {
    let split = solve_config(&Config::from_toml(&two_integrators(0.0, true), &[]).unwrap(), &mut Silent).unwrap();
    assert_eq!(split.len(), 2);
    assert_eq!(split[0].problem.name, "pair_a");
    assert_eq!(split[1].problem.grid.shape(), &[25, 25]);
    let whole = solve_config(&Config::from_toml(&two_integrators(0.0, false), &[]).unwrap(), &mut Silent).unwrap();
    assert_eq!(whole.len(), 1);
    let (full, grid) = (whole[0].outcome.values.to_f64(), &whole[0].problem.grid);
    let subs: Vec<_> = split.iter().map(|s| (s.problem.grid.clone(), s.outcome.values.to_f64())).collect();
    let subsystems: Vec<hjr::model::dynamics::Subsystem> = [(vec![0, 1], "a"), (vec![2, 3], "b")]
        .into_iter()
        .map(|(states, name)| hjr::model::dynamics::Subsystem {
            name: name.into(),
            states,
            controls: vec![],
            disturbances: vec![],
        })
        .collect();
    let mut rng = common::Lcg(11);
    let (mut compared, mut disagree) = (0, 0);
    for _ in 0..4000 {
        let x: Vec<f64> = (0..4).map(|k| rng.uniform(grid.lo()[k] * 0.9, grid.hi()[k] * 0.9)).collect();
        let combined = combined_value(&subsystems, &x, |i, xi| subs[i].0.interpolate(&subs[i].1, xi));
        let direct = grid.interpolate(&full, &x);
        let parts = [subs[0].0.interpolate(&subs[0].1, &x[..2]), subs[1].0.interpolate(&subs[1].1, &x[2..])];
        // Inside, near the zero level and away from the kink of the max (which the whole solve's
        // dissipation rounds off), the two discretizations agree to the grid's accuracy.
        if (-0.3..=0.0).contains(&combined) && (parts[0] - parts[1]).abs() > 0.5 {
            assert!((combined - direct).abs() < 0.1, "x = {x:?}: max of parts {combined}, whole {direct}");
            compared += 1;
        }
        if (combined <= 0.0) != (direct <= 0.0) {
            disagree += 1;
        }
    }
    assert!(compared > 20, "only {compared} samples near the boundary");
    assert!(disagree <= 200, "{disagree} of 4000 labels differ");
}

#[test]
fn a_subsystem_solve_equals_the_whole_solve_of_a_constraint_on_its_states() {
    // With c depending on (x3, x4) only, the whole 4-D value is V_b(x3, x4) exactly (up to
    // time stepping): the test that the kernel treats every axis pair alike.
    let split = solve_config(&Config::from_toml(&two_integrators(0.0, true), &[]).unwrap(), &mut Silent).unwrap();
    let (sub_grid, sub) = (&split[1].problem.grid, split[1].outcome.values.to_f64());
    let text = integrators_with(0.0, false, "[-inf, -inf, -0.8, -inf]", "[inf, inf, 0.8, inf]");
    let whole = solve_config(&Config::from_toml(&text, &[]).unwrap(), &mut Silent).unwrap();
    let (grid, full) = (&whole[0].problem.grid, whole[0].outcome.values.to_f64());
    let mut x = [0.0; 4];
    let mut worst = 0.0f64;
    for n in 0..grid.len() {
        grid.node(n, &mut x);
        let part = sub_grid.interpolate(&sub, &x[2..]);
        if part.abs() < 0.3 {
            worst = worst.max((part - full[n]).abs());
        }
    }
    assert!(worst < 5e-3, "whole and part differ by {worst} near the boundary");
}

/// Two decoupled 1-D linear subsystems `x_i' = a_i x_i + b_i u_i + e_i d_i` in a box.
fn one_dimensional_pair(a: [f64; 2], b: [f64; 2], e: [f64; 2], d: f64, decompose: bool) -> String {
    format!(
        r#"
name = "pair"
[dynamics]
type = "Linear"
a = [[{a0}, 0.0], [0.0, {a1}]]
b = [[{b0}, 0.0], [0.0, {b1}]]
e = [[{e0}, 0.0], [0.0, {e1}]]
control = {{ type = "Box", lo = [-1.0, -1.0], hi = [1.0, 1.0] }}
subsystems = [
  {{ name = "p", states = [0], controls = [0], disturbances = [0] }},
  {{ name = "q", states = [1], controls = [1], disturbances = [1] }},
]
[disturbance]
type = "Box"
lo = [-{d}, -{d}]
hi = [{d}, {d}]
[constraint]
type = "Box"
lo = [-1.0, -1.0]
hi = [1.0, 1.0]
[grid]
lo = [-1.5, -1.5]
hi = [1.5, 1.5]
shape = [41, 41]
[scheme]
spatial = "eno2"
[solve]
mode = "viability"
horizon = 4.0
tolerance = 0
decompose = {decompose}
"#,
        a0 = a[0],
        a1 = a[1],
        b0 = b[0],
        b1 = b[1],
        e0 = e[0],
        e1 = e[1]
    )
}

proptest! {
    // A fixed seed draws the same cases on every run and machine; a case that fails is saved
    // beside this file (decomposition.proptest-regressions, committed) and replayed first.
    #![proptest_config(ProptestConfig {
        cases: 64,
        rng_seed: RngSeed::Fixed(25),
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource("proptest-regressions"))),
        ..ProptestConfig::default()
    })]

    #[test]
    fn decomposed_and_whole_viability_solves_give_the_same_set(
        a0 in -1.0..1.0f64, a1 in -1.0..1.0f64, b0 in 0.5..2.0f64, b1 in 0.5..2.0f64,
        e0 in 0.0..1.0f64, e1 in 0.0..1.0f64, d in 0.0..0.5f64,
    ) {
        let solve = |decompose: bool| {
            let text = one_dimensional_pair([a0, a1], [b0, b1], [e0, e1], d, decompose);
            solve_config(&Config::from_toml(&text, &[]).unwrap(), &mut Silent).unwrap()
        };
        let (split, whole) = (solve(true), solve(false));
        let (grid, v) = (&whole[0].problem.grid, whole[0].outcome.values.to_f64());
        let (p, q) = (split[0].outcome.values.to_f64(), split[1].outcome.values.to_f64());
        // Labels may differ only next to the product set's boundary (the whole solve's
        // dissipation rounds the corners of max(V_p, V_q)).
        let mut far = 0;
        for i in 0..41 {
            for j in 0..41 {
                let combined = p[i].max(q[j]);
                if (combined <= 0.0) != (v[i * 41 + j] <= 0.0) {
                    let near = |k: usize, w: &[f64]| {
                        (k > 0 && (w[k - 1] <= 0.0) != (w[k] <= 0.0)) || (k < 40 && (w[k + 1] <= 0.0) != (w[k] <= 0.0))
                    };
                    if !(near(i, &p) || near(j, &q)) {
                        far += 1;
                    }
                }
            }
        }
        prop_assert_eq!(far, 0, "labels differ away from the boundary ({} nodes)", grid.len());
    }
}

#[test]
fn a_coupled_system_cannot_be_declared_decomposable() {
    let e = Config::from_toml(&two_integrators(0.5, true), &[]).unwrap().jobs().unwrap_err();
    assert_eq!(e.key, "dynamics.subsystems[0]", "{e}");
    assert!(e.message.contains("outside the subsystem"), "{e}");
}

/// A double integrator `(p, v)` kept to `|p| ≤ 1` and `v ≤ 0.95`, beside a stable
/// `q' = −0.5 q + u + d` kept to the ball `|q − 0.2| ≤ 0.6`: one `Intersection` of three
/// members, two on the first subsystem's states and one on the second's.
fn integrator_and_lag(decompose: bool) -> String {
    format!(
        r#"
name = "three"
[dynamics]
type = "Linear"
a = [[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -0.5]]
b = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
e = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
control = {{ type = "Box", lo = [-1.0, -0.5], hi = [1.0, 0.5] }}
subsystems = [
  {{ name = "a", states = [0, 1], controls = [0], disturbances = [0] }},
  {{ name = "b", states = [2], controls = [1], disturbances = [1] }},
]
[disturbance]
type = "Box"
lo = [-0.2, -0.3]
hi = [0.2, 0.3]
[constraint]
type = "Intersection"
shapes = [
  {{ type = "Box", lo = [-1.0, -inf, -inf], hi = [1.0, inf, inf] }},
  {{ type = "HalfSpace", normal = [0.0, 1.0, 0.0], offset = 0.95 }},
  {{ type = "Ball", axes = [2], center = [0.2], radius = 0.6 }},
]
[grid]
lo = [-1.5, -2.5, -1.2]
hi = [1.5, 2.5, 1.2]
shape = [41, 51, 33]
[scheme]
spatial = "eno2"
[solve]
mode = "viability"
horizon = 4.0
tolerance = 0
decompose = {decompose}
"#
    )
}

/// The lowest and highest coordinate along `axis` of the nodes where `values ≤ 0`.
fn safe_extent(grid: &Grid, values: &[f64], axis: usize) -> (f64, f64) {
    let mut x = vec![0.0; grid.ndim()];
    (0..grid.len()).filter(|&n| values[n] <= 0.0).fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), n| {
        grid.node(n, &mut x);
        (lo.min(x[axis]), hi.max(x[axis]))
    })
}

#[test]
fn an_intersection_split_over_subsystems_gives_the_whole_solves_safe_set() {
    let solve = |decompose| {
        solve_config(&Config::from_toml(&integrator_and_lag(decompose), &[]).unwrap(), &mut Silent).unwrap()
    };
    let (split, whole) = (solve(true), solve(false));
    assert_eq!(split.len(), 2);
    let [(a_grid, a), (b_grid, b)] = [0, 1].map(|i| (&split[i].problem.grid, split[i].outcome.values.to_f64()));
    // Each factor keeps its own members on its own axes: the half-space bounds the
    // integrator's speed (1.79 at p = −1 without it), and the ball on the model's axis 2 is
    // the interval [−0.4, 0.8] on the second subsystem's only axis.
    let (h_v, h_q) = (a_grid.spacing()[1], b_grid.spacing()[0]);
    let fastest = safe_extent(a_grid, &a, 1).1;
    assert!((fastest - 0.95).abs() < h_v, "fastest safe speed {fastest}");
    let (q_lo, q_hi) = safe_extent(b_grid, &b, 0);
    assert!((q_lo + 0.4).abs() < h_q && (q_hi - 0.8).abs() < h_q, "safe q in [{q_lo}, {q_hi}]");
    // The whole solve against V = max(V_a, V_b) at its nodes. Its dissipation rounds the
    // product's corners, where both factors are near zero, so it is the more conservative:
    // measured, 56 of the split's 8,784 safe nodes are unsafe to it, each with V ≥ −0.05 (the
    // spacing is 0.075 to 0.1) and within one node of the split set's boundary; no node is
    // safe to the whole solve alone.
    let (grid, full) = (&whole[0].problem.grid, whole[0].outcome.values.to_f64());
    let mut x = [0.0; 3];
    let split_value: Vec<f64> = (0..grid.len())
        .map(|n| {
            grid.node(n, &mut x);
            a_grid.interpolate(&a, &x[..2]).max(b_grid.interpolate(&b, &x[2..]))
        })
        .collect();
    let inside: Vec<bool> = split_value.iter().map(|&v| v <= 0.0).collect();
    let outside: Vec<bool> = inside.iter().map(|s| !s).collect();
    let edge: Vec<bool> =
        grid.dilate(&inside, 1).into_iter().zip(grid.dilate(&outside, 1)).map(|(i, o)| i && o).collect();
    let (mut only_split, mut only_whole, mut far, mut deepest) = (0, 0, 0, 0.0f64);
    for n in 0..grid.len() {
        match (inside[n], full[n] <= 0.0) {
            (true, false) => only_split += 1,
            (false, true) => only_whole += 1,
            _ => continue,
        }
        far += usize::from(!edge[n]);
        deepest = deepest.max(-split_value[n]);
    }
    let (safe_split, safe_whole) = (inside.iter().filter(|&&s| s).count(), full.iter().filter(|&&v| v <= 0.0).count());
    eprintln!(
        "safe nodes: {safe_split} split, {safe_whole} whole; {only_split} only split, {only_whole} only whole, \
         {far} away from the edge, deepest {deepest:.4}"
    );
    assert_eq!((far, only_whole), (0, 0), "labels differ away from the boundary, or the split set is too small");
    assert!(only_split <= 60, "{only_split} nodes the whole solve calls unsafe are in the decomposed set");
    assert!(deepest < 0.055, "a node the whole solve calls unsafe lies {deepest} inside the decomposed set");
}

#[test]
fn a_slice_of_the_full_value_is_the_max_of_the_subsystem_values_at_their_nodes() {
    // `hjr slice` on the decomposed pair: (x0, x2) at x1 = 0.625, x3 = −0.625 (grid nodes of
    // the 25-node axes), read back from the .npy files it writes, against the subsystem
    // value files read directly.
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("slice_pair");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.with_extension("toml");
    std::fs::write(&config, two_integrators(0.0, true)).unwrap();
    hjr::app::run::solve_file(&config, &[], &dir, None, &mut Silent).unwrap();
    use hjr::app::slice::{slice_dir, write_slice, SliceSpec};
    let spec = SliceSpec { axes: "x0,x2", at: Some("x1=0.625,x3=-0.625"), ..SliceSpec::default() };
    let slice = slice_dir(&dir, &spec).unwrap();
    assert_eq!(slice.parts.len(), 2);
    assert_eq!(slice.fixed, vec![("x1".to_string(), 0.625), ("x3".to_string(), -0.625)]);
    let out = dir.join("slice/x0_x2.npy");
    let files = write_slice(&slice, &out).unwrap();
    assert_eq!(files.len(), 4);
    let (shape, values) = hjr::app::output::read_npy(&out).unwrap();
    let (axis_shape, axis) = hjr::app::output::read_npy(&dir.join("slice/x0_x2.axis1.npy")).unwrap();
    assert_eq!((shape, axis_shape), (vec![25, 25], vec![25]));
    let (values, axis) = (values.to_f64(), axis.to_f64());
    assert_eq!((axis[0], axis[24]), (-1.5, 1.5));
    let read = |name: &str| hjr::app::output::Report::load(&dir, Some(name)).unwrap().2.to_f64();
    let (a, b) = (read("pair_a"), read("pair_b"));
    // x1 = 0.625 and x3 = −0.625 are nodes 15 and 9 of the 25 on [−2.5, 2.5].
    for i in 0..25 {
        for j in 0..25 {
            let expected = a[i * 25 + 15].max(b[j * 25 + 9]);
            assert_eq!(values[i * 25 + j], expected, "node ({i}, {j})");
        }
    }
    // Off the nodes (--shape), the slice interpolates each part: still the max of the parts.
    let fine = slice_dir(&dir, &SliceSpec { shape: Some(&[7, 5]), ..spec.clone() }).unwrap();
    assert_eq!(fine.coordinates[1], vec![-1.5, -0.75, 0.0, 0.75, 1.5]);
    // One subsystem alone, and the mistakes a user can make, each named.
    let one = slice_dir(&dir, &SliceSpec { axes: "x0,x1", name: Some("pair_a"), ..SliceSpec::default() }).unwrap();
    assert_eq!(one.values[..25], a[..25]);
    for (spec, key) in [
        (SliceSpec { axes: "x0,x9", ..SliceSpec::default() }, "--axes"),
        (SliceSpec { axes: "x0,x0", ..SliceSpec::default() }, "--axes"),
        (SliceSpec { axes: "x0,x2", name: Some("pair_a"), ..SliceSpec::default() }, "--axes"),
        (SliceSpec { axes: "x0", at: Some("x0=1"), ..SliceSpec::default() }, "--at"),
        (SliceSpec { axes: "x0", at: Some("x1=9"), ..SliceSpec::default() }, "--at"),
        (SliceSpec { axes: "x0", shape: Some(&[2]), ..SliceSpec::default() }, "--shape"),
        (SliceSpec { axes: "x0", name: Some("pair_c"), ..SliceSpec::default() }, "--name"),
    ] {
        assert_eq!(slice_dir(&dir, &spec).unwrap_err().key, key, "{spec:?}");
    }
    assert_eq!(write_slice(&slice, &dir.join("x.png")).unwrap_err().key, "--out");
}
