//! Uniform Cartesian grids in 1–6 dimensions: node coordinates, strides, multilinear
//! interpolation, resampling and node gradients.
//!
//! Convention: a periodic axis excludes `hi` (`x_k = lo + k (hi − lo) / n`); any other axis
//! includes both ends (`x_k = lo + k (hi − lo) / (n − 1)`). Values are stored flat in C order
//! (last axis contiguous).

use crate::error::{check, Error, Result};
use crate::numerics::scalar::Real;
use serde::{Deserialize, Serialize};

/// The largest dimension the engine accepts: O(N^D) memory makes more pointless.
pub const MAX_DIM: usize = 6;
/// Every axis needs room for the widest stencil (WENO5 reads three neighbours).
pub const MIN_NODES: usize = 3;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    lo: Vec<f64>,
    hi: Vec<f64>,
    shape: Vec<usize>,
    periodic: Vec<bool>,
    spacing: Vec<f64>,
    strides: Vec<usize>,
}

impl Grid {
    /// Builds a grid; `periodic_axes` lists axis indices. Errors name `lo`, `hi`, `shape`
    /// or `periodic` (callers re-root them with [`Error::under`]).
    pub fn new(lo: &[f64], hi: &[f64], shape: &[usize], periodic_axes: &[usize]) -> Result<Grid> {
        let d = shape.len();
        if d == 0 || d > MAX_DIM {
            return Err(Error::input("shape", format!("expected 1 to {MAX_DIM} axes, got {d}")));
        }
        check::len("lo", lo.len(), d, "one per axis of `shape`")?;
        check::len("hi", hi.len(), d, "one per axis of `shape`")?;
        check::finite("lo", lo)?;
        check::finite("hi", hi)?;
        for (i, (l, h)) in lo.iter().zip(hi).enumerate() {
            if l >= h {
                return Err(Error::input(format!("hi[{i}]"), format!("expected hi > lo, got lo = {l}, hi = {h}")));
            }
        }
        if let Some(i) = shape.iter().position(|&n| n < MIN_NODES) {
            return Err(Error::input(
                format!("shape[{i}]"),
                format!("expected at least {MIN_NODES} nodes, got {}", shape[i]),
            ));
        }
        shape
            .iter()
            .try_fold(1usize, |acc, &n| acc.checked_mul(n))
            .ok_or_else(|| Error::input("shape", "the number of nodes overflows"))?;
        let mut periodic = vec![false; d];
        for &a in periodic_axes {
            if a >= d {
                return Err(Error::input(
                    "periodic",
                    format!("axis {a} does not exist (the grid has axes 0..{})", d - 1),
                ));
            }
            periodic[a] = true;
        }
        let spacing = (0..d)
            .map(|k| {
                let cells = if periodic[k] { shape[k] } else { shape[k] - 1 };
                (hi[k] - lo[k]) / cells as f64
            })
            .collect();
        let mut strides = vec![1; d];
        for k in (0..d - 1).rev() {
            strides[k] = strides[k + 1] * shape[k + 1];
        }
        Ok(Grid { lo: lo.to_vec(), hi: hi.to_vec(), shape: shape.to_vec(), periodic, spacing, strides })
    }

