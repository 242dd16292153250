//! Linear time-invariant systems `x' = A x + B u + E d`, given by their matrices.

use hjr::sets::InputSet;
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
}

impl Linear {
    fn n(&self) -> usize {
        self.a.len()
    }
    fn cols(rows: &[Vec<f64>]) -> usize {
        rows.first().map_or(0, Vec::len)
    }
}

impl Dynamics for Linear {
    fn dims(&self) -> Dims {
        Dims { state: self.n(), control: Self::cols(&self.b), disturbance: Self::cols(&self.e) }
    }
    fn control_set(&self) -> &dyn InputSet {
        &*self.control
    }
    fn state_names(&self) -> Vec<String> {
        if self.names.len() == self.n() {
            self.names.clone()
        } else {
            (0..self.n()).map(|k| format!("x{k}")).collect()
        }
    }
    #[inline]
    fn affine(&self, x: &[f64], t: &mut AffineTerms) -> bool {
        let Dims { control: m, disturbance: q, .. } = t.dims;
        for (i, row) in self.a.iter().enumerate() {
            t.f0[i] = row.iter().zip(x).map(|(a, b)| a * b).sum();
            t.g[i * m..(i + 1) * m].copy_from_slice(&self.b[i]);
            if q > 0 {
                t.h[i * q..(i + 1) * q].copy_from_slice(&self.e[i]);
            }
        }
        true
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
        System::new(self.clone())
    }
}
