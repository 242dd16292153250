//! The model library (`examples/models/`, models written as `type = "Expr"` configs): the
//! expression models equal the Rust plugins they restate, every library model solves to the
//! set its closed form predicts, and a mistake in an expression is named with its position.

mod common;
use common::{solve, zero_crossings};
use hjr::app::config::Config;
use hjr::{AffineTerms, ErrorKind, Grid, System};

fn model(name: &str) -> String {
    std::fs::read_to_string(format!("{}/examples/models/{name}", env!("CARGO_MANIFEST_DIR"))).expect("model exists")
}

fn system(text: &str) -> (System, Grid) {
    let (system, problem) = Config::from_toml(text, &[]).unwrap().resolve().unwrap();
    (system, problem.grid)
}

/// The largest difference of the control-affine terms of two systems over every node.
fn largest_term_difference(a: &System, b: &System, grid: &Grid) -> f64 {
    let dims = a.dims();
    assert_eq!(dims, b.dims());
    let (mut ta, mut tb, mut x) = (AffineTerms::new(dims), AffineTerms::new(dims), vec![0.0; grid.ndim()]);
    let mut worst = 0.0f64;
    for n in 0..grid.len() {
        grid.node(n, &mut x);
        ta.clear();
        tb.clear();
        assert!(a.affine(&x, &mut ta) && b.affine(&x, &mut tb));
        for k in 0..dims.state {
            worst = worst.max((ta.f0[k] - tb.f0[k]).abs());
            for j in 0..dims.control {
                worst = worst.max((ta.g[k][j] - tb.g[k][j]).abs());
            }
            for j in 0..dims.disturbance {
                worst = worst.max((ta.h[k][j] - tb.h[k][j]).abs());
            }
        }
    }
    worst
}

fn largest_value_difference(a: &str, b: &str) -> f64 {
    let (va, vb) = (solve(a, &[]).1.values.to_f64(), solve(b, &[]).1.values.to_f64());
    assert_eq!(va.len(), vb.len());
    va.iter().zip(&vb).fold(0.0, |m: f64, (x, y)| m.max((x - y).abs()))
}

#[test]
fn expr_air3d_gives_the_rust_plugins_terms_and_values() {
    let (expr, plugin) = (model("air3d.toml"), common::example("air3d.toml"));
    let ((a, grid), (b, _)) = (system(&expr), system(&plugin));
    assert!(largest_term_difference(&a, &b, &grid) <= 1e-12);
    // The solve runs the row path (last-axis table, row scalars) on both.
    assert!(largest_value_difference(&expr, &plugin) <= 1e-12);
}

#[test]
fn expr_vertical_quadrotor_gives_the_rust_plugins_terms_and_values() {
    let (expr, plugin) = (model("quad_vertical.toml"), common::example("quad2d.toml"));
    let ((a, grid), (b, _)) = (system(&expr), system(&plugin));
    assert!(largest_term_difference(&a, &b, &grid) <= 1e-12);
    assert!(largest_value_difference(&expr, &plugin) <= 1e-12);
}

/// `V` along the +x axis at y = 0 with heading `theta` (node index on the periodic axis).
fn along_x(text: &str, heading: usize) -> (Vec<f64>, Vec<f64>) {
    let (problem, outcome) = solve(text, &[]);
    let (grid, v) = (&problem.grid, outcome.values.to_f64());
    let shape = grid.shape().to_vec();
    let (j, strides) = (shape[1] / 2, grid.strides());
    let xs = grid.axis_coordinates(0);
    let on_ray: Vec<usize> = (shape[0] / 2..shape[0]).collect();
    let values = on_ray.iter().map(|&i| v[i * strides[0] + j * strides[1] + heading * strides[2]]).collect();
    (on_ray.iter().map(|&i| xs[i]).collect(), values)
}

#[test]
fn dubins_car_sets_meet_their_closed_forms_on_the_ray_at_the_disc() {
    // Heading at the disc's centre from distance d (theta = pi on +x: node 0 of [-pi, pi)).
    // Avoid: a minimum-radius turn (radius v/u = 1) passes the centre at sqrt(d² + 1) − 1,
    // so the car is captured iff that is ≤ 0.5: d ≤ sqrt(1.25).
    let (xs, v) = along_x(&model("dubins_avoid.toml"), 0);
    let crossings = zero_crossings(&xs, &v);
    assert_eq!(crossings.len(), 1, "{crossings:?}");
    // Measured 1.089 (0.3 cells inside: the 9° heading cells round the turn).
    assert!((crossings[0] - 1.25f64.sqrt()).abs() < 0.05, "{crossings:?}");
    // Reach: straight at the goal reaches it iff d − 0.5 ≤ v·T = 2.
    let (xs, v) = along_x(&model("dubins_reach.toml"), 0);
    let crossings = zero_crossings(&xs, &v);
    assert_eq!(crossings.len(), 1, "{crossings:?}");
    assert!((crossings[0] - 2.5).abs() < 0.02, "{crossings:?}");
}

