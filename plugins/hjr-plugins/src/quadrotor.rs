//! Quadrotor models of the seed paper: the vertical 2-D quadrotor and Bouffard's 10-D
//! near-hover model, which splits into two lateral 4-D subsystems and a vertical 2-D one.

use hjr::model::dynamics::{RowTerms, Subsystem};
use hjr::model::sets::{BoxSet, InputSet};
use hjr::{AffineTerms, Dims, Dynamics, DynamicsSpec, Error, Result, System};
use serde::{Deserialize, Serialize};

fn positive(key: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::input(key, format!("expected a finite number > 0, got {v}")))
    }
}

/// `x1' = x2`, `x2' = k_t·u + g + k_0 + d` with normalized thrust `u ∈ [0, 1]` (height `x1`,
/// vertical speed `x2`). The defaults are a Crazyflie-class fit (`k_t = 2.49`, `k_0 = −6.34`
/// on the raw command `u_raw ∈ [5, 8]`) rewritten for `u = (u_raw − 5)/3`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuadVertical2D {
    #[serde(default = "QuadVertical2D::default_k_t")]
    pub k_t: f64,
    #[serde(default = "QuadVertical2D::default_k_0")]
    pub k_0: f64,
    #[serde(default = "QuadVertical2D::default_gravity")]
    pub gravity: f64,
    #[serde(default = "QuadVertical2D::default_control")]
    pub control: Box<dyn InputSet>,
}

impl QuadVertical2D {
    fn default_k_t() -> f64 {
        7.47
    }
    fn default_k_0() -> f64 {
        6.11
    }
    fn default_gravity() -> f64 {
        -9.8
    }
    fn default_control() -> Box<dyn InputSet> {
        BoxSet::boxed(&[0.0], &[1.0])
    }
}

impl Default for QuadVertical2D {
    fn default() -> Self {
        QuadVertical2D {
            k_t: Self::default_k_t(),
            k_0: Self::default_k_0(),
            gravity: Self::default_gravity(),
            control: Self::default_control(),
        }
    }
}

#[typetag::serde]
impl DynamicsSpec for QuadVertical2D {
    fn build(&self) -> Result<System> {
        positive("k_t", self.k_t)?;
        if !(self.k_0.is_finite() && self.gravity.is_finite()) {
            return Err(Error::input("k_0", "expected finite k_0 and gravity"));
        }
        let axis = VerticalAxis { accel: self.k_t, offset: self.gravity + self.k_0 };
        System::new(Vertical { axis, control: self.control.clone(), names: ["z", "vz"] })
    }
}

/// Bouffard's near-hover quadrotor, states `(px, vx, θx, ωx, py, vy, θy, ωy, pz, vz)`:
/// `px' = vx`, `vx' = g tan θx + dx`, `θx' = −d1 θx + ωx`, `ωx' = −d0 θx + n0 Sx` (same for y),
/// `pz' = vz`, `vz' = (k_t/m) Tz − g + dz`. Controls `(Sx, Sy, Tz)`: angle commands and thrust.
///
/// Thrust normalization: `Tz` is the thrust command, so hover is `Tz = m g / k_t`; the default
/// bound `0.6 m g ≤ k_t Tz ≤ 1.4 m g` is `Tz ∈ [0.6, 1.4]·m g/k_t` and contains hover. (Only
/// `k_t/m` enters the dynamics.) Angle commands default to `|S| ≤ 14°`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NearHoverQuad10D {
    #[serde(default = "d0")]
    pub d0: f64,
    #[serde(default = "d1")]
    pub d1: f64,
    #[serde(default = "n0")]
    pub n0: f64,
    #[serde(default = "k_t")]
    pub k_t: f64,
    #[serde(default = "one")]
    pub mass: f64,
    #[serde(default = "g")]
    pub gravity: f64,
    /// Default: `|Sx|, |Sy| ≤ 14°`, `Tz ∈ [0.6, 1.4]·m g/k_t`.
    #[serde(default)]
    pub control: Option<Box<dyn InputSet>>,
}

