//! The backward-time march: CFL time step, Runge–Kutta stages, the viability floor, and
//! the convergence test every `check_every` seconds of horizon.

use crate::error::{Error, Result};
use crate::model::dynamics::{AffineTerms, Dynamics, LastAxisTable, RowTerms};
use crate::model::sets::SetShape;
use crate::numerics::field::{DisturbanceBounds, NodeBoxes};
use crate::numerics::grid::{Grid, MAX_DIM};
use crate::numerics::hamiltonian::partial_bounds;
use crate::numerics::hamiltonian_row::Sparsity;
use crate::numerics::kernel::{Active, Dissipation, Operator, ScratchPool, Stage};
use crate::numerics::sampling::{sample, Role};
use crate::numerics::scalar::Real;
use crate::numerics::scalar::Values;
use crate::numerics::scheme::DissipationKind;
use crate::numerics::stencil::Spatial;
use crate::numerics::sweep::Wavefronts;
use crate::numerics::tiles::Tiles;
use crate::numerics::time_integration::Integrator;
use crate::solve::active::ActiveTiles;
use crate::solve::convergence::{compare, Anchors, Comparison};
use crate::solve::problem::{
    FaceContact, Finish, FinishReport, Mode, Observer, Outcome, Problem, Progress, Start, StopRule, TimeSteps,
};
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
    time: f64,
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
            model.affine_at(time, &x, &mut terms);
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
/// start on the same grid, at its elapsed horizon) or from `c`.
pub(crate) fn solve<D: Dynamics, T: Real>(
    model: &D,
    control: &SetShape,
    problem: &Problem,
    start: Option<Start>,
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
    let moving_model = model.time_varying();
    if moving_model && !problem.time_varying.as_ref().is_some_and(|t| t.dynamics) {
        return Err(Error::input(
            "dynamics",
            "the model reads the time, so its problem must say so (`Problem::time_varying` with `dynamics: true`)",
        ));
    }
    if problem.time_varying.is_some() && problem.stop.time_steps == TimeSteps::Local {
        return Err(Error::input(
            "solve.time_steps",
            "\"local\" steps march pseudo-time to a fixed point, and a time-varying problem has none",
        ));
    }
    if problem.scheme.time == Integrator::GaussSeidel && problem.stop.time_steps != TimeSteps::Local {
        return Err(Error::input(
            "scheme.time",
            "\"gauss_seidel\" sweeps reach a march's fixed point, but their steps are no time steps: it needs \
             solve.time_steps = \"local\"",
        ));
    }
    if problem.time_varying.is_some() && start.is_some() {
        return Err(Error::input(
            "--warm-start",
            "a time-varying problem starts from its set at the horizon: it has no warm start",
        ));
    }
    check_rows(grid, model, problem.time_at(0.0))?;
    if moving_model {
        check_rows(grid, model, problem.time_at(problem.stop.horizon))?;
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
    let prober = Prober { grid, model, control, disturbance, node_boxes, problem };
    let (Probe { alpha, max_rate, sparsity, rates }, time_step) = prober.over_step(0.0, local_steps);
    // Local steps: node i advances by dt·ratio_i, its own CFL step (the config check makes
    // sure the dissipation is local, so each node's bound covers its own coefficients).
    let ratios: Option<Vec<T>> = rates.map(|r| local_step_ratios(&r, max_rate));
    let ratios = ratios.as_deref();
    // `min(0, H)` lets the winning player hold the value while the clock runs: for a
    // time-invariant problem that is the tube, but when the model or the target changes with
    // time the held state would wait for better dynamics (a reach tube too large). Then a
    // backward tube takes `min(V, l(t))` after each step, and a forward tube is the running
    // minimum of its forward sets.
    let running_min = problem.mode == Mode::ForwardTube && moving_model;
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
        clip_nonpositive: problem.mode.clips() && problem.time_varying.is_none(),
        sparsity,
        last_axis: grid.axis_coordinates(grid.ndim() - 1),
        last_table: model.last_axis_table(&grid.axis_coordinates(grid.ndim() - 1)),
        reverse: problem.mode.forward(),
        source: None,
    };
    let limits = Limits::<T>::at(problem, 0.0, 0.0, !op.clip_nonpositive && !running_min)?;
    let elapsed = start.map_or(0.0, |s| s.elapsed);
    if !(elapsed.is_finite() && elapsed >= 0.0) {
        return Err(Error::input("warm_start", format!("expected an elapsed horizon >= 0, got {elapsed}")));
    }
    // `c` at the march's start (a moving set where it is at t(0)), in storage precision.
    let c0 = || -> Vec<T> { limits.set(problem).iter().map(|&c| T::from_f64(c)).collect() };
    let initial = || -> Result<Vec<T>> {
        Ok(match start.map(|s| s.values) {
            Some(w) if w.len() != grid.len() => {
                return Err(Error::input("warm_start", format!("expected {} values, got {}", grid.len(), w.len())))
            }
            // Viability values never fall below c, tube values never rise above it (the target
            // is in its own tube): a start that breaks the rule is moved onto it before the
            // first step.
            Some(w) => {
                let mut w = to_storage::<T>(w);
                match problem.mode {
                    Mode::Avoid | Mode::Reach | Mode::ForwardTube => {
                        w.iter_mut().zip(&c0()).for_each(|(a, &c)| *a = a.min(c))
                    }
                    _ => limits.clamp(&mut w),
                }
                w
            }
            None => {
                let mut v = c0();
                limits.clamp(&mut v);
                v
            }
        })
    };
    problem.check_save_times(elapsed)?;
    let mut v = initial()?;
    let tiles = Tiles::new(grid);
    let threshold = crate::solve::active::threshold(problem, time_step);
    // A global dissipation coefficient moves with any bound: a local change seeds the active
    // set only with local dissipation.
    let changed = match op.dissipation {
        Dissipation::Local => start.and_then(|s| s.changed),
        Dissipation::Global(_) => None,
    };
    let mut march = March {
        op,
        prober: moving_model.then_some(prober),
        problem,
        ratios,
        limits,
        time_step,
        pool: ScratchPool::new(),
        s1: vec![T::zero(); v.len()],
        s2: vec![T::zero(); v.len()],
        snapshot: v.clone(),
        tube: running_min.then(|| v.clone()),
        active: threshold.map(|t| ActiveTiles::new(&tiles, grid, t, changed)),
        tiles,
        sweeps: (scheme.time == Integrator::GaussSeidel).then(|| Wavefronts::new(grid)),
        saved: Vec::new(),
        exit: problem.stop.exit_margin.filter(|_| problem.mode == Mode::Viability).map(|margin| {
            let levels = [T::zero(), T::from_f64(-margin)];
            let times =
                levels.map(|level| v.par_iter().map(|x| if *x > level { elapsed } else { f64::INFINITY }).collect());
            (levels, times)
        }),
    };
    // min(M, ·) commutes with the max/inf/sup of the dynamic programming principle, so in the
    // continuum capping V at any M > 0 leaves {V ≤ 0} (and every {V ≤ −γ}) unchanged — and
    // stops the values of unstable systems, which grow like the escaping trajectories' c, from
    // overflowing and leaking into the safe set through the stencils. Discretely it moves the
    // front when M is small: the config keeps M at or above the largest c on the grid.
    let mut end = march.run(&mut v, elapsed, problem.value_cap, observer)?;
    if let Some(tube) = march.tube.take() {
        v = tube;
    }
    // Local steps march pseudo-time: short of convergence a tube's values are no tube at any
    // horizon (a reach tube runs ahead of the clock, too large), so that result is refused;
    // so is any answer asked for converged that is not.
    let tube = problem.mode.clips() || problem.mode == Mode::ReachAvoid;
    if ((local_steps && tube) || problem.stop.infinite_horizon) && !end.converged {
        return Err(Error::input(
            if problem.stop.infinite_horizon { "solve.infinite_horizon" } else { "solve.time_steps" },
            format!(
                "the {} did not converge within solve.horizon = {}, and the converged answer was asked for{}: raise \
                 the horizon, or {}",
                problem.mode.set_words(),
                problem.stop.horizon,
                if local_steps { " (local steps mean something only converged)" } else { "" },
                if local_steps {
                    "use uniform steps for a finite-horizon answer"
                } else {
                    "set solve.infinite_horizon = false for the answer at the horizon"
                }
            ),
        ));
    }
    // The scheme's front lags the true forward set by up to 0.4 cell (the double integrator
    // from a disc, 201²): one cell of dilation makes the forward modes outer bounds at the
    // nodes on every closed form measured.
    let dilated_cells = if problem.mode.forward() { FORWARD_DILATION_CELLS } else { 0 };
    for _ in 0..dilated_cells {
        v = grid.min_over_neighbours(&v);
        for (_, frame) in march.saved.iter_mut() {
            *frame = grid.min_over_neighbours(frame);
        }
    }
    let mut saved = std::mem::take(&mut march.saved);
    saved.sort_by_key(|(i, _)| *i);
    // A face the dilation reached is a face the answer reached.
    if dilated_cells > 0 {
        end.faces.see(grid, &v, end.tau);
    }
    let safe = v.par_iter().filter(|x| **x <= T::zero()).count();
    let touches_boundary = grid.face_axes(|n| v[n] <= T::zero());
    Ok(Outcome {
        safe_fraction: safe as f64 / v.len() as f64,
        values: T::into_values(v),
        converged: end.converged,
        horizon: end.tau,
        steps: end.steps,
        stages_per_step: scheme.time.keeps().len(),
        seconds: clock.elapsed().as_secs_f64(),
        stage_seconds: end.stage_seconds,
        max_delta_band: end.last.max_delta_band,
        band_nodes: end.last.band_nodes,
        band_over: end.last.band_over,
        membership_changes: end.last.membership_changes,
        time_step,
        node_updates: end.node_updates,
        full_updates: end.full_updates,
        finish: end.finish,
        active_threshold: threshold,
        touches_boundary,
        face_contacts: end.faces.contacts,
        dilated_cells,
        saved: saved.into_iter().map(|(_, frame)| T::into_values(frame)).collect(),
        exit_times_margin: march.exit.as_mut().map(|(_, [_, e])| reached(std::mem::take(e), end.tau)),
        exit_times: march.exit.take().map(|(_, [e, _])| reached(e, end.tau)),
    })
}

