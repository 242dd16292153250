//! Reach-avoid, time-varying and forward problems against closed forms on `x' = c + w(t) + u
//! (+ d)` in 1-D and `x' = c + u` in 2-D: each solve's set `{V ≤ 0}` is compared node by node
//! with the exact set, and may differ only within a cell of the exact boundary.

mod common;
use common::solve;
use hjr::app::config::Config;
use hjr::model::shape::Shape;
use hjr::Problem;
use serde::{Deserialize, Serialize};

/// A 1-D line `x' = drift + w(t) + u + d` with the given tables after `[dynamics]`.
fn line(mode: &str, horizon: f64, dynamics_extra: &str, tables: &str, grid: (f64, f64, usize)) -> String {
    format!(
        r#"
name = "line"
[dynamics]
type = "Linear"
a = [[0.0]]
b = [[1.0]]
control = {{ type = "Box", lo = [-1.0], hi = [1.0] }}
{dynamics_extra}
{tables}
[grid]
lo = [{}]
hi = [{}]
shape = [{}]
[solve]
mode = "{mode}"
horizon = {horizon}
check_every = 0.1
tolerance = 0
"#,
        grid.0, grid.1, grid.2
    )
}

/// Nodes whose membership in `{V ≤ 0}` differs from `exact`, and the largest distance of one
/// of them from the exact boundary (`boundary` lists the boundary's points in 1-D, or gives
/// the distance in general).
struct Misfit {
    wrong: usize,
    /// Of the wrong nodes off the exact boundary (farther than 1e-9 from it: on it, membership
    /// is a matter of round-off), those in the computed set and not in the exact one
    /// (`extra`), and those in the exact set that the computed one misses (`missing`).
    extra: usize,
    missing: usize,
    nodes: usize,
    farthest: f64,
}

impl Misfit {
    fn share(&self) -> f64 {
        self.wrong as f64 / self.nodes as f64
    }
}

fn misfit(text: &str, exact: &dyn Fn(&[f64]) -> bool, boundary_distance: &dyn Fn(&[f64]) -> f64) -> Misfit {
    let (problem, outcome) = solve(text, &[]);
    compare(&problem, &outcome.values.to_f64(), exact, boundary_distance)
}

/// [`misfit`] of values already solved for `problem`.
fn compare(
    problem: &Problem,
    v: &[f64],
    exact: &dyn Fn(&[f64]) -> bool,
    boundary_distance: &dyn Fn(&[f64]) -> f64,
) -> Misfit {
    let grid = &problem.grid;
    let mut x = vec![0.0; grid.ndim()];
    let (mut wrong, mut extra, mut missing, mut farthest) = (0, 0, 0, 0.0f64);
    for (n, &value) in v.iter().enumerate() {
        grid.node(n, &mut x);
        if (value <= 0.0) != exact(&x) {
            wrong += 1;
            let distance = boundary_distance(&x);
            if distance > 1e-9 {
                *(if value <= 0.0 { &mut extra } else { &mut missing }) += 1;
            }
            farthest = farthest.max(distance);
        }
    }
    eprintln!(
        "{}: {wrong} of {} nodes misclassified ({extra} extra, {missing} missing off the exact boundary), farthest \
         {farthest:.2e} from it",
        problem.mode.name(),
        v.len()
    );
    Misfit { wrong, extra, missing, nodes: v.len(), farthest }
}

/// Distance from `x` to the nearest of the 1-D boundary points `ends`.
fn to_ends(ends: &[f64]) -> impl Fn(&[f64]) -> f64 + '_ {
    move |x: &[f64]| ends.iter().map(|e| (x[0] - e).abs()).fold(f64::INFINITY, f64::min)
}

/// The interval `[a, b]` as a membership test.
fn within(a: f64, b: f64) -> impl Fn(&[f64]) -> bool {
    move |x: &[f64]| x[0] >= a && x[0] <= b
}

const CELL_1D: f64 = 0.02;

