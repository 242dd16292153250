//! Linear systems `x' = A x + B u + E d + c + w(t)`, given by their matrices, an optional
//! constant drift `c` and an optional forcing schedule `w(t)` (which makes them time-varying).

use hjr::model::dynamics::{LastAxisTable, RowTerms, Subsystem};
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
    /// A constant drift added to the rates, one per state (omitted: none).
    #[serde(default)]
    pub c: Vec<f64>,
    /// A forcing `w(t)` added to the rates: the model becomes time-varying.
    #[serde(default)]
    pub forcing: Option<Forcing>,
}

/// `w(t)`, one vector per time, linear in between and held at the first and last values
/// outside `times` (`t` in seconds from the instant the computed set refers to).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Forcing {
    pub times: Vec<f64>,
    pub values: Vec<Vec<f64>>,
}

impl Forcing {
    fn check(&self, n: usize) -> Result<()> {
        if self.times.is_empty() {
            return Err(Error::input("forcing.times", "expected at least one time"));
        }
        if self.values.len() != self.times.len() {
            return Err(Error::input(
                "forcing.values",
                format!("expected one value per time ({}), got {}", self.times.len(), self.values.len()),
            ));
        }
        if let Some(i) = (0..self.times.len()).find(|&i| !self.times[i].is_finite()) {
            return Err(Error::input(format!("forcing.times[{i}]"), "expected a finite number"));
        }
        if let Some(i) = (1..self.times.len()).find(|&i| self.times[i] <= self.times[i - 1]) {
            return Err(Error::input(format!("forcing.times[{i}]"), "expected increasing times"));
        }
        check_matrix("forcing.values", &self.values, self.times.len(), n)
    }
    /// `w(t)` into `out`.
    fn at(&self, t: f64, out: &mut [f64]) {
        let (times, last) = (&self.times, self.times.len() - 1);
        let (i, j, s) = if t <= times[0] {
            (0, 0, 0.0)
        } else if t >= times[last] {
            (last, last, 0.0)
        } else {
            let i = times.partition_point(|&ti| ti <= t) - 1;
            (i, i + 1, (t - times[i]) / (times[i + 1] - times[i]))
        };
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.values[i][k] + s * (self.values[j][k] - self.values[i][k]);
        }
    }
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
    c: [f64; MAX_STATE],
    spec: Linear,
}

impl LinearModel {
    /// `c + w(t)`.
    #[inline(always)]
    fn drift(&self, t: f64) -> [f64; MAX_STATE] {
        let mut out = self.c;
        if let Some(f) = &self.spec.forcing {
            let mut w = [0.0; MAX_STATE];
            f.at(t, &mut w[..self.dims.state]);
            out.iter_mut().zip(&w).for_each(|(o, w)| *o += w);
        }
        out
    }
    fn terms_at(&self, t: f64, x: &[f64], terms: &mut AffineTerms) -> bool {
        let n = self.dims.state;
        let drift = self.drift(t);
        for (i, &drift) in drift.iter().enumerate().take(n) {
            let a = &self.a[i];
            terms.f0[i] = (0..n).map(|k| a[k] * x[k]).sum::<f64>() + drift;
            terms.g[i] = self.b[i];
            terms.h[i] = self.e[i];
        }
        true
    }
    fn row_at(&self, t: f64, x: &mut [f64], last: &[f64], rows: &mut RowTerms) -> bool {
        // Along a row only the last coordinate moves: f0_k = (A x)_k + c_k + w_k(t) with
        // x_last = last[i].
        let Dims { state: n, control: m, disturbance: q } = self.dims;
        let drift = self.drift(t);
        for (k, &drift) in drift.iter().enumerate().take(n) {
            let a = &self.a[k];
            let fixed: f64 = (0..n - 1).map(|l| a[l] * x[l]).sum::<f64>() + drift;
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
        self.terms_at(0.0, x, t)
    }
    fn affine_row(&self, x: &mut [f64], last: &[f64], rows: &mut RowTerms) -> bool {
        self.row_at(0.0, x, last, rows)
    }
    fn time_varying(&self) -> bool {
        self.spec.forcing.is_some()
    }
    fn time_knots(&self) -> Vec<f64> {
        self.spec.forcing.as_ref().map_or_else(Vec::new, |f| f.times.clone())
    }
    fn affine_at(&self, t: f64, x: &[f64], terms: &mut AffineTerms) -> bool {
        self.terms_at(t, x, terms)
    }
    fn affine_row_at(&self, t: f64, x: &mut [f64], last: &[f64], _: LastAxisTable, rows: &mut RowTerms) -> bool {
        self.row_at(t, x, last, rows)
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
        if !self.c.is_empty() && self.c.len() != n {
            return Err(Error::input("c", format!("expected {n} entries (one per state), got {}", self.c.len())));
        }
        if let Some(j) = self.c.iter().position(|v| !v.is_finite()) {
            return Err(Error::input(format!("c[{j}]"), "expected a finite number"));
        }
        if let Some(f) = &self.forcing {
            f.check(n)?;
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
            c: padded::<MAX_STATE>(std::slice::from_ref(&self.c), 1)[0],
            spec: self.clone(),
        })
    }
}