    pub fn ndim(&self) -> usize {
        self.shape.len()
    }
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }
    pub fn is_empty(&self) -> bool {
        false
    }
    pub fn lo(&self) -> &[f64] {
        &self.lo
    }
    pub fn hi(&self) -> &[f64] {
        &self.hi
    }
    pub fn shape(&self) -> &[usize] {
        &self.shape
    }
    pub fn spacing(&self) -> &[f64] {
        &self.spacing
    }
    pub fn strides(&self) -> &[usize] {
        &self.strides
    }
    pub fn is_periodic(&self, axis: usize) -> bool {
        self.periodic[axis]
    }
    /// Indices of the periodic axes.
    pub fn periodic_axes(&self) -> Vec<usize> {
        (0..self.ndim()).filter(|&k| self.periodic[k]).collect()
    }

    /// Coordinate of node `i` along `axis`.
    #[inline]
    pub fn coordinate(&self, axis: usize, i: usize) -> f64 {
        self.lo[axis] + i as f64 * self.spacing[axis]
    }

    /// All coordinates along `axis`.
    pub fn axis_coordinates(&self, axis: usize) -> Vec<f64> {
        (0..self.shape[axis]).map(|i| self.coordinate(axis, i)).collect()
    }

    /// Multi-index of a flat index.
    pub fn unravel(&self, mut flat: usize, index: &mut [usize]) {
        for k in (0..self.ndim()).rev() {
            index[k] = flat % self.shape[k];
            flat /= self.shape[k];
        }
    }

    /// State at a flat node index.
    pub fn node(&self, flat: usize, x: &mut [f64]) {
        let mut rest = flat;
        for k in (0..self.ndim()).rev() {
            let i = rest % self.shape[k];
            rest /= self.shape[k];
            x[k] = self.coordinate(k, i);
        }
    }

    /// Evaluates `f` at every node (in parallel), in C order.
    pub fn map_nodes<T: Send, F: Fn(&[f64]) -> T + Sync>(&self, f: F) -> Vec<T> {
        use rayon::prelude::*;
        (0..self.len())
            .into_par_iter()
            .map_init(
                || vec![0.0; self.ndim()],
                |x, n| {
                    self.node(n, x);
                    f(x)
                },
            )
            .collect()
    }

    /// Cell index and weight of `x` along `axis`: the point lies between nodes `i` and
    /// `i + 1` (wrapped on periodic axes) at fraction `t`. Off-grid points are clamped to
    /// the boundary on non-periodic axes.
    #[inline]
    fn locate(&self, axis: usize, x: f64) -> (usize, usize, f64) {
        let n = self.shape[axis];
        let s = (x - self.lo[axis]) / self.spacing[axis];
        if self.periodic[axis] {
            let s = s.rem_euclid(n as f64);
            let i = (s.floor() as usize).min(n - 1);
            (i, (i + 1) % n, s - i as f64)
        } else {
            let s = s.clamp(0.0, (n - 1) as f64);
            let i = (s.floor() as usize).min(n - 2);
            (i, i + 1, s - i as f64)
        }
    }

    /// Multilinear interpolation of node values at a point (clamped to the grid).
    pub fn interpolate<T: Real>(&self, values: &[T], x: &[f64]) -> f64 {
        self.interpolate_with(x, |flat| values[flat].to_f64_lossy())
    }

    /// Multilinear interpolation of a function of node indices: the primitive behind
    /// [`Grid::interpolate`] and [`Grid::gradient_at`].
    fn interpolate_with(&self, x: &[f64], value_at: impl Fn(usize) -> f64) -> f64 {
        let d = self.ndim();
        let mut cells = [(0usize, 0usize, 0.0f64); MAX_DIM];
        for k in 0..d {
            cells[k] = self.locate(k, x[k]);
        }
        let mut total = 0.0;
        for corner in 0..(1usize << d) {
            let mut weight = 1.0;
            let mut flat = 0;
            for (k, &(i0, i1, t)) in cells[..d].iter().enumerate() {
                let upper = (corner >> k) & 1 == 1;
                weight *= if upper { t } else { 1.0 - t };
                flat += if upper { i1 } else { i0 } * self.strides[k];
            }
            if weight != 0.0 {
                total += weight * value_at(flat);
            }
        }
        total
    }

    /// The flat indices of the (up to 2^d) corners of the cell holding `x` (clamped).
    pub fn cell_corners(&self, x: &[f64]) -> Vec<usize> {
        let d = self.ndim();
        let cells: Vec<(usize, usize, f64)> = (0..d).map(|k| self.locate(k, x[k])).collect();
        let mut corners: Vec<usize> = (0..(1usize << d))
            .map(|corner| {
                cells
                    .iter()
                    .enumerate()
                    .map(|(k, &(i0, i1, _))| if (corner >> k) & 1 == 1 { i1 } else { i0 } * self.strides[k])
                    .sum()
            })
            .collect();
        corners.sort_unstable();
        corners.dedup();
        corners
    }

    /// Central-difference derivative along `axis` at a node (one-sided at non-periodic ends).
    fn node_derivative<T: Real>(&self, values: &[T], flat: usize, axis: usize) -> f64 {
        let n = self.shape[axis];
        let stride = self.strides[axis];
        let i = (flat / stride) % n;
        let at = |j: usize| values[flat - i * stride + j * stride].to_f64_lossy();
        let h = self.spacing[axis];
        if self.periodic[axis] {
            (at((i + 1) % n) - at((i + n - 1) % n)) / (2.0 * h)
        } else if i == 0 {
            (at(1) - at(0)) / h
        } else if i == n - 1 {
            (at(n - 1) - at(n - 2)) / h
        } else {
            (at(i + 1) - at(i - 1)) / (2.0 * h)
        }
    }

    /// Gradient at a point: node central differences, interpolated multilinearly. This is
    /// the gradient the safety controller uses.
    pub fn gradient_at<T: Real>(&self, values: &[T], x: &[f64], grad: &mut [f64]) {
        for (k, g) in grad.iter_mut().enumerate().take(self.ndim()) {
            *g = self.interpolate_with(x, |flat| self.node_derivative(values, flat, k));
        }
    }

    /// Central-difference gradient at every node, one array per axis.
    pub fn central_gradient<T: Real>(&self, values: &[T]) -> Vec<Vec<f64>> {
        use rayon::prelude::*;
        (0..self.ndim())
            .map(|k| (0..self.len()).into_par_iter().map(|n| self.node_derivative(values, n, k)).collect())
            .collect()
    }

    /// Upwind (left `D⁻`, right `D⁺`) derivatives along every axis at every node with the
    /// given stencil, one pair of arrays per axis. Ghost values come from `boundary` on
    /// non-periodic axes and wrap on periodic ones, exactly as in the solver.
    pub fn upwind_gradients<T: Real>(
        &self,
        values: &[T],
        spatial: crate::numerics::stencil::Spatial,
        boundary: crate::numerics::boundary::Boundary,
    ) -> Vec<(Vec<T>, Vec<T>)> {
        use crate::numerics::stencil::{Window, GHOST};
        (0..self.ndim())
            .map(|k| {
                let (n, stride) = (self.shape[k], self.strides[k]);
                let (mut left, mut right) = (vec![T::zero(); values.len()], vec![T::zero(); values.len()]);
                let mut padded = vec![T::zero(); n + 2 * GHOST];
                let (mut l, mut r) = (vec![T::zero(); n], vec![T::zero(); n]);
                // Each line along axis k starts at a node whose k-th index is zero.
                for start in (0..values.len()).filter(|&f| (f / stride) % n == 0) {
                    for i in 0..n {
                        padded[GHOST + i] = values[start + i * stride];
                    }
                    for m in 1..=GHOST {
                        let (lo, hi) = if self.periodic[k] {
                            (padded[GHOST + (n - m % n) % n], padded[GHOST + (m - 1) % n])
                        } else {
                            let mm = T::from_f64(m as f64);
                            let at = |i: usize| padded[GHOST + i];
                            (boundary.ghost(at(0), at(1), mm), boundary.ghost(at(n - 1), at(n - 2), mm))
                        };
                        padded[GHOST - m] = lo;
                        padded[GHOST + n - 1 + m] = hi;
                    }
                    let p = &padded;
                    let w: Window<T> = std::array::from_fn(|j| &p[j..]);
                    spatial.apply(&w, T::from_f64(1.0 / self.spacing[k]), &mut l, &mut r);
                    for i in 0..n {
                        left[start + i * stride] = l[i];
                        right[start + i * stride] = r[i];
                    }
                }
                (left, right)
            })
            .collect()
    }

    /// Resamples node values onto `target` by multilinear interpolation (clamped outside).
    pub fn resample<T: Real>(&self, values: &[T], target: &Grid) -> Result<Vec<T>> {
        if target.ndim() != self.ndim() {
            return Err(Error::input(
                "grid",
                format!("cannot resample a {}-D value function onto a {}-D grid", self.ndim(), target.ndim()),
            ));
        }
        Ok(target.map_nodes(|x| T::from_f64(self.interpolate(values, x))))
    }

    /// `mask` grown by `cells` nodes along every axis (a box dilation; periodic axes wrap,
    /// other axes stop at the faces).
    pub fn dilate(&self, mask: &[bool], cells: usize) -> Vec<bool> {
        use rayon::prelude::*;
        let mut out = mask.to_vec();
        for k in 0..self.ndim() {
            let (len, stride, periodic) = (self.shape[k], self.strides[k], self.periodic[k]);
            let current = out.clone();
            out.par_iter_mut().enumerate().filter(|(_, o)| !**o).for_each(|(n, o)| {
                let i = (n / stride) % len;
                let base = n - i * stride;
                *o = (1..=cells as isize).any(|off| {
                    [i as isize - off, i as isize + off].into_iter().any(|j| {
                        let j = if periodic {
                            j.rem_euclid(len as isize)
                        } else if (0..len as isize).contains(&j) {
                            j
                        } else {
                            return false;
                        };
                        current[base + j as usize * stride]
                    })
                });
            });
        }
        out
    }

    /// Whether `inside` holds at some node of the `lo` (`high = false`) or `hi` face of
    /// `axis`; reads only that face's nodes.
    pub fn face_any(&self, axis: usize, high: bool, inside: impl Fn(usize) -> bool + Sync) -> bool {
        use rayon::prelude::*;
        let (len, stride) = (self.shape[axis], self.strides[axis]);
        let i = if high { len - 1 } else { 0 };
        // Face nodes: outer blocks of `len · stride` nodes, each holding `stride` of them.
        (0..self.len() / (len * stride)).into_par_iter().any(|outer| {
            let base = outer * len * stride + i * stride;
            (base..base + stride).any(&inside)
        })
    }

    /// `out[n] = min` of `values` over the node and its `2d` neighbours one cell away along
    /// the axes (wrapped on periodic axes, cut at the faces of the others): the set
    /// `{v ≤ 0}` dilated by one cell along each axis.
    pub fn min_over_neighbours<T: Real>(&self, values: &[T]) -> Vec<T> {
        use rayon::prelude::*;
        let d = self.ndim();
        (0..values.len())
            .into_par_iter()
            .map(|n| {
                let mut m = values[n];
                for k in 0..d {
                    let (len, stride) = (self.shape[k], self.strides[k]);
                    let i = (n / stride) % len;
                    let base = n - i * stride;
                    let below = match (i, self.periodic[k]) {
                        (0, true) => Some(len - 1),
                        (0, false) => None,
                        _ => Some(i - 1),
                    };
                    let above = match (i + 1 == len, self.periodic[k]) {
                        (true, true) => Some(0),
                        (true, false) => None,
                        _ => Some(i + 1),
                    };
                    for j in below.into_iter().chain(above) {
                        m = m.min(values[base + j * stride]);
                    }
                }
                m
            })
            .collect()
    }

    /// The non-periodic axes on which some node where `inside` holds lies on a face.
    pub fn face_axes(&self, inside: impl Fn(usize) -> bool + Sync) -> Vec<usize> {
        use rayon::prelude::*;
        (0..self.ndim())
            .filter(|&k| !self.periodic[k])
            .filter(|&k| {
                let (len, stride) = (self.shape[k], self.strides[k]);
                (0..self.len()).into_par_iter().any(|n| {
                    let i = (n / stride) % len;
                    (i == 0 || i == len - 1) && inside(n)
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faces_and_one_cell_dilation() {
        let g = Grid::new(&[0.0, 0.0], &[1.0, 1.0], &[4, 5], &[1]).unwrap();
        let mut v = vec![1.0f64; 20];
        v[5 + 4] = -1.0; // (1, 4): on the periodic axis's last node, inside the other axis
        assert!(!g.face_any(0, false, |n| v[n] <= 0.0) && !g.face_any(0, true, |n| v[n] <= 0.0));
        let w = g.min_over_neighbours(&v);
        let inside: Vec<usize> = (0..20).filter(|&n| w[n] <= 0.0).collect();
        // (1, 4) and its axis neighbours (0, 4), (2, 4), (1, 3) and (1, 0) (wrapped).
        assert_eq!(inside, vec![4, 5, 8, 9, 14]);
        assert!(g.face_any(0, false, |n| w[n] <= 0.0) && !g.face_any(0, true, |n| w[n] <= 0.0));
    }

    #[test]
    fn periodic_axes_exclude_hi_and_others_include_it() {
        let g = Grid::new(&[0.0, 0.0], &[1.0, 1.0], &[5, 4], &[1]).unwrap();
        assert_eq!(g.axis_coordinates(0), vec![0.0, 0.25, 0.5, 0.75, 1.0]);
        assert_eq!(g.axis_coordinates(1), vec![0.0, 0.25, 0.5, 0.75]);
        assert_eq!(g.strides(), &[4, 1]);
    }

    #[test]
    fn interpolation_reproduces_multilinear_functions() {
        let g = Grid::new(&[-1.0, 0.0, 2.0], &[1.0, 3.0, 4.0], &[5, 7, 4], &[]).unwrap();
        let f = |x: &[f64]| 1.0 + 2.0 * x[0] - x[1] + 0.5 * x[0] * x[1] * x[2];
        let v: Vec<f64> = g.map_nodes(f);
        for p in [[0.13, 1.7, 2.2], [-0.99, 0.01, 3.9], [0.5, 2.5, 3.0]] {
            assert!((g.interpolate(&v, &p) - f(&p)).abs() < 1e-12);
        }
    }

    #[test]
    fn interpolation_wraps_on_periodic_axes() {
        let g = Grid::new(&[0.0], &[1.0], &[4], &[0]).unwrap();
        let v = [0.0, 1.0, 2.0, 3.0];
        // Between the last node (0.75 -> 3) and the first again (1.0 ≡ 0 -> 0).
        assert!((g.interpolate(&v, &[0.875]) - 1.5).abs() < 1e-12);
        assert!((g.interpolate(&v, &[1.25]) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn gradient_at_is_exact_for_linear_functions() {
        let g = Grid::new(&[0.0, 0.0], &[1.0, 2.0], &[11, 21], &[]).unwrap();
        let v: Vec<f64> = g.map_nodes(|x| 3.0 * x[0] - 2.0 * x[1]);
        let mut grad = [0.0; 2];
        g.gradient_at(&v, &[0.33, 1.01], &mut grad);
        assert!((grad[0] - 3.0).abs() < 1e-12 && (grad[1] + 2.0).abs() < 1e-12);
    }

    #[test]
    fn upwind_gradients_match_the_derivative_on_every_axis() {
        use crate::numerics::boundary::Boundary;
        use crate::numerics::stencil::Spatial;
        let tau = std::f64::consts::TAU;
        let g = Grid::new(&[0.0, -1.0], &[tau, 1.0], &[64, 41], &[0]).unwrap();
        let v: Vec<f64> = g.map_nodes(|x| x[0].sin() + x[1] * x[1]);
        let grads = g.upwind_gradients(&v, Spatial::Weno5, Boundary::Extrapolate);
        let mut x = [0.0; 2];
        for n in 0..g.len() {
            g.node(n, &mut x);
            let want = [x[0].cos(), 2.0 * x[1]];
            for k in 0..2 {
                // Linear extrapolation makes the outermost stencils first order on axis 1.
                let tol = if k == 1 && x[1].abs() > 0.85 { 0.2 } else { 1e-4 };
                assert!((grads[k].0[n] - want[k]).abs() < tol, "axis {k} at {x:?}: {}", grads[k].0[n]);
                assert!((grads[k].1[n] - want[k]).abs() < tol, "axis {k} at {x:?}: {}", grads[k].1[n]);
            }
        }
    }

    #[test]
    fn resampling_a_linear_function_is_exact() {
        let a = Grid::new(&[0.0, 0.0], &[1.0, 1.0], &[5, 5], &[]).unwrap();
        let b = Grid::new(&[0.0, 0.0], &[1.0, 1.0], &[9, 13], &[]).unwrap();
        let v: Vec<f64> = a.map_nodes(|x| x[0] + 2.0 * x[1]);
        let w = a.resample(&v, &b).unwrap();
        let exact: Vec<f64> = b.map_nodes(|x| x[0] + 2.0 * x[1]);
        assert!(w.iter().zip(&exact).all(|(p, q)| (p - q).abs() < 1e-12));
    }

    #[test]
    fn bad_grids_name_the_offending_key() {
        assert_eq!(Grid::new(&[0.0], &[0.0], &[5], &[]).unwrap_err().key, "hi[0]");
        assert_eq!(Grid::new(&[0.0], &[1.0], &[2], &[]).unwrap_err().key, "shape[0]");
        assert_eq!(Grid::new(&[0.0, 0.0], &[1.0], &[5, 5], &[]).unwrap_err().key, "hi");
        assert_eq!(Grid::new(&[0.0], &[1.0], &[5], &[3]).unwrap_err().key, "periodic");
        assert_eq!(Grid::new(&[f64::NAN], &[1.0], &[5], &[]).unwrap_err().key, "lo[0]");
    }
}
