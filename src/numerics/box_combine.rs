//! The fused kernel's last part for box input sets, a few nodes at a time: from the upwind
//! derivatives and the model's row terms to the stage's new values, with every
//! intermediate in registers.
//!
//! It computes exactly what the general row passes compute (`Operator::combine`: the drift
//! term, `hamiltonian_row`'s input terms and box dissipation, the source, the clip and the
//! stage combination), node by node in the same order of operations, so its values are
//! bit-for-bit theirs (tested). The general passes make about thirty sweeps over a row's
//! scratch arrays; these nodes are read once and written once.

use crate::model::dynamics::RowTerms;
use crate::numerics::field::NodeBoxes;
use crate::numerics::grid::MAX_DIM;
use crate::numerics::hamiltonian::Players;
use crate::numerics::hamiltonian_row::Sparsity;
use crate::numerics::kernel::Stage;
use crate::numerics::scalar::Real;

/// Nodes computed together: one AVX-512 vector of f64.
const LANES: usize = 8;

/// One span of a row, with everything its nodes read.
pub(crate) struct BoxCombine<'a, T> {
    /// The model's terms along the span (`rows.len` is the span's length).
    pub rows: &'a RowTerms,
    /// `D⁻` and `D⁺` per axis along the span.
    pub left: &'a [Vec<T>],
    pub right: &'a [Vec<T>],
    pub sparsity: &'a Sparsity,
    pub players: Players,
    /// The control box's `lo` and `hi`.
    pub control: (&'a [f64], &'a [f64]),
    /// The disturbance box (with per-node bounds, a box holding them all).
    pub disturbance: (&'a [f64], &'a [f64]),
    pub node_boxes: Option<&'a NodeBoxes>,
    /// Global Lax–Friedrichs coefficients per axis; `None`: local, from the boxes.
    pub alpha: Option<&'a [f64]>,
    pub source: Option<&'a [f64]>,
    pub clip_nonpositive: bool,
    /// The flat index of the span's first node.
    pub start: usize,
    pub stage: &'a Stage<'a, T>,
}