/// Exit times with the nodes that never left set to the horizon reached.
fn reached(mut exit: Vec<f64>, tau: f64) -> Vec<f64> {
    exit.iter_mut().filter(|x| x.is_infinite()).for_each(|x| *x = tau);
    exit
}

/// Cells a forward set or tube is dilated by after its march (see [`Outcome::dilated_cells`]).
pub const FORWARD_DILATION_CELLS: usize = 1;

/// The faces the set `{V ≤ 0}` has reached so far in a march.
struct Faces {
    contacts: Vec<FaceContact>,
    /// Faces not reached yet (non-periodic axes only): `(axis, high)`.
    open: Vec<(usize, bool)>,
}

impl Faces {
    fn new(grid: &Grid) -> Faces {
        let open = (0..grid.ndim()).filter(|&k| !grid.is_periodic(k)).flat_map(|k| [(k, false), (k, true)]).collect();
        Faces { contacts: Vec::new(), open }
    }
    /// Records the faces `v` reaches at march time `at` (reads only the nodes of faces not
    /// reached before).
    fn see<T: Real>(&mut self, grid: &Grid, v: &[T], at: f64) {
        if self.open.is_empty() {
            return;
        }
        let reached: Vec<(usize, bool)> =
            self.open.iter().copied().filter(|&(k, high)| grid.face_any(k, high, |n| v[n] <= T::zero())).collect();
        for (axis, high) in reached {
            self.open.retain(|&f| f != (axis, high));
            self.contacts.push(FaceContact { axis, high, first_at: at });
        }
    }
}