#[test]
fn reach_avoid_stops_at_an_obstacle_band_between_the_state_and_the_target() {
    // Target [2, 2.5], obstacle [0.5, 1], |u| ≤ 1, 2 s: from the right of the band the target
    // is within reach up to 2 away; from the left every path crosses the band.
    let tables = r#"
[target]
type = "Box"
lo = [2.0]
hi = [2.5]
[obstacle]
type = "Box"
lo = [0.5]
hi = [1.0]
"#;
    let m = misfit(&line("reach_avoid", 2.0, "", tables, (-3.0, 5.0, 401)), &within(1.0, 4.5), &to_ends(&[1.0, 4.5]));
    assert!(m.farthest <= 1.01 * CELL_1D, "a misclassified node {} from the boundary", m.farthest);
    assert!(m.share() < 0.01, "share {}", m.share());
    // Without the obstacle the same target is reached from [0, 4.5]: the band is what cut it.
    let reach = tables.split("[obstacle]").next().unwrap();
    let m = misfit(&line("reach", 2.0, "", reach, (-3.0, 5.0, 401)), &within(0.0, 4.5), &to_ends(&[0.0, 4.5]));
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01);
}

#[test]
fn reach_avoid_with_the_disturbance_against_the_control() {
    // x' = u + d, |d| ≤ 0.5: the control nets 0.5, so from the right of the band the target is
    // reached from up to 1 away in 2 s.
    let extra = "e = [[1.0]]\n[disturbance]\ntype = \"Box\"\nlo = [-0.5]\nhi = [0.5]";
    let tables = "[target]\ntype = \"Box\"\nlo = [2.0]\nhi = [2.5]\n[obstacle]\ntype = \"Box\"\nlo = [0.5]\nhi = [1.0]";
    let m =
        misfit(&line("reach_avoid", 2.0, extra, tables, (-3.0, 5.0, 401)), &within(1.0, 3.5), &to_ends(&[1.0, 3.5]));
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}", m.share());
}

#[test]
fn a_target_moving_at_constant_speed_is_reached_where_the_cones_reach() {
    // Target [-0.5, 0.5] moving at +0.5: reached at time t from [0.5t − 0.5 − t, 0.5t + 0.5 + t],
    // so within 2 s from [−1.5, 3.5]. A march that read the time backwards would give [−2.5, 2.5].
    let tables = r#"
[target]
type = "Moving"
shape = { type = "Box", lo = [-0.5], hi = [0.5] }
velocity = [0.5]
"#;
    let m = misfit(&line("reach", 2.0, "", tables, (-4.0, 4.0, 401)), &within(-1.5, 3.5), &to_ends(&[-1.5, 3.5]));
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}", m.share());
    // The same motion given as offsets at times, interpolated.
    let keyed = r#"
[target]
type = "Moving"
shape = { type = "Box", lo = [-0.5], hi = [0.5] }
times = [0.0, 1.0, 2.0]
offsets = [[0.0], [0.5], [1.0]]
"#;
    let m = misfit(&line("reach", 2.0, "", keyed, (-4.0, 4.0, 401)), &within(-1.5, 3.5), &to_ends(&[-1.5, 3.5]));
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}", m.share());
}

#[test]
fn time_varying_dynamics_are_read_at_the_right_time() {
    // w(t) = 3 (t − 1)⁺ on [0, 2]: drifted by W(t) = 1.5 (t − 1)²⁺, the target [−0.5, 0.5] is
    // reached at time t from [−W − t − 0.5, −W + t + 0.5]; the union over t ≤ 2 is
    // [−4, 4/3 − 1/6 + 0.5]. Read backwards in time (w(2 − t)) the right end would be 1.
    let forcing = "forcing = { times = [0.0, 1.0, 2.0], values = [[0.0], [0.0], [3.0]] }";
    let target = "[target]\ntype = \"Box\"\nlo = [-0.5]\nhi = [0.5]";
    let right = 4.0 / 3.0 - 1.0 / 6.0 + 0.5;
    let m =
        misfit(&line("reach", 2.0, forcing, target, (-5.0, 3.0, 401)), &within(-4.0, right), &to_ends(&[-4.0, right]));
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}", m.share());
}

