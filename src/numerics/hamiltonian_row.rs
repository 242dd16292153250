//! The Hamiltonian along a whole grid row at once, as elementwise loops over
//! structure-of-arrays buffers: the input terms and the local Lax–Friedrichs dissipation
//! the fused kernel adds per node (the pointwise forms are `hamiltonian`).

use crate::model::dynamics::{AffineTerms, RowTerms, MAX_INPUT};
use crate::model::sets::SetShape;
use crate::numerics::field::NodeBoxes;
use crate::numerics::hamiltonian::{partial_bounds, Goal, Players};

/// The input sets and how each player uses them: what the row kernels need besides the
/// model's terms.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Inputs<'a> {
    pub control: &'a SetShape,
    /// With per-node bounds: a box holding them all (what `node_boxes` refines).
    pub disturbance: &'a SetShape,
    pub players: Players,
    /// Per-node disturbance boxes and the flat index of the row's first node.
    pub node_boxes: Option<(&'a NodeBoxes, usize)>,
}

/// Which entries of `G` and `H` are non-zero somewhere on the grid (found by probing every
/// node once), so the row kernels skip the structural zeros.
#[derive(Debug, Clone, PartialEq)]
pub struct Sparsity {
    pub g: Vec<bool>,
    pub h: Vec<bool>,
}

impl Sparsity {
    pub fn empty(dims: crate::model::dynamics::Dims) -> Self {
        Sparsity { g: vec![false; dims.state * dims.control], h: vec![false; dims.state * dims.disturbance] }
    }
    /// Marks the non-zeros of `t`.
    pub fn record(&mut self, t: &AffineTerms) {
        let crate::model::dynamics::Dims { state, control, disturbance } = t.dims;
        for k in 0..state {
            for j in 0..control {
                self.g[k * control + j] |= t.g[k][j] != 0.0;
            }
            for j in 0..disturbance {
                self.h[k * disturbance + j] |= t.h[k][j] != 0.0;
            }
        }
    }
    pub fn union(mut self, other: &Sparsity) -> Self {
        self.g.iter_mut().zip(&other.g).for_each(|(a, b)| *a |= b);
        self.h.iter_mut().zip(&other.h).for_each(|(a, b)| *a |= b);
        self
    }
}

/// Scratch for the row Hamiltonian.
pub(crate) struct RowScratch {
    c: Vec<f64>,
    cs: Vec<f64>,
}

impl RowScratch {
    pub fn new(len: usize) -> Self {
        RowScratch { c: vec![0.0; len], cs: vec![0.0; MAX_INPUT * len] }
    }
}

/// `Σ_j ext_{w_j} (Mᵀp)_j w_j` along a row, added into `out`: the input term of the
/// Hamiltonian for every node at once. `p` holds `p_k` rows of length `len`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn input_term_row(
    entry: impl Fn(usize, usize) -> usize,
    mat: &[f64],
    nonzero: &[bool],
    cols: usize,
    p: &[f64],
    (set, boxes): (&SetShape, Option<(&NodeBoxes, usize)>),
    goal: Goal,
    scratch: &mut RowScratch,
    out: &mut [f64],
) {
    let len = out.len();
    let n = p.len() / len;
    // `c = Σ_k p_k·M_kj` along the row. A macro, not a closure: closures are not inlined
    // into the kernel's AVX builds, and this is the hot loop.
    macro_rules! column {
        ($j:expr, $c:expr) => {{
            let (j, c): (usize, &mut [f64]) = ($j, $c);
            c.fill(0.0);
            for k in 0..n {
                if nonzero[k * cols + j] {
                    let m = &mat[entry(k, j)..][..len];
                    let pk = &p[k * len..][..len];
                    for i in 0..len {
                        c[i] += m[i] * pk[i];
                    }
                }
            }
        }};
    }
    match (set, boxes) {
        (SetShape::Box { .. }, Some((boxes, start))) => {
            for j in 0..cols {
                column!(j, &mut scratch.c);
                let (l, h) = boxes.rows(j, start, len);
                let c = &scratch.c[..len];
                for i in 0..len {
                    out[i] += goal.pick(c[i] * l[i], c[i] * h[i]);
                }
            }
        }
        (SetShape::Box { lo, hi }, None) => {
            for j in 0..cols {
                column!(j, &mut scratch.c);
                let (l, h) = (lo[j], hi[j]);
                let c = &scratch.c[..len];
                for i in 0..len {
                    out[i] += goal.pick(c[i] * l, c[i] * h);
                }
            }
        }
        _ => {
            for j in 0..cols {
                let (head, _) = scratch.cs.split_at_mut((j + 1) * len);
                column!(j, &mut head[j * len..]);
            }
            let mut c = [0.0; MAX_INPUT];
            for i in 0..len {
                for j in 0..cols {
                    c[j] = scratch.cs[j * len + i];
                }
                out[i] += goal.extreme_value(set, &mut c[..cols]);
            }
        }
    }
}

