//! The fused Lax–Friedrichs Runge–Kutta stage: one parallel pass over the grid that
//! computes upwind derivatives along every axis, the Hamiltonian, the dissipation and the
//! stage combination, writing each node once.
//!
//! Work is organised by *rows* (lines along the last, contiguous axis): a row's neighbours
//! along any axis are again contiguous rows, so every stencil is elementwise code over
//! slices. Ghost rows are materialised only at non-periodic faces.

use crate::boundary::Boundary;
use crate::dynamics::{AffineTerms, Dynamics};
use crate::grid::{Grid, MAX_DIM};
use crate::hamiltonian::{hamiltonian, partial_bounds, Players};
use crate::scalar::Real;
use crate::sets::SetShape;
use crate::stencil::{Spatial, Window, GHOST};
use rayon::prelude::*;

/// Lax–Friedrichs dissipation coefficients.
#[derive(Debug, Clone)]
pub(crate) enum Dissipation {
    /// One `α_k` per axis, the maximum over the grid.
    Global(Vec<f64>),
    /// `α_k(x)` at every node, from the model's bounds there.
    Local,
}

/// Everything a stage needs that does not change between stages.
pub(crate) struct Operator<'a, D: Dynamics> {
    pub grid: &'a Grid,
    pub model: &'a D,
    pub control: &'a SetShape,
    pub disturbance: &'a SetShape,
    pub players: Players,
    pub spatial: Spatial,
    pub boundary: Boundary,
    pub dissipation: Dissipation,
    /// Tubes clip the rate at zero (`min(0, H)`): the set only grows.
    pub clip_nonpositive: bool,
}

/// One Runge–Kutta stage in Shu–Osher form:
/// `out = keep·base + (1 − keep)·(src + dt·L(src))`, then `out = max(out, floor)`.
pub(crate) struct Stage<'b, T> {
    pub src: &'b [T],
    pub base: &'b [T],
    pub keep: T,
    pub dt: T,
    pub floor: Option<&'b [T]>,
}

struct Scratch<T> {
    padded: Vec<T>,
    ghosts: Vec<Vec<T>>,
    left: Vec<Vec<T>>,
    right: Vec<Vec<T>>,
    terms: AffineTerms,
    x: Vec<f64>,
}

