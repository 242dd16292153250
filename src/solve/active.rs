//! Where the active set is decided: which tiles a converging viability march computes.
//!
//! A tile stays on while a node in it moved by more than the threshold in the last step,
//! grown by the stencil reach; frozen tiles are not computed and hold the same values in all
//! three Runge–Kutta buffers. The step that reaches each convergence check computes every
//! node (a *sweep*): it wakes tiles that started moving again, and each tile that was frozen
//! before it enters the band test with what it would have moved over the check at the
//! sweep's rate, so convergence is held to the full march's standard.
//!
//! Only viability marches use it: a frozen node misses motion below the threshold, which
//! lowers viability values (a set too large by at most that motion) and would leave an avoid
//! tube too small at a finite horizon, where nothing checks it. A viability march that ends
//! unconverged says so in its outcome (`active_set_unconverged`).

use crate::numerics::grid::Grid;
use crate::numerics::scalar::Real;
use crate::numerics::stencil::GHOST;
use crate::numerics::tiles::Tiles;
use crate::solve::problem::{ActiveSet, Mode, Problem};
use rayon::prelude::*;

/// The per-step threshold `problem` asks for, or `None` for the full march. `time_step` is
/// the uniform CFL step. The auto threshold spreads a tenth of the tolerance over the whole
/// horizon: a tile that slow could not move by that much in all the steps the march may take,
/// so the motion frozen tiles hide stays below a tenth of the tolerance over any window of
/// checks. (It once spread it over one check: frozen tiles then held 10⁻³ of unseen motion
/// per check, which no longer settled, and a window of many checks summed it past the
/// tolerance.)
pub(crate) fn threshold(problem: &Problem, time_step: f64) -> Option<f64> {
    let stop = &problem.stop;
    // Active sets freeze what stopped moving toward a fixed point: a time-varying problem
    // has none, and marches every node.
    if problem.mode != Mode::Viability || stop.tolerance <= 0.0 || problem.time_varying.is_some() {
        return None;
    }
    match stop.active_set {
        ActiveSet::Off => None,
        ActiveSet::Threshold(t) => Some(t),
        ActiveSet::Auto => Some(0.1 * stop.tolerance * time_step / stop.horizon.max(stop.check_every)),
    }
}

/// The active set of one march.
pub(crate) struct ActiveTiles {
    threshold: f64,
    /// Tiles the next step computes.
    on: Vec<bool>,
    /// Tiles the last step computed: the others hold the same values in all three buffers.
    was_on: Vec<bool>,
    /// Per tile, how far the last step moved it (written by the kernel's final stage).
    change: Vec<f64>,
    moved: Vec<bool>,
    /// Per tile frozen before the last sweep: its sweep motion times the steps of a check.
    projected: Vec<f64>,
    /// Whether the last step was a sweep (then `projected` is current).
    swept: bool,
}

impl ActiveTiles {
    /// Every tile on, or — for a start that differs from a fixed point only at the nodes
    /// marked in `changed` — the tiles holding those nodes, grown by the stencil reach.
    pub fn new(tiles: &Tiles, grid: &Grid, threshold: f64, changed: Option<&[bool]>) -> Self {
        let on = match changed {
            Some(changed) if changed.len() == grid.len() => {
                let mut marked = vec![false; tiles.len()];
                for n in (0..changed.len()).filter(|&n| changed[n]) {
                    marked[tiles.of_node(n)] = true;
                }
                let mut on = vec![false; tiles.len()];
                tiles.dilate(&marked, GHOST, &mut on);
                on
            }
            _ => vec![true; tiles.len()],
        };
        ActiveTiles {
            threshold,
            on,
            // Nothing is known to be in sync yet: the first step's frozen tiles are copied.
            was_on: vec![true; tiles.len()],
            change: vec![0.0; tiles.len()],
            moved: vec![false; tiles.len()],
            projected: vec![0.0; tiles.len()],
            swept: false,
        }
    }

    /// Readies a step: for a sweep nothing (every tile is computed); otherwise copies the
    /// tiles that froze into the stage buffers. Returns the tiles to compute (`None`: all)
    /// and where the final stage writes each tile's motion.
    pub fn begin<T: Real>(
        &mut self,
        tiles: &Tiles,
        sweep: bool,
        v: &[T],
        s1: &mut [T],
        s2: &mut [T],
    ) -> (Option<&[bool]>, &mut [f64]) {
        if !sweep {
            let (n, per_row) = (tiles.row_len, tiles.per_row);
            let (on, was_on) = (&self.on, &self.was_on);
            s1.par_chunks_mut(n).zip(s2.par_chunks_mut(n)).enumerate().for_each(|(r, (a, b))| {
                for t in (0..per_row).filter(|t| was_on[r * per_row + t] && !on[r * per_row + t]) {
                    let (lo, hi) = tiles.segment(t);
                    a[lo..hi].copy_from_slice(&v[r * n + lo..r * n + hi]);
                    b[lo..hi].copy_from_slice(&v[r * n + lo..r * n + hi]);
                }
            });
        }
        ((!sweep).then_some(self.on.as_slice()), &mut self.change)
    }

    /// After a step: the next step's tiles, and after a sweep the frozen tiles' projected
    /// motion over a check of `steps_per_check` steps.
    pub fn end(&mut self, tiles: &Tiles, sweep: bool, steps_per_check: f64) {
        let threshold = self.threshold;
        self.moved.par_iter_mut().zip(&self.change).for_each(|(m, c)| *m = *c > threshold);
        if sweep {
            self.projected.par_iter_mut().zip(&self.change).zip(&self.on).for_each(|((p, c), on)| {
                *p = if *on { 0.0 } else { c * steps_per_check };
            });
            self.was_on.fill(true);
        } else {
            self.was_on.copy_from_slice(&self.on);
        }
        self.swept = sweep;
        tiles.dilate(&self.moved, GHOST, &mut self.on);
    }

    /// The motion the last sweep found in tiles that were frozen, per tile, for the band test.
    pub fn unseen_motion(&self) -> Option<&[f64]> {
        self.swept.then_some(self.projected.as_slice())
    }
}
