//! Constraint and target shapes `c(x)`: `K = {x : c(x) ≤ 0}`.
//!
//! Shapes are typetag-registered (`type = "Box"`, `"Ball"`, `"HalfSpace"`, `"Union"`,
//! `"Intersection"`) and evaluated once per node when a solve starts.

use crate::error::{check, Error, Result};
use crate::model::dynamics::MAX_STATE;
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
    /// `c(x, t)` at time `t` (seconds from the instant the computed set refers to). The
    /// default ignores `t`: a shape that stays put.
    fn value_at(&self, x: &[f64], t: f64) -> f64 {
        let _ = t;
        self.value(x)
    }
    /// A bound on `|c(x, t) − c(x, s)| / |t − s|`: how fast the shape's value can change in
    /// time anywhere (0: it stays put; the default). The march checks a moving obstacle at
    /// each step's middle and widens it by this rate times half the step, so it covers where
    /// the obstacle was during the whole step.
    fn time_rate(&self) -> f64 {
        0.0
    }
    /// A Lipschitz constant of `c` in `x` (Euclidean norm), if known; `None` (the default):
    /// unknown, which a moving shape refuses (it could not bound [`Shape::time_rate`]).
    fn lipschitz(&self) -> Option<f64> {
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
    /// The max of coordinate differences: 1 in the max norm, so 1 in the Euclidean.
    fn lipschitz(&self) -> Option<f64> {
        Some(1.0)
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
    fn lipschitz(&self) -> Option<f64> {
        Some(1.0)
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
    fn lipschitz(&self) -> Option<f64> {
        Some(1.0)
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
    fn value_at(&self, x: &[f64], t: f64) -> f64 {
        self.shapes.iter().map(|s| s.value_at(x, t)).fold(f64::INFINITY, f64::min)
    }
    fn time_rate(&self) -> f64 {
        self.shapes.iter().map(|s| s.time_rate()).fold(0.0, f64::max)
    }
    fn lipschitz(&self) -> Option<f64> {
        lipschitz_of(&self.shapes)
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
    fn value_at(&self, x: &[f64], t: f64) -> f64 {
        self.shapes.iter().map(|s| s.value_at(x, t)).fold(f64::NEG_INFINITY, f64::max)
    }
    fn time_rate(&self) -> f64 {
        self.shapes.iter().map(|s| s.time_rate()).fold(0.0, f64::max)
    }
    fn lipschitz(&self) -> Option<f64> {
        lipschitz_of(&self.shapes)
    }
}

/// The min or max of functions is Lipschitz with the largest of their constants.
fn lipschitz_of(shapes: &[Box<dyn Shape>]) -> Option<f64> {
    shapes.iter().map(|s| s.lipschitz()).try_fold(0.0, |m: f64, l| l.map(|l| m.max(l)))
}

/// A shape that moves by translation: `c(x, t) = c₀(x − p(t))`, with the offset `p(t)`
/// either `velocity · t` or interpolated linearly between `offsets` given at `times` (held
/// at the first and last offsets outside them). `value` is the shape at `t = 0`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Moving {
    pub shape: Box<dyn Shape>,
    #[serde(default)]
    pub velocity: Option<Vec<f64>>,
    #[serde(default)]
    pub times: Vec<f64>,
    #[serde(default)]
    pub offsets: Vec<Vec<f64>>,
}

impl Moving {
    /// The translation at time `t`, written into `p`.
    fn offset(&self, t: f64, p: &mut [f64]) {
        if let Some(v) = &self.velocity {
            p.iter_mut().zip(v).for_each(|(p, v)| *p = v * t);
            return;
        }
        let (times, offsets) = (&self.times, &self.offsets);
        let last = times.len() - 1;
        let (i, s) = if t <= times[0] {
            (0, 0.0)
        } else if t >= times[last] {
            (last.max(1) - 1, if last == 0 { 0.0 } else { 1.0 })
        } else {
            let i = times.partition_point(|&ti| ti <= t) - 1;
            (i, (t - times[i]) / (times[i + 1] - times[i]))
        };
        let j = (i + 1).min(last);
        for (k, p) in p.iter_mut().enumerate() {
            *p = offsets[i][k] + s * (offsets[j][k] - offsets[i][k]);
        }
    }
    /// The largest speed of the translation (Euclidean).
    fn speed(&self) -> f64 {
        let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
        match &self.velocity {
            Some(v) => norm(v),
            None => (1..self.times.len())
                .map(|i| {
                    let d: Vec<f64> = self.offsets[i].iter().zip(&self.offsets[i - 1]).map(|(a, b)| a - b).collect();
                    norm(&d) / (self.times[i] - self.times[i - 1])
                })
                .fold(0.0, f64::max),
        }
    }
}

#[typetag::serde(name = "Moving")]
impl Shape for Moving {
    fn validate(&self, n: usize) -> Result<()> {
        self.shape.validate(n).map_err(|e| e.under("shape"))?;
        if self.shape.time_rate() != 0.0 {
            return Err(Error::input("shape", "expected a shape that stays put (it is moved by this one)"));
        }
        if self.shape.lipschitz().is_none() {
            return Err(Error::input(
                "shape",
                "this shape declares no Lipschitz constant, so how fast a moving copy changes cannot be bounded \
                 (the march widens a moving obstacle by that rate); use Box, Ball, HalfSpace, Union or Intersection",
            ));
        }
        match (&self.velocity, self.times.is_empty() && self.offsets.is_empty()) {
            (Some(v), true) => {
                check::len("velocity", v.len(), n, "one per state")?;
                check::finite("velocity", v)
            }
            (Some(_), false) => Err(Error::input("velocity", "give either velocity or times with offsets, not both")),
            (None, true) => Err(Error::input("velocity", "missing: give velocity, or times with offsets")),
            (None, false) => {
                if self.times.is_empty() {
                    return Err(Error::input("times", "expected at least one time"));
                }
                check::len("offsets", self.offsets.len(), self.times.len(), "one per time")?;
                check::finite("times", &self.times)?;
                if let Some(i) = (1..self.times.len()).find(|&i| self.times[i] <= self.times[i - 1]) {
                    return Err(Error::input(
                        format!("times[{i}]"),
                        format!("expected increasing times, got {} after {}", self.times[i], self.times[i - 1]),
                    ));
                }
                for (i, o) in self.offsets.iter().enumerate() {
                    check::len(&format!("offsets[{i}]"), o.len(), n, "one per state")?;
                    check::finite(&format!("offsets[{i}]"), o)?;
                }
                Ok(())
            }
        }
    }
    fn axes(&self) -> Option<Vec<usize>> {
        None
    }
    fn value(&self, x: &[f64]) -> f64 {
        self.value_at(x, 0.0)
    }
    fn value_at(&self, x: &[f64], t: f64) -> f64 {
        // Fixed-size scratch: this runs at every node of every step of a moving solve.
        let n = x.len().min(MAX_STATE);
        let (mut p, mut shifted) = ([0.0; MAX_STATE], [0.0; MAX_STATE]);
        self.offset(t, &mut p[..n]);
        for k in 0..n {
            shifted[k] = x[k] - p[k];
        }
        self.shape.value(&shifted[..n])
    }
    fn time_rate(&self) -> f64 {
        self.shape.lipschitz().unwrap_or(f64::INFINITY) * self.speed()
    }
    fn lipschitz(&self) -> Option<f64> {
        self.shape.lipschitz()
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
