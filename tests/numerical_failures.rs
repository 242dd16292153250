//! A NaN is never a silent "converged": a model whose terms are not finite at a grid node is
//! named before the solve (the user can mend it), and a NaN that reaches the march anyway is
//! a numerical error.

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
fn nan_in_the_dynamics_is_named_with_its_node_before_the_solve() {
    let config = Config::from_toml(&example("double_integrator.toml"), &["grid.shape=[31,31]".into()]).unwrap();
    let (_, problem) = config.resolve().unwrap();
    let system = System::new(Broken(BoxSet::boxed(&[-1.0], &[1.0]))).unwrap();
    let e = system.solve(&problem, None, &mut Silent).unwrap_err();
    assert_eq!((e.kind, e.exit_code(), e.key.as_str()), (ErrorKind::Input, 2, "dynamics"), "{e}");
    assert!(e.message.contains("f0[0] is NaN") && e.message.contains("finite at every grid node"), "{e}");
}

#[test]
fn a_nan_that_reaches_the_march_is_a_numerical_error() {
    let config = Config::from_toml(&example("double_integrator.toml"), &["grid.shape=[31,31]".into()]).unwrap();
    let (system, mut problem) = config.resolve().unwrap();
    let middle = problem.set_values.len() / 2;
    problem.set_values[middle] = f64::NAN;
    let e = system.solve(&problem, None, &mut Silent).unwrap_err();
    assert_eq!(e.kind, ErrorKind::Numerical, "{e}");
    assert!(e.message.contains("NaN"));
}
