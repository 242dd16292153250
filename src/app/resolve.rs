//! Where a config is validated and resolved: a [`Config`] → its [`Job`]s, each a model and
//! the problems of its refinement levels (grids, `c`, disturbance bounds, settings). Every
//! error names its key path; what cannot be answered soundly is refused here.

use crate::app::config::Config;
use crate::error::{check, Error, Result};
use crate::model::disturbance::DisturbanceModel;
use crate::model::shape::Shape;
use crate::numerics::field::DisturbanceBounds;
use crate::numerics::grid::Grid;
use crate::numerics::sampling::{sample, Role};
use crate::numerics::scalar::Precision;
use crate::solve::problem::{ActiveSet, Mode, Problem, StopRule, TimeSteps, TimeVarying};
use crate::solve::system::System;
use std::sync::Arc;

impl Config {
    /// Validates the config and resolves it into a model and the problem on the config's
    /// grid (a config that defines several problems must use [`Config::jobs`]).
    pub fn resolve(&self) -> Result<(System, Problem)> {
        let mut jobs = self.jobs()?;
        if jobs.len() != 1 {
            return Err(Error::input(
                "dynamics",
                format!("the config defines {} problems; use `Config::jobs`", jobs.len()),
            ));
        }
        let job = jobs.remove(0);
        Ok((job.system, job.fine))
    }

    /// Validates the config and resolves it into its jobs: one per problem, each with the
    /// problems of its refinement levels (coarsest first, the config's grid last).
    pub fn jobs(&self) -> Result<Vec<Job>> {
        self.jobs_with_bounds(&|_, _| None)
    }