/// Probes the model over the grid for a step's CFL bound and dissipation.
struct Prober<'a, D> {
    grid: &'a Grid,
    model: &'a D,
    control: &'a SetShape,
    disturbance: &'a SetShape,
    node_boxes: Option<&'a NodeBoxes>,
    problem: &'a Problem,
}

impl<D: Dynamics> Prober<'_, D> {
    /// The probe for a step from backward time `tau` and its CFL step. A time-varying model
    /// is probed at every stage's time and at every knot of its time dependence inside the
    /// step ([`Dynamics::time_knots`]), and the largest bounds are kept.
    fn over_step(&self, tau: f64, per_node: bool) -> (Probe, f64) {
        let probe_at_time =
            |t: f64| probe_model(self.grid, self.model, self.control, self.disturbance, self.node_boxes, per_node, t);
        let probe_at = |tau: f64| probe_at_time(self.problem.time_at(tau));
        let step_of = |p: &Probe| match self.problem.scheme.dissipation {
            DissipationKind::Global => {
                let rate: f64 = p.alpha.iter().zip(self.grid.spacing()).map(|(a, h)| a / h).sum();
                self.problem.scheme.cfl / rate
            }
            DissipationKind::Local => self.problem.scheme.cfl / p.max_rate,
        };
        let first = probe_at(tau);
        let dt = step_of(&first);
        if !self.model.time_varying() {
            return (first, dt);
        }
        // `dt` is the Euler substep; the step covers `substeps` of them.
        let substeps = self.problem.scheme.time.substeps();
        let merge = |a: Probe, b: Probe| Probe {
            alpha: a.alpha.iter().zip(&b.alpha).map(|(x, y)| x.max(*y)).collect(),
            max_rate: a.max_rate.max(b.max_rate),
            sparsity: a.sparsity.union(&b.sparsity),
            rates: None,
        };
        // The model is read at tau + s·dt for each stage's share s; the step found from the
        // first probe bounds the interval, and a shorter final step stays inside it.
        let (t0, t1) = (self.problem.time_at(tau), self.problem.time_at(tau + substeps * dt));
        let (lo, hi) = (t0.min(t1), t0.max(t1));
        let mut merged = first;
        for &s in self.problem.scheme.time.stage_times().iter().filter(|&&s| s > 0.0) {
            merged = merge(merged, probe_at(tau + s * substeps * dt));
        }
        for knot in self.model.time_knots().into_iter().filter(|k| *k > lo && *k < hi) {
            merged = merge(merged, probe_at_time(knot));
        }
        let dt = step_of(&merged).min(dt);
        (merged, dt)
    }
}

/// The per-node clips after each step that make a mode's recursion, with `c` (constraint,
/// target or initial set) at the step's time.
///
/// A moving set is checked where it is at the step's end, and where soundness needs the
/// whole step it is widened by its [`crate::model::shape::Shape::time_rate`] times half the
/// step around the step's middle (which covers every instant of the step): a viability
/// constraint and an avoid target grow into where they were during the step, a reach-avoid
/// obstacle too; a reach target is taken at the step's end only (reaching it at those
/// instants alone is a subset of the answer).
struct Limits<T> {
    /// A moving `c` at every node at the step's end (`None`: `Problem::set_values`).
    moved: Option<Vec<f64>>,
    floor: Option<Vec<T>>,
    ceiling: Option<Vec<T>>,
    /// Recomputed every step.
    moving: bool,
    /// Tubes take `min(V, c)` here (no `min(0, H)` in the kernel).
    clip_tube: bool,
}

