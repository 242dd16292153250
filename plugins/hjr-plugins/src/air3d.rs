//! Air3D, the pursuit–evasion benchmark of ToolboxLS and hj_reachability, in the evader's
//! frame: `x' = −v_e + v_p cos ψ + u y`, `y' = v_p sin ψ − u x`, `ψ' = d − u`, with the
//! evader's turn rate `u` the control and the pursuer's turn rate `d` the disturbance.

use hjr::model::dynamics::{LastAxisTable, RowTerms};
use hjr::model::sets::{BoxSet, InputSet};
use hjr::{AffineTerms, Dims, Dynamics, DynamicsSpec, Error, Result, System};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Air3D {
    #[serde(default = "five")]
    pub evader_speed: f64,
    #[serde(default = "five")]
    pub pursuer_speed: f64,
    #[serde(default = "unit_box")]
    pub control: Box<dyn InputSet>,
}

fn five() -> f64 {
    5.0
}
fn unit_box() -> Box<dyn InputSet> {
    BoxSet::boxed(&[-1.0], &[1.0])
}

impl Default for Air3D {
    fn default() -> Self {
        Air3D { evader_speed: 5.0, pursuer_speed: 5.0, control: unit_box() }
    }
}

impl Dynamics for Air3D {
    fn dims(&self) -> Dims {
        Dims { state: 3, control: 1, disturbance: 1 }
    }
    fn control_set(&self) -> &dyn InputSet {
        &*self.control
    }
    fn state_names(&self) -> Vec<String> {
        vec!["x".into(), "y".into(), "psi".into()]
    }
    #[inline(always)]
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        let (s, c) = x[2].sin_cos();
        t.f0[0] = -self.evader_speed + self.pursuer_speed * c;
        t.f0[1] = self.pursuer_speed * s;
        t.set_g(0, 0, x[1]);
        t.set_g(1, 0, -x[0]);
        t.set_g(2, 0, -1.0);
        t.set_h(2, 0, 1.0);
        true
    }
    fn affine_row(&self, x: &mut [f64], last: &[f64], rows: &mut RowTerms) -> bool {
        let table = self.last_axis_table(last);
        self.affine_row_tabled(x, last, LastAxisTable::new(&table, 0, last.len()), rows)
    }
    /// `cos ψ` and `sin ψ` along ψ: per node they cost more than the rest of the stage.
    fn last_axis_table(&self, last: &[f64]) -> Vec<Vec<f64>> {
        let (s, c): (Vec<f64>, Vec<f64>) = last.iter().map(|psi| psi.sin_cos()).unzip();
        vec![c, s]
    }
    fn affine_row_tabled(&self, x: &mut [f64], _last: &[f64], table: LastAxisTable, rows: &mut RowTerms) -> bool {
        let (cos, sin) = (table.column(0), table.column(1));
        for (f, c) in rows.f0_mut(0).iter_mut().zip(cos) {
            *f = -self.evader_speed + self.pursuer_speed * c;
        }
        for (f, s) in rows.f0_mut(1).iter_mut().zip(sin) {
            *f = self.pursuer_speed * s;
        }
        rows.g_mut(0, 0).fill(x[1]);
        rows.g_mut(1, 0).fill(-x[0]);
        rows.g_mut(2, 0).fill(-1.0);
        rows.h_mut(2, 0).fill(1.0);
        true
    }
}

#[typetag::serde]
impl DynamicsSpec for Air3D {
    fn build(&self) -> Result<System> {
        for (key, v) in [("evader_speed", self.evader_speed), ("pursuer_speed", self.pursuer_speed)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::input(key, format!("expected a finite speed >= 0, got {v}")));
            }
        }
        System::new(self.clone())
    }
}
