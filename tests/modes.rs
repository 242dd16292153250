//! Every solver mode against a 1-D closed form, `x' = u + d` on a box (the fronts move at
//! the net speed the winning player can force).

mod common;
use common::{solve, zero_crossings};

fn config(mode: &str, u: (f64, f64), d: Option<(f64, f64)>, horizon: f64) -> String {
    let (e, dist) = match d {
        Some((lo, hi)) => ("e = [[1.0]]", format!("[disturbance]\ntype = \"Box\"\nlo = [{lo}]\nhi = [{hi}]\n")),
        None => ("", String::new()),
    };
    let set = if mode == "viability" { "constraint" } else { "target" };
    format!(
        r#"
name = "line"
[dynamics]
type = "Linear"
a = [[0.0]]
b = [[1.0]]
{e}
control = {{ type = "Box", lo = [{}], hi = [{}] }}
{dist}
[{set}]
type = "Box"
lo = [-1.0]
hi = [1.0]
[grid]
lo = [-3.0]
hi = [3.0]
shape = [301]
[solve]
mode = "{mode}"
horizon = {horizon}
tolerance = 0
"#,
        u.0, u.1
    )
}

fn crossings(text: &str) -> Vec<f64> {
    let (problem, outcome) = solve(text, &[]);
    zero_crossings(&problem.grid.axis_coordinates(0), &outcome.values.to_f64())
}

fn assert_near(got: &[f64], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "crossings {got:?}, expected {want:?}");
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() < 0.04, "crossings {got:?}, expected {want:?}");
    }
}

#[test]
fn viability_shrinks_k_at_the_disturbance_surplus() {
    // |d| can beat |u| by 1: the walls close in at speed 1.
    assert_near(&crossings(&config("viability", (-1.0, 1.0), Some((-2.0, 2.0)), 0.5)), &[-0.5, 0.5]);
}

#[test]
fn viability_keeps_k_when_control_dominates() {
    assert_near(&crossings(&config("viability", (-1.0, 1.0), Some((-0.5, 0.5)), 1.0)), &[-1.0, 1.0]);
}

#[test]
fn reach_tube_grows_at_the_control_surplus() {
    assert_near(&crossings(&config("reach", (-1.0, 1.0), Some((-0.5, 0.5)), 1.0)), &[-1.5, 1.5]);
}

#[test]
fn avoid_tube_grows_at_the_disturbance_surplus() {
    // The disturbance (pursuer) forces entry; the control (evader) maximizes.
    assert_near(&crossings(&config("avoid", (-0.5, 0.5), Some((-1.0, 1.0)), 1.0)), &[-1.5, 1.5]);
}

#[test]
fn avoid_tube_stays_the_target_when_the_control_wins() {
    assert_near(&crossings(&config("avoid", (-1.0, 1.0), Some((-0.5, 0.5)), 1.0)), &[-1.0, 1.0]);
}

#[test]
fn reach_set_moves_while_the_reach_tube_accumulates() {
    // Drift x' = 1 (the control set is the single point 1): after 0.5 s the states that
    // *are* in the target came from [-1.5, 0.5]; the tube is everything that passed through.
    assert_near(&crossings(&config("reach_set", (1.0, 1.0), None, 0.5)), &[-1.5, 0.5]);
    assert_near(&crossings(&config("reach", (1.0, 1.0), None, 0.5)), &[-1.5, 1.0]);
}

#[test]
fn saved_times_hold_the_tube_for_the_time_left() {
    // The reach tube of the horizon left, 1 − t: the front at ±(1 + 0.5·(1 − t)); at t = 0
    // the saved value is the solve's answer itself, at t = 1 the target.
    let text = config("reach", (-1.0, 1.0), Some((-0.5, 0.5)), 1.0);
    let times = [0.0, 0.25, 0.5, 1.0];
    let (problem, outcome) = common::solve(&text, &["solve.save_times=[0.0, 0.25, 0.5, 1.0]"]);
    assert_eq!(outcome.saved.len(), times.len());
    assert_eq!(outcome.saved[0], outcome.values);
    let xs = problem.grid.axis_coordinates(0);
    for (frame, t) in outcome.saved.iter().zip(times) {
        let front = 1.0 + 0.5 * (1.0 - t);
        assert_near(&zero_crossings(&xs, &frame.to_f64()), &[-front, front]);
    }
}

#[test]
fn a_ball_disturbance_takes_the_same_toll_in_every_direction() {
    // x' = u + d in the plane, |u| ≤ 1, |d| ≤ 0.5 (Euclidean): the reach tube of the disc of
    // radius 0.5 grows at the net speed 0.5 in every direction, to radius 1 after 1 s — along
    // an axis and along the diagonal alike (a box |d_i| ≤ 0.5 would cost √2·0.5 diagonally).
    let text = r#"
name = "plane"
[dynamics]
type = "Linear"
a = [[0.0, 0.0], [0.0, 0.0]]
b = [[1.0, 0.0], [0.0, 1.0]]
e = [[1.0, 0.0], [0.0, 1.0]]
control = { type = "Ball", center = [0.0, 0.0], radius = 1.0 }
[disturbance]
type = "Ball"
center = [0.0, 0.0]
radius = 0.5
[target]
type = "Ball"
center = [0.0, 0.0]
radius = 0.5
[grid]
lo = [-2.0, -2.0]
hi = [2.0, 2.0]
shape = [81, 81]
[solve]
mode = "reach"
horizon = 1.0
tolerance = 0
"#;
    let (problem, outcome) = common::solve(text, &[]);
    let v = outcome.values.to_f64();
    let n = problem.grid.shape()[0];
    let xs = problem.grid.axis_coordinates(0);
    let axis: Vec<f64> = (0..n).map(|i| v[i * n + n / 2]).collect();
    let diagonal: Vec<f64> = (0..n).map(|i| v[i * n + i]).collect();
    assert_near(&zero_crossings(&xs, &axis), &[-1.0, 1.0]);
    let r = std::f64::consts::FRAC_1_SQRT_2;
    assert_near(&zero_crossings(&xs, &diagonal), &[-r, r]);
}