impl<T: Real> Limits<T> {
    /// The clips after a step from backward time `tau` of length `dt` (0: the start);
    /// `clip_tube`: tubes take `min(V, c)` here (no `min(0, H)` in the kernel).
    fn at(problem: &Problem, tau: f64, dt: f64, clip_tube: bool) -> Result<Limits<T>> {
        // Static sets are read from the problem: no copy of `c` lives beside the march.
        let tv = problem.time_varying.as_ref();
        let (end, mid, half) = (problem.time_at(tau + dt), problem.time_at(tau + 0.5 * dt), 0.5 * dt);
        let grid = &problem.grid;
        // Sampled as at t = 0 (on the circle, thin features refused or kept by cells).
        let evaluate = |shape: &dyn crate::model::shape::Shape, key: &str, t: f64, widen: f64| -> Result<Vec<f64>> {
            let shift = widen * shape.time_rate() * half;
            let role = if key == "obstacle" { Role::MayGrow } else { problem.mode.set_role() };
            Ok(sample(grid, shape, t, shift, role, key)?.0)
        };
        let set_shape = tv.and_then(|t| t.set.as_deref());
        // `c` at the step's end is read only at the start (dt = 0) and by the modes that clip
        // at it; viability and avoid read the set swept over the step instead.
        let end_read = dt == 0.0 || !matches!(problem.mode, Mode::Viability | Mode::Avoid);
        let moved = match set_shape {
            Some(shape) if end_read => Some(evaluate(shape, problem.mode.set_key(), end, 0.0)?),
            _ => None,
        };
        let set = moved.as_deref().unwrap_or(&problem.set_values);
        // `c` over the whole step, widened by `widen` (+1: where it was largest, −1: smallest).
        let swept = |widen: f64| -> Result<std::borrow::Cow<[f64]>> {
            match set_shape {
                Some(shape) => Ok(evaluate(shape, problem.mode.set_key(), mid, widen)?.into()),
                None => Ok(set.into()),
            }
        };
        let to_t = |v: &[f64]| -> Vec<T> { v.iter().map(|&x| T::from_f64(x)).collect() };
        let (floor, ceiling) = match problem.mode {
            Mode::Viability => {
                let beta = problem.value_floor.map_or(f64::NEG_INFINITY, |b| -b);
                (Some(swept(1.0)?.iter().map(|&c| T::from_f64(c.max(beta))).collect()), None)
            }
            Mode::Reach | Mode::ForwardTube if clip_tube => (None, Some(to_t(set))),
            Mode::Avoid if clip_tube => (None, Some(to_t(&swept(-1.0)?))),
            Mode::ReachAvoid => {
                let obstacle: std::borrow::Cow<[f64]> =
                    match (tv.and_then(|t| t.obstacle.as_deref()), &problem.obstacle_values) {
                        (Some(shape), _) => evaluate(shape, "obstacle", mid, -1.0)?.into(),
                        (None, Some(o)) => o.as_slice().into(),
                        (None, None) => return Err(Error::input("obstacle", "missing: reach_avoid needs an obstacle")),
                    };
                let floor = obstacle.iter().map(|&o| T::from_f64(-o)).collect();
                let ceiling = set.iter().zip(obstacle.iter()).map(|(&l, &o)| T::from_f64(l.max(-o))).collect();
                (Some(floor), Some(ceiling))
            }
            _ => (None, None),
        };
        let moving = tv.is_some_and(|t| t.set.is_some() || t.obstacle.is_some());
        Ok(Limits { moved, floor, ceiling, moving, clip_tube })
    }

    /// `c` at the step's end.
    fn set<'p>(&'p self, problem: &'p Problem) -> &'p [f64] {
        self.moved.as_deref().unwrap_or(&problem.set_values)
    }

    /// The clips after the next step, when the sets move (`None`: these hold).
    fn next(&self, problem: &Problem, tau: f64, dt: f64) -> Result<Option<Limits<T>>> {
        match self.moving {
            true => Limits::at(problem, tau, dt, self.clip_tube).map(Some),
            false => Ok(None),
        }
    }

    /// `v ← min(max(v, floor), ceiling)`.
    fn clamp(&self, v: &mut [T]) {
        if let Some(f) = &self.floor {
            v.iter_mut().zip(f).for_each(|(a, &f)| *a = a.max(f));
        }
        if let Some(c) = &self.ceiling {
            v.iter_mut().zip(c).for_each(|(a, &c)| *a = a.min(c));
        }
    }
}

/// The march's fixed parts and buffers.
struct March<'a, D: Dynamics, T: Real> {
    op: Operator<'a, D>,
    /// Re-probes a time-varying model every step (`None`: the first probe holds).
    prober: Option<Prober<'a, D>>,
    problem: &'a Problem,
    ratios: Option<&'a [T]>,
    limits: Limits<T>,
    time_step: f64,
    pool: ScratchPool<T>,
    s1: Vec<T>,
    s2: Vec<T>,
    snapshot: Vec<T>,
    /// The running minimum of a forward tube of a time-varying model.
    tube: Option<Vec<T>>,
    tiles: Tiles,
    active: Option<ActiveTiles>,
    /// Gauss–Seidel order (`scheme.time = "gauss_seidel"`).
    sweeps: Option<Wavefronts>,
    /// `V` at each of the problem's save times reached so far, by index in `save_times`.
    saved: Vec<(usize, Vec<T>)>,
    /// The levels 0 and `−exit_margin` (`StopRule::exit_margin`), and per node the horizon `V`
    /// first rose above each.
    exit: Option<([T; 2], [Vec<f64>; 2])>,
}

