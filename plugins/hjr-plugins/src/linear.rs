//! Linear time-invariant systems `x' = A x + B u + E d`, given by their matrices.

use hjr::model::dynamics::{RowTerms, Subsystem};
use hjr::model::dynamics::{MAX_INPUT, MAX_STATE};
use hjr::model::sets::InputSet;
use hjr::{AffineTerms, Dims, Dynamics, DynamicsSpec, Error, Result, System};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Linear {
    /// `n × n`, rows.
    pub a: Vec<Vec<f64>>,
    /// `n × m`, rows.
    pub b: Vec<Vec<f64>>,
    /// `n × q`, rows (empty rows or omitted: no disturbance).
    #[serde(default)]
    pub e: Vec<Vec<f64>>,
    pub control: Box<dyn InputSet>,
    /// Optional state names.
    #[serde(default)]
    pub names: Vec<String>,
    /// Optional decomposition into self-contained subsystems (checked against `a`, `b`, `e`).
    #[serde(default)]
    pub subsystems: Vec<Subsystem>,
}

impl Linear {
    fn n(&self) -> usize {
        self.a.len()
    }
    fn cols(rows: &[Vec<f64>]) -> usize {
        rows.first().map_or(0, Vec::len)
    }
}

/// The model a [`Linear`] config builds: rows padded to fixed sizes so the per-node copy
/// is a handful of vector moves.
#[derive(Debug, Clone)]
struct LinearModel {
    dims: Dims,
    a: Vec<[f64; MAX_STATE]>,
    b: Vec<[f64; MAX_INPUT]>,
    e: Vec<[f64; MAX_INPUT]>,
    spec: Linear,
}

fn padded<const N: usize>(rows: &[Vec<f64>], n: usize) -> Vec<[f64; N]> {
    (0..n)
        .map(|i| {
            let mut row = [0.0; N];
            if let Some(r) = rows.get(i) {
                row[..r.len()].copy_from_slice(r);
            }
            row
        })
        .collect()
}

impl Dynamics for LinearModel {
    fn dims(&self) -> Dims {
        self.dims
    }
    fn control_set(&self) -> &dyn InputSet {
        &*self.spec.control
    }
    fn state_names(&self) -> Vec<String> {
        self.spec.state_names()
    }
    fn subsystems(&self) -> Vec<Subsystem> {
        self.spec.subsystems.clone()
    }
    #[inline(always)]
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        let n = self.dims.state;
        for i in 0..n {
            let a = &self.a[i];
            t.f0[i] = (0..n).map(|k| a[k] * x[k]).sum();
            t.g[i] = self.b[i];
            t.h[i] = self.e[i];
        }
        true
    }
    fn affine_row(&self, x: &mut [f64], last: &[f64], rows: &mut RowTerms) -> bool {
        // Along a row only the last coordinate moves: f0_k = (A x)_k with x_last = last[i].
        let Dims { state: n, control: m, disturbance: q } = self.dims;
        for k in 0..n {
            let a = &self.a[k];
            let fixed: f64 = (0..n - 1).map(|l| a[l] * x[l]).sum();
            let slope = a[n - 1];
            for (f, &xl) in rows.f0_mut(k).iter_mut().zip(last) {
                *f = fixed + slope * xl;
            }
            for j in 0..m {
                rows.g_mut(k, j).fill(self.b[k][j]);
            }
            for j in 0..q {
                rows.h_mut(k, j).fill(self.e[k][j]);
            }
        }
        true
    }
}

impl Linear {
    fn state_names(&self) -> Vec<String> {
        if self.names.len() == self.n() {
            self.names.clone()
        } else {
            (0..self.n()).map(|k| format!("x{k}")).collect()
        }
    }
}

impl Linear {
    fn dims(&self) -> Dims {
        Dims { state: self.n(), control: Self::cols(&self.b), disturbance: Self::cols(&self.e) }
    }
}

fn check_matrix(key: &str, rows: &[Vec<f64>], n: usize, cols: usize) -> Result<()> {
    if rows.len() != n {
        return Err(Error::input(key, format!("expected {n} rows (one per state), got {}", rows.len())));
    }
    for (i, r) in rows.iter().enumerate() {
        if r.len() != cols {
            return Err(Error::input(format!("{key}[{i}]"), format!("expected {cols} entries, got {}", r.len())));
        }
        if let Some(j) = r.iter().position(|v| !v.is_finite()) {
            return Err(Error::input(format!("{key}[{i}][{j}]"), "expected a finite number"));
        }
    }
    Ok(())
}

#[typetag::serde]
impl DynamicsSpec for Linear {
    fn build(&self) -> Result<System> {
        let n = self.n();
        if n == 0 {
            return Err(Error::input("a", "expected at least one row"));
        }
        check_matrix("a", &self.a, n, n)?;
        check_matrix("b", &self.b, n, Self::cols(&self.b))?;
        if !self.e.is_empty() {
            check_matrix("e", &self.e, n, Self::cols(&self.e))?;
        }
        let dims = self.dims();
        if n > MAX_STATE || dims.control > MAX_INPUT || dims.disturbance > MAX_INPUT {
            return Err(Error::input("a", format!("at most {MAX_STATE} states and {MAX_INPUT} inputs are supported")));
        }
        System::new(LinearModel {
            dims,
            a: padded(&self.a, n),
            b: padded(&self.b, n),
            e: padded(&self.e, n),
            spec: self.clone(),
        })
    }
}