fn d0() -> f64 {
    10.0
}
fn d1() -> f64 {
    8.0
}
fn n0() -> f64 {
    10.0
}
fn k_t() -> f64 {
    4.55
}
fn one() -> f64 {
    1.0
}
fn g() -> f64 {
    9.81
}

/// Largest angle command, 14°.
pub const MAX_ANGLE_COMMAND: f64 = 14.0 * std::f64::consts::PI / 180.0;

impl NearHoverQuad10D {
    fn hover_thrust(&self) -> f64 {
        self.mass * self.gravity / self.k_t
    }
    fn default_control(&self) -> BoxSet {
        let (s, h) = (MAX_ANGLE_COMMAND, self.hover_thrust());
        BoxSet { lo: vec![-s, -s, 0.6 * h], hi: vec![s, s, 1.4 * h] }
    }
}

/// The model a [`NearHoverQuad10D`] config builds, with its control box resolved.
#[derive(Debug, Clone)]
struct NearHover {
    spec: NearHoverQuad10D,
    control: BoxSet,
}

impl Dynamics for NearHover {
    fn dims(&self) -> Dims {
        Dims { state: 10, control: 3, disturbance: 3 }
    }
    fn control_set(&self) -> &dyn InputSet {
        &self.control
    }
    fn state_names(&self) -> Vec<String> {
        ["px", "vx", "thx", "wx", "py", "vy", "thy", "wy", "pz", "vz"].iter().map(|s| s.to_string()).collect()
    }
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        // The subsystems' own terms, at their offsets: one definition of each axis.
        let (lateral, vertical) = self.spec.axes();
        lateral.write(x, 0, 0, t);
        lateral.write(x, 4, 1, t);
        vertical.write(x, 8, 2, t);
        true
    }
    fn subsystems(&self) -> Vec<Subsystem> {
        let sub = |name: &str, states: Vec<usize>, input: usize| Subsystem {
            name: name.into(),
            states,
            controls: vec![input],
            disturbances: vec![input],
        };
        vec![sub("x", vec![0, 1, 2, 3], 0), sub("y", vec![4, 5, 6, 7], 1), sub("z", vec![8, 9], 2)]
    }
}

impl NearHover {
    /// The dedicated models of the declared subsystems: the lateral `x`, `y` and vertical `z`.
    fn subsystem_models(&self) -> Result<Vec<Option<System>>> {
        let (lateral, vertical) = self.spec.axes();
        let BoxSet { lo, hi } = &self.control;
        let control = |j: usize| BoxSet { lo: vec![lo[j]], hi: vec![hi[j]] };
        let side = |j: usize, a: &'static str| System::new(Lateral { axis: lateral, control: control(j), name: a });
        let up = System::new(Vertical { axis: vertical, control: Box::new(control(2)), names: ["pz", "vz"] });
        Ok(vec![Some(side(0, "x")?), Some(side(1, "y")?), Some(up?)])
    }
}

impl NearHoverQuad10D {
    /// The lateral axis (the same for x and y) and the vertical one.
    fn axes(&self) -> (LateralAxis, VerticalAxis) {
        let lateral = LateralAxis { gravity: self.gravity, d0: self.d0, d1: self.d1, n0: self.n0 };
        (lateral, VerticalAxis { accel: self.k_t / self.mass, offset: -self.gravity })
    }
}

#[typetag::serde]
impl DynamicsSpec for NearHoverQuad10D {
    fn build(&self) -> Result<System> {
        let params = [("d0", self.d0), ("d1", self.d1), ("n0", self.n0), ("k_t", self.k_t), ("mass", self.mass)];
        for (key, v) in params.into_iter().chain([("gravity", self.gravity)]) {
            positive(key, v)?;
        }
        let control =
            match &self.control {
                None => self.default_control(),
                Some(set) => match set.compile().map_err(|e| e.under("control"))? {
                    hjr::model::sets::SetShape::Box { lo, hi } if lo.len() == 3 => BoxSet { lo, hi },
                    _ => return Err(Error::input(
                        "control",
                        "expected a Box of 3 components (Sx, Sy, Tz): the decomposition needs a product of intervals",
                    )),
                },
            };
        let model = NearHover { spec: self.clone(), control };
        let subsystems = model.subsystem_models()?;
        Ok(System::new(model)?.with_subsystem_models(subsystems))
    }
}

