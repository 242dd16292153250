//! Input sets for controls and disturbances.
//!
//! [`InputSet`] is the config-facing, typetag-registered *data* (`type = "Box"`); it
//! compiles to a [`SetShape`], the closed-form *behaviour* used per grid node. Every set
//! also describes itself as a conic program ([`ConicForm`]) so that Clarabel can compute
//! its support function independently — the general path and the test oracle.

use crate::error::{check, Error, Result};
use serde::{Deserialize, Serialize};
use std::fmt::Debug;

/// A convex, compact set of control or disturbance values.
#[typetag::serde(tag = "type")]
pub trait InputSet: Debug + Send + Sync {
    fn dim(&self) -> usize;
    /// The closed form used in kernels; validates the data (keys relative to the set).
    fn compile(&self) -> Result<SetShape>;
    /// `{u : A u + s = b, s ∈ K}` over variables whose first `dim()` entries are `u`.
    fn conic(&self) -> ConicForm;
    /// A boxed copy (so models holding a set can derive `Clone`).
    fn clone_box(&self) -> Box<dyn InputSet>;
}

impl Clone for Box<dyn InputSet> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

/// Closed-form sets with cheap support functions.
#[derive(Debug, Clone, PartialEq)]
pub enum SetShape {
    Box {
        lo: Vec<f64>,
        hi: Vec<f64>,
    },
    Ball {
        center: Vec<f64>,
        radius: f64,
    },
    /// Convex hull of the vertices (row-major, `dim` columns).
    Polytope {
        dim: usize,
        vertices: Vec<f64>,
    },
}

impl SetShape {
    pub fn dim(&self) -> usize {
        match self {
            SetShape::Box { lo, .. } => lo.len(),
            SetShape::Ball { center, .. } => center.len(),
            SetShape::Polytope { dim, .. } => *dim,
        }
    }

    /// Support function `σ(c) = max_{u ∈ S} c·u`, writing a maximizer into `arg`.
    /// Ties are resolved deterministically: a zero direction component of a box picks the
    /// box centre, a zero direction for a ball picks its centre, and a polytope picks the
    /// lowest-indexed maximizing vertex.
    #[inline]
    pub fn support(&self, c: &[f64], arg: &mut [f64]) -> f64 {
        match self {
            SetShape::Box { lo, hi } => {
                let mut s = 0.0;
                for j in 0..lo.len() {
                    arg[j] = if c[j] > 0.0 {
                        hi[j]
                    } else if c[j] < 0.0 {
                        lo[j]
                    } else {
                        0.5 * (lo[j] + hi[j])
                    };
                    s += c[j] * arg[j];
                }
                s
            }
            SetShape::Ball { center, radius } => {
                let norm = c.iter().map(|v| v * v).sum::<f64>().sqrt();
                let mut s = 0.0;
                for j in 0..center.len() {
                    arg[j] = if norm > 0.0 { center[j] + radius * c[j] / norm } else { center[j] };
                    s += c[j] * arg[j];
                }
                s
            }
            SetShape::Polytope { dim, vertices } => {
                let mut best = f64::NEG_INFINITY;
                let mut best_i = 0;
                for (i, v) in vertices.chunks_exact(*dim).enumerate() {
                    let s: f64 = v.iter().zip(c).map(|(a, b)| a * b).sum();
                    if s > best {
                        best = s;
                        best_i = i;
                    }
                }
                arg[..*dim].copy_from_slice(&vertices[best_i * dim..(best_i + 1) * dim]);
                best
            }
        }
    }

    /// Whether `p` lies in the set, up to `tol` (a polytope asks Clarabel whether `p` is a
    /// convex combination of its vertices).
    pub fn contains(&self, p: &[f64], tol: f64) -> bool {
        match self {
            SetShape::Box { lo, hi } => {
                p.iter().zip(lo.iter().zip(hi)).all(|(v, (l, h))| *v >= l - tol && *v <= h + tol)
            }
            SetShape::Ball { center, radius } => {
                p.iter().zip(center).map(|(a, c)| (a - c).powi(2)).sum::<f64>().sqrt() <= radius + tol
            }
            SetShape::Polytope { dim, vertices } => in_hull(*dim, vertices, p, tol),
        }
    }

