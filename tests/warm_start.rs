//! Warm starts and coarse-to-fine levels against cold solves.

mod common;
use common::example;
use hjr::app::config::Config;
use hjr::app::run::{solve_job, Solved};
use hjr::solve::warm_start::{BoundChange, OnTighter, WarmStart};
use hjr::{Grid, Silent};

fn solve(overrides: &[&str], warm: Option<&WarmStart>, policy: OnTighter) -> Solved {
    let mut o: Vec<String> = vec!["grid.shape=[101,101]".into()];
    o.extend(overrides.iter().map(|s| s.to_string()));
    let config = Config::from_toml(&example("double_integrator.toml"), &o).unwrap();
    let jobs = config.jobs().unwrap();
    solve_job(&jobs[0], warm, policy, &mut Silent).unwrap()
}

fn bound(d: f64) -> [String; 2] {
    [format!("disturbance.lo=[-{d}]"), format!("disturbance.hi=[{d}]")]
}

fn refs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

fn warm_from(s: &Solved) -> WarmStart {
    WarmStart::of(&s.problem, &s.outcome, "test")
}

/// Nodes whose labels differ and that are not within one cell of `reference`'s boundary.
fn far_disagreements(grid: &Grid, reference: &[f64], other: &[f64]) -> usize {
    let shape = grid.shape();
    let strides = grid.strides();
    let mut index = [0usize; 2];
    (0..reference.len())
        .filter(|&n| (reference[n] <= 0.0) != (other[n] <= 0.0))
        .filter(|&n| {
            grid.unravel(n, &mut index);
            // Near the boundary: some neighbour of the reference has the other label.
            let label = reference[n] <= 0.0;
            let near = (0..2).any(|k| {
                let up = index[k] + 1 < shape[k] && (reference[n + strides[k]] <= 0.0) != label;
                let down = index[k] > 0 && (reference[n - strides[k]] <= 0.0) != label;
                up || down
            });
            !near
        })
        .count()
}

#[test]
fn a_warm_start_from_a_smaller_bound_reproduces_the_cold_result() {
    for active in ["solve.active_set=true", "solve.active_set=false"] {
        let set = |d: f64| {
            let mut s = bound(d).to_vec();
            s.push(active.to_string());
            s
        };
        let small = solve(&refs(&set(0.1)), None, OnTighter::Cold);
        let cold = solve(&refs(&set(0.2)), None, OnTighter::Cold);
        let warm = solve(&refs(&set(0.2)), Some(&warm_from(&small)), OnTighter::Cold);
        let report = warm.warm_start.as_ref().unwrap();
        assert_eq!(report.bound_change, BoundChange::Wider);
        assert!(report.used && !report.conservative);
        let (a, b) = (cold.outcome.values.to_f64(), warm.outcome.values.to_f64());
        let differ = a.iter().zip(&b).filter(|(x, y)| (**x <= 0.0) != (**y <= 0.0)).count();
        assert!(differ <= 2, "{active}: {differ} labels differ");
        let max_gap = a.iter().zip(&b).filter(|(x, _)| x.abs() < 0.2).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(max_gap < 5e-3, "{active}: values near the boundary differ by {max_gap}");
        if active.ends_with("true") {
            // Measured: the warm start's 420 steps compute 7.79 M node updates, the cold
            // solve's 390 steps 7.38 M: a uniform widening moves the value everywhere, and active
            // sets make the cold march cheaper than the warm one. Not slower by more than 10 %.
            assert!(
                (warm.outcome.node_updates as f64) < 1.1 * cold.outcome.node_updates as f64,
                "warm {} vs cold {} node updates",
                warm.outcome.node_updates,
                cold.outcome.node_updates
            );
            continue;
        }
        // The full march: the warm start saves steps.
        assert!(
            warm.outcome.steps < cold.outcome.steps,
            "warm {} vs cold {} steps",
            warm.outcome.steps,
            cold.outcome.steps
        );
    }
}

#[test]
fn a_tighter_bound_follows_the_policy() {
    let big = solve(&refs(&bound(0.3)), None, OnTighter::Cold);
    let cold = solve(&refs(&bound(0.2)), None, OnTighter::Cold);
    let warm = warm_from(&big);
    // cold: the warm start is dropped and the result is the cold one.
    let dropped = solve(&refs(&bound(0.2)), Some(&warm), OnTighter::Cold);
    let r = dropped.warm_start.as_ref().unwrap();
    assert_eq!((r.bound_change, r.used), (BoundChange::Tighter, false));
    assert_eq!(dropped.outcome.values, cold.outcome.values);
    // keep: flagged, and conservative — never safer than the cold result.
    let kept = solve(&refs(&bound(0.2)), Some(&warm), OnTighter::Keep);
    assert!(kept.warm_start.as_ref().unwrap().conservative);
    let (c, k) = (cold.outcome.values.to_f64(), kept.outcome.values.to_f64());
    let unsafe_claims = c.iter().zip(&k).filter(|(c, k)| **k <= 0.0 && **c > 1e-3).count();
    assert_eq!(unsafe_claims, 0, "keep labelled states safe that the cold solve does not");
    // relax: with a uniform bound every node is tighter, so it is the cold result.
    let relaxed = solve(&refs(&bound(0.2)), Some(&warm), OnTighter::Relax);
    assert_eq!(relaxed.outcome.values, cold.outcome.values);
}

#[test]
fn coarse_to_fine_matches_the_fine_cold_set_up_to_one_cell() {
    let cold = solve(&[], None, OnTighter::Cold);
    let staged = solve(&["solve.refine=[[26,26],[51,51]]"], None, OnTighter::Cold);
    assert_eq!(staged.levels.len(), 3);
    assert_eq!(staged.levels[0].shape, vec![26, 26]);
    assert!(staged.levels.iter().all(|l| l.converged));
    let far = far_disagreements(&cold.problem.grid, &cold.outcome.values.to_f64(), &staged.outcome.values.to_f64());
    assert_eq!(far, 0);
    // (It does not need fewer fine steps here: the interpolation error of the coarse start
    // sits on the zero level and is carried along the braking characteristics, which take
    // as long to leave the band as the cold march takes to converge.)
}

#[test]
fn refine_levels_are_validated() {
    let o = ["solve.refine=[[301,51]]".to_string()];
    let e = Config::from_toml(&example("double_integrator.toml"), &o).unwrap().jobs().unwrap_err();
    assert_eq!(e.key, "solve.refine[0][0]");
    let o = ["solve.refine=[[51]]".to_string()];
    let e = Config::from_toml(&example("double_integrator.toml"), &o).unwrap().jobs().unwrap_err();
    assert_eq!(e.key, "solve.refine[0]");
}