#[test]
fn a_time_varying_problem_never_claims_convergence() {
    // A viability kernel of [−1, 1] under |d| ≤ 0.5 < |u|: K itself, converged at once. The
    // same with a forcing that is zero throughout reads the time, and marches the horizon.
    let extra = "e = [[1.0]]\n[disturbance]\ntype = \"Box\"\nlo = [-0.5]\nhi = [0.5]";
    let constraint = "[constraint]\ntype = \"Box\"\nlo = [-1.0]\nhi = [1.0]";
    let text =
        line("viability", 30.0, extra, constraint, (-3.0, 3.0, 101)).replace("tolerance = 0", "tolerance = 1e-3");
    let (_, still) = solve(&text, &[]);
    assert!(still.converged && still.horizon < 30.0, "converged {} at {}", still.converged, still.horizon);
    let forced = format!("forcing = {{ times = [0.0], values = [[0.0]] }}\n{extra}");
    let text =
        line("viability", 30.0, &forced, constraint, (-3.0, 3.0, 101)).replace("tolerance = 0", "tolerance = 1e-3");
    let (_, moving) = solve(&text, &[]);
    assert!(!moving.converged && moving.horizon == 30.0);
    // ... and it gives the same set.
    assert_eq!(still.safe_fraction, moving.safe_fraction);
}

#[test]
fn forward_set_and_tube_of_a_drift_with_bounded_input_and_disturbance() {
    // x' = 2 + u + d, |u| ≤ 1, |d| ≤ 0.5, from [−0.5, 0.5]: both inputs widen where the state
    // can be, at 1.5 per second around the drift: at 2 s in [0.5, 7.5]; within 2 s in [−0.5, 7.5].
    let extra = "c = [2.0]\ne = [[1.0]]\n[disturbance]\ntype = \"Box\"\nlo = [-0.5]\nhi = [0.5]";
    let initial = "[initial]\ntype = \"Box\"\nlo = [-0.5]\nhi = [0.5]";
    let grid = (-2.0, 9.0, 551);
    let m = misfit(&line("forward_set", 2.0, extra, initial, grid), &within(0.5, 7.5), &to_ends(&[0.5, 7.5]));
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}", m.share());
    let m = misfit(&line("forward_tube", 2.0, extra, initial, grid), &within(-0.5, 7.5), &to_ends(&[-0.5, 7.5]));
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}", m.share());
}

#[test]
fn forward_tube_of_a_time_varying_model_is_the_union_of_its_forward_sets() {
    // x' = w(t) + u with w = 3 (t − 1)⁺: from [−0.5, 0.5] the state is at time t in
    // [W − t − 0.5, W + t + 0.5], W = 1.5 (t − 1)²⁺: at 2 s in [−1, 4]; within 2 s in
    // [−(4/3 − 1/6) − 0.5, 4].
    let forcing = "forcing = { times = [0.0, 1.0, 2.0], values = [[0.0], [0.0], [3.0]] }";
    let initial = "[initial]\ntype = \"Box\"\nlo = [-0.5]\nhi = [0.5]";
    let left = -(4.0 / 3.0 - 1.0 / 6.0) - 0.5;
    let m = misfit(
        &line("forward_tube", 2.0, forcing, initial, (-3.0, 5.0, 401)),
        &within(left, 4.0),
        &to_ends(&[left, 4.0]),
    );
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}", m.share());
    let m = misfit(
        &line("forward_set", 2.0, forcing, initial, (-3.0, 5.0, 401)),
        &within(-1.0, 4.0),
        &to_ends(&[-1.0, 4.0]),
    );
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}", m.share());
}

