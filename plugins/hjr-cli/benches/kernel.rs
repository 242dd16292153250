//! `cargo bench -p hjr-cli --bench kernel`: the fused kernel under divan, per scheme and
//! precision, on the subsystem `hjr bench` times (`src/bench_subsystem.toml`), 24⁴ nodes,
//! local Lax–Friedrichs, RK3. An item is a node-stage (ns per node-stage = 1000 / Mitem/s).
//! One sample is a whole solve of ten steps, so the figure includes the solve's set-up;
//! `hjr bench` reports the stages alone and measures its cases in turn, the figure to
//! compare on a shared machine.

use divan::counter::ItemsCount;
use divan::Bencher;
use hjr::app::config::Config;
use hjr::{Problem, Silent, System};
use hjr_plugins as _;

const SUBSYSTEM: &str = include_str!("../src/bench_subsystem.toml");
const SHAPE: [usize; 4] = [24, 24, 24, 24];
const STEPS: usize = 10;

fn main() {
    divan::main();
}

/// The system and problem of `case` ("spatial/precision") for `STEPS` steps, and how many
/// node-stages one solve computes.
fn setup(case: &str) -> (System, Problem, usize) {
    let (spatial, precision) = case.split_once('/').expect("cases are spatial/precision");
    let config = |horizon: f64| {
        let set = [
            format!("grid.shape={SHAPE:?}"),
            format!("scheme.spatial={spatial}"),
            format!("precision={precision}"),
            "scheme.dissipation=local".to_string(),
            format!("solve.horizon={horizon:e}"),
            format!("solve.check_every={horizon:e}"),
        ];
        Config::from_toml(SUBSYSTEM, &set).and_then(|c| c.resolve()).expect("the bench config resolves")
    };
    let (system, problem) = config(1e-9);
    let dt = system.solve(&problem, None, &mut Silent).expect("the probe solve runs").time_step;
    let (system, problem) = config(dt * STEPS as f64);
    let o = system.solve(&problem, None, &mut Silent).expect("the bench solve runs");
    let node_stages = o.steps * o.stages_per_step * SHAPE.iter().product::<usize>();
    (system, problem, node_stages)
}

#[divan::bench(args = ["weno5/f64", "weno5/f32", "first/f64", "first/f32"], sample_count = 10)]
fn node_stage(bencher: Bencher, case: &str) {
    let (system, problem, node_stages) = setup(case);
    bencher
        .counter(ItemsCount::new(node_stages))
        .bench_local(|| system.solve(&problem, None, &mut Silent).expect("the bench solve runs"));
}