/// Adds the control and disturbance terms of the Hamiltonian along a row to `out` (the
/// drift term `p·f0` is fused into the kernel's derivative loop).
#[inline(always)]
pub(crate) fn add_input_terms_row(
    rows: &RowTerms,
    sparsity: &Sparsity,
    p: &[f64],
    inputs: Inputs,
    scratch: &mut RowScratch,
    out: &mut [f64],
) {
    let Inputs { control, disturbance, players, node_boxes } = inputs;
    let len = rows.len;
    let crate::model::dynamics::Dims { control: m, disturbance: q, .. } = rows.dims;
    let (g, h) = (&rows.g, &rows.h);
    input_term_row(|k, j| (k * m + j) * len, g, &sparsity.g, m, p, (control, None), players.control, scratch, out);
    let d = (disturbance, node_boxes);
    input_term_row(|k, j| (k * q + j) * len, h, &sparsity.h, q, p, d, players.disturbance, scratch, out);
}

/// `Σ_k α_k(x_i)·w_k(i)` along a row: local Lax–Friedrichs dissipation with the exact
/// per-node bounds of [`partial_bounds`], weighted by `w` (the half jumps `(p⁺ − p⁻)/2`).
#[inline(always)]
pub(crate) fn local_dissipation_row(
    rows: &RowTerms,
    sparsity: &Sparsity,
    inputs: Inputs,
    w: &[f64],
    scratch: &mut RowScratch,
    out: &mut [f64],
) {
    let Inputs { control, disturbance, node_boxes, .. } = inputs;
    if let (SetShape::Box { lo: ul, hi: uh }, SetShape::Box { lo: dl, hi: dh }) = (control, disturbance) {
        return local_dissipation_row_boxes(rows, sparsity, (ul, uh), (dl, dh), node_boxes, w, scratch, out);
    }
    let len = rows.len;
    let dims = rows.dims;
    let n = dims.state;
    let mut t = AffineTerms::new(dims);
    let mut a = [0.0; crate::numerics::grid::MAX_DIM];
    let mut here_box = disturbance.clone();
    for i in 0..len {
        for k in 0..n {
            t.f0[k] = rows.f0(k)[i];
            for j in 0..dims.control {
                t.g[k][j] = rows.g(k, j)[i];
            }
            for j in 0..dims.disturbance {
                t.h[k][j] = rows.h(k, j)[i];
            }
        }
        match node_boxes {
            Some((boxes, start)) => {
                boxes.write_at(start + i, &mut here_box);
                partial_bounds(&t, control, &here_box, &mut a[..n])
            }
            None => partial_bounds(&t, control, disturbance, &mut a[..n]),
        }
        out[i] = (0..n).map(|k| a[k] * w[k * len + i]).sum();
    }
}

