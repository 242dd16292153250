//! Each upwind scheme's order of accuracy on a smooth periodic function: the max error of
//! both one-sided derivatives must fall by 2^order when the grid is halved. And each
//! Runge–Kutta scheme's order in time, through whole solves. And the fused kernel's vector
//! builds give the same values bit for bit, the portable build the same within rounding.

mod common;

use hjr::numerics::stencil::{Spatial, Window};

fn f(x: f64) -> f64 {
    (x).sin() + 0.3 * (2.0 * x + 0.4).cos()
}
fn df(x: f64) -> f64 {
    x.cos() - 0.6 * (2.0 * x + 0.4).sin()
}

/// Max error of D⁻ and D⁺ on `n` periodic nodes over [0, 2π).
fn max_error(scheme: Spatial, n: usize) -> f64 {
    let h = 2.0 * std::f64::consts::PI / n as f64;
    let xs: Vec<f64> = (0..n).map(|i| i as f64 * h).collect();
    let shifted: Vec<Vec<f64>> =
        (-3i64..=3).map(|o| (0..n as i64).map(|i| f(xs[(i + o).rem_euclid(n as i64) as usize])).collect()).collect();
    let w: Window<f64> = std::array::from_fn(|j| shifted[j].as_slice());
    let (mut left, mut right) = (vec![0.0; n], vec![0.0; n]);
    scheme.apply(&w, 1.0 / h, &mut left, &mut right);
    (0..n).map(|i| (left[i] - df(xs[i])).abs().max((right[i] - df(xs[i])).abs())).fold(0.0, f64::max)
}

fn observed_order(scheme: Spatial, n: usize) -> f64 {
    let p = (max_error(scheme, n) / max_error(scheme, 2 * n)).log2();
    eprintln!("{scheme:?} at n = {n}: observed order {p:.3}");
    p
}

#[test]
fn first_order_upwind_is_first_order() {
    let p = observed_order(Spatial::First, 100);
    assert!((0.9..1.2).contains(&p), "observed order {p}");
}

#[test]
fn eno2_is_second_order() {
    let p = observed_order(Spatial::Eno2, 100);
    assert!((1.8..2.4).contains(&p), "observed order {p}");
}

#[test]
fn eno3_is_third_order() {
    let p = observed_order(Spatial::Eno3, 100);
    assert!((2.7..3.5).contains(&p), "observed order {p}");
}

#[test]
fn weno3_is_at_least_second_and_near_third_order() {
    // WENO3 drops towards second order at critical points; away from them it is third.
    let p = observed_order(Spatial::Weno3, 200);
    assert!((1.9..3.5).contains(&p), "observed order {p}");
}

#[test]
fn weno5_is_fifth_order() {
    let p = observed_order(Spatial::Weno5, 40);
    assert!((4.5..5.8).contains(&p), "observed order {p}");
}

#[test]
fn every_scheme_is_exact_for_linear_functions() {
    for scheme in [Spatial::First, Spatial::Eno2, Spatial::Eno3, Spatial::Weno3, Spatial::Weno5] {
        let rows: Vec<Vec<f64>> = (-3..=3).map(|o| (0..5).map(|i| 2.0 * (i + o) as f64 - 1.0).collect()).collect();
        let w: Window<f64> = std::array::from_fn(|j| rows[j].as_slice());
        let (mut l, mut r) = (vec![0.0; 5], vec![0.0; 5]);
        scheme.apply(&w, 1.0, &mut l, &mut r);
        assert!(l.iter().chain(&r).all(|d| (d - 2.0).abs() < 1e-12), "{scheme:?}: {l:?} {r:?}");
    }
}

#[test]
fn f32_stencils_track_f64() {
    let n = 64;
    let rows: Vec<Vec<f64>> = (-3i64..=3).map(|o| (0..n as i64).map(|i| f((i + o) as f64 * 0.1)).collect()).collect();
    let rows32: Vec<Vec<f32>> = rows.iter().map(|r| r.iter().map(|&v| v as f32).collect()).collect();
    let w: Window<f64> = std::array::from_fn(|j| rows[j].as_slice());
    let w32: Window<f32> = std::array::from_fn(|j| rows32[j].as_slice());
    let (mut l, mut r) = (vec![0.0; n], vec![0.0; n]);
    let (mut l32, mut r32) = (vec![0.0f32; n], vec![0.0f32; n]);
    Spatial::Weno5.apply(&w, 10.0, &mut l, &mut r);
    Spatial::Weno5.apply(&w32, 10.0, &mut l32, &mut r32);
    for i in 0..n {
        assert!((l[i] - l32[i] as f64).abs() < 1e-4 && (r[i] - r32[i] as f64).abs() < 1e-4);
    }
}

/// Max error at the nodes of the reach set of the rotation `x' = −y, y' = x` from the
/// half-plane `x ≤ 0` after one second, solved with `time` at CFL number `cfl`. The exact
/// value `x cos 1 − y sin 1` is linear, which every stencil (and plain extrapolation at the
/// faces) differentiates exactly, and the dissipation vanishes on it: what remains is the time
/// integration's error alone.
fn rotation_error(time: &str, cfl: f64) -> f64 {
    let text = format!(
        r#"
name = "rk_order"
[dynamics]
type = "Linear"
a = [[0.0, -1.0], [1.0, 0.0]]
b = [[0.0], [0.0]]
control = {{ type = "Box", lo = [-1.0], hi = [1.0] }}
names = ["x", "y"]
[target]
type = "HalfSpace"
normal = [1.0, 0.0]
offset = 0.0
[grid]
lo = [-1.0, -1.0]
hi = [1.0, 1.0]
shape = [21, 21]
[scheme]
spatial = "weno5"
time = "{time}"
cfl = {cfl}
boundary = "extrapolate"
[solve]
mode = "reach_set"
horizon = 1.0
tolerance = 0
"#
    );
    let (problem, outcome) = common::solve(&text, &[]);
    let v = outcome.values.to_f64();
    let mut x = [0.0; 2];
    (0..v.len())
        .map(|n| {
            problem.grid.node(n, &mut x);
            (v[n] - (x[0] * 1f64.cos() - x[1] * 1f64.sin())).abs()
        })
        .fold(0.0, f64::max)
}

