//! Warm starts and coarse-to-fine levels against cold solves.

mod common;
use common::example;
use hjr::app::config::Config;
use hjr::app::resolve::Job;
use hjr::app::run::{solve_job, Solved};
use hjr::solve::problem::Mode;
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
        // The full march: the warm start takes no more steps (measured before issue 26: 420 and
        // 390 with active sets, fewer warm without; since then both wait the same 960 steps
        // for the monotone finish's tail to slow below the speed bound, 5e-7 per check).
        assert!(
            warm.outcome.steps <= cold.outcome.steps,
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
    // The levels share one clock: the 26² level settles at 9.6 s, and the 51² level's finish
    // needs more than the 10.4 s the default horizon of 20 s leaves it.
    let cold = solve(&["solve.horizon=40"], None, OnTighter::Cold);
    let staged = solve(&["solve.refine=[[26,26],[51,51]]", "solve.horizon=40"], None, OnTighter::Cold);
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

/// `x' = u + d` on a line, `|u| ≤ 1`, `|d| ≤ 0.5`, for 0.5 s in `mode`, with the box ±`half` as
/// its constraint, target or initial set (reach-avoid: and the obstacle [2, 2.5]).
fn line_job(mode: Mode, half: f64) -> Job {
    line_job_with(mode, half, &[])
}

/// [`line_job`] with config overrides.
fn line_job_with(mode: Mode, half: f64, overrides: &[&str]) -> Job {
    let obstacle = if mode == Mode::ReachAvoid { "[obstacle]\ntype = \"Box\"\nlo = [2.0]\nhi = [2.5]" } else { "" };
    let text = format!(
        r#"
name = "line"
[dynamics]
type = "Linear"
a = [[0.0]]
b = [[1.0]]
e = [[1.0]]
control = {{ type = "Box", lo = [-1.0], hi = [1.0] }}
[disturbance]
type = "Box"
lo = [-0.5]
hi = [0.5]
[{set}]
type = "Box"
lo = [-{half}]
hi = [{half}]
{obstacle}
[grid]
lo = [-4.0]
hi = [4.0]
shape = [161]
[solve]
mode = "{mode}"
horizon = 0.5
tolerance = 0
"#,
        set = mode.set_key(),
        mode = mode.name()
    );
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    Config::from_toml(&text, &overrides).unwrap().jobs().unwrap().remove(0)
}

/// The half-widths of the old and the new problem's set: ±1 then ±0.5, except in viability,
/// where the old constraint is the smaller (±0.5 then ±1). Either way the old values, marched
/// on, would keep a set the new problem does not have.
fn halves(mode: Mode) -> (f64, f64) {
    if mode == Mode::Viability {
        (0.5, 1.0)
    } else {
        (1.0, 0.5)
    }
}

fn labels_differ(a: &[f64], b: &[f64]) -> usize {
    a.iter().zip(b).filter(|(x, y)| (**x <= 0.0) != (**y <= 0.0)).count()
}

#[test]
fn a_start_from_another_problem_is_dropped_in_every_mode_by_default() {
    for mode in Mode::ALL {
        let (old_half, new_half) = halves(mode);
        let old = solve_job(&line_job(mode, old_half), None, OnTighter::Cold, &mut Silent).unwrap();
        let warm = warm_from(&old);
        let job = line_job(mode, new_half);
        let cold = solve_job(&job, None, OnTighter::Cold, &mut Silent).unwrap();
        let started = solve_job(&job, Some(&warm), OnTighter::Cold, &mut Silent).unwrap();
        let r = started.warm_start.as_ref().unwrap();
        assert!(!r.same_problem && !r.used && !r.conservative, "{}: {r:?}", mode.name());
        assert!(r.note.as_deref().is_some_and(|n| n.contains("another problem")), "{}: {r:?}", mode.name());
        assert_eq!(started.outcome.values, cold.outcome.values, "{}: not the cold solve", mode.name());
        // Dropping it matters: marched on from the old values, the set differs from the cold one.
        let used = job.system.solve(&job.fine, Some(&old.outcome.values), &mut Silent).unwrap();
        let differ = labels_differ(&used.values.to_f64(), &cold.outcome.values.to_f64());
        eprintln!("{}: the old start, used, moves {differ} of 161 labels", mode.name());
        assert!(differ >= 10, "{}: the old start would move only {differ} labels", mode.name());
    }
}

#[test]
fn a_start_from_another_problem_cannot_be_kept_or_relaxed_outside_viability() {
    for mode in Mode::ALL.into_iter().filter(|&m| m != Mode::Viability) {
        let (old_half, new_half) = halves(mode);
        let old = solve_job(&line_job(mode, old_half), None, OnTighter::Cold, &mut Silent).unwrap();
        let job = line_job(mode, new_half);
        for policy in [OnTighter::Keep, OnTighter::Relax] {
            let e = solve_job(&job, Some(&warm_from(&old)), policy, &mut Silent).err().expect("refused");
            assert_eq!((e.key.as_str(), e.exit_code()), ("solve.on_tighter", 2), "{} {policy:?}: {e}", mode.name());
            assert!(e.message.contains("another problem"), "{} {policy:?}: {e}", mode.name());
        }
    }
}

#[test]
fn a_viability_start_from_another_problem_is_kept_conservatively_or_relaxed_to_c() {
    // New constraint ±1, control ahead of the disturbance: the kernel is ±1, which the cold
    // march keeps. Kept from the kernel of ±0.5, the set grows toward it at 0.5 and is at
    // ±0.75 when the 0.5 s horizon ends: smaller, never larger. Kept from the kernel of ±2,
    // whose values lie below the new c, the march's `max(c, V)` holds it inside ±1.
    let job = line_job(Mode::Viability, 1.0);
    let cold = solve_job(&job, None, OnTighter::Cold, &mut Silent).unwrap();
    let c = cold.outcome.values.to_f64();
    for (half, least_given_up) in [(0.5, 10), (2.0, 0)] {
        let old = solve_job(&line_job(Mode::Viability, half), None, OnTighter::Cold, &mut Silent).unwrap();
        let kept = solve_job(&job, Some(&warm_from(&old)), OnTighter::Keep, &mut Silent).unwrap();
        let r = kept.warm_start.as_ref().unwrap();
        assert!(r.used && r.conservative && !r.same_problem, "{r:?}");
        let k = kept.outcome.values.to_f64();
        let claimed = c.iter().zip(&k).filter(|(c, k)| **k <= 0.0 && **c > 0.0).count();
        let given_up = c.iter().zip(&k).filter(|(c, k)| **c <= 0.0 && **k > 0.0).count();
        // Measured: from ±0.5, 0 claimed and 12 given up (0.05 per cell); from ±2, 0 and 0.
        eprintln!("kept from ±{half}: {claimed} nodes safe only kept, {given_up} safe only cold");
        assert_eq!(claimed, 0, "from ±{half}: keep labelled states safe that the cold solve does not");
        assert!(given_up >= least_given_up, "from ±{half}: {given_up} nodes given up");
        // relax: another problem differs everywhere, so it resets to c at every node: the
        // cold solve.
        let relaxed = solve_job(&job, Some(&warm_from(&old)), OnTighter::Relax, &mut Silent).unwrap();
        let r = relaxed.warm_start.as_ref().unwrap();
        assert!(r.used && !r.conservative, "{r:?}");
        assert_eq!(relaxed.outcome.values, cold.outcome.values, "from ±{half}: relax is not the cold solve");
    }
}

/// The double integrator in a window moving at 0.1 m/s on 41² for 1 s, with `extra` overrides.
fn moving_window(extra: &[&str]) -> Vec<String> {
    let moving = "constraint={ type = \"Moving\", shape = { type = \"Box\", lo = [-1.0, -inf], hi = [1.0, inf] }, \
                  velocity = [0.1, 0.0] }";
    [moving, "grid.shape=[41,41]", "solve.horizon=1.0"].iter().chain(extra).map(|s| s.to_string()).collect()
}

#[test]
fn a_time_varying_problem_refuses_coarse_levels() {
    // A coarse level hands on a converged value, and a time-varying problem never converges.
    let di = example("double_integrator.toml");
    let refine = ["solve.refine=[[21,21]]"];
    let still = ["grid.shape=[41,41]", "solve.horizon=1.0", refine[0]].map(String::from);
    Config::from_toml(&di, &still).unwrap().jobs().expect("the still window refines");
    let e = Config::from_toml(&di, &moving_window(&refine)).unwrap().jobs().unwrap_err();
    assert_eq!((e.key.as_str(), e.exit_code()), ("solve.refine", 2), "{e}");
    assert!(e.message.contains("time-varying"), "{e}");
}

#[test]
fn a_time_varying_problem_refuses_a_warm_start_even_from_its_own_solve() {
    // A time-varying march starts from its set at the horizon, t = T, and a value solved for
    // t = 0 is no point on it: it takes no warm start, not even its own solve's, in viability
    // and in a tube alike (a still tube's own solve continues its march).
    let di = example("double_integrator.toml");
    let window = Config::from_toml(&di, &moving_window(&[])).unwrap().jobs().unwrap().remove(0);
    let moving = "target={ type = \"Moving\", shape = { type = \"Box\", lo = [-0.5], hi = [0.5] }, velocity = [0.5] }";
    for job in [window, line_job_with(Mode::Reach, 0.5, &[moving])] {
        let mode = job.fine.mode.name();
        let first = solve_job(&job, None, OnTighter::Cold, &mut Silent).unwrap();
        assert!(first.problem.time_varying.is_some() && !first.outcome.converged, "{mode}");
        let e = solve_job(&job, Some(&warm_from(&first)), OnTighter::Cold, &mut Silent).err().expect("refused");
        assert_eq!((e.key.as_str(), e.exit_code()), ("--warm-start", 2), "{mode}: {e}");
        assert!(e.message.contains("time-varying"), "{mode}: {e}");
    }
    // A start from another problem is refused too, not silently dropped under `cold`.
    let still = line_job(Mode::Reach, 0.5);
    let other = solve_job(&still, None, OnTighter::Cold, &mut Silent).unwrap();
    let moving_tube = line_job_with(Mode::Reach, 0.5, &[moving]);
    let e = solve_job(&moving_tube, Some(&warm_from(&other)), OnTighter::Cold, &mut Silent).err().expect("refused");
    assert_eq!(e.key, "--warm-start", "{e}");
    // The same start of the still tube continues its march.
    let still = line_job(Mode::Reach, 0.5);
    let first = solve_job(&still, None, OnTighter::Cold, &mut Silent).unwrap();
    let again = solve_job(&still, Some(&warm_from(&first)), OnTighter::Cold, &mut Silent).unwrap();
    assert!(again.warm_start.unwrap().continued_from.is_some());
}