/// The same for box sets, as elementwise loops: for a row `r` of `G` (or `H`),
/// `r·u` ranges over `[−σ(−r), σ(r)]` with `σ(r) = Σ_j max(r_j lo_j, r_j hi_j)`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn local_dissipation_row_boxes(
    rows: &RowTerms,
    sparsity: &Sparsity,
    (ul, uh): (&[f64], &[f64]),
    (dl, dh): (&[f64], &[f64]),
    node_boxes: Option<(&NodeBoxes, usize)>,
    w: &[f64],
    scratch: &mut RowScratch,
    out: &mut [f64],
) {
    let len = rows.len;
    let crate::model::dynamics::Dims { state: n, control: m, disturbance: q } = rows.dims;
    out[..len].fill(0.0);
    let (up, down) = scratch.cs.split_at_mut(len);
    let (up, down) = (&mut up[..len], &mut down[..len]);
    for k in 0..n {
        let f0 = rows.f0(k);
        let wk = &w[k * len..][..len];
        // up = f0 + σ(g_k) + σ(h_k), down = −f0 + σ(−g_k) + σ(−h_k): the ends of f_k's range.
        for i in 0..len {
            up[i] = f0[i];
            down[i] = -f0[i];
        }
        for (entries, nonzero, cols, lo, hi, per_node) in
            [(&rows.g, &sparsity.g, m, ul, uh, None), (&rows.h, &sparsity.h, q, dl, dh, node_boxes)]
        {
            for j in 0..cols {
                if !nonzero[k * cols + j] {
                    continue;
                }
                let r = &entries[(k * cols + j) * len..][..len];
                match per_node {
                    None => {
                        let (l, h) = (lo[j], hi[j]);
                        for i in 0..len {
                            let (a, b) = (r[i] * l, r[i] * h);
                            up[i] += if a > b { a } else { b };
                            down[i] += if -a > -b { -a } else { -b };
                        }
                    }
                    Some((boxes, start)) => {
                        let (l, h) = boxes.rows(j, start, len);
                        for i in 0..len {
                            let (a, b) = (r[i] * l[i], r[i] * h[i]);
                            up[i] += if a > b { a } else { b };
                            down[i] += if -a > -b { -a } else { -b };
                        }
                    }
                }
            }
        }
        for i in 0..len {
            out[i] += up[i].abs().max(down[i].abs()) * wk[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::dynamics::Dims;
    use crate::numerics::hamiltonian::hamiltonian;

    /// `H(x_i, p_i)` for every node `i` of a row (`p` holds the `p_k` rows), into `out`.
    fn hamiltonian_row(
        rows: &RowTerms,
        sparsity: &Sparsity,
        p: &[f64],
        inputs: Inputs,
        scratch: &mut RowScratch,
        out: &mut [f64],
    ) {
        let len = rows.len;
        out.fill(0.0);
        for k in 0..rows.dims.state {
            let (f, pk) = (rows.f0(k), &p[k * len..][..len]);
            for i in 0..len {
                out[i] += f[i] * pk[i];
            }
        }
        add_input_terms_row(rows, sparsity, p, inputs, scratch, out);
    }

    /// Node `i`'s terms into the row arrays, recorded in the sparsity.
    fn put(rows: &mut RowTerms, sparsity: &mut Sparsity, i: usize, t: &AffineTerms) {
        let dims = rows.dims;
        sparsity.record(t);
        for k in 0..dims.state {
            rows.f0_mut(k)[i] = t.f0[k];
            for j in 0..dims.control {
                rows.g_mut(k, j)[i] = t.g[k][j];
            }
            for j in 0..dims.disturbance {
                rows.h_mut(k, j)[i] = t.h[k][j];
            }
        }
    }

    #[test]
    fn row_hamiltonian_equals_the_pointwise_one() {
        // A model with state-dependent G and H and every set kind.
        let dims = Dims { state: 3, control: 2, disturbance: 2 };
        let len = 7;
        let mut rows = RowTerms::new(dims, len);
        let mut sparsity = Sparsity::empty(dims);
        let terms_at = |i: usize| {
            let mut t = AffineTerms::new(dims);
            let x = i as f64 * 0.3 - 1.0;
            t.f0[..3].copy_from_slice(&[x, 1.0 - x * x, 0.5]);
            t.g[0][0] = x;
            t.g[2][1] = 2.0;
            t.h[1][0] = -x;
            t.h[1][1] = 0.7;
            t
        };
        for i in 0..len {
            put(&mut rows, &mut sparsity, i, &terms_at(i));
        }
        let p: Vec<f64> = (0..3 * len).map(|v| ((v * 37 % 11) as f64 - 5.0) * 0.2).collect();
        let sets = [
            SetShape::Box { lo: vec![-1.0, 0.0], hi: vec![0.5, 2.0] },
            SetShape::Ball { center: vec![0.1, -0.2], radius: 0.8 },
            SetShape::Polytope { dim: 2, vertices: vec![0.0, 0.0, 1.0, 0.0, 0.0, 1.0] },
        ];
        for u in &sets {
            for d in &sets {
                for players in [
                    Players { control: Goal::Minimize, disturbance: Goal::Maximize },
                    Players { control: Goal::Maximize, disturbance: Goal::Minimize },
                ] {
                    let mut out = vec![0.0; len];
                    let inputs = Inputs { control: u, disturbance: d, players, node_boxes: None };
                    hamiltonian_row(&rows, &sparsity, &p, inputs, &mut RowScratch::new(len), &mut out);
                    for i in 0..len {
                        let pi: Vec<f64> = (0..3).map(|k| p[k * len + i]).collect();
                        let want = hamiltonian(&terms_at(i), &pi, u, d, players);
                        assert!((out[i] - want).abs() < 1e-12, "{u:?} {d:?} node {i}: {} vs {want}", out[i]);
                    }
                }
            }
        }
    }

    #[test]
    fn local_dissipation_on_boxes_equals_the_pointwise_bounds() {
        let dims = Dims { state: 2, control: 2, disturbance: 1 };
        let len = 5;
        let mut rows = RowTerms::new(dims, len);
        let mut sparsity = Sparsity::empty(dims);
        for i in 0..len {
            let x = i as f64 - 2.0;
            let mut t = AffineTerms::new(dims);
            t.f0[0] = x;
            t.f0[1] = -0.5;
            t.g[0][1] = x * x - 1.0;
            t.g[1][0] = 2.0;
            t.h[1][0] = x;
            put(&mut rows, &mut sparsity, i, &t);
        }
        let w: Vec<f64> = (0..2 * len).map(|v| 0.1 * v as f64 - 0.3).collect();
        let u = SetShape::Box { lo: vec![-1.0, 0.5], hi: vec![2.0, 1.5] };
        let d = SetShape::Box { lo: vec![-0.2], hi: vec![0.4] };
        let (mut fast, mut slow) = (vec![0.0; len], vec![0.0; len]);
        let players = Players { control: Goal::Minimize, disturbance: Goal::Maximize };
        let boxes = Inputs { control: &u, disturbance: &d, players, node_boxes: None };
        local_dissipation_row(&rows, &sparsity, boxes, &w, &mut RowScratch::new(len), &mut fast);
        // The generic per-node path, reached through polytopes equal to the boxes.
        let as_polytope = |lo: &[f64], hi: &[f64]| {
            let dim = lo.len();
            let vertices = (0..1usize << dim)
                .flat_map(|c| (0..dim).map(move |j| if (c >> j) & 1 == 1 { hi[j] } else { lo[j] }))
                .collect();
            SetShape::Polytope { dim, vertices }
        };
        let (SetShape::Box { lo: ul, hi: uh }, SetShape::Box { lo: dl, hi: dh }) = (&u, &d) else { unreachable!() };
        let (pu, pd) = (as_polytope(ul, uh), as_polytope(dl, dh));
        let polytopes = Inputs { control: &pu, disturbance: &pd, players, node_boxes: None };
        local_dissipation_row(&rows, &sparsity, polytopes, &w, &mut RowScratch::new(len), &mut slow);
        for i in 0..len {
            assert!((fast[i] - slow[i]).abs() < 1e-12, "node {i}: {} vs {}", fast[i], slow[i]);
        }
    }
}