/// How a march ended.
struct End {
    faces: Faces,
    tau: f64,
    steps: usize,
    converged: bool,
    last: Comparison,
    stage_seconds: f64,
    node_updates: u64,
    full_updates: u64,
    finish: Option<FinishReport>,
}

/// `L(v)` per node with the operator's current stencil: no source, no clip at zero, no
/// floor or ceiling (one stage of `v + 1·L(v)`).
fn rate_at<D: Dynamics, T: Real>(
    op: &mut Operator<D>,
    tiles: &Tiles,
    pool: &ScratchPool<T>,
    v: &[T],
    time: f64,
) -> Vec<f64> {
    let (source, clip) = (op.source.take(), op.clip_nonpositive);
    op.clip_nonpositive = false;
    let stage = Stage {
        src: v,
        base: v,
        keep: T::zero(),
        dt: T::one(),
        time,
        ratios: None,
        floor: None,
        ceiling: None,
        cap: T::from_f64(f64::INFINITY),
    };
    let mut out = vec![T::zero(); v.len()];
    op.stage(&stage, &mut out, pool, Active { tiles, on: None, change: None });
    (op.source, op.clip_nonpositive) = (source, clip);
    out.iter().zip(v).map(|(o, x)| (*o - *x).to_f64_lossy()).collect()
}

/// The finish also begins where the high-order march's noise stays above the tolerance
/// (measured: x at 49⁴ under the corner-wind bound, 1.4–2·10⁻² per check and ~230 flips at
/// every check from 1.2 s to 2.8 s, where it was stopped): over a window of at least this
/// many checks …
const NOISE_SPAN: usize = 4;
/// … the band moved by at most this times its last check's motion, and the last check moved
/// by at most this times the check before it.
const NOISE_RATIO: f64 = 1.5;

/// Whether the band's motion looks like noise the high-order march cannot wait out: over a
/// window of at least [`NOISE_SPAN`] checks it moved no more than [`NOISE_RATIO`] times its
/// last check (a front still moving at a constant speed adds up: four checks, four times one
/// check's motion; nodes going back and forth do not), and the last check moved no more than
/// [`NOISE_RATIO`] times the one before. The second condition keeps a front that accelerates
/// from passing for noise: checks growing by 3× each also sum to under 1.5× the last
/// (1 + 1/3 + 1/9 + 1/27), but each one exceeds the one before by 3×, where noise fluctuates
/// around one level. `previous` is `None` before the second check (no trigger then).
fn looks_like_noise(window_checks: usize, window_motion: f64, last: f64, previous: Option<f64>) -> bool {
    window_checks >= NOISE_SPAN
        && window_motion <= NOISE_RATIO * last
        && previous.is_some_and(|p| last <= NOISE_RATIO * p)
}

/// Checks of the finish before it may converge: from the fourth on, its window (the last
/// half of its checks) spans at least two.
const FINISH_MIN_CHECKS: usize = 4;

/// The CFL number of the settling finish's forward-Euler steps: below the monotone first-order
/// scheme's limit of 1 by a margin for rounding.
const FINISH_CFL: f64 = 0.9;

/// The settling finish ([`crate::solve::problem::Finish::Monotone`]) from the state `w`: the
/// operator becomes the monotone first-order one plus the frozen correction
/// `L_high(w) − L_first(w)`, so at `w` it computes the high-order rate and its fixed point
/// lies where the high-order march's noise is.
fn freeze_correction<D: Dynamics, T: Real>(
    op: &mut Operator<D>,
    high: Spatial,
    tiles: &Tiles,
    pool: &ScratchPool<T>,
    w: &[T],
    time: f64,
) {
    op.spatial = high;
    let mut correction = rate_at(op, tiles, pool, w, time);
    op.spatial = Spatial::First;
    let first_rate = rate_at(op, tiles, pool, w, time);
    correction.iter_mut().zip(&first_rate).for_each(|(c, l)| *c -= l);
    op.source = Some(correction);
}

