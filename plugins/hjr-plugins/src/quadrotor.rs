//! Quadrotor models of the seed paper: the vertical 2-D quadrotor and Bouffard's 10-D
//! near-hover model, which splits into two lateral 4-D subsystems and a vertical 2-D one.

use hjr::dynamics::{RowTerms, Subsystem};
use hjr::sets::{BoxSet, InputSet};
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

impl Dynamics for QuadVertical2D {
    fn dims(&self) -> Dims {
        Dims { state: 2, control: 1, disturbance: 1 }
    }
    fn control_set(&self) -> &dyn InputSet {
        &*self.control
    }
    fn state_names(&self) -> Vec<String> {
        vec!["z".into(), "vz".into()]
    }
    #[inline(always)]
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        t.f0[0] = x[1];
        t.f0[1] = self.gravity + self.k_0;
        t.set_g(1, 0, self.k_t);
        t.set_h(1, 0, 1.0);
        true
    }
    fn affine_row(&self, _x: &mut [f64], vz: &[f64], rows: &mut RowTerms) -> bool {
        rows.f0_mut(0).copy_from_slice(vz);
        rows.f0_mut(1).fill(self.gravity + self.k_0);
        rows.g_mut(1, 0).fill(self.k_t);
        rows.h_mut(1, 0).fill(1.0);
        true
    }
}

#[typetag::serde]
impl DynamicsSpec for QuadVertical2D {
    fn build(&self) -> Result<System> {
        positive("k_t", self.k_t)?;
        if !(self.k_0.is_finite() && self.gravity.is_finite()) {
            return Err(Error::input("k_0", "expected finite k_0 and gravity"));
        }
        System::new(self.clone())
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
        let p = &self.spec;
        for (base, c) in [(0usize, 0usize), (4, 1)] {
            t.f0[base] = x[base + 1];
            t.f0[base + 1] = p.gravity * x[base + 2].tan();
            t.f0[base + 2] = -p.d1 * x[base + 2] + x[base + 3];
            t.f0[base + 3] = -p.d0 * x[base + 2];
            t.set_g(base + 3, c, p.n0);
            t.set_h(base + 1, c, 1.0);
        }
        t.f0[8] = x[9];
        t.f0[9] = -p.gravity;
        t.set_g(9, 2, p.k_t / p.mass);
        t.set_h(9, 2, 1.0);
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
    fn subsystem_model(&self, index: usize) -> Option<Result<System>> {
        let (p, BoxSet { lo, hi }) = (&self.spec, &self.control);
        let control = |j: usize| BoxSet { lo: vec![lo[j]], hi: vec![hi[j]] };
        Some(match index {
            0 | 1 => System::new(NearHoverLateral {
                gravity: p.gravity,
                d0: p.d0,
                d1: p.d1,
                n0: p.n0,
                control: control(index),
                axis: if index == 0 { "x" } else { "y" },
            }),
            _ => System::new(NearHoverVertical { accel: p.k_t / p.mass, offset: -p.gravity, control: control(2) }),
        })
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
                    hjr::sets::SetShape::Box { lo, hi } if lo.len() == 3 => BoxSet { lo, hi },
                    _ => return Err(Error::input(
                        "control",
                        "expected a Box of 3 components (Sx, Sy, Tz): the decomposition needs a product of intervals",
                    )),
                },
            };
        System::new(NearHover { spec: self.clone(), control })
    }
}

/// One lateral subsystem `(p, v, θ, ω)` of the near-hover model.
#[derive(Debug, Clone)]
struct NearHoverLateral {
    gravity: f64,
    d0: f64,
    d1: f64,
    n0: f64,
    control: BoxSet,
    axis: &'static str,
}

impl Dynamics for NearHoverLateral {
    fn dims(&self) -> Dims {
        Dims { state: 4, control: 1, disturbance: 1 }
    }
    fn control_set(&self) -> &dyn InputSet {
        &self.control
    }
    fn state_names(&self) -> Vec<String> {
        let a = self.axis;
        vec![format!("p{a}"), format!("v{a}"), format!("th{a}"), format!("w{a}")]
    }
    #[inline(always)]
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        t.f0[0] = x[1];
        t.f0[1] = self.gravity * x[2].tan();
        t.f0[2] = -self.d1 * x[2] + x[3];
        t.f0[3] = -self.d0 * x[2];
        t.set_g(3, 0, self.n0);
        t.set_h(1, 0, 1.0);
        true
    }
    fn affine_row(&self, x: &mut [f64], omega: &[f64], rows: &mut RowTerms) -> bool {
        // Along a row only ω moves.
        rows.f0_mut(0).fill(x[1]);
        rows.f0_mut(1).fill(self.gravity * x[2].tan());
        let tilt = -self.d1 * x[2];
        for (f, &w) in rows.f0_mut(2).iter_mut().zip(omega) {
            *f = tilt + w;
        }
        rows.f0_mut(3).fill(-self.d0 * x[2]);
        rows.g_mut(3, 0).fill(self.n0);
        rows.h_mut(1, 0).fill(1.0);
        true
    }
}

/// The vertical subsystem `(pz, vz)`: `vz' = accel·Tz + offset + dz`.
#[derive(Debug, Clone)]
struct NearHoverVertical {
    accel: f64,
    offset: f64,
    control: BoxSet,
}

impl Dynamics for NearHoverVertical {
    fn dims(&self) -> Dims {
        Dims { state: 2, control: 1, disturbance: 1 }
    }
    fn control_set(&self) -> &dyn InputSet {
        &self.control
    }
    fn state_names(&self) -> Vec<String> {
        vec!["pz".into(), "vz".into()]
    }
    #[inline(always)]
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        t.f0[0] = x[1];
        t.f0[1] = self.offset;
        t.set_g(1, 0, self.accel);
        t.set_h(1, 0, 1.0);
        true
    }
    fn affine_row(&self, _x: &mut [f64], vz: &[f64], rows: &mut RowTerms) -> bool {
        rows.f0_mut(0).copy_from_slice(vz);
        rows.f0_mut(1).fill(self.offset);
        rows.g_mut(1, 0).fill(self.accel);
        rows.h_mut(1, 0).fill(1.0);
        true
    }
}
