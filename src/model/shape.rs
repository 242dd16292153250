//! Constraint and target shapes `c(x)`: `K = {x : c(x) ≤ 0}`.
//!
//! Shapes are typetag-registered (`type = "Box"`, `"Ball"`, `"HalfSpace"`, `"Union"`,
//! `"Intersection"`) and evaluated once per node when a solve starts.

use crate::error::{check, Error, Result};
use serde::{Deserialize, Serialize};
use std::fmt::Debug;

#[typetag::serde(tag = "type")]
pub trait Shape: Debug + Send + Sync {
    /// Checks the shape against the state dimension (keys relative to the shape).
    fn validate(&self, state_dim: usize) -> Result<()>;
    /// `c(x)`: negative inside, positive outside.
    fn value(&self, x: &[f64]) -> f64;
    /// The factor of a product shape on the coordinates `axes` (decomposition needs
    /// `c(x) = max_i c_i(x_i)`); shapes that are not products over those axes refuse.
    fn project(&self, axes: &[usize]) -> Result<Box<dyn Shape>> {
        let _ = axes;
        Err(Error::input(
            "",
            "this shape is not a product over subsystems, so it cannot be decomposed (set solve.decompose = false)",
        ))
    }
    /// The state coordinates `c` reads; `None` (the default): unknown, so a decomposition
    /// treats the shape as reading every state.
    fn axes(&self) -> Option<Vec<usize>> {
        None
    }
}

/// Why a shape reading `reads` cannot be restricted to a subsystem holding `axes`.
fn not_within(what: &str, reads: Option<&[usize]>, axes: &[usize]) -> Error {
    let reads = reads.map_or("states it does not name".to_string(), |r| format!("states {r:?}"));
    Error::input(
        "",
        format!(
            "{what} reads {reads}, not all in the subsystem {axes:?}: c is not a product over the subsystems, and \
             the decomposed value would drop it; set solve.decompose = false to solve the model whole"
        ),
    )
}

/// `c(x) = max_i max(lo_i − x_i, x_i − hi_i)` over the finite bounds (`-inf`/`inf` leave an
/// axis free). Exact signed distance inside; the max-norm form outside.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxShape {
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

#[typetag::serde(name = "Box")]
impl Shape for BoxShape {
    fn validate(&self, n: usize) -> Result<()> {
        check::len("lo", self.lo.len(), n, "one per state")?;
        check::len("hi", self.hi.len(), n, "one per state")?;
        check::not_nan("lo", &self.lo)?;
        check::not_nan("hi", &self.hi)?;
        check::ordered("", &self.lo, &self.hi, true)?;
        if self.lo.iter().chain(&self.hi).all(|v| v.is_infinite()) {
            return Err(Error::input("lo", "every bound is infinite: the box constrains nothing"));
        }
        Ok(())
    }
    fn project(&self, axes: &[usize]) -> Result<Box<dyn Shape>> {
        let lo: Vec<f64> = axes.iter().map(|&a| self.lo[a]).collect();
        let hi: Vec<f64> = axes.iter().map(|&a| self.hi[a]).collect();
        if lo.iter().chain(&hi).all(|v| v.is_infinite()) {
            return Err(Error::input("lo", format!("the box constrains none of the subsystem's states {axes:?}")));
        }
        Ok(Box::new(BoxShape { lo, hi }))
    }
    fn axes(&self) -> Option<Vec<usize>> {
        Some((0..self.lo.len()).filter(|&k| self.lo[k].is_finite() || self.hi[k].is_finite()).collect())
    }
    fn value(&self, x: &[f64]) -> f64 {
        let mut c = f64::NEG_INFINITY;
        for i in 0..self.lo.len() {
            if self.lo[i].is_finite() {
                c = c.max(self.lo[i] - x[i]);
            }
            if self.hi[i].is_finite() {
                c = c.max(x[i] - self.hi[i]);
            }
        }
        c
    }
}