impl<D: Dynamics, T: Real> March<'_, D, T> {
    /// Marches `v` from backward time `elapsed` until it converges or reaches the horizon,
    /// clipping viability values at `cap`.
    fn run(&mut self, v: &mut Vec<T>, elapsed: f64, cap: Option<f64>, observer: &mut dyn Observer) -> Result<End> {
        let (problem, grid) = (self.problem, &self.problem.grid);
        let cap = T::from_f64(cap.unwrap_or(f64::INFINITY));
        let stop = problem.stop;
        let (mut keeps, mut stage_times) = (problem.scheme.time.keeps(), problem.scheme.time.stage_times());
        let mut substeps = problem.scheme.time.substeps();
        let high = self.op.spatial;
        let finishes =
            problem.converges() && stop.tolerance > 0.0 && stop.finish == Finish::Monotone && high != Spatial::First;
        let mut finish: Option<FinishReport> = None;
        // The state the finish froze its correction at, to report how far it moved from it.
        let mut frozen_at: Option<Vec<T>> = None;
        // The check the finish began at (the window restarts there).
        let mut switched_at: Option<usize> = None;
        // The finish's steps are the CFL step times this (1 before it).
        let mut step_scale = 1.0;
        let mut last_check = elapsed;
        let mut full_updates = 0u64;
        let ratios = self.ratios;
        self.snapshot.copy_from_slice(v);
        // The clock starts where the start left off: a continued march (a finer level, a warm
        // start from the same problem) covers the rest of the horizon, not the horizon again.
        let (mut tau, mut steps, mut checks) = (elapsed, 0usize, 1usize);
        let mut last =
            Comparison { max_delta_band: f64::NAN, band_nodes: 0, band_over: 0, membership_changes: 0, entered: 0 };
        // The band's motion at the check before `last` (the noise trigger's second condition).
        let mut previous_motion: Option<f64> = None;
        let mut stage_seconds = 0.0;
        let mut node_updates = 0u64;
        let tiles = &self.tiles;
        let mut faces = Faces::new(grid);
        faces.see(grid, v, tau);
        let mut anchors = (problem.converges() && stop.tolerance > 0.0).then(|| Anchors::new(v, tiles.len()));
        // Set where the march settles; it also ends, unconverged, at the horizon or on an
        // empty set (`StopRule::stop_when_empty`).
        let mut converged = false;
        // The save times the march lands on exactly, as it lands on checks.
        let saves = problem.save_taus();
        let mut next_save = 0;
        let reached = |tau: f64, at: f64| tau >= at * (1.0 - 1e-12) - 1e-15;
        while next_save < saves.len() && reached(tau, saves[next_save].0) {
            // A forward tube's frame is its running minimum.
            self.saved.push((saves[next_save].1, self.tube.as_deref().unwrap_or(v).to_vec()));
            next_save += 1;
        }
        while tau < stop.horizon * (1.0 - 1e-12) {
            if let Some(prober) = &self.prober {
                let (probe, dt) = prober.over_step(tau, false);
                if let Dissipation::Global(alpha) = &mut self.op.dissipation {
                    *alpha = probe.alpha;
                }
                self.op.sparsity = probe.sparsity;
                self.time_step = dt;
            }
            let next_check = (elapsed + checks as f64 * stop.check_every).min(stop.horizon);
            // A save time at the next check (within rounding: 2.0 − 0.3 vs 17 × 0.1) is landed on
            // by the check, so saving adds no steps where the two agree.
            let save_at = saves.get(next_save).map(|s| s.0).filter(|&s| !reached(s, next_check));
            // `dt` is the step (the time it covers); each stage's Euler substep is `dt / substeps`.
            let dt = (self.time_step * step_scale * substeps)
                .min(next_check - tau)
                .min(save_at.map_or(f64::INFINITY, |s| s - tau));
            let dt_t = T::from_f64(dt / substeps);
            if let Some(next) = self.limits.next(problem, tau, dt)? {
                self.limits = next;
            }
            // The step that reaches a check computes every node: it wakes the frozen nodes that
            // still move, and certifies the others before convergence is declared.
            let sweep = dt == next_check - tau;
            let stage_clock = Instant::now();
            let (s1, s2, pool) = (&mut self.s1, &mut self.s2, &self.pool);
            let (on, mut change) = match self.active.as_mut() {
                Some(a) => {
                    let (on, change) = a.begin(tiles, sweep, v, s1, s2);
                    (on, Some(change))
                }
                None => (None, None),
            };
            let computed = on.map_or(grid.len(), |on| tiles.nodes_in(on));
            node_updates += (computed * keeps.len()) as u64;
            full_updates += (grid.len() * keeps.len()) as u64;
            if let Some(sweeps) = self.sweeps.as_mut() {
                // Forward Euler in Gauss–Seidel order: each wavefront reads the values the
                // wavefronts before it wrote in this step (the high-order march and the finish
                // alike; the finish's steps are forward Euler anyway).
                sweeps.arrange(steps);
                let (floor, ceiling) = (self.limits.floor.as_deref(), self.limits.ceiling.as_deref());
                let keep = T::from_f64(keeps[0]);
                let time = problem.time_at(tau);
                for rows in sweeps.fronts() {
                    let stage = Stage { src: &v[..], base: &v[..], keep, dt: dt_t, time, ratios, floor, ceiling, cap };
                    self.op.stage_rows(&stage, s1, pool, rows, Active { tiles, on, change: change.as_deref_mut() });
                    Operator::<D>::copy_rows(s1, v, rows, tiles, on);
                }
            }
            for (s, &keep) in keeps.iter().enumerate().filter(|_| self.sweeps.is_none()) {
                let last_stage = s + 1 == keeps.len();
                let (floor, ceiling) = match last_stage {
                    true => (self.limits.floor.as_deref(), self.limits.ceiling.as_deref()),
                    false => (None, None),
                };
                let keep = T::from_f64(keep);
                let time = problem.time_at(tau + stage_times[s] * dt);
                let active = Active { tiles, on, change: if last_stage { change.as_deref_mut() } else { None } };
                let stage = |src, base| Stage { src, base, keep, dt: dt_t, time, ratios, floor, ceiling, cap };
                // Stage sources and targets alternate between the two scratch buffers: stage 0
                // writes s1, odd stages read s1 and write s2, even ones read s2 and write s1.
                match s {
                    0 => self.op.stage(&stage(v, v), s1, pool, active),
                    _ if s % 2 == 1 => self.op.stage(&stage(s1, v), s2, pool, active),
                    _ => self.op.stage(&stage(s2, v), s1, pool, active),
                }
            }
            stage_seconds += stage_clock.elapsed().as_secs_f64();
            if self.sweeps.is_some() {
                // `v` holds the step's values already.
            } else if keeps.len() % 2 == 0 {
                std::mem::swap(v, s2);
            } else {
                std::mem::swap(v, s1);
            }
            if let Some(tube) = self.tube.as_mut() {
                tube.iter_mut().zip(v.iter()).for_each(|(m, &x)| *m = m.min(x));
            }
            if let Some(a) = self.active.as_mut() {
                a.end(tiles, sweep, stop.check_every / (self.time_step * step_scale * substeps));
            }
            steps += 1;
            tau = match save_at {
                _ if dt == next_check - tau => next_check,
                Some(s) if dt == s - tau => s,
                _ => tau + dt,
            };
            while next_save < saves.len() && reached(tau, saves[next_save].0) {
                self.saved.push((saves[next_save].1, self.tube.as_deref().unwrap_or(v).to_vec()));
                next_save += 1;
            }
            faces.see(grid, v, tau);
            if let Some((levels, exits)) = self.exit.as_mut() {
                for (exit, &level) in exits.iter_mut().zip(levels.iter()) {
                    exit.par_iter_mut().zip(v.par_iter()).for_each(|(e, x)| {
                        if e.is_infinite() && *x > level {
                            *e = tau;
                        }
                    });
                }
            }
            if tau >= next_check {
                let n = checks;
                checks += 1;
                let unseen = self.active.as_ref().and_then(ActiveTiles::unseen_motion);
                last = compare(grid, &self.snapshot, v, stop.band, stop.tolerance, unseen.map(|m| (tiles, m)))?;
                self.snapshot.copy_from_slice(v);
                let window = match anchors.as_mut() {
                    Some(anchors) => {
                        anchors.hide(unseen);
                        let (at, hidden) = anchors.anchor(n);
                        let frozen = self.active.is_some().then_some((tiles, hidden));
                        let window = compare(grid, at, v, stop.band, stop.tolerance, frozen)?;
                        anchors.keep(n, v);
                        Some((anchors.anchor_check(n), window))
                    }
                    None => None,
                };
                let interval = tau - last_check;
                last_check = tau;
                observer.progress(&Progress {
                    horizon_reached: tau,
                    horizon: stop.horizon,
                    steps,
                    max_delta_band: last.max_delta_band,
                    band_over: last.band_over,
                    membership_changes: last.membership_changes,
                    entered: last.entered,
                    window: window.map(|(anchor, w)| (anchor, w.max_delta_band, w.membership_changes)),
                    finishing: finish.is_some(),
                });
                // Every node unsafe: a time-invariant viability value only grows with the
                // horizon, so the set of every longer horizon is empty too.
                let empty = stop.stop_when_empty
                    && problem.mode == Mode::Viability
                    && problem.time_varying.is_none()
                    && v.par_iter().all(|x| *x > T::zero());
                if empty {
                    break;
                }
                let time = problem.time_at(tau);
                let quiet = last.band_nodes > 0 && last.band_over == 0;
                // Noise above the tolerance (see `looks_like_noise`).
                let noisy = window.is_some_and(|(anchor, w)| {
                    last.band_nodes > 0
                        && looks_like_noise(n - anchor, w.max_delta_band, last.max_delta_band, previous_motion)
                });
                previous_motion = (last.band_nodes > 0).then_some(last.max_delta_band);
                // The high-order march has come as close as its noise lets it: finish.
                if finishes && finish.is_none() && (quiet || noisy) {
                    freeze_correction(&mut self.op, high, tiles, &self.pool, v, time);
                    // Forward Euler: a monotone scheme needs no more stages to settle, and
                    // settles three times cheaper (measured: the same decades per step).
                    (keeps, stage_times) = (Integrator::Rk1.keeps(), Integrator::Rk1.stage_times());
                    substeps = Integrator::Rk1.substeps();
                    // Its fixed point does not depend on the step, and forward Euler on the
                    // first-order Lax–Friedrichs scheme is monotone up to a CFL number of 1
                    // (the centre's weight is 1 − dt·Σ αᵢ/hᵢ): take the longest step with a
                    // margin, which settles in proportionally fewer steps.
                    step_scale = (FINISH_CFL / problem.scheme.cfl).max(1.0);
                    finish = Some(FinishReport {
                        from: tau,
                        high_order_steps: steps,
                        on_noise: !quiet,
                        moved: 0.0,
                        flips: 0,
                    });
                    frozen_at = Some(v.clone());
                    if let Some(anchors) = anchors.as_mut() {
                        anchors.restart(n, v);
                        switched_at = Some(n);
                    }
                    continue;
                }
                // A restarted window is short at first (at the finish's first check it is the
                // last check itself): the finish converges only once its window reaches back
                // over at least two of its checks.
                let long_enough = switched_at.map_or(true, |s| n - s >= FINISH_MIN_CHECKS);
                let settled = long_enough && window.is_some_and(|(_, w)| stop.settled(&last, &w, interval));
                if problem.converges() && settled && (finish.is_some() || !finishes) {
                    converged = true;
                    break;
                }
            }
        }
        let finish = finish.map(|f| f.since(grid, frozen_at.as_deref(), v, stop)).transpose()?;
        Ok(End { faces, tau, steps, converged, last, stage_seconds, node_updates, full_updates, finish })
    }
}

