//! Agreement with an independent solver: hj_reachability 0.7.0 (JAX) solved the shipped
//! reach-avoid and time-varying examples on its own grid (`tests/peer/hj_reachability_cases.py`
//! wrote its values to `tests/data/peer`). hjr solves the same configs on that grid; the two
//! sets may differ only at nodes next to the other solver's boundary.

mod common;
use common::{example, solve};
use hjr::numerics::grid::Grid;

/// The peer's grid: [-3, 3]² at 101², both ends included.
const PEER_GRID: [&str; 3] = ["grid.lo=[-3.0, -3.0]", "grid.hi=[3.0, 3.0]", "grid.shape=[101, 101]"];

fn peer_values(file: &str) -> Vec<f64> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/peer").join(file);
    let (shape, values) = hjr::app::output::read_npy(&path).expect("peer values load");
    assert_eq!(shape, vec![101, 101]);
    values.to_f64()
}

/// Nodes whose membership differs, and whether each such node has a neighbour (along an
/// axis) on the other side of the peer's zero level: a boundary disagreement, not a
/// different set.
fn compare(grid: &Grid, ours: &[f64], peer: &[f64]) -> (usize, usize) {
    let (n0, n1) = (grid.shape()[0], grid.shape()[1]);
    let inside = |v: f64| v <= 0.0;
    let (mut wrong, mut off_boundary) = (0, 0);
    for i in 0..n0 {
        for j in 0..n1 {
            let k = i * n1 + j;
            if inside(ours[k]) == inside(peer[k]) {
                continue;
            }
            wrong += 1;
            let neighbours = [(i.wrapping_sub(1), j), (i + 1, j), (i, j.wrapping_sub(1)), (i, j + 1)];
            let at_boundary = neighbours
                .iter()
                .filter(|(a, b)| *a < n0 && *b < n1)
                .any(|&(a, b)| inside(peer[a * n1 + b]) != inside(peer[k]));
            if !at_boundary {
                off_boundary += 1;
            }
        }
    }
    (wrong, off_boundary)
}

fn check(config: &str, peer_file: &str) -> f64 {
    let (problem, outcome) = solve(&example(config), &PEER_GRID);
    let peer = peer_values(peer_file);
    let ours = outcome.values.to_f64();
    let (wrong, off_boundary) = compare(&problem.grid, &ours, &peer);
    let share = wrong as f64 / ours.len() as f64;
    eprintln!(
        "{config}: {wrong} of {} nodes differ from hj_reachability ({share:.5}), {off_boundary} away from its boundary",
        ours.len()
    );
    assert_eq!(off_boundary, 0, "{off_boundary} nodes differ away from the peer's boundary");
    share
}

#[test]
fn reach_avoid_agrees_with_hj_reachability() {
    // Measured: 0.2425 of the nodes in the set here, 0.2437 there.
    assert!(check("reach_avoid.toml", "reach_avoid_double_integrator.npy") < 0.005);
}

#[test]
fn time_varying_reach_tube_agrees_with_hj_reachability() {
    assert!(check("time_varying.toml", "time_varying_double_integrator.npy") < 0.005);
}
