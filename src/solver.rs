//! The backward-time march: CFL time step, Runge–Kutta stages, the viability floor, and
//! the convergence test every `check_every` seconds of horizon.

use crate::convergence::{compare, Comparison};
use crate::disturbance::{DisturbanceBounds, NodeBoxes};
use crate::dynamics::{AffineTerms, Dynamics};
use crate::error::{Error, Result};
use crate::grid::{Grid, MAX_DIM};
use crate::hamiltonian::{partial_bounds, Sparsity};
use crate::kernel::{Dissipation, Operator, ScratchPool, Stage};
use crate::problem::{Mode, Observer, Outcome, Problem, Progress, TimeSteps, Values};
use crate::scalar::Real;
use crate::scheme::DissipationKind;
use crate::sets::SetShape;
use rayon::prelude::*;
use std::time::Instant;

/// What one pass over the grid learns about the model there.
struct Probe {
    /// Per-axis maxima of `α_k(x)`.
    alpha: Vec<f64>,
    /// `max_x Σ_k α_k(x)/Δx_k`.
    max_rate: f64,
    /// Structural non-zeros of `G` and `H`.
    sparsity: Sparsity,
    /// `Σ_k α_k(x)/Δx_k` at every node, when asked for (local time steps).
    rates: Option<Vec<f64>>,
}

/// One pass over the grid: the bounds of [`Probe`], in parallel over chunks of nodes.
fn probe_model<D: Dynamics>(
    grid: &Grid,
    model: &D,
    control: &SetShape,
    disturbance: &SetShape,
    node_boxes: Option<&NodeBoxes>,
    per_node: bool,
) -> Probe {
    let d = grid.ndim();
    let dims = model.dims();
    type Acc = ([f64; MAX_DIM], f64, Sparsity);
    let merge = |(a, r, s): Acc, (b, q, t): Acc| (std::array::from_fn(|k| a[k].max(b[k])), r.max(q), s.union(&t));
    // Chunks with their own scratch: a per-node fold would move the terms by value.
    let chunk = 4096;
    let mut rates = vec![0.0; if per_node { grid.len() } else { 0 }];
    let probe_chunk = |c: usize, out: &mut [f64]| {
        let (mut terms, mut x) = (AffineTerms::new(dims), vec![0.0; d]);
        let (mut amax, mut rate, mut sparsity) = ([0.0f64; MAX_DIM], 0.0f64, Sparsity::empty(dims));
        let mut here_box = disturbance.clone();
        for (i, n) in (c * chunk..((c + 1) * chunk).min(grid.len())).enumerate() {
            grid.node(n, &mut x);
            terms.clear();
            model.affine(&x, &mut terms);
            sparsity.record(&terms);
            let mut a = [0.0; MAX_DIM];
            match node_boxes {
                Some(boxes) => {
                    boxes.write_at(n, &mut here_box);
                    partial_bounds(&terms, control, &here_box, &mut a[..d])
                }
                None => partial_bounds(&terms, control, disturbance, &mut a[..d]),
            }
            let here = (0..d).map(|k| a[k] / grid.spacing()[k]).sum::<f64>();
            if let Some(o) = out.get_mut(i) {
                *o = here;
            }
            rate = rate.max(here);
            for k in 0..d {
                amax[k] = amax[k].max(a[k]);
            }
        }
        (amax, rate, sparsity)
    };
    let identity = || ([0.0; MAX_DIM], 0.0, Sparsity::empty(dims));
    let (amax, max_rate, sparsity) = if per_node {
        rates.par_chunks_mut(chunk).enumerate().map(|(c, out)| probe_chunk(c, out)).reduce(identity, merge)
    } else {
        (0..grid.len().div_ceil(chunk)).into_par_iter().map(|c| probe_chunk(c, &mut [])).reduce(identity, merge)
    };
    Probe { alpha: amax[..d].to_vec(), max_rate, sparsity, rates: per_node.then_some(rates) }
}