impl FinishReport {
    /// With how far the band moved, and how many nodes changed sides, between the state the
    /// correction was frozen at and `v`.
    fn since<T: Real>(self, grid: &Grid, frozen_at: Option<&[T]>, v: &[T], stop: StopRule) -> Result<FinishReport> {
        let Some(w) = frozen_at else { return Ok(self) };
        let c = compare(grid, w, v, stop.band, stop.tolerance, None)?;
        Ok(FinishReport { moved: c.max_delta_band, flips: c.membership_changes, ..self })
    }
}

/// The model's row terms (`affine_row_tabled`, what the kernel reads) must equal its pointwise
/// terms (`affine`, what the CFL bound, the sparsity and the controller read) at every
/// node: a fast path with a bug would otherwise solve another problem, silently.
fn check_rows<D: Dynamics>(grid: &Grid, model: &D, time: f64) -> Result<()> {
    let d = grid.ndim();
    let dims = model.dims();
    let n = grid.shape()[d - 1];
    let last = grid.axis_coordinates(d - 1);
    let table = model.last_axis_table(&last);
    let name = std::any::type_name::<D>();
    let close = |a: f64, b: f64| a == b || (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()));
    let first_bad = (0..grid.len() / n).into_par_iter().find_map_first(|r| {
        let mut x = vec![0.0; d];
        grid.node(r * n, &mut x);
        let mut row = RowTerms::new(dims, n);
        let mut point = AffineTerms::new(dims);
        let mut xr = x.clone();
        let row_ok = model.affine_row_at(time, &mut xr, &last, LastAxisTable::new(&table, 0, n), &mut row);
        for i in 0..n {
            x[d - 1] = last[i];
            point.clear();
            if !model.affine_at(time, &x, &mut point) {
                return Some(format!(
                    "the grid solver needs the control-affine form, and `affine` returned false at x = {x:?}"
                ));
            }
            if !row_ok {
                return Some(format!("`affine_row_tabled` returned false for the row through x = {x:?}"));
            }
            // A term that is not finite at a node (a NaN or an infinity: a division by zero,
            // the root of a negative) would poison the march there: the model is wrong on this
            // grid, which the user can mend, so it is named now rather than as a NaN later. The
            // term's name is formatted only for the fault reported (this runs at every node of
            // every solve).
            let differ = |term: &dyn Fn() -> String, from_row: f64, from_point: f64| {
                if !from_point.is_finite() {
                    return Some(format!(
                        "at x = {x:?}, {} is {from_point}: a model's terms must be finite at every grid node \
                         (shrink the grid or mend the model where it is undefined)",
                        term()
                    ));
                }
                (!close(from_row, from_point)).then(|| {
                    format!("at x = {x:?}, {} is {from_row} from the row path (`affine_row`, `affine_row_tabled`) but {from_point} from `affine`", term())
                })
            };
            for k in 0..dims.state {
                let bad = differ(&|| format!("f0[{k}]"), row.f0(k)[i], point.f0[k])
                    .or_else(|| {
                        (0..dims.control).find_map(|j| differ(&|| format!("G[{k}][{j}]"), row.g(k, j)[i], point.g[k][j]))
                    })
                    .or_else(|| {
                        (0..dims.disturbance)
                            .find_map(|j| differ(&|| format!("H[{k}][{j}]"), row.h(k, j)[i], point.h[k][j]))
                    });
                if bad.is_some() {
                    return bad;
                }
            }
        }
        None
    });
    match first_bad {
        None => Ok(()),
        Some(why) => Err(Error::input("dynamics", format!("model {name}: {why}"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The trigger on sequences of per-check motions: each case gives the motions of the
    /// window's checks, oldest first; the window's motion is taken as their sum (the most a
    /// front moving one way can move), and the trigger is asked at the last check.
    fn fires(motions: &[f64]) -> bool {
        let n = motions.len();
        let window: f64 = motions.iter().sum();
        looks_like_noise(n, window, motions[n - 1], n.checked_sub(2).map(|i| motions[i]))
    }

    #[test]
    fn the_noise_trigger_fires_on_noise_and_not_on_a_front_that_moves_or_accelerates() {
        // Noise: the nodes go back and forth, so the window moved about as far as one check.
        let noise = [0.014, 0.019, 0.016, 0.015];
        let window = 0.02;
        assert!(looks_like_noise(4, window, noise[3], Some(noise[2])));
        // Too short a window, or no check before the last: no trigger.
        assert!(!looks_like_noise(3, window, noise[3], Some(noise[2])));
        assert!(!looks_like_noise(4, window, noise[3], None));
        // A front at a constant speed: four checks add up to four times one.
        assert!(!fires(&[0.01, 0.01, 0.01, 0.01]));
        // A front that accelerates 3x per check sums to 1.48x its last check, under the
        // window's ratio: the second condition refuses it, at any length of window.
        for len in 4..12 {
            let accelerating: Vec<f64> = (0..len).map(|i| 1e-4 * 3f64.powi(i)).collect();
            let sum: f64 = accelerating.iter().sum();
            assert!(sum <= NOISE_RATIO * accelerating[len as usize - 1], "the window alone would pass it");
            assert!(!fires(&accelerating), "a front accelerating 3x per check, {len} checks");
        }
        // Faster acceleration too.
        assert!(!fires(&[1e-5, 1e-4, 1e-3, 1e-2]));
    }
}