/// `min_{t ∈ [0, T]} (|x − c(t)| − r(t))` by dense sampling in `t` (the function of `t` is
/// convex for these linear paths, so the sampled minimum is within 1e-4 of the true one).
fn cone_gap(x: &[f64], horizon: f64, centre: &dyn Fn(f64) -> [f64; 2], radius: &dyn Fn(f64) -> f64) -> f64 {
    (0..=20_000)
        .map(|i| {
            let t = horizon * i as f64 / 20_000.0;
            let c = centre(t);
            ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2)).sqrt() - radius(t)
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_shipped_moving_target_example_matches_its_closed_form() {
    // Reached at time t from the disc of radius 0.5 + t around (0.5 t, 0), t ≤ 2.5.
    let gap = |x: &[f64]| cone_gap(x, 2.5, &|t| [0.5 * t, 0.0], &|t| 0.5 + t);
    let m = misfit(&common::example("moving_target.toml"), &|x| gap(x) <= 0.0, &|x| gap(x).abs());
    assert!(m.farthest <= 0.05 && m.share() < 0.005, "share {}, farthest {}", m.share(), m.farthest);
}

#[test]
fn the_shipped_forward_example_matches_its_closed_form() {
    // At time t the state is in the disc of radius 0.5 + 0.5 t around (−2 + t, −1 + 0.5 t).
    let gap = |x: &[f64]| cone_gap(x, 3.0, &|t| [-2.0 + t, -1.0 + 0.5 * t], &|t| 0.5 + 0.5 * t);
    // Forward sets are dilated by a cell (an outer bound at the nodes): every error is an
    // extra node, within one cell (0.05) of the exact boundary.
    let m = misfit(&common::example("forward.toml"), &|x| gap(x) <= 0.0, &|x| gap(x).abs());
    assert!(m.missing == 0 && m.farthest <= 0.0501 && m.share() < 0.02, "share {}, farthest {}", m.share(), m.farthest);
    // The forward set at exactly 3 s: the last disc alone.
    let text = common::example("forward.toml").replace("mode = \"forward_tube\"", "mode = \"forward_set\"");
    let last = |x: &[f64]| ((x[0] - 1.0).powi(2) + (x[1] - 0.5).powi(2)).sqrt() - 2.0;
    let m = misfit(&text, &|x| last(x) <= 0.0, &|x| last(x).abs());
    assert!(
        m.missing == 0 && m.farthest <= 0.0501 && m.share() < 0.015,
        "share {}, farthest {}",
        m.share(),
        m.farthest
    );
}

#[test]
fn viability_in_a_window_that_outruns_the_control() {
    // K(t) = [−1 + 1.5 t, 1 + 1.5 t], |u| ≤ 1: the left wall gains 0.5 per second, so over
    // 2 s the states that stay inside start in [−1 + 0.5·2, 1] = [0, 1]. A march that read
    // the time backwards (the window at 2 − t) would give a set within K(2) = [2, 4].
    let constraint = r#"
[constraint]
type = "Moving"
shape = { type = "Union", shapes = [{ type = "Box", lo = [-1.0], hi = [1.0] }] }
velocity = [1.5]
"#;
    let text = line("viability", 2.0, "", constraint, (-3.0, 5.0, 401));
    let m = misfit(&text, &within(0.0, 1.0), &to_ends(&[0.0, 1.0]));
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}", m.share());
}

#[test]
fn a_reach_tube_of_a_time_varying_model_cannot_wait_for_better_dynamics() {
    // x' = w(t) + u, |u| ≤ 0.1, w = +1 until t = 1 then −2: the target x ≤ 0 is reached
    // within 2 s from x ≤ 1.2 (at t = 2: x + 1 − 2 − 0.2). A tube update `min(0, H)` would
    // let the state hold still through the push to the right and answer x ≤ 2.1: too large.
    let text = line(
        "reach",
        2.0,
        "forcing = { times = [0.0, 1.0, 1.0001, 2.0], values = [[1.0], [1.0], [-2.0], [-2.0]] }",
        "[target]\ntype = \"Box\"\nlo = [-inf]\nhi = [0.0]",
        (-2.0, 4.0, 301),
    )
    .replace("lo = [-1.0], hi = [1.0] }", "lo = [-0.1], hi = [0.1] }");
    // The ramp between 1 and 1.0001 s moves the exact end by less than 1e-4.
    let m = misfit(&text, &|x: &[f64]| x[0] <= 1.2, &to_ends(&[1.2]));
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}, farthest {}", m.share(), m.farthest);
}