impl<T: Real> BoxCombine<'_, T> {
    /// Writes the span's new values into `out` (the span's own slice).
    #[inline(always)]
    pub fn run(&self, out: &mut [T]) {
        let n = out.len();
        let mut i = 0;
        while i + LANES <= n {
            self.lanes::<LANES>(i, &mut out[i..i + LANES]);
            i += LANES;
        }
        while i < n {
            self.lanes::<1>(i, &mut out[i..i + 1]);
            i += 1;
        }
    }

    /// Nodes `i0..i0 + W` of the span.
    #[inline(always)]
    fn lanes<const W: usize>(&self, i0: usize, out: &mut [T]) {
        let rows = self.rows;
        let crate::model::dynamics::Dims { state: d, control: m, disturbance: q } = rows.dims;
        let mut p = [[0.0f64; W]; MAX_DIM];
        let mut jump = [[0.0f64; W]; MAX_DIM];
        let mut rate = [0.0f64; W];
        // The drift term p̄_k·f0_k and (global) α_k·(p⁺_k − p⁻_k)/2, axis by axis.
        for k in 0..d {
            let (l, r, f0) = (&self.left[k][i0..i0 + W], &self.right[k][i0..i0 + W], lanes::<W>(rows.f0(k), i0));
            let a = self.alpha.map_or(0.0, |alpha| alpha[k]);
            for i in 0..W {
                let (l, r) = (l[i].to_f64_lossy(), r[i].to_f64_lossy());
                let (pk, jk) = (0.5 * (l + r), 0.5 * (r - l));
                p[k][i] = pk;
                jump[k][i] = jk;
                rate[i] += f0[i] * pk + a * jk;
            }
        }
        // The input terms `ext_{w ∈ box} (Mᵀp)_j w_j`, control then disturbance.
        let (ul, uh) = self.control;
        for j in 0..m {
            let c = column(&p, d, (&rows.g, &self.sparsity.g, m), j, rows.len, i0);
            for i in 0..W {
                rate[i] += self.players.control.pick(c[i] * ul[j], c[i] * uh[j]);
            }
        }
        let (dl, dh) = self.disturbance;
        for j in 0..q {
            let c = column(&p, d, (&rows.h, &self.sparsity.h, q), j, rows.len, i0);
            let goal = self.players.disturbance;
            match self.node_boxes {
                Some(boxes) => {
                    let (l, h) = boxes.rows(j, self.start + i0, W);
                    for i in 0..W {
                        rate[i] += goal.pick(c[i] * l[i], c[i] * h[i]);
                    }
                }
                None => {
                    for i in 0..W {
                        rate[i] += goal.pick(c[i] * dl[j], c[i] * dh[j]);
                    }
                }
            }
        }
        if self.alpha.is_none() {
            // Local dissipation: α_k = max(|up|, |down|) over the ends of f_k's range,
            // `up = f0 + σ(g_k) + σ(h_k)`, `down = −f0 + σ(−g_k) + σ(−h_k)`.
            let mut dissipation = [0.0f64; W];
            for k in 0..d {
                let (mut up, mut down) = (lanes::<W>(rows.f0(k), i0), [0.0f64; W]);
                for i in 0..W {
                    down[i] = -up[i];
                }
                for j in 0..m {
                    if self.sparsity.g[k * m + j] {
                        let r = lanes::<W>(rows.g(k, j), i0);
                        widen(&mut up, &mut down, &r, &[ul[j]; W], &[uh[j]; W]);
                    }
                }
                for j in 0..q {
                    if self.sparsity.h[k * q + j] {
                        let r = lanes::<W>(rows.h(k, j), i0);
                        match self.node_boxes {
                            Some(boxes) => {
                                let (l, h) = boxes.rows(j, self.start + i0, W);
                                widen(&mut up, &mut down, &r, &lanes::<W>(l, 0), &lanes::<W>(h, 0));
                            }
                            None => widen(&mut up, &mut down, &r, &[dl[j]; W], &[dh[j]; W]),
                        }
                    }
                }
                for i in 0..W {
                    dissipation[i] += up[i].abs().max(down[i].abs()) * jump[k][i];
                }
            }
            for i in 0..W {
                rate[i] += dissipation[i];
            }
        }
        let g0 = self.start + i0;
        if let Some(source) = self.source {
            for i in 0..W {
                rate[i] += source[g0 + i];
            }
        }
        if self.clip_nonpositive {
            for r in rate.iter_mut() {
                if *r > 0.0 {
                    *r = 0.0;
                }
            }
        }
        self.update(g0, &rate, out);
    }

    /// The stage combination `keep·base + (1 − keep)·(src + dt·L)` and its clips.
    #[inline(always)]
    fn update<const W: usize>(&self, g0: usize, rate: &[f64; W], out: &mut [T]) {
        let stage = self.stage;
        let one_minus_keep = T::one() - stage.keep;
        let (src, base) = (&stage.src[g0..g0 + W], &stage.base[g0..g0 + W]);
        let mut value = [T::zero(); W];
        match stage.ratios {
            None => {
                for i in 0..W {
                    value[i] = stage.keep * base[i] + one_minus_keep * (src[i] + stage.dt * T::from_f64(rate[i]));
                }
            }
            Some(ratios) => {
                let ratios = &ratios[g0..g0 + W];
                for i in 0..W {
                    let step = stage.dt * ratios[i] * T::from_f64(rate[i]);
                    value[i] = stage.keep * base[i] + one_minus_keep * (src[i] + step);
                }
            }
        }
        match (stage.floor, stage.ceiling) {
            (None, None) => out[..W].copy_from_slice(&value),
            (floor, ceiling) => {
                for i in 0..W {
                    let mut v = value[i];
                    // `<` rather than `max`: a NaN must survive the floor so the march reports it.
                    if let Some(floor) = floor {
                        if v < floor[g0 + i] {
                            v = floor[g0 + i];
                        }
                    }
                    if let Some(ceiling) = ceiling {
                        if v > ceiling[g0 + i] {
                            v = ceiling[g0 + i];
                        }
                    }
                    if v > stage.cap {
                        v = stage.cap;
                    }
                    out[i] = v;
                }
            }
        }
    }
}

/// `W` values of `row` from `i0`.
#[inline(always)]
fn lanes<const W: usize>(row: &[f64], i0: usize) -> [f64; W] {
    let row = &row[i0..i0 + W];
    let mut v = [0.0; W];
    v.copy_from_slice(row);
    v
}

/// `c_j = Σ_k M_kj·p_k` over the structural non-zeros of the `cols`-column term matrix
/// `mat` (rows of `len` nodes), for the lanes at `i0`.
#[inline(always)]
fn column<const W: usize>(
    p: &[[f64; W]; MAX_DIM],
    d: usize,
    (mat, nonzero, cols): (&[f64], &[bool], usize),
    j: usize,
    len: usize,
    i0: usize,
) -> [f64; W] {
    let mut c = [0.0f64; W];
    for (k, pk) in p.iter().enumerate().take(d) {
        if nonzero[k * cols + j] {
            let e = lanes::<W>(&mat[(k * cols + j) * len..], i0);
            for i in 0..W {
                c[i] += e[i] * pk[i];
            }
        }
    }
    c
}

/// `up += max(r·lo, r·hi)`, `down += max(−r·lo, −r·hi)`: one input's share of the ends of
/// `f_k`'s range over its box.
#[inline(always)]
fn widen<const W: usize>(up: &mut [f64; W], down: &mut [f64; W], r: &[f64; W], lo: &[f64; W], hi: &[f64; W]) {
    for i in 0..W {
        let (a, b) = (r[i] * lo[i], r[i] * hi[i]);
        up[i] += if a > b { a } else { b };
        down[i] += if -a > -b { -a } else { -b };
    }
}
