//! Decomposition: the value of a system made of self-contained subsystems is the max of the
//! subsystem values, checked against a solve of the whole system on its full grid.
#![allow(clippy::needless_range_loop)]

mod common;
use hjr::app::config::Config;
use hjr::app::run::solve_config;
use hjr::solve::decomposition::combined_value;
use hjr::Silent;
use hjr_plugins as _;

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

#[test]
fn a_coupled_system_cannot_be_declared_decomposable() {
    let e = Config::from_toml(&two_integrators(0.5, true), &[]).unwrap().jobs().unwrap_err();
    assert_eq!(e.key, "dynamics.subsystems[0]", "{e}");
    assert!(e.message.contains("outside the subsystem"), "{e}");
}