/// The largest ratio of a node's local step to the uniform one: a node whose bounds vanish
/// (no motion) would otherwise get an infinite step.
const MAX_LOCAL_STEP_RATIO: f64 = 64.0;

/// Per-node step multipliers `max_rate / rate(x) ≥ 1` for local time steps.
fn local_step_ratios<T: Real>(rates: &[f64], max_rate: f64) -> Vec<T> {
    rates.par_iter().map(|&r| T::from_f64((max_rate / r.max(max_rate / MAX_LOCAL_STEP_RATIO)).max(1.0))).collect()
}

fn to_storage<T: Real>(values: &Values) -> Vec<T> {
    match values {
        Values::F64(v) => v.iter().map(|&x| T::from_f64(x)).collect(),
        Values::F32(v) => v.iter().map(|&x| T::from_f64(x as f64)).collect(),
    }
}

/// Solves `problem` for the model `D` in precision `T`, starting from `start` (a warm
/// start on the same grid) or from `c`.
pub(crate) fn solve<D: Dynamics, T: Real>(
    model: &D,
    control: &SetShape,
    problem: &Problem,
    start: Option<&Values>,
    observer: &mut dyn Observer,
) -> Result<Outcome> {
    let clock = Instant::now();
    let grid = &problem.grid;
    let dims = model.dims();
    if grid.ndim() != dims.state {
        return Err(Error::input(
            "grid",
            format!("expected {} axes (the model's states), got {}", dims.state, grid.ndim()),
        ));
    }
    let mut probe = AffineTerms::new(dims);
    let mut x0 = vec![0.0; dims.state];
    grid.node(0, &mut x0);
    if !model.affine(&x0, &mut probe) {
        return Err(Error::input("dynamics", "the grid solver needs the control-affine form (`Dynamics::affine`)"));
    }
    let bounds = &problem.disturbance;
    if bounds.dim() != dims.disturbance {
        return Err(Error::input(
            "disturbance",
            format!("expected {} components (the model's disturbances), got {}", dims.disturbance, bounds.dim()),
        ));
    }
    let node_boxes = match bounds {
        DisturbanceBounds::PerNode(b) if b.nodes != grid.len() => {
            return Err(Error::input(
                "disturbance",
                format!("expected bounds at {} nodes, got {}", grid.len(), b.nodes),
            ))
        }
        DisturbanceBounds::PerNode(b) => Some(b),
        DisturbanceBounds::Uniform(_) => None,
    };
    let hull = bounds.hull();
    let disturbance = &hull;
    let scheme = problem.scheme;
    let local_steps = problem.stop.time_steps == TimeSteps::Local;
    let Probe { alpha, max_rate, sparsity, rates } =
        probe_model(grid, model, control, disturbance, node_boxes, local_steps);
    let time_step = match scheme.dissipation {
        DissipationKind::Global => {
            let rate: f64 = alpha.iter().zip(grid.spacing()).map(|(a, h)| a / h).sum();
            scheme.cfl / rate
        }
        DissipationKind::Local => scheme.cfl / max_rate,
    };
    // Local steps: node i advances by dt·ratio_i, its own CFL step (the config check makes
    // sure the dissipation is local, so each node's bound covers its own coefficients).
    let ratios: Option<Vec<T>> = rates.map(|r| local_step_ratios(&r, max_rate));
    let ratios = ratios.as_deref();
    let op = Operator {
        grid,
        model,
        control,
        disturbance,
        node_boxes,
        players: problem.mode.players(),
        spatial: scheme.spatial,
        boundary: scheme.boundary,
        dissipation: match scheme.dissipation {
            DissipationKind::Global => Dissipation::Global(alpha),
            DissipationKind::Local => Dissipation::Local,
        },
        clip_nonpositive: problem.mode.clips(),
        sparsity,
        last_axis: grid.axis_coordinates(grid.ndim() - 1),
    };
    let floor: Vec<T> = problem.set_values.iter().map(|&c| T::from_f64(c)).collect();
    let mut v: Vec<T> = match start {
        Some(w) if w.len() != grid.len() => {
            return Err(Error::input("warm_start", format!("expected {} values, got {}", grid.len(), w.len())))
        }
        // The max(c, ·) floor keeps a warm start inside K from the first step.
        Some(w) if problem.mode == Mode::Viability => {
            to_storage::<T>(w).into_iter().zip(&floor).map(|(a, &c)| a.max(c)).collect()
        }
        Some(w) => to_storage(w),
        None => floor.clone(),
    };
    let viability_floor = (problem.mode == Mode::Viability).then_some(floor.as_slice());
    // min(M, ·) commutes with the max/inf/sup of the dynamic programming principle, so capping
    // V at any M > 0 leaves {V ≤ 0} (and every {V ≤ −γ}) unchanged — and stops the values of
    // unstable systems, which grow like the escaping trajectories' c, from overflowing and
    // leaking into the safe set through the stencils.
    let cap = T::from_f64(problem.value_cap.unwrap_or(f64::INFINITY));
    let pool = ScratchPool::new();
    let mut s1 = vec![T::zero(); v.len()];
    let mut s2 = vec![T::zero(); v.len()];
    let mut snapshot = v.clone();
    let stop = problem.stop;
    let keeps = scheme.time.keeps();
    let (mut tau, mut steps, mut checks) = (0.0f64, 0usize, 1usize);
    let mut last = Comparison { max_delta_band: f64::NAN, membership_changes: 0, entered: 0 };
    let mut converged = false;
    let mut stage_seconds = 0.0;
    while tau < stop.horizon * (1.0 - 1e-12) {
        let next_check = (checks as f64 * stop.check_every).min(stop.horizon);
        let dt = time_step.min(next_check - tau);
        let dt_t = T::from_f64(dt);
        let stage_clock = Instant::now();
        for (s, &keep) in keeps.iter().enumerate() {
            let last_stage = s + 1 == keeps.len();
            let floor = if last_stage { viability_floor } else { None };
            let keep = T::from_f64(keep);
            // Stage sources and targets alternate between the two scratch buffers.
            match s {
                0 => op.stage(&Stage { src: &v, base: &v, keep, dt: dt_t, ratios, floor, cap }, &mut s1, &pool),
                1 => op.stage(&Stage { src: &s1, base: &v, keep, dt: dt_t, ratios, floor, cap }, &mut s2, &pool),
                _ => op.stage(&Stage { src: &s2, base: &v, keep, dt: dt_t, ratios, floor, cap }, &mut s1, &pool),
            }
        }
        stage_seconds += stage_clock.elapsed().as_secs_f64();
        if keeps.len() == 2 {
            std::mem::swap(&mut v, &mut s2);
        } else {
            std::mem::swap(&mut v, &mut s1);
        }
        steps += 1;
        tau = if dt == next_check - tau { next_check } else { tau + dt };
        if tau >= next_check {
            checks += 1;
            last = compare(grid, &snapshot, &v, stop.band)?;
            snapshot.copy_from_slice(&v);
            observer.progress(&Progress {
                horizon_reached: tau,
                horizon: stop.horizon,
                steps,
                max_delta_band: last.max_delta_band,
                membership_changes: last.membership_changes,
                entered: last.entered,
            });
            let allowed_flips = (stop.flip_share * grid.len() as f64).floor() as usize;
            if problem.mode.converges()
                && stop.tolerance > 0.0
                && last.max_delta_band < stop.tolerance
                && last.membership_changes <= allowed_flips
            {
                converged = true;
                break;
            }
        }
    }
    let safe = v.par_iter().filter(|x| **x <= T::zero()).count();
    Ok(Outcome {
        safe_fraction: safe as f64 / v.len() as f64,
        values: T::into_values(v),
        converged,
        horizon: tau,
        steps,
        stages_per_step: keeps.len(),
        seconds: clock.elapsed().as_secs_f64(),
        stage_seconds,
        max_delta_band: last.max_delta_band,
        membership_changes: last.membership_changes,
        time_step,
    })
}