    /// As [`Config::jobs`], with the disturbance bound of a problem (by name and grid) taken
    /// from `recorded` where it returns one instead of evaluating the disturbance model: what
    /// `hjr verify` uses to check a solve against the bounds it was solved for, not a refit
    /// of today's data.
    pub fn jobs_with_bounds(&self, recorded: &dyn Fn(&str, &Grid) -> Option<DisturbanceBounds>) -> Result<Vec<Job>> {
        if self.name.is_empty() || !self.name.chars().all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c)) {
            return Err(Error::input(
                "name",
                format!("expected letters, digits, `_`, `-` or `.` (it names the output file), got `{}`", self.name),
            ));
        }
        let system = self.dynamics.build().map_err(|e| e.under("dynamics"))?;
        let dims = system.dims();
        let g = &self.grid;
        if g.shape.len() != dims.state {
            return Err(Error::input(
                "grid.shape",
                format!("expected {} axes (the dynamics has {} states), got {}", dims.state, dims.state, g.shape.len()),
            ));
        }
        check::len("grid.lo", g.lo.len(), dims.state, "one per state")?;
        check::len("grid.hi", g.hi.len(), dims.state, "one per state")?;
        if let Some(&a) = g.periodic.iter().find(|&&a| a >= dims.state) {
            return Err(Error::input(
                "grid.periodic",
                format!("axis {a} does not exist (states are 0..{})", dims.state - 1),
            ));
        }
        self.scheme.settings().map_err(|e| e.under("scheme"))?;
        let mode = self.solve.mode;
        let tables = [("constraint", &self.constraint), ("target", &self.target), ("initial", &self.initial)];
        let set_key = mode.set_key();
        if let Some((unused, _)) = tables.iter().find(|(key, shape)| *key != set_key && shape.is_some()) {
            return Err(Error::input(*unused, format!("mode `{}` uses `[{set_key}]`, not `[{unused}]`", mode.name())));
        }
        let set = tables
            .iter()
            .find(|(key, _)| *key == set_key)
            .and_then(|(_, shape)| shape.as_ref())
            .ok_or_else(|| Error::input(set_key, format!("missing: mode `{}` needs it", mode.name())))?;
        set.validate(dims.state).map_err(|e| e.under(set_key))?;
        let obstacle = match (mode, &self.obstacle) {
            (Mode::ReachAvoid, None) => {
                return Err(Error::input(
                    "obstacle",
                    "missing: mode `reach_avoid` needs the set to stay out of (mode `reach` has none)",
                ))
            }
            (Mode::ReachAvoid, Some(o)) => {
                o.validate(dims.state).map_err(|e| e.under("obstacle"))?;
                Some(o)
            }
            (_, Some(_)) => {
                return Err(Error::input(
                    "obstacle",
                    format!("only mode `reach_avoid` has an obstacle, not `{}`", mode.name()),
                ))
            }
            (_, None) => None,
        };
        let time_varying = self.time_varying(&system, &**set, obstacle.map(|o| &**o))?;
        match (&self.disturbance, dims.disturbance) {
            (None, 0) => {}
            (None, q) => {
                return Err(Error::input("disturbance", format!("missing: the dynamics has {q} disturbance input(s)")))
            }
            (Some(model), q) if model.dim() != q => {
                return Err(Error::input(
                    "disturbance",
                    format!("expected {q} component(s) (the dynamics' disturbance inputs), got {}", model.dim()),
                ))
            }
            _ => {}
        }
        // An axis shorter than the stencil: every node's derivative would read ghost values
        // beyond the grid, and the answer would come from the extrapolation, not the dynamics
        // (a 3×3 WENO5 grid gave an empty set and a warning about something else). Coarse
        // `refine` levels may be shorter: they only start the finer levels, which converge on
        // their own.
        let spatial = self.scheme.settings().map_err(|e| e.under("scheme"))?.spatial;
        let need = 2 * spatial.reach() + 1;
        if let Some(k) = (0..g.shape.len()).find(|&k| g.shape[k] < need) {
            return Err(Error::input(
                format!("grid.shape[{k}]"),
                format!(
                    "expected at least {need} nodes for scheme.spatial = \"{}\" (its stencil reads {} nodes on each side), \
                     got {}: refine the grid, or choose a shorter stencil (\"first\" needs 3)",
                    spatial.name(),
                    spatial.reach(),
                    g.shape[k]
                ),
            ));
        }
        let mut shapes = Vec::new();
        for (i, level) in self.solve.refine.iter().enumerate() {
            let key = format!("solve.refine[{i}]");
            check::len(&key, level.len(), g.shape.len(), "one per grid axis")?;
            if let Some(k) = (0..level.len()).find(|&k| level[k] > g.shape[k]) {
                return Err(Error::input(
                    format!("{key}[{k}]"),
                    format!("expected a level no finer than grid.shape ({}), got {}", g.shape[k], level[k]),
                ));
            }
            shapes.push((key, level.clone()));
        }
        if !self.solve.refine.is_empty() && mode != Mode::Viability {
            let why = if matches!(mode, Mode::ReachSet | Mode::ForwardSet) {
                "a fixed-horizon set has no converged coarse level to hand on"
            } else {
                "a tube's values only decrease, so a start from a coarse grid keeps the coarse tube whichever way it errs"
            };
            return Err(Error::input(
                "solve.refine",
                format!(
                    "coarse-to-fine levels need viability mode: {why}; solve the {} on the fine grid alone",
                    mode.name()
                ),
            ));
        }
        if !self.solve.refine.is_empty() && self.solve.tolerance == 0.0 {
            return Err(Error::input(
                "solve.refine",
                "coarse-to-fine levels hand a converged coarse result to the next level: they need solve.tolerance > 0",
            ));
        }
        shapes.push(("grid.shape".to_string(), g.shape.clone()));
        let decompose = match (self.solve.decompose, mode) {
            (Some(true), _) if time_varying.is_some() => {
                return Err(Error::input(
                    "solve.decompose",
                    "a time-varying problem is solved whole (its subsystem models would not read the time): set \
                     solve.decompose = false",
                ))
            }
            (None, _) if time_varying.is_some() => false,
            (Some(true), Mode::Viability) | (None, Mode::Viability) => true,
            (Some(true), _) => {
                return Err(Error::input(
                    "solve.decompose",
                    format!(
                        "decomposition is exact only for viability (V = max of the subsystem values); a {} set of a \
                         product target is not the product of the subsystems' sets: set solve.decompose = false \
                         (the default outside viability)",
                        mode.name()
                    ),
                ))
            }
            (_, _) => false,
        };
        let subsystems = if decompose { system.subsystems().map_err(|e| e.under("dynamics"))? } else { vec![] };
        let fingerprint = |states: &[usize]| {
            fingerprint(&format!(
                "{:?}|{states:?}|{:?}|{:?}|{:?}|{}|{:?}{}{}",
                self.dynamics,
                set,
                self.scheme,
                self.precision,
                mode.name(),
                self.solve.value_cap,
                // Only a floor changes the march's fixed point (older fingerprints stay valid).
                self.solve.value_floor.map_or(String::new(), |b| format!("|floor {b:?}")),
                obstacle.map_or(String::new(), |o| format!("|obstacle {o:?}"))
            ))
        };
        if subsystems.is_empty() {
            let all: Vec<usize> = (0..dims.state).collect();
            let print = fingerprint(&all);
            let levels = shapes
                .iter()
                .map(|(key, shape)| {
                    let grid = self.sub_grid(&all, shape, key)?;
                    let bounds = recorded(&self.name, &grid);
                    let mut problem = self.problem_on(
                        &self.name,
                        grid,
                        &**set,
                        set_key,
                        self.disturbance.as_deref(),
                        bounds,
                        &print,
                    )?;
                    if let Some(o) = obstacle {
                        let (values, note) = sample(&problem.grid, &**o, 0.0, 0.0, Role::MayGrow, "obstacle")?;
                        problem.obstacle_values = Some(values);
                        problem.sampled.push(note);
                    }
                    problem.time_varying = time_varying.clone();
                    // (A time-varying march runs its whole horizon whatever the tolerance.)
                    problem.check_save_times(0.0)?;
                    // A moving constraint's c can grow by its time rate over the horizon: the cap
                    // must stay above the largest c at every time, not only at t = 0.
                    if let (Some(cap), Some(moving)) =
                        (problem.value_cap, time_varying.as_ref().and_then(|t| t.set.as_ref()))
                    {
                        let max_c = problem.set_values.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                        let least = max_c + moving.time_rate() * self.solve.horizon;
                        match self.solve.value_cap {
                            Some(given) if given < least => {
                                return Err(Error::input(
                                    "solve.value_cap",
                                    format!(
                                        "expected a cap of at least {least} for this moving constraint (the largest c \
                                         at t = 0 plus its time rate times the horizon); got {given}"
                                    ),
                                ))
                            }
                            _ => problem.value_cap = Some(cap.max(least)),
                        }
                    }
                    Ok(problem)
                })
                .collect::<Result<Vec<_>>>()?;
            return Ok(vec![Job::new(system, None, levels)?]);
        }
        subsystems
            .into_iter()
            .map(|(sub, sub_system)| {
                // A product constraint splits exactly; a member that reads several subsystems'
                // states does not, and is refused rather than dropped.
                let sub_set = set.project(&sub.states).map_err(|e| e.under(set_key))?;
                let sub_disturbance = match &self.disturbance {
                    Some(d) => {
                        // The full grid's extent: where the coordinates a subsystem lacks can be.
                        let ranges: Vec<(f64, f64)> =
                            self.grid.lo.iter().zip(&self.grid.hi).map(|(&l, &h)| (l, h)).collect();
                        Some(d.project(&sub.disturbances, &sub.states, &ranges).map_err(|e| e.under("disturbance"))?)
                    }
                    None => None,
                };
                let name = format!("{}_{}", self.name, sub.name);
                let print = fingerprint(&sub.states);
                let levels = shapes
                    .iter()
                    .map(|(key, shape)| {
                        let grid = self.sub_grid(&sub.states, shape, key)?;
                        let bounds = recorded(&name, &grid);
                        let problem = self.problem_on(
                            &name,
                            grid,
                            &*sub_set,
                            set_key,
                            sub_disturbance.as_deref(),
                            bounds,
                            &print,
                        )?;
                        problem.check_save_times(0.0)?;
                        Ok(problem)
                    })
                    .collect::<Result<Vec<_>>>()?;
                Job::new(sub_system, Some(sub), levels)
            })
            .collect()
    }

    /// The grid over the state axes `axes` with `shape` (a full-length shape list), errors
    /// keyed by the config's axis indices.
    fn sub_grid(&self, axes: &[usize], shape: &[usize], shape_key: &str) -> Result<Grid> {
        let g = &self.grid;
        let pick = |v: &[f64]| axes.iter().map(|&a| v[a]).collect::<Vec<f64>>();
        let sub_shape: Vec<usize> = axes.iter().map(|&a| shape[a]).collect();
        let periodic: Vec<usize> = g.periodic.iter().filter_map(|p| axes.iter().position(|a| a == p)).collect();
        Grid::new(&pick(&g.lo), &pick(&g.hi), &sub_shape, &periodic).map_err(|e| {
            // `hi[1]` of the subsystem grid is `grid.hi[axes[1]]` of the config.
            let (field, rest) = e.key.split_once('[').unwrap_or((e.key.as_str(), ""));
            let index = rest.trim_end_matches(']').parse::<usize>().ok().map(|i| axes[i]);
            let table = if field == "shape" { shape_key.to_string() } else { format!("grid.{field}") };
            let key = match index {
                Some(i) => format!("{table}[{i}]"),
                None => table,
            };
            Error::input(key, e.message)
        })
    }

    /// The problem on one grid: `c` and the disturbance bound evaluated there (or `recorded`).
    #[allow(clippy::too_many_arguments)]
    fn problem_on(
        &self,
        name: &str,
        grid: Grid,
        set: &dyn Shape,
        set_key: &str,
        disturbance: Option<&dyn DisturbanceModel>,
        recorded: Option<DisturbanceBounds>,
        fingerprint: &str,
    ) -> Result<Problem> {
        let scheme = self.scheme.settings().map_err(|e| e.under("scheme"))?;
        let precision = self.precision;
        check_memory(grid.len(), precision)?;
        let disturbance = match (recorded, disturbance) {
            (Some(bounds), _) => bounds,
            (None, None) => DisturbanceBounds::none(),
            (None, Some(model)) => DisturbanceBounds::of(model, &grid).map_err(|e| e.under("disturbance"))?,
        };
        let s = &self.solve;
        let mode = s.mode;
        let (set_values, note) = sample(&grid, set, 0.0, 0.0, mode.set_role(), set_key)?;
        check::positive("solve.horizon", s.horizon)?;
        check::positive("solve.check_every", s.check_every)?;
        if !(s.tolerance.is_finite() && s.tolerance >= 0.0) {
            return Err(Error::input("solve.tolerance", format!("expected a finite number >= 0, got {}", s.tolerance)));
        }
        if s.flip_share.is_some() {
            return Err(Error::input(
                "solve.flip_share",
                "was removed: it let noisy nodes pass the stopping rule, and with them a set still moving. \
                 Delete the key: converging marches with a WENO or ENO stencil now settle through a monotone \
                 finish (solve.finish = \"monotone\", the default), and convergence allows no noise",
            ));
        }
        let band = match s.band {
            Some(width) => {
                check::positive("solve.band", width)?;
                crate::solve::convergence::Band::Value(width)
            }
            None if s.band_cells == 0 => return Err(Error::input("solve.band_cells", "expected at least 1 cell")),
            None => crate::solve::convergence::Band::Cells(s.band_cells),
        };
        if s.infinite_horizon && (!mode.converges() || s.tolerance == 0.0) {
            return Err(Error::input(
                "solve.infinite_horizon",
                format!(
                    "the converged answer needs a converging mode (not reach_set or forward_set) and solve.tolerance > 0; \
                     got mode {} with tolerance {}",
                    mode.name(),
                    s.tolerance
                ),
            ));
        }
        // Forward Euler in Jacobi order is not stable with the high-order stencils: its noise
        // settles, and the finish freezes it, on the optimistic side (quad2d, converged: 7
        // unsafe nodes labelled safe at CFL 0.75, 11 with local steps at CFL 0.5, 43 at 0.75).
        if scheme.time == crate::numerics::time_integration::Integrator::Rk1
            && scheme.spatial != crate::numerics::stencil::Spatial::First
            && mode.converges()
            && s.tolerance > 0.0
        {
            return Err(Error::input(
                "scheme.time",
                format!(
                    "\"rk1\" (forward Euler) with scheme.spatial = \"{}\" settles on the optimistic side of its own \
                     noise (the quad2d example labels unsafe states safe): use \"rk3\" or \"rk2\", \"gauss_seidel\" \
                     with solve.time_steps = \"local\", or scheme.spatial = \"first\"",
                    scheme.spatial.name()
                ),
            ));
        }
        if scheme.time == crate::numerics::time_integration::Integrator::GaussSeidel && s.time_steps != TimeSteps::Local
        {
            return Err(Error::input(
                "scheme.time",
                "\"gauss_seidel\" sweeps reach the same fixed point as a march, but their steps are no time steps: \
                 it needs solve.time_steps = \"local\" (a march to the converged answer); use \"rk3\" for uniform steps",
            ));
        }
        if s.time_steps == TimeSteps::Local {
            // Pseudo-time reaches the fixed point, the tube for an unbounded horizon: a tube
            // asked for at a finite horizon would get another one (x' = x + u: the 2-s reach
            // tube is |x| <= 0.878, the converged one |x| < 1).
            let tube = mode.clips() || mode == Mode::ReachAvoid;
            if tube && !s.infinite_horizon && mode.converges() {
                return Err(Error::input(
                    "solve.time_steps",
                    format!(
                        "\"local\" steps march pseudo-time to a fixed point, the converged {} (an unbounded horizon), not \
                         the tube at solve.horizon = {}: use uniform steps for a finite-horizon tube, or set \
                         solve.infinite_horizon = true to ask for the converged one",
                        mode.set_words(),
                        s.horizon
                    ),
                ));
            }
            if !mode.converges() || s.tolerance == 0.0 {
                return Err(Error::input(
                    "solve.time_steps",
                    "\"local\" steps only reach a converged result: it needs a converging mode (not reach_set or \
                     forward_set) and solve.tolerance > 0",
                ));
            }
            if scheme.dissipation != crate::numerics::scheme::DissipationKind::Local {
                return Err(Error::input(
                    "solve.time_steps",
                    "\"local\" steps need scheme.dissipation = \"local\" (each node's step is bounded by its own coefficients)",
                ));
            }
        }
        let max_c = set_values.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let value_cap = match (mode, s.value_cap) {
            // The discrete scheme is not cap-invariant (see `value_cap` above): a cap below the
            // largest c on the grid is refused.
            (Mode::Viability, Some(cap)) if !(cap.is_finite() && cap >= max_c && cap > 0.0) => {
                return Err(Error::input(
                    "solve.value_cap",
                    format!(
                        "expected a cap of at least {}, the largest c on the grid (lower caps move the computed \
                         set: on the double integrator caps of 0.1 to 0.005 labelled 7 to 387 unsafe nodes safe); \
                         got {cap}",
                        max_c.max(f64::MIN_POSITIVE)
                    ),
                ))
            }
            (Mode::Viability, Some(cap)) => Some(cap),
            (Mode::Viability, None) if max_c > 0.0 => Some(max_c),
            (Mode::Viability, None) => None,
            (_, Some(_)) => return Err(Error::input("solve.value_cap", "only viability mode clips values")),
            (_, None) => None,
        };
        let value_floor = match (mode, s.value_floor) {
            (Mode::Viability, Some(beta)) => {
                let step = largest_cell_step(&grid, &set_values);
                let least = FLOOR_CELLS * step;
                // The limit as printed is accepted: `step` carries rounding (0.015 computes as
                // 0.01500000000000001), and 16 cells is a measured margin, not an exact edge.
                if !(beta.is_finite() && beta >= least * (1.0 - 1e-9) && beta > 0.0) {
                    return Err(Error::input(
                        "solve.value_floor",
                        format!(
                            "expected a floor depth of at least {least:.4} ({FLOOR_CELLS} cells of c's steepest \
                             one-cell step, {step:.4}): a floor nearer zero moves the computed set's boundary; got {beta}"
                        ),
                    ));
                }
                Some(beta)
            }
            (_, Some(_)) => return Err(Error::input("solve.value_floor", "only viability mode clips values")),
            (_, None) => None,
        };
        let active_set = match (s.active_set, s.active_threshold) {
            (false, _) => ActiveSet::Off,
            (true, None) => ActiveSet::Auto,
            (true, Some(t)) if t.is_finite() && t >= 0.0 => ActiveSet::Threshold(t),
            (true, Some(t)) => {
                return Err(Error::input("solve.active_threshold", format!("expected a finite number >= 0, got {t}")))
            }
        };
        let problem = Problem {
            name: name.to_string(),
            grid,
            mode,
            scheme,
            stop: StopRule {
                horizon: s.horizon,
                check_every: s.check_every,
                tolerance: s.tolerance,
                finish: match s.finish {
                    crate::app::config::FinishConfig::Monotone => crate::solve::problem::Finish::Monotone,
                    crate::app::config::FinishConfig::None => crate::solve::problem::Finish::Off,
                },
                band,
                time_steps: s.time_steps,
                active_set,
                infinite_horizon: s.infinite_horizon,
                stop_when_empty: false,
                exit_margin: None,
            },
            precision,
            disturbance,
            set_values,
            value_cap,
            value_floor,
            obstacle_values: None,
            time_varying: None,
            sampled: vec![note],
            fingerprint: fingerprint.to_string(),
            save_times: s.save_times.clone(),
        };
        Ok(problem)
    }

    /// What of the problem changes with time, with the settings a time-varying problem
    /// refuses (each of them rests on a time-invariant fixed point).
    fn time_varying(
        &self,
        system: &System,
        set: &dyn Shape,
        obstacle: Option<&dyn Shape>,
    ) -> Result<Option<TimeVarying>> {
        let mode = self.solve.mode;
        let moving = |shape: &dyn Shape, key: &str| -> Result<Option<Arc<dyn Shape>>> {
            if shape.time_rate() == 0.0 {
                return Ok(None);
            }
            if !shape.time_rate().is_finite() {
                return Err(Error::input(key, "how fast this shape moves cannot be bounded"));
            }
            if mode.forward() && key == mode.set_key() {
                return Err(Error::input(
                    key,
                    "a forward set starts from its initial set at t = 0: the initial set cannot move",
                ));
            }
            // The march keeps its own copy: a round trip through the shape's config form (TOML,
            // which keeps infinite bounds; JSON would turn them into nulls).
            let text = toml::Value::try_from(shape).map_err(|e| Error::input(key, e.to_string()))?;
            let copy: Box<dyn Shape> =
                text.try_into().map_err(|e: toml::de::Error| Error::input(key, e.to_string()))?;
            Ok(Some(Arc::from(copy)))
        };
        let tv = TimeVarying {
            dynamics: system.time_varying(),
            set: moving(set, mode.set_key())?,
            obstacle: match obstacle {
                Some(o) => moving(o, "obstacle")?,
                None => None,
            },
        };
        if !tv.dynamics && tv.set.is_none() && tv.obstacle.is_none() {
            return Ok(None);
        }
        let s = &self.solve;
        let why = "a time-varying problem has no fixed point to converge to";
        let refuse = |key: &str, what: &str| Err(Error::input(key, format!("{what}: {why}")));
        if !s.refine.is_empty() {
            return refuse("solve.refine", "coarse-to-fine levels hand on a converged coarse value");
        }
        if s.time_steps == TimeSteps::Local {
            return refuse("solve.time_steps", "\"local\" steps march pseudo-time to a fixed point");
        }
        if s.value_floor.is_some() {
            return refuse("solve.value_floor", "a floor is exact only for a time-invariant viability kernel");
        }
        if s.infinite_horizon {
            return refuse("solve.infinite_horizon", "the converged answer is a fixed point");
        }
        Ok(Some(tv))
    }
}

