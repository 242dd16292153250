//! `type = "Expr"`: a control-affine model `x' = f(x, t) + g(x, t) u + e(x, t) d` written in
//! the config as expression strings over the state names, named parameters and the time
//! `t`. Parsed and compiled once at build; evaluated through the row fast path (see
//! `program`), so a model written this way runs at about the speed of one written in Rust.
//!
//! Written by hand rather than with an expression crate: the crates evaluate one point per
//! call, while the kernel asks for whole rows, and the row path needs each subexpression's
//! dependence (row scalar, last-axis table, elementwise) — see the README's "Your own
//! dynamics" for the measurement behind the choice.

mod parse;
mod program;

use hjr::model::dynamics::{LastAxisTable, RowTerms, Subsystem};
use hjr::model::sets::InputSet;
use hjr::{AffineTerms, Dims, Dynamics, DynamicsSpec, Error, Result, System};
use parse::{Meaning, Names, Tree};
use program::{Program, RowValue};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::collections::BTreeMap;

/// One term of `f`, `g` or `e`: an expression, or a plain number.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Term {
    Number(f64),
    Text(String),
}

impl Term {
    fn text(&self) -> String {
        match self {
            Term::Number(v) => format!("{v:?}"),
            Term::Text(s) => s.clone(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expr {
    /// State names, in grid-axis order; expressions refer to states by these names.
    pub states: Vec<String>,
    /// Named constants the expressions may use.
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// The drift `f`, one term per state.
    pub f: Vec<Term>,
    /// The control matrix, one row per state, one column per control.
    pub g: Vec<Vec<Term>>,
    /// The disturbance matrix, one row per state (omitted: no disturbance).
    #[serde(default)]
    pub e: Vec<Vec<Term>>,
    pub control: Box<dyn InputSet>,
    /// Optional decomposition into self-contained subsystems (checked by hjr).
    #[serde(default)]
    pub subsystems: Vec<Subsystem>,
}

/// Names the expressions of one model may use, and the parameters they did use.
struct ModelNames<'a>(&'a Expr, RefCell<std::collections::BTreeSet<String>>);

/// Names an expression may not take for a state or parameter.
const RESERVED: [&str; 2] = ["t", "pi"];

impl Names for ModelNames<'_> {
    fn meaning(&self, name: &str) -> Option<Meaning> {
        let spec = self.0;
        if let Some(k) = spec.states.iter().position(|s| s == name) {
            return Some(Meaning::Input(k));
        }
        match name {
            "t" => Some(Meaning::Input(spec.states.len())),
            "pi" => Some(Meaning::Number(std::f64::consts::PI)),
            _ => spec.params.get(name).map(|v| {
                self.1.borrow_mut().insert(name.to_string());
                Meaning::Number(*v)
            }),
        }
    }
    fn known(&self) -> String {
        let mut names: Vec<&str> = self.0.states.iter().map(String::as_str).collect();
        names.extend(self.0.params.keys().map(String::as_str));
        names.extend(RESERVED);
        format!("{}; controls and disturbances enter through the columns of the matrices g and e", names.join(", "))
    }
}

fn is_identifier(name: &str) -> bool {
    let mut chars = name.chars();
    chars.next().is_some_and(|c| c.is_alphabetic() || c == '_') && chars.all(|c| c.is_alphanumeric() || c == '_')
}

impl Expr {
    fn dims(&self) -> Dims {
        let cols = |rows: &[Vec<Term>]| rows.first().map_or(0, Vec::len);
        Dims { state: self.states.len(), control: cols(&self.g), disturbance: cols(&self.e) }
    }

    fn check_names(&self) -> Result<()> {
        if self.states.is_empty() {
            return Err(Error::input("states", "expected at least one state name"));
        }
        let functions = parse::function_names();
        let taken = |name: &str| RESERVED.contains(&name) || functions.split(", ").any(|f| f == name);
        for (i, name) in self.states.iter().enumerate() {
            let key = format!("states[{i}]");
            if !is_identifier(name) {
                return Err(Error::input(key, format!("expected a name of letters, digits and `_`, got `{name}`")));
            }
            if taken(name) {
                return Err(Error::input(key, format!("`{name}` is reserved (the time, a constant or a function)")));
            }
            if self.states[..i].contains(name) {
                return Err(Error::input(key, format!("`{name}` names two states")));
            }
        }
        for (name, v) in &self.params {
            let key = format!("params.{name}");
            if !is_identifier(name) || taken(name) || self.states.contains(name) {
                return Err(Error::input(key, "expected a name that is not a state, `t`, `pi` or a function"));
            }
            if !v.is_finite() {
                return Err(Error::input(key, format!("expected a finite number, got {v}")));
            }
        }
        Ok(())
    }

    /// Every term, in output order (`f`, then `g` and `e` row by row), with its key.
    fn terms(&self) -> Result<Vec<(String, &Term)>> {
        let n = self.states.len();
        let Dims { control: m, disturbance: q, .. } = self.dims();
        if self.f.len() != n {
            return Err(Error::input("f", format!("expected {n} terms (one per state), got {}", self.f.len())));
        }
        let mut terms: Vec<(String, &Term)> = self.f.iter().enumerate().map(|(i, t)| (format!("f[{i}]"), t)).collect();
        for (key, rows, cols) in [("g", &self.g, m), ("e", &self.e, q)] {
            if key == "e" && rows.is_empty() {
                continue;
            }
            if rows.len() != n {
                return Err(Error::input(key, format!("expected {n} rows (one per state), got {}", rows.len())));
            }
            for (i, row) in rows.iter().enumerate() {
                if row.len() != cols {
                    return Err(Error::input(
                        format!("{key}[{i}]"),
                        format!("expected {cols} terms, got {}", row.len()),
                    ));
                }
                terms.extend(row.iter().enumerate().map(|(j, t)| (format!("{key}[{i}][{j}]"), t)));
            }
        }
        Ok(terms)
    }

    fn compile(&self) -> Result<Program> {
        self.check_names()?;
        let names = ModelNames(self, RefCell::default());
        let mut trees: Vec<Tree> = Vec::new();
        for (key, term) in self.terms()? {
            let text = term.text();
            let tree = parse::parse(&text, &names)
                .map_err(|e| Error::input(key, format!("`{text}`: at character {}, {}", e.at, e.message)))?;
            trees.push(tree);
        }
        // A parameter no term reads is most likely a misspelt one that a term meant to read.
        if let Some(unused) = self.params.keys().find(|p| !names.1.borrow().contains(*p)) {
            return Err(Error::input(
                format!("params.{unused}"),
                "not read by any term of f, g or e (a misspelt name?): use it or remove it",
            ));
        }
        Ok(Program::compile(&trees, self.states.len()))
    }
}

/// The model an [`Expr`] config builds.
#[derive(Debug, Clone)]
struct ExprModel {
    dims: Dims,
    program: Program,
    spec: Expr,
}

thread_local! {
    /// Per-thread evaluation scratch: per-op values, per-op rows, outputs.
    static SCRATCH: RefCell<(Vec<f64>, Vec<f64>, Vec<f64>)> = const { RefCell::new((Vec::new(), Vec::new(), Vec::new())) };
}

impl ExprModel {
    fn terms_at(&self, t: f64, x: &[f64], terms: &mut AffineTerms) -> bool {
        let Dims { state: n, control: m, disturbance: q } = self.dims;
        SCRATCH.with(|s| {
            let (values, _, out) = &mut *s.borrow_mut();
            out.resize(n * (1 + m + q), 0.0);
            self.program.eval_point(x, t, values, out);
            terms.f0[..n].copy_from_slice(&out[..n]);
            for k in 0..n {
                terms.g[k][..m].copy_from_slice(&out[n + k * m..][..m]);
                terms.h[k][..q].copy_from_slice(&out[n + n * m + k * q..][..q]);
            }
        });
        true
    }

    fn row_at(&self, t: f64, x: &mut [f64], table: LastAxisTable, rows: &mut RowTerms) -> bool {
        let Dims { state: n, control: m, disturbance: q } = self.dims;
        let len = rows.len;
        let column = |c: usize| table.column(c);
        SCRATCH.with(|s| {
            let (scalars, scratch, _) = &mut *s.borrow_mut();
            self.program.eval_row(x, t, len, &column, scalars, scratch, |o, value| {
                // The rows arrive zeroed: structural zeros need no writing.
                if self.program.constant_output(o) == Some(0.0) {
                    return;
                }
                let target = if o < n {
                    rows.f0_mut(o)
                } else if o < n + n * m {
                    let e = o - n;
                    rows.g_mut(e / m, e % m)
                } else {
                    let e = o - n - n * m;
                    rows.h_mut(e / q, e % q)
                };
                match value {
                    RowValue::Same(v) => target.fill(v),
                    RowValue::Each(v) => target.copy_from_slice(v),
                }
            });
        });
        true
    }
}

impl Dynamics for ExprModel {
    fn dims(&self) -> Dims {
        self.dims
    }
    fn control_set(&self) -> &dyn InputSet {
        &*self.spec.control
    }
    fn state_names(&self) -> Vec<String> {
        self.spec.states.clone()
    }
    fn subsystems(&self) -> Vec<Subsystem> {
        self.spec.subsystems.clone()
    }
    fn affine(&self, x: &[f64], terms: &mut AffineTerms) -> bool {
        self.terms_at(0.0, x, terms)
    }
    fn affine_at(&self, t: f64, x: &[f64], terms: &mut AffineTerms) -> bool {
        self.terms_at(t, x, terms)
    }
    fn time_varying(&self) -> bool {
        self.program.reads_time()
    }
    fn affine_row(&self, x: &mut [f64], last: &[f64], rows: &mut RowTerms) -> bool {
        let table = self.program.table(last);
        self.row_at(0.0, x, LastAxisTable::new(&table, 0, last.len()), rows)
    }
    fn last_axis_table(&self, last: &[f64]) -> Vec<Vec<f64>> {
        self.program.table(last)
    }
    fn affine_row_tabled(&self, x: &mut [f64], _last: &[f64], table: LastAxisTable, rows: &mut RowTerms) -> bool {
        self.row_at(0.0, x, table, rows)
    }
    fn affine_row_at(&self, t: f64, x: &mut [f64], _last: &[f64], table: LastAxisTable, rows: &mut RowTerms) -> bool {
        self.row_at(t, x, table, rows)
    }
}

#[typetag::serde(name = "Expr")]
impl DynamicsSpec for Expr {
    fn build(&self) -> Result<System> {
        let program = self.compile()?;
        System::new(ExprModel { dims: self.dims(), program, spec: self.clone() })
    }
}