/// `c(x) = |x_axes − center| − radius` over the listed axes (a cylinder in the others).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BallShape {
    #[serde(default)]
    pub axes: Option<Vec<usize>>,
    pub center: Vec<f64>,
    pub radius: f64,
}

impl BallShape {
    fn axes(&self) -> Vec<usize> {
        self.axes.clone().unwrap_or_else(|| (0..self.center.len()).collect())
    }
}

#[typetag::serde(name = "Ball")]
impl Shape for BallShape {
    fn validate(&self, n: usize) -> Result<()> {
        let axes = self.axes();
        check::len("center", self.center.len(), axes.len(), "one per listed axis")?;
        if let Some(a) = axes.iter().find(|&&a| a >= n) {
            return Err(Error::input("axes", format!("axis {a} does not exist (states are 0..{})", n - 1)));
        }
        check::finite("center", &self.center)?;
        check::positive("radius", self.radius)
    }
    fn project(&self, axes: &[usize]) -> Result<Box<dyn Shape>> {
        let own = self.axes();
        let mapped: Option<Vec<usize>> = own.iter().map(|a| axes.iter().position(|b| b == a)).collect();
        match mapped {
            Some(m) => Ok(Box::new(BallShape { axes: Some(m), center: self.center.clone(), radius: self.radius })),
            None => Err(not_within("the ball", Some(&own), axes)),
        }
    }
    fn axes(&self) -> Option<Vec<usize>> {
        Some(BallShape::axes(self))
    }
    fn value(&self, x: &[f64]) -> f64 {
        let r2: f64 = self.axes().iter().zip(&self.center).map(|(&a, c)| (x[a] - c).powi(2)).sum();
        r2.sqrt() - self.radius
    }
}

/// `c(x) = (normal·x − offset) / |normal|`: the half-space `normal·x ≤ offset`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HalfSpace {
    pub normal: Vec<f64>,
    pub offset: f64,
}

#[typetag::serde(name = "HalfSpace")]
impl Shape for HalfSpace {
    fn validate(&self, n: usize) -> Result<()> {
        check::len("normal", self.normal.len(), n, "one per state")?;
        check::finite("normal", &self.normal)?;
        check::finite("offset", &[self.offset])?;
        if self.normal.iter().all(|v| *v == 0.0) {
            return Err(Error::input("normal", "expected a non-zero normal"));
        }
        Ok(())
    }
    /// A half-space whose normal is zero outside `axes` is one subsystem's constraint.
    fn project(&self, axes: &[usize]) -> Result<Box<dyn Shape>> {
        let reads = Shape::axes(self).unwrap_or_default();
        if !reads.iter().all(|k| axes.contains(k)) {
            return Err(not_within("the half-space", Some(&reads), axes));
        }
        Ok(Box::new(HalfSpace { normal: axes.iter().map(|&k| self.normal[k]).collect(), offset: self.offset }))
    }
    fn axes(&self) -> Option<Vec<usize>> {
        Some((0..self.normal.len()).filter(|&k| self.normal[k] != 0.0).collect())
    }
    fn value(&self, x: &[f64]) -> f64 {
        let norm = self.normal.iter().map(|v| v * v).sum::<f64>().sqrt();
        (self.normal.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() - self.offset) / norm
    }
}

/// Union of shapes: `c = min_i c_i`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Union {
    pub shapes: Vec<Box<dyn Shape>>,
}

/// Intersection of shapes: `c = max_i c_i`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intersection {
    pub shapes: Vec<Box<dyn Shape>>,
}

/// The states a list of shapes reads together (`None` if any member does not say).
fn axes_of(shapes: &[Box<dyn Shape>]) -> Option<Vec<usize>> {
    let mut all = Vec::new();
    for s in shapes {
        all.extend(s.axes()?);
    }
    all.sort_unstable();
    all.dedup();
    Some(all)
}

fn validate_all(shapes: &[Box<dyn Shape>], n: usize) -> Result<()> {
    if shapes.is_empty() {
        return Err(Error::input("shapes", "expected at least one shape"));
    }
    shapes.iter().enumerate().try_for_each(|(i, s)| s.validate(n).map_err(|e| e.under(&format!("shapes[{i}]"))))
}