impl<D: Dynamics> Operator<'_, D> {
    /// Runs one stage over the whole grid (parallel over blocks of rows).
    pub fn stage<T: Real>(&self, stage: &Stage<T>, out: &mut [T]) {
        let d = self.grid.ndim();
        let row_len = self.grid.shape()[d - 1];
        let rows = self.grid.len() / row_len;
        let blocks = rayon::current_num_threads() * 16;
        let rows_per_block = rows.div_ceil(blocks).max(1);
        out.par_chunks_mut(rows_per_block * row_len).enumerate().for_each_init(
            || self.scratch(row_len),
            |scratch, (b, block)| {
                for (j, out_row) in block.chunks_exact_mut(row_len).enumerate() {
                    self.row(b * rows_per_block + j, stage, scratch, out_row);
                }
            },
        );
    }

    fn scratch<T: Real>(&self, row_len: usize) -> Scratch<T> {
        let d = self.grid.ndim();
        Scratch {
            padded: vec![T::zero(); row_len + 2 * GHOST],
            ghosts: vec![vec![T::zero(); row_len]; 2 * GHOST],
            left: vec![vec![T::zero(); row_len]; d],
            right: vec![vec![T::zero(); row_len]; d],
            terms: AffineTerms::new(self.model.dims()),
            x: vec![0.0; d],
        }
    }

    fn row<T: Real>(&self, r: usize, stage: &Stage<T>, s: &mut Scratch<T>, out: &mut [T]) {
        let g = self.grid;
        let d = g.ndim();
        let shape = g.shape();
        let strides = g.strides();
        let n = shape[d - 1];
        let start = r * n;
        // Multi-index of the row over the leading axes, and their coordinates.
        let mut index = [0usize; MAX_DIM];
        let mut rest = r;
        for k in (0..d - 1).rev() {
            index[k] = rest % shape[k];
            rest /= shape[k];
            s.x[k] = g.coordinate(k, index[k]);
        }
        let src = stage.src;
        for k in 0..d - 1 {
            let (i, len, stride) = (index[k], shape[k], strides[k]);
            let row_at = |j: usize| &src[start - i * stride + j * stride..][..n];
            // Ghost rows for offsets that fall off a non-periodic face.
            if !g.is_periodic(k) {
                for (slot, o) in (-(GHOST as isize)..=GHOST as isize).filter(|o| *o != 0).enumerate() {
                    let j = i as isize + o;
                    if j < 0 {
                        self.boundary.ghost_row(row_at(0), row_at(1), (-j) as usize, &mut s.ghosts[slot]);
                    } else if j >= len as isize {
                        let m = j as usize - (len - 1);
                        self.boundary.ghost_row(row_at(len - 1), row_at(len - 2), m, &mut s.ghosts[slot]);
                    }
                }
            }
            let pick = |o: isize| -> &[T] {
                let j = i as isize + o;
                if (0..len as isize).contains(&j) {
                    row_at(j as usize)
                } else if g.is_periodic(k) {
                    row_at(j.rem_euclid(len as isize) as usize)
                } else {
                    let slot = if o < 0 { (o + GHOST as isize) as usize } else { (o + GHOST as isize - 1) as usize };
                    &s.ghosts[slot][..n]
                }
            };
            let w: Window<T> = [pick(-3), pick(-2), pick(-1), pick(0), pick(1), pick(2), pick(3)];
            let inv_dx = T::from_f64(1.0 / g.spacing()[k]);
            self.spatial.apply(&w, inv_dx, &mut s.left[k], &mut s.right[k]);
        }
        // The contiguous axis: pad the row itself.
        {
            let k = d - 1;
            let row = &src[start..start + n];
            let p = &mut s.padded;
            p[GHOST..GHOST + n].copy_from_slice(row);
            for m in 1..=GHOST {
                if g.is_periodic(k) {
                    p[GHOST - m] = row[(n - m % n) % n];
                    p[GHOST + n - 1 + m] = row[(m - 1) % n];
                } else {
                    let mm = T::from_f64(m as f64);
                    p[GHOST - m] = self.boundary.ghost(row[0], row[1], mm);
                    p[GHOST + n - 1 + m] = self.boundary.ghost(row[n - 1], row[n - 2], mm);
                }
            }
            let p = &s.padded;
            let w: Window<T> = [&p[0..], &p[1..], &p[2..], &p[3..], &p[4..], &p[5..], &p[6..]];
            let inv_dx = T::from_f64(1.0 / g.spacing()[k]);
            self.spatial.apply(&w, inv_dx, &mut s.left[k], &mut s.right[k]);
        }
        self.combine(start, stage, s, out);
    }

    /// Hamiltonian, dissipation and the stage update for every node of a row.
    #[inline]
    fn combine<T: Real>(&self, start: usize, stage: &Stage<T>, s: &mut Scratch<T>, out: &mut [T]) {
        let g = self.grid;
        let d = g.ndim();
        let n = out.len();
        let one_minus_keep = T::one() - stage.keep;
        let mut p = [0.0; MAX_DIM];
        let mut jump = [0.0; MAX_DIM];
        let mut alpha = [0.0; MAX_DIM];
        if let Dissipation::Global(a) = &self.dissipation {
            alpha[..d].copy_from_slice(a);
        }
        for i in 0..n {
            s.x[d - 1] = g.coordinate(d - 1, i);
            for k in 0..d {
                let (l, r) = (s.left[k][i].to_f64_lossy(), s.right[k][i].to_f64_lossy());
                p[k] = 0.5 * (l + r);
                jump[k] = 0.5 * (r - l);
            }
            s.terms.clear();
            self.model.affine(&s.x, &mut s.terms);
            let h = hamiltonian(&s.terms, &p[..d], self.control, self.disturbance, self.players);
            if let Dissipation::Local = self.dissipation {
                partial_bounds(&s.terms, self.control, self.disturbance, &mut alpha[..d]);
            }
            let mut rate = h + (0..d).map(|k| alpha[k] * jump[k]).sum::<f64>();
            if self.clip_nonpositive {
                rate = rate.min(0.0);
            }
            let node = start + i;
            let advanced = stage.src[node] + stage.dt * T::from_f64(rate);
            let mut v = stage.keep * stage.base[node] + one_minus_keep * advanced;
            if let Some(floor) = stage.floor {
                v = v.max(floor[node]);
            }
            out[i] = v;
        }
    }
}