#[test]
fn an_avoid_tube_of_a_moving_target_holds_every_state_the_pursuit_closes_on() {
    // x' = u + d, |u| ≤ 0.5 (the evader), |d| ≤ 1 (the pursuer nets 0.5 either way), target
    // [−0.5, 0.5] moving at +0.25. From the right the gap closes at 0.5 + 0.25, from the left
    // at 0.5 − 0.25: within 2 s the target is forced on the states of [−1, 2]. Held still, or
    // read backwards in time (at 0.5 − 0.25 t), it would be forced on [−1.5, 1.5].
    let extra = "e = [[1.0]]\n[disturbance]\ntype = \"Box\"\nlo = [-1.0]\nhi = [1.0]";
    let target = r#"
[target]
type = "Moving"
shape = { type = "Box", lo = [-0.5], hi = [0.5] }
velocity = [0.25]
"#;
    let text = line("avoid", 2.0, extra, target, (-3.0, 5.0, 401))
        .replace("lo = [-1.0], hi = [1.0] }", "lo = [-0.5], hi = [0.5] }");
    let (problem, outcome) = solve(&text, &[]);
    let v = outcome.values.to_f64();
    let m = compare(&problem, &v, &within(-1.0, 2.0), &to_ends(&[-1.0, 2.0]));
    // Measured: 2 of 401, both on the exact boundary. The avoid tube is the unsafe side: a
    // state off the boundary that it misses is one the disturbance can force into the target
    // and the answer calls safe.
    assert_eq!(m.missing, 0, "{} states of the exact tube called safe", m.missing);
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}", m.share());
    // The closed form tells the motion apart: the still target's tube is 50 nodes away.
    let still = compare(&problem, &v, &within(-1.5, 1.5), &to_ends(&[-1.5, 1.5]));
    assert!(still.wrong >= 40, "only {} nodes from the still target's tube", still.wrong);
}

#[test]
fn reach_avoid_outruns_an_obstacle_that_chases_the_state_to_the_target() {
    // Target x ≤ 0, obstacle [1, 1.5] moving at −2, |u| ≤ 1, 2 s. Between the two the state
    // runs left and reaches 0 at t = x, while the obstacle's left edge 1 − 2t meets it at
    // t = 1 − x: it gets home from x ≤ 0.5. Behind the obstacle it follows (the obstacle runs
    // away faster) and gets home from x ≤ 2. So (−∞, 0.5] ∪ [1.5, 2] (the obstacle's edge is
    // on {V ≤ 0}, as in the static case above). Held still the obstacle would leave (−∞, 1);
    // read backwards in time (from [−3, −2.5], moving right) (−∞, −3] ∪ [−2.5, 1.25].
    let tables = r#"
[target]
type = "Box"
lo = [-inf]
hi = [0.0]
[obstacle]
type = "Moving"
shape = { type = "Box", lo = [1.0], hi = [1.5] }
velocity = [-2.0]
"#;
    let (problem, outcome) = solve(&line("reach_avoid", 2.0, "", tables, (-4.0, 4.0, 401)), &[]);
    let v = outcome.values.to_f64();
    let exact = |x: &[f64]| x[0] <= 0.5 || (1.5..=2.0).contains(&x[0]);
    let m = compare(&problem, &v, &exact, &to_ends(&[0.5, 1.5, 2.0]));
    // Measured: 1 of 401, on the exact boundary. A node of the set off the boundary and
    // outside the exact set is a state claimed to get home that is caught on the way (or
    // cannot make it in time).
    assert_eq!(m.extra, 0, "{} states claimed that cannot reach the target safely", m.extra);
    assert!(m.farthest <= 1.01 * CELL_1D && m.share() < 0.01, "share {}", m.share());
    let still = compare(&problem, &v, &|x: &[f64]| x[0] <= 1.0, &to_ends(&[1.0]));
    let backwards = |x: &[f64]| x[0] <= -3.0 || (-2.5..=1.25).contains(&x[0]);
    let backwards = compare(&problem, &v, &backwards, &to_ends(&[-3.0, -2.5, 1.25]));
    assert!(still.wrong >= 40 && backwards.wrong >= 40, "{} and {} nodes", still.wrong, backwards.wrong);
}