#[typetag::serde(name = "Union")]
impl Shape for Union {
    fn validate(&self, n: usize) -> Result<()> {
        validate_all(&self.shapes, n)
    }
    /// A union is a product factor only when every member lies in the subsystem.
    fn project(&self, axes: &[usize]) -> Result<Box<dyn Shape>> {
        let reads = Shape::axes(self);
        if !reads.as_ref().is_some_and(|r| r.iter().all(|k| axes.contains(k))) {
            return Err(not_within("the union", reads.as_deref(), axes));
        }
        let shapes = self.shapes.iter().map(|s| s.project(axes)).collect::<Result<Vec<_>>>()?;
        Ok(Box::new(Union { shapes }))
    }
    fn axes(&self) -> Option<Vec<usize>> {
        axes_of(&self.shapes)
    }
    fn value(&self, x: &[f64]) -> f64 {
        self.shapes.iter().map(|s| s.value(x)).fold(f64::INFINITY, f64::min)
    }
}

#[typetag::serde(name = "Intersection")]
impl Shape for Intersection {
    fn validate(&self, n: usize) -> Result<()> {
        validate_all(&self.shapes, n)
    }
    /// Members that read none of the subsystem's states constrain other subsystems; every
    /// other member must project onto it — a product (a `Box`) splits across subsystems, a
    /// member that couples them (a `HalfSpace` over two, a `Ball`) refuses: `c = max` of the
    /// members is then no product, and the member is refused, never dropped.
    fn project(&self, axes: &[usize]) -> Result<Box<dyn Shape>> {
        let mut shapes = Vec::new();
        for (i, s) in self.shapes.iter().enumerate() {
            if s.axes().is_some_and(|reads| reads.iter().all(|k| !axes.contains(k))) {
                continue;
            }
            shapes.push(s.project(axes).map_err(|e| e.under(&format!("shapes[{i}]")))?);
        }
        if shapes.is_empty() {
            return Err(Error::input("shapes", format!("no member constrains the subsystem's states {axes:?}")));
        }
        Ok(Box::new(Intersection { shapes }))
    }
    fn axes(&self) -> Option<Vec<usize>> {
        axes_of(&self.shapes)
    }
    fn value(&self, x: &[f64]) -> f64 {
        self.shapes.iter().map(|s| s.value(x)).fold(f64::NEG_INFINITY, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_value_ignores_infinite_bounds() {
        let b = BoxShape { lo: vec![-1.0, f64::NEG_INFINITY], hi: vec![1.0, f64::INFINITY] };
        b.validate(2).unwrap();
        assert_eq!(b.value(&[0.5, 100.0]), -0.5);
        assert_eq!(b.value(&[1.5, -100.0]), 0.5);
    }

    #[test]
    fn ball_on_axes_is_a_cylinder() {
        let b = BallShape { axes: Some(vec![0, 1]), center: vec![0.0, 0.0], radius: 5.0 };
        b.validate(3).unwrap();
        assert_eq!(b.value(&[3.0, 4.0, 99.0]), 0.0);
        assert_eq!(
            BallShape { axes: Some(vec![3]), center: vec![0.0], radius: 1.0 }.validate(3).unwrap_err().key,
            "axes"
        );
    }

    #[test]
    fn union_and_intersection_take_min_and_max() {
        // a: x ≤ 1, b: x ≥ 0; at x = 0.25 their values are −0.75 and −0.25.
        let a = || Box::new(HalfSpace { normal: vec![1.0], offset: 1.0 }) as Box<dyn Shape>;
        let b = || Box::new(HalfSpace { normal: vec![-1.0], offset: 0.0 }) as Box<dyn Shape>;
        assert_eq!(Union { shapes: vec![a(), b()] }.value(&[0.25]), -0.75);
        assert_eq!(Intersection { shapes: vec![a(), b()] }.value(&[0.25]), -0.25);
    }
}