/// How many of `c`'s one-cell steps a value floor must lie below zero. Measured on the double
/// integrator (201², WENO5/RK3, c one cell step 0.015): floors 1, 2, 4 and 8 cells deep
/// changed 212, 102, 32 and 4 of the 40,401 labels (all safe → unsafe there), 16 cells none;
/// on the quadrotor's lateral subsystem (33⁴) floors of 0.1 and 0.2 (under one cell of `vx`)
/// changed 0.8 % and 0.1 %, some of them unsafe → safe. So: 16 cells of the steepest axis.
pub const FLOOR_CELLS: f64 = 16.0;

/// The largest change of `c` between neighbouring nodes along any axis: one cell's worth of
/// value where `c` is steepest.
fn largest_cell_step(grid: &Grid, c: &[f64]) -> f64 {
    use rayon::prelude::*;
    (0..grid.ndim())
        .map(|k| {
            let (len, stride) = (grid.shape()[k], grid.strides()[k]);
            (0..c.len())
                .into_par_iter()
                .filter(|n| (n / stride) % len + 1 < len)
                .map(|n| (c[n + stride] - c[n]).abs())
                .filter(|d| d.is_finite())
                .reduce(|| 0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

/// A short, stable name for `text` (64-bit FNV-1a in hex): the same on every machine and run.
fn fingerprint(text: &str) -> String {
    let hash = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3));
    format!("{hash:016x}")
}

/// One problem of a config: its model, its coarser refinement levels and the problem on the
/// config's grid.
#[derive(Debug, Clone)]
pub struct Job {
    pub system: System,
    /// The subsystem this job solves, for decomposed models.
    pub subsystem: Option<crate::model::dynamics::Subsystem>,
    /// Coarser levels, coarsest first (none without `solve.refine`).
    pub coarse: Vec<Problem>,
    /// The problem on the config's grid.
    pub fine: Problem,
}

impl Job {
    /// From every level, coarsest first; the last is the config's grid.
    pub fn new(
        system: System,
        subsystem: Option<crate::model::dynamics::Subsystem>,
        mut levels: Vec<Problem>,
    ) -> Result<Job> {
        let fine = levels.pop().ok_or_else(|| Error::input("grid.shape", "expected a grid to solve on"))?;
        Ok(Job { system, subsystem, coarse: levels, fine })
    }

    /// The problem on the config's grid.
    pub fn fine(&self) -> &Problem {
        &self.fine
    }

    /// Every level, coarsest first; the last is [`Job::fine`].
    pub fn levels(&self) -> impl Iterator<Item = &Problem> {
        self.coarse.iter().chain(std::iter::once(&self.fine))
    }
}

/// Refuses grids whose working arrays would not fit in memory.
fn check_memory(nodes: usize, precision: Precision) -> Result<()> {
    let word = match precision {
        Precision::F64 => 8,
        Precision::F32 => 4,
    };
    // The march keeps V, two stage buffers, a convergence snapshot and the floor, plus c in f64.
    let need = nodes as f64 * (5 * word + 8) as f64;
    let available = available_memory().unwrap_or(16.0 * (1u64 << 30) as f64);
    if need > 0.8 * available {
        return Err(Error::input(
            "grid.shape",
            format!(
                "{nodes} nodes need about {:.1} GiB, more than this machine has available ({:.1} GiB); use a coarser grid",
                need / (1u64 << 30) as f64,
                available / (1u64 << 30) as f64
            ),
        ));
    }
    Ok(())
}

fn available_memory() -> Option<f64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = info.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}