/// `c(x) = x³ − 1` in 1-D: a shape steeper without bound, which declares no Lipschitz constant.
#[derive(Debug, Serialize, Deserialize)]
struct Cubic {}

#[typetag::serde]
impl Shape for Cubic {
    fn validate(&self, _state_dim: usize) -> hjr::Result<()> {
        Ok(())
    }
    fn value(&self, x: &[f64]) -> f64 {
        x[0].powi(3) - 1.0
    }
}

/// Why `text` is not a valid config (it must parse).
fn refusal(text: &str) -> hjr::Error {
    Config::from_toml(text, &[]).expect("config parses").jobs().expect_err("refused")
}

#[test]
fn a_moving_shape_without_a_lipschitz_constant_is_refused() {
    // How fast c₀(x − p(t)) changes in t is |p'| times c₀'s Lipschitz constant: without one,
    // the widening that covers a moving set between a step's instants has no bound.
    let grid = (-3.0, 3.0, 61);
    let still = "[constraint]\ntype = \"Cubic\"";
    Config::from_toml(&line("viability", 1.0, "", still, grid), &[]).unwrap().jobs().expect("a still Cubic is fine");
    let moving = "[constraint]\ntype = \"Moving\"\nshape = { type = \"Cubic\" }\nvelocity = [0.5]";
    let e = refusal(&line("viability", 1.0, "", moving, grid));
    assert_eq!((e.key.as_str(), e.exit_code()), ("constraint.shape", 2), "{e}");
    assert!(e.message.contains("Lipschitz"), "{e}");
    // Inside a union too: the union's constant is its members' largest, unknown here.
    let union = moving.replace("{ type = \"Cubic\" }", "{ type = \"Union\", shapes = [{ type = \"Cubic\" }] }");
    let e = refusal(&line("viability", 1.0, "", &union, grid));
    assert_eq!((e.key.as_str(), e.exit_code()), ("constraint.shape", 2), "{e}");
}

#[test]
fn a_moving_shape_whose_offsets_jump_faster_than_any_bound_is_refused() {
    // Offsets 1 apart over the smallest positive time: a speed beyond any float, so the
    // shape's time rate is infinite (the same schedule over 1 s is accepted).
    let grid = (-3.0, 3.0, 61);
    let schedule = |dt: &str| {
        let shape = "shape = { type = \"Box\", lo = [-0.5], hi = [0.5] }";
        format!("type = \"Moving\"\n{shape}\ntimes = [0.0, {dt}]\noffsets = [[0.0], [1.0]]")
    };
    let target = |dt: &str| format!("[target]\n{}", schedule(dt));
    Config::from_toml(&line("reach", 1.0, "", &target("1.0"), grid), &[]).unwrap().jobs().expect("1 m/s is fine");
    let e = refusal(&line("reach", 1.0, "", &target("5e-324"), grid));
    assert_eq!((e.key.as_str(), e.exit_code()), ("target", 2), "{e}");
    assert!(e.message.contains("cannot be bounded"), "{e}");
    // The same schedule on a reach-avoid obstacle, which the march widens by that rate.
    let obstacle = format!("[target]\ntype = \"Box\"\nlo = [2.0]\nhi = [2.5]\n[obstacle]\n{}", schedule("5e-324"));
    let e = refusal(&line("reach_avoid", 1.0, "", &obstacle, grid));
    assert_eq!((e.key.as_str(), e.exit_code()), ("obstacle", 2), "{e}");
    assert!(e.message.contains("cannot be bounded"), "{e}");
}