#[test]
fn runge_kutta_schemes_have_their_order_in_time() {
    // ssprk43's step is two Euler substeps: at half the CFL number it takes the others' steps
    // (at CFL 0.4 against 0.2 its steps are not yet asymptotic: 2.73).
    for (time, order, cfl) in [("rk1", 1.0, 0.4), ("rk2", 2.0, 0.4), ("rk3", 3.0, 0.4), ("ssprk43", 3.0, 0.2)] {
        // Measured: rk1 1.005, rk2 2.002, rk3 3.002, ssprk43 3.002 (at CFL 0.8 against 0.4 the
        // rk1 and rk2 steps are not yet asymptotic: 0.86 and 1.77).
        let (coarse, fine) = (rotation_error(time, cfl), rotation_error(time, cfl / 2.0));
        let p = (coarse / fine).log2();
        eprintln!("{time}: errors {coarse:.3e} (cfl {cfl}), {fine:.3e} (cfl {}), observed order {p:.3}", cfl / 2.0);
        assert!(fine > 1e-13, "{time}: error {fine:e} at rounding level, no order to observe");
        assert!((order - 0.1..order + 0.2).contains(&p), "{time}: observed order {p}, expected {order}");
    }
}

/// The kernel's builds (AVX-512, AVX2, portable: whichever this CPU runs). The vector builds
/// compute the same fused operations in the same order, so their values must be equal bit
/// for bit; the portable build leaves WENO5's multiply-adds unfused, so its values may differ
/// by rounding, and must stay within a tolerance of theirs with every label and the
/// convergence verdict the same. Cases: per-node disturbance boxes (the corner wind's GP
/// bound) with local and global dissipation, f64 and f32, and a converging solve through the
/// monotone finish (its frozen correction is the kernel's source term).
#[test]
fn the_kernel_builds_agree_bit_for_bit_or_within_rounding() {
    use hjr::numerics::{set_kernel, KernelBuild};
    let text = common::example("quad10d_small.toml");
    // The x subsystem of the quadrotor, under its config's corner wind: a GP bound, per node.
    let declared = hjr::app::config::parse_table(&text).unwrap();
    let wind = hjr::app::table::updates(&declared, vec![], vec![]).unwrap().local;
    let short = ["solve.horizon=0.3", "solve.tolerance=0", "solve.time_steps=\"uniform\""];
    let cases: Vec<Vec<String>> = vec![
        wind.iter().cloned().chain(short.map(String::from)).collect(),
        wind.iter()
            .cloned()
            .chain(short.map(String::from))
            .chain(["scheme.dissipation=\"global\"".into(), "precision=\"f32\"".into()])
            .collect(),
        vec!["solve.horizon=1.5".into()],
    ];
    let builds: Vec<KernelBuild> = KernelBuild::ALL.into_iter().filter(|b| b.supported()).collect();
    // `set_kernel` is process-wide: the other tests of this binary run beside this one on
    // whichever build is set, which changes nothing for as long as the builds agree.
    for (c, overrides) in cases.iter().enumerate() {
        let jobs = hjr::app::config::Config::from_toml(&text, overrides).unwrap().jobs().unwrap();
        let x = jobs.into_iter().find(|j| j.subsystem.as_ref().unwrap().name == "x").unwrap();
        let mut first: Option<(KernelBuild, Vec<f64>, bool)> = None;
        for &choice in &builds {
            {
                set_kernel(Some(choice)).unwrap();
                let outcome = x.system.solve(&x.fine, None, &mut hjr::Silent).unwrap();
                let v = outcome.values.to_f64();
                match &first {
                    None => first = Some((choice, v, outcome.converged)),
                    Some((base, w, converged)) => {
                        assert_eq!(outcome.converged, *converged, "case {c}: {choice:?}");
                        let labels = v.iter().zip(w).filter(|(a, b)| (**a <= 0.0) != (**b <= 0.0)).count();
                        assert_eq!(labels, 0, "case {c}: {choice:?} labels {labels} nodes unlike {base:?}");
                        if choice == KernelBuild::Portable {
                            let most = v.iter().zip(w).fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                            eprintln!("case {c}: portable against {base:?}: max |dV| {most:.3e}");
                            // Measured on the AVX2 host (2026-12-24): 3.5e-15, 8.9e-7 (f32) and
                            // 2.9e-14 (through the finish).
                            let tolerance = if c == 1 { 1e-5 } else { 1e-10 };
                            assert!(most <= tolerance, "case {c}: portable differs by {most:e}");
                        } else {
                            let differ = v.iter().zip(w).filter(|(a, b)| a.to_bits() != b.to_bits()).count();
                            assert_eq!(differ, 0, "case {c}: {choice:?} differs from {base:?} at {differ} nodes");
                        }
                    }
                }
            }
        }
        // The converging case reaches the finish, where the kernel reads its source term.
        if c == 2 {
            assert!(first.as_ref().is_some_and(|f| f.2), "case 2 must converge (through the finish)");
        }
    }
    set_kernel(None).unwrap();
}