/// One lateral axis `(p, v, θ, ω)` of the near-hover model: `p' = v`, `v' = g tan θ + d`,
/// `θ' = −d1 θ + ω`, `ω' = −d0 θ + n0 S`.
#[derive(Debug, Clone, Copy)]
struct LateralAxis {
    gravity: f64,
    d0: f64,
    d1: f64,
    n0: f64,
}

impl LateralAxis {
    /// Its terms for the states `base..base + 4`, driven by input `input` of each kind.
    #[inline(always)]
    fn write(&self, x: &[f64], base: usize, input: usize, t: &mut AffineTerms) {
        t.f0[base] = x[base + 1];
        t.f0[base + 1] = self.gravity * x[base + 2].tan();
        t.f0[base + 2] = -self.d1 * x[base + 2] + x[base + 3];
        t.f0[base + 3] = -self.d0 * x[base + 2];
        t.set_g(base + 3, input, self.n0);
        t.set_h(base + 1, input, 1.0);
    }
}

/// A vertical axis `(p, v)`: `p' = v`, `v' = accel·u + offset + d`.
#[derive(Debug, Clone, Copy)]
struct VerticalAxis {
    accel: f64,
    offset: f64,
}

impl VerticalAxis {
    /// Its terms for the states `base..base + 2`, driven by input `input` of each kind.
    #[inline(always)]
    fn write(&self, x: &[f64], base: usize, input: usize, t: &mut AffineTerms) {
        t.f0[base] = x[base + 1];
        t.f0[base + 1] = self.offset;
        t.set_g(base + 1, input, self.accel);
        t.set_h(base + 1, input, 1.0);
    }
}

/// A lateral subsystem of the near-hover model on its own.
#[derive(Debug, Clone)]
struct Lateral {
    axis: LateralAxis,
    control: BoxSet,
    name: &'static str,
}

impl Dynamics for Lateral {
    fn dims(&self) -> Dims {
        Dims { state: 4, control: 1, disturbance: 1 }
    }
    fn control_set(&self) -> &dyn InputSet {
        &self.control
    }
    fn state_names(&self) -> Vec<String> {
        let a = self.name;
        vec![format!("p{a}"), format!("v{a}"), format!("th{a}"), format!("w{a}")]
    }
    #[inline(always)]
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        self.axis.write(x, 0, 0, t);
        true
    }
    fn affine_row(&self, x: &mut [f64], omega: &[f64], rows: &mut RowTerms) -> bool {
        // Along a row only ω moves.
        let a = &self.axis;
        rows.f0_mut(0).fill(x[1]);
        rows.f0_mut(1).fill(a.gravity * x[2].tan());
        let tilt = -a.d1 * x[2];
        for (f, &w) in rows.f0_mut(2).iter_mut().zip(omega) {
            *f = tilt + w;
        }
        rows.f0_mut(3).fill(-a.d0 * x[2]);
        rows.g_mut(3, 0).fill(a.n0);
        rows.h_mut(1, 0).fill(1.0);
        true
    }
}

/// A vertical model on its own: the 2-D quadrotor, and the near-hover model's `z`.
#[derive(Debug, Clone)]
struct Vertical {
    axis: VerticalAxis,
    control: Box<dyn InputSet>,
    names: [&'static str; 2],
}

impl Dynamics for Vertical {
    fn dims(&self) -> Dims {
        Dims { state: 2, control: 1, disturbance: 1 }
    }
    fn control_set(&self) -> &dyn InputSet {
        &*self.control
    }
    fn state_names(&self) -> Vec<String> {
        self.names.iter().map(|s| s.to_string()).collect()
    }
    #[inline(always)]
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        self.axis.write(x, 0, 0, t);
        true
    }
    fn affine_row(&self, _x: &mut [f64], v: &[f64], rows: &mut RowTerms) -> bool {
        rows.f0_mut(0).copy_from_slice(v);
        rows.f0_mut(1).fill(self.axis.offset);
        rows.g_mut(1, 0).fill(self.axis.accel);
        rows.h_mut(1, 0).fill(1.0);
        true
    }
}
