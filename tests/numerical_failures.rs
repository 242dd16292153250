//! A model that produces NaN is reported as a numerical error, not a silent "converged".

mod common;
use common::example;
use hjr::app::config::Config;
use hjr::model::sets::{BoxSet, InputSet};
use hjr::{AffineTerms, Dims, Dynamics, ErrorKind, Silent, System};

struct Broken(Box<dyn InputSet>);

impl Dynamics for Broken {
    fn dims(&self) -> Dims {
        Dims { state: 2, control: 1, disturbance: 1 }
    }
    fn control_set(&self) -> &dyn InputSet {
        &*self.0
    }
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        t.f0[0] = if x[0] > 0.5 { f64::NAN } else { x[1] };
        t.set_g(1, 0, 1.0);
        t.set_h(1, 0, 1.0);
        true
    }
}

#[test]
fn nan_in_the_dynamics_is_a_numerical_error() {
    let config = Config::from_toml(&example("double_integrator.toml"), &["grid.shape=[31,31]".into()]).unwrap();
    let (_, problem) = config.resolve().unwrap();
    let system = System::new(Broken(BoxSet::boxed(&[-1.0], &[1.0]))).unwrap();
    let e = system.solve(&problem, None, &mut Silent).unwrap_err();
    assert_eq!(e.kind, ErrorKind::Numerical, "{e}");
    assert!(e.message.contains("NaN"));
}