/// `V` at the node nearest `x`.
fn value_near(grid: &Grid, v: &[f64], x: &[f64]) -> f64 {
    let index: usize = (0..grid.ndim())
        .map(|k| {
            let i = ((x[k] - grid.lo()[k]) / grid.spacing()[k]).round() as usize;
            i.min(grid.shape()[k] - 1) * grid.strides()[k]
        })
        .sum();
    v[index]
}

#[test]
fn the_other_library_models_solve_to_sets_that_hold_what_they_must() {
    // Pendulum: upright at rest is safe; at 0.45 rad swinging out at 3 rad/s the net torque
    // (≤ 6 − 9.81·sin 0.45 − 0.5 ≈ 1.1 rad/s²) cannot stop it within 0.05 rad.
    let (problem, outcome) = solve(&model("pendulum.toml"), &[]);
    let v = outcome.values.to_f64();
    assert!(outcome.converged);
    assert!(value_near(&problem.grid, &v, &[0.0, 0.0]) < 0.0);
    assert!(value_near(&problem.grid, &v, &[0.45, 3.0]) > 0.0);
    // Car with acceleration: standing still 0.7 m from the disc's centre is never captured
    // (the wind moves it at most 0.3 m sideways in 1.5 s); at 2 m/s heading at it from 0.7 m
    // it can neither brake nor turn in the 0.2 m left.
    let (problem, outcome) = solve(&model("car4d.toml"), &[]);
    let v = outcome.values.to_f64();
    let pi = std::f64::consts::PI;
    assert!(value_near(&problem.grid, &v, &[0.7, 0.0, 0.0, 0.0]) > 0.0);
    assert!(value_near(&problem.grid, &v, &[0.7, 0.0, -pi, 2.0]) <= 0.0);
    assert!(value_near(&problem.grid, &v, &[0.0, 0.0, 0.0, 1.0]) <= 0.0);
}

#[test]
fn every_library_model_is_one_of_the_tested() {
    let tested = ["air3d", "car4d", "dubins_avoid", "dubins_reach", "pendulum", "quad_vertical"];
    let dir = format!("{}/examples/models", env!("CARGO_MANIFEST_DIR"));
    let mut found: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().to_str()?.strip_suffix(".toml").map(str::to_string))
        .collect();
    found.sort();
    assert_eq!(found, tested, "a model added to examples/models needs its test here");
}

/// The pendulum model with `dynamics.KEY = VALUE` edits.
fn expr_error(edits: &[&str]) -> hjr::Error {
    let overrides: Vec<String> = edits.iter().map(|s| s.to_string()).collect();
    let result = Config::from_toml(&model("pendulum.toml"), &overrides).and_then(|c| c.resolve().map(|_| ()));
    let e = result.expect_err("the config must be rejected");
    assert_eq!((e.kind, e.exit_code()), (ErrorKind::Input, 2));
    e
}

#[test]
fn expression_mistakes_name_the_term_the_position_and_what_was_expected() {
    let cases: [(&[&str], &str, &[&str]); 9] = [
        (
            &["dynamics.f=[\"omega\", \"g / l * sin(theta\"]"],
            "dynamics.f[1]",
            &["at character 18", "expected `,` or `)`"],
        ),
        (&["dynamics.f=[\"omega\", \"g * sin(thet)\"]"], "dynamics.f[1]", &["unknown name `thet`", "theta, omega"]),
        (&["dynamics.f=[\"omega\", \"u * 2\"]"], "dynamics.f[1]", &["unknown name `u`", "enter through the columns"]),
        (&["dynamics.g=[[0], [\"1 / m +\"]]"], "dynamics.g[1][0]", &["at character 8", "expected a number"]),
        (&["dynamics.f=[\"omega\"]"], "dynamics.f", &["expected 2 terms"]),
        (&["dynamics.e=[[0, 1], [1]]"], "dynamics.e[1]", &["expected 2 terms"]),
        (&["dynamics.states=[\"theta\", \"t\"]"], "dynamics.states[1]", &["reserved"]),
        (&["dynamics.params={ g = 9.81, theta = 1.0 }"], "dynamics.params.theta", &["not a state"]),
        (&["dynamics.params.gg=9.81"], "dynamics.params.gg", &["not read by any term", "misspelt"]),
    ];
    for (edits, key, words) in cases {
        let e = expr_error(edits);
        assert_eq!(e.key, key, "{e}");
        for w in words {
            assert!(e.message.contains(w), "`{}` should mention `{w}`", e.message);
        }
    }
    // A term undefined somewhere on the grid is named with its node before the march.
    let config =
        Config::from_toml(&model("pendulum.toml"), &["dynamics.g=[[0], [\"1 / (m * theta)\"]]".into()]).unwrap();
    let (system, problem) = config.resolve().unwrap();
    let e = system.solve(&problem, None, &mut hjr::Silent).unwrap_err();
    assert_eq!((e.kind, e.key.as_str()), (ErrorKind::Input, "dynamics"), "{e}");
    assert!(e.message.contains("G[1][0] is inf") && e.message.contains("finite at every grid node"), "{e}");
}
