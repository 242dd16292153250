//! `x1' = x2`, `x2' = u + d`: the textbook system whose safe set has a closed form.

use hjr::model::dynamics::RowTerms;
use hjr::model::sets::{BoxSet, InputSet};
use hjr::{AffineTerms, Dims, Dynamics, DynamicsSpec, Result, System};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DoubleIntegrator {
    #[serde(default = "unit_box")]
    pub control: Box<dyn InputSet>,
}

fn unit_box() -> Box<dyn InputSet> {
    BoxSet::boxed(&[-1.0], &[1.0])
}

impl Default for DoubleIntegrator {
    fn default() -> Self {
        DoubleIntegrator { control: unit_box() }
    }
}

impl Dynamics for DoubleIntegrator {
    fn dims(&self) -> Dims {
        Dims { state: 2, control: 1, disturbance: 1 }
    }
    fn control_set(&self) -> &dyn InputSet {
        &*self.control
    }
    fn state_names(&self) -> Vec<String> {
        vec!["position".into(), "velocity".into()]
    }
    #[inline(always)]
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        t.f0[0] = x[1];
        t.set_g(1, 0, 1.0);
        t.set_h(1, 0, 1.0);
        true
    }
    fn affine_row(&self, _x: &mut [f64], last: &[f64], rows: &mut RowTerms) -> bool {
        rows.f0_mut(0).copy_from_slice(last);
        rows.g_mut(1, 0).fill(1.0);
        rows.h_mut(1, 0).fill(1.0);
        true
    }
}

#[typetag::serde]
impl DynamicsSpec for DoubleIntegrator {
    fn build(&self) -> Result<System> {
        System::new(self.clone())
    }
}