    /// Support value only, without the maximizer.
    #[inline]
    pub fn support_value(&self, c: &[f64]) -> f64 {
        match self {
            SetShape::Box { lo, hi } => {
                lo.iter().zip(hi).zip(c).map(|((l, h), c)| if *c >= 0.0 { c * h } else { c * l }).sum()
            }
            SetShape::Ball { center, radius } => {
                let norm = c.iter().map(|v| v * v).sum::<f64>().sqrt();
                center.iter().zip(c).map(|(a, b)| a * b).sum::<f64>() + radius * norm
            }
            SetShape::Polytope { dim, vertices } => vertices
                .chunks_exact(*dim)
                .map(|v| v.iter().zip(c).map(|(a, b)| a * b).sum::<f64>())
                .fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// Whether `p` is within `tol` of the convex hull of `vertices` (a feasibility LP over the
/// convex weights, the components' residual bounded by `tol`).
fn in_hull(dim: usize, vertices: &[f64], p: &[f64], tol: f64) -> bool {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
    let k = vertices.len() / dim;
    // Rows: Σλ = 1 (zero cone); ±(Vᵀλ − p) ≤ tol (2·dim nonnegative rows); −λ ≤ 0.
    let mut rows: Vec<Vec<f64>> = vec![vec![1.0; k]];
    let mut b = vec![1.0];
    for j in 0..dim {
        let col: Vec<f64> = (0..k).map(|i| vertices[i * dim + j]).collect();
        rows.push(col.clone());
        b.push(p[j] + tol);
        rows.push(col.iter().map(|v| -v).collect());
        b.push(tol - p[j]);
    }
    for i in 0..k {
        rows.push((0..k).map(|c| if c == i { -1.0 } else { 0.0 }).collect());
        b.push(0.0);
    }
    let a = csc_from_rows(&rows, k);
    let cones = [SupportedConeT::ZeroConeT(1), SupportedConeT::NonnegativeConeT(2 * dim + k)];
    let Ok(settings) = DefaultSettingsBuilder::default().verbose(false).build() else { return false };
    let Ok(mut solver) = DefaultSolver::new(&CscMatrix::zeros((k, k)), &vec![0.0; k], &a, &b, &cones, settings) else {
        return false;
    };
    solver.solve();
    matches!(solver.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved)
}

/// Conic description of a set for Clarabel: variables `z` (the first `dim` are `u`),
/// constraints `A z + s = b` with `s` in the listed cones (in row order).
#[derive(Debug, Clone)]
pub struct ConicForm {
    pub dim: usize,
    pub vars: usize,
    /// Dense rows of `A`, each of length `vars`.
    pub a: Vec<Vec<f64>>,
    pub b: Vec<f64>,
    pub cones: Vec<Cone>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cone {
    Zero(usize),
    Nonnegative(usize),
    SecondOrder(usize),
}

/// Axis-aligned box `lo ≤ u ≤ hi`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxSet {
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

impl BoxSet {
    /// A boxed `lo ≤ u ≤ hi`, handy as a model's default control set.
    pub fn boxed(lo: &[f64], hi: &[f64]) -> Box<dyn InputSet> {
        Box::new(BoxSet { lo: lo.to_vec(), hi: hi.to_vec() })
    }
}

#[typetag::serde(name = "Box")]
impl InputSet for BoxSet {
    fn clone_box(&self) -> Box<dyn InputSet> {
        Box::new(self.clone())
    }
    fn dim(&self) -> usize {
        self.lo.len()
    }
    fn compile(&self) -> Result<SetShape> {
        check::len("hi", self.hi.len(), self.lo.len(), "as many as `lo`")?;
        if self.lo.is_empty() {
            return Err(Error::input("lo", "expected at least one component"));
        }
        check::finite("lo", &self.lo)?;
        check::finite("hi", &self.hi)?;
        check::ordered("", &self.lo, &self.hi, false)?;
        Ok(SetShape::Box { lo: self.lo.clone(), hi: self.hi.clone() })
    }
    fn conic(&self) -> ConicForm {
        let m = self.lo.len();
        let mut a = Vec::with_capacity(2 * m);
        let mut b = Vec::with_capacity(2 * m);
        for j in 0..m {
            let mut row = vec![0.0; m];
            row[j] = 1.0;
            a.push(row);
            b.push(self.hi[j]);
        }
        for j in 0..m {
            let mut row = vec![0.0; m];
            row[j] = -1.0;
            a.push(row);
            b.push(-self.lo[j]);
        }
        ConicForm { dim: m, vars: m, a, b, cones: vec![Cone::Nonnegative(2 * m)] }
    }
}

/// Euclidean ball `|u − center| ≤ radius`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BallSet {
    pub center: Vec<f64>,
    pub radius: f64,
}

#[typetag::serde(name = "Ball")]
impl InputSet for BallSet {
    fn clone_box(&self) -> Box<dyn InputSet> {
        Box::new(self.clone())
    }
    fn dim(&self) -> usize {
        self.center.len()
    }
    fn compile(&self) -> Result<SetShape> {
        if self.center.is_empty() {
            return Err(Error::input("center", "expected at least one component"));
        }
        check::finite("center", &self.center)?;
        if !(self.radius.is_finite() && self.radius >= 0.0) {
            return Err(Error::input("radius", format!("expected a finite number >= 0, got {}", self.radius)));
        }
        Ok(SetShape::Ball { center: self.center.clone(), radius: self.radius })
    }
    fn conic(&self) -> ConicForm {
        // s = (radius, u − center) ∈ SOC  ⇔  A u + s = b with A = [0; −I], b = [r; −c].
        let m = self.center.len();
        let mut a = vec![vec![0.0; m]];
        let mut b = vec![self.radius];
        for j in 0..m {
            let mut row = vec![0.0; m];
            row[j] = -1.0;
            a.push(row);
            b.push(-self.center[j]);
        }
        ConicForm { dim: m, vars: m, a, b, cones: vec![Cone::SecondOrder(m + 1)] }
    }
}

/// Convex hull of listed vertices (the V-representation is what the kernels need).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolytopeSet {
    pub vertices: Vec<Vec<f64>>,
}

#[typetag::serde(name = "Polytope")]
impl InputSet for PolytopeSet {
    fn clone_box(&self) -> Box<dyn InputSet> {
        Box::new(self.clone())
    }
    fn dim(&self) -> usize {
        self.vertices.first().map_or(0, Vec::len)
    }
    fn compile(&self) -> Result<SetShape> {
        let dim = self.dim();
        if dim == 0 {
            return Err(Error::input("vertices", "expected at least one non-empty vertex"));
        }
        for (i, v) in self.vertices.iter().enumerate() {
            check::len(&format!("vertices[{i}]"), v.len(), dim, "the dimension of the first vertex")?;
            check::finite(&format!("vertices[{i}]"), v)?;
        }
        Ok(SetShape::Polytope { dim, vertices: self.vertices.concat() })
    }
    fn conic(&self) -> ConicForm {
        // Variables (u, λ): u − Vᵀλ = 0, Σλ = 1, λ ≥ 0.
        let m = self.dim();
        let k = self.vertices.len();
        let vars = m + k;
        let mut a = Vec::new();
        let mut b = Vec::new();
        for j in 0..m {
            let mut row = vec![0.0; vars];
            row[j] = 1.0;
            for (i, v) in self.vertices.iter().enumerate() {
                row[m + i] = -v[j];
            }
            a.push(row);
            b.push(0.0);
        }
        let mut sum = vec![0.0; vars];
        sum[m..].iter_mut().for_each(|v| *v = 1.0);
        a.push(sum);
        b.push(1.0);
        for i in 0..k {
            let mut row = vec![0.0; vars];
            row[m + i] = -1.0;
            a.push(row);
            b.push(0.0);
        }
        ConicForm { dim: m, vars, a, b, cones: vec![Cone::Zero(m + 1), Cone::Nonnegative(k)] }
    }
}

/// Support function of any [`InputSet`] by Clarabel: `max c·u` over the set's conic form.
/// Returns the value and a maximizer. This is the general path for point queries on sets
/// without a closed form, and the oracle the closed forms are tested against.
pub fn support_by_conic_program(set: &dyn InputSet, c: &[f64]) -> Result<(f64, Vec<f64>)> {
    conic_support(&set.conic(), c)
}

/// Support function of a conic form by Clarabel (see [`support_by_conic_program`]).
pub fn conic_support(form: &ConicForm, c: &[f64]) -> Result<(f64, Vec<f64>)> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus};
    if c.len() != form.dim {
        return Err(Error::input("direction", format!("expected {} components, got {}", form.dim, c.len())));
    }
    let n = form.vars;
    let p = CscMatrix::<f64>::zeros((n, n));
    let mut q = vec![0.0; n];
    q[..form.dim].iter_mut().zip(c).for_each(|(q, c)| *q = -c);
    let a = csc_from_rows(&form.a, n);
    let cones = clarabel_cones(&form.cones);
    let settings = clarabel_settings()?;
    let mut solver = DefaultSolver::new(&p, &q, &a, &form.b, &cones, settings)
        .map_err(|e| Error::numerical(format!("clarabel setup: {e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            let u = solver.solution.x[..form.dim].to_vec();
            Ok((c.iter().zip(&u).map(|(a, b)| a * b).sum(), u))
        }
        status => Err(Error::numerical(format!("support function LP/SOCP did not solve: {status:?}"))),
    }
}

/// Quiet settings with tight (1e-10) gap and feasibility tolerances: support values and
/// filter inputs are compared with closed forms to ~1e-8.
pub(crate) fn clarabel_settings() -> Result<clarabel::solver::DefaultSettings<f64>> {
    clarabel::solver::DefaultSettingsBuilder::default()
        .verbose(false)
        .tol_gap_abs(1e-10)
        .tol_gap_rel(1e-10)
        .tol_feas(1e-10)
        .build()
        .map_err(|e| Error::numerical(format!("clarabel settings: {e:?}")))
}

/// The cones in Clarabel's terms.
pub(crate) fn clarabel_cones(cones: &[Cone]) -> Vec<clarabel::solver::SupportedConeT<f64>> {
    use clarabel::solver::SupportedConeT;
    cones
        .iter()
        .map(|c| match *c {
            Cone::Zero(k) => SupportedConeT::ZeroConeT(k),
            Cone::Nonnegative(k) => SupportedConeT::NonnegativeConeT(k),
            Cone::SecondOrder(k) => SupportedConeT::SecondOrderConeT(k),
        })
        .collect()
}

/// A dense row-major matrix (`rows`, each `cols` long) in Clarabel's compressed-column form,
/// zeros dropped.
pub(crate) fn csc_from_rows(rows: &[Vec<f64>], cols: usize) -> clarabel::algebra::CscMatrix<f64> {
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], Vec::new(), Vec::new());
    for col in 0..cols {
        for (r, row) in rows.iter().enumerate() {
            if row[col] != 0.0 {
                rowval.push(r);
                nzval.push(row[col]);
            }
        }
        colptr.push(rowval.len());
    }
    clarabel::algebra::CscMatrix::new(rows.len(), cols, colptr, rowval, nzval)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_support_ties_pick_the_centre() {
        let s = BoxSet { lo: vec![-1.0, 0.0], hi: vec![1.0, 2.0] }.compile().unwrap();
        let mut u = [9.0; 2];
        assert_eq!(s.support(&[0.0, -1.0], &mut u), 0.0);
        assert_eq!(u, [0.0, 0.0]);
        assert_eq!(s.support(&[2.0, 0.0], &mut u), 2.0);
        assert_eq!(u, [1.0, 1.0]);
    }

    #[test]
    fn ball_support_is_centre_plus_radius_norm() {
        let s = BallSet { center: vec![1.0, 0.0], radius: 2.0 }.compile().unwrap();
        let mut u = [0.0; 2];
        let v = s.support(&[3.0, 4.0], &mut u);
        assert!((v - (3.0 + 10.0)).abs() < 1e-12);
        assert!((u[0] - 2.2).abs() < 1e-12 && (u[1] - 1.6).abs() < 1e-12);
    }

    #[test]
    fn invalid_sets_name_their_keys() {
        assert_eq!(BoxSet { lo: vec![1.0], hi: vec![0.0] }.compile().unwrap_err().key, "lo[0]");
        assert_eq!(BoxSet { lo: vec![0.0], hi: vec![1.0, 2.0] }.compile().unwrap_err().key, "hi");
        assert_eq!(BallSet { center: vec![0.0], radius: -1.0 }.compile().unwrap_err().key, "radius");
        let p = PolytopeSet { vertices: vec![vec![0.0, 1.0], vec![1.0]] };
        assert_eq!(p.compile().unwrap_err().key, "vertices[1]");
    }
}
