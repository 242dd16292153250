//! Snapshots of rounded summaries of the shipped example configs: safe fraction, value
//! range, how the solve went, and a downsampled map of the computed set.

mod common;
use common::{example, solve};
use hjr::{Grid, Outcome};

/// A downsampled picture of `{V ≤ 0}` on a 2-D slice (`#` inside, `.` outside).
fn sign_map(grid: &Grid, v: &[f64], axes: [usize; 2], fixed: &[usize], step: usize) -> String {
    let shape = grid.shape();
    let mut index = fixed.to_vec();
    let mut lines = Vec::new();
    for j in (0..shape[axes[1]]).rev().step_by(step) {
        let mut line = String::new();
        for i in (0..shape[axes[0]]).step_by(step) {
            index[axes[0]] = i;
            index[axes[1]] = j;
            let flat: usize = index.iter().zip(grid.strides()).map(|(a, b)| a * b).sum();
            line.push(if v[flat] <= 0.0 { '#' } else { '.' });
        }
        lines.push(line);
    }
    lines.join("\n")
}

fn summary(o: &Outcome) -> String {
    let v = o.values.to_f64();
    let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    format!(
        "converged: {}\nhorizon: {:.3}\nsteps: {}\nsafe_fraction: {:.4}\nmin: {:.3}\nmax: {:.3}",
        o.converged, o.horizon, o.steps, o.safe_fraction, lo, hi
    )
}

#[test]
fn double_integrator_example_summary() {
    let (problem, outcome) = solve(&example("double_integrator.toml"), &[]);
    let map = sign_map(&problem.grid, &outcome.values.to_f64(), [0, 1], &[0, 0], 10);
    insta::assert_snapshot!(format!("{}\n\nset (position →, velocity ↑):\n{map}", summary(&outcome)));
}

#[test]
fn air3d_example_summary() {
    let (problem, outcome) = solve(&example("air3d.toml"), &[]);
    let v = outcome.values.to_f64();
    // psi index 25 of 50 is psi = π (head-on).
    let map = sign_map(&problem.grid, &v, [0, 1], &[0, 0, 25], 2);
    insta::assert_snapshot!(format!("{}\n\nset at psi = pi (x →, y ↑):\n{map}", summary(&outcome)));
}

#[test]
fn reach_avoid_example_summary() {
    let (problem, outcome) = solve(&example("reach_avoid.toml"), &[]);
    let map = sign_map(&problem.grid, &outcome.values.to_f64(), [0, 1], &[0, 0], 5);
    insta::assert_snapshot!(format!("{}\n\nset (position →, velocity ↑):\n{map}", summary(&outcome)));
}

#[test]
fn time_varying_example_summary() {
    let (problem, outcome) = solve(&example("time_varying.toml"), &[]);
    let map = sign_map(&problem.grid, &outcome.values.to_f64(), [0, 1], &[0, 0], 5);
    insta::assert_snapshot!(format!("{}\n\nset (position →, velocity ↑):\n{map}", summary(&outcome)));
}

#[test]
fn forward_example_summary() {
    let (problem, outcome) = solve(&example("forward.toml"), &[]);
    let map = sign_map(&problem.grid, &outcome.values.to_f64(), [0, 1], &[0, 0], 5);
    insta::assert_snapshot!(format!("{}\n\nset (x →, y ↑):\n{map}", summary(&outcome)));
}
