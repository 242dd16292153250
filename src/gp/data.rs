//! Measured disturbances `(x_j, d_j)`: in memory, and from CSV files.
//!
//! The CSV format: a header row naming the columns; the state columns (any names), then a
//! column `d` with the measured disturbance, optionally followed by `d_var`, the known noise
//! variance of that sample. A GP reads the state columns it is given by index (`inputs`).

use crate::error::{Error, Result};
use std::path::Path;

/// Samples of one disturbance component over `dim` GP inputs.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Samples {
    pub dim: usize,
    /// Inputs, row-major: sample `j` is `x[j*dim..(j+1)*dim]`.
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// Known per-sample noise variances (added to the fitted noise), if measured.
    pub noise: Option<Vec<f64>>,
}

impl Samples {
    pub fn new(dim: usize) -> Self {
        Samples { dim, ..Default::default() }
    }

    pub fn len(&self) -> usize {
        self.y.len()
    }

    pub fn is_empty(&self) -> bool {
        self.y.is_empty()
    }

    pub fn input(&self, j: usize) -> &[f64] {
        &self.x[j * self.dim..(j + 1) * self.dim]
    }

    /// Appends one sample; `noise` is its known variance (0 when only the fitted noise applies).
    pub fn push(&mut self, x: &[f64], y: f64, noise: f64) -> Result<()> {
        if x.len() != self.dim {
            return Err(Error::input("samples", format!("expected {} inputs, got {}", self.dim, x.len())));
        }
        if !(x.iter().all(|v| v.is_finite()) && y.is_finite() && noise.is_finite() && noise >= 0.0) {
            return Err(Error::input("samples", "a sample must be finite, with a noise variance >= 0"));
        }
        if noise > 0.0 && self.noise.is_none() {
            self.noise = Some(vec![0.0; self.len()]);
        }
        self.x.extend_from_slice(x);
        self.y.push(y);
        if let Some(n) = &mut self.noise {
            n.push(noise);
        }
        Ok(())
    }

    /// Keeps only the newest `n` samples.
    pub fn keep_last(&mut self, n: usize) {
        let drop = self.len().saturating_sub(n);
        if drop > 0 {
            self.x.drain(..drop * self.dim);
            self.y.drain(..drop);
            if let Some(v) = &mut self.noise {
                v.drain(..drop);
            }
        }
    }

    /// At most `n` samples spread evenly over the data (all of them if there are fewer).
    pub fn subset(&self, n: usize) -> Samples {
        if self.len() <= n {
            return self.clone();
        }
        let mut out = Samples::new(self.dim);
        for i in 0..n {
            let j = i * self.len() / n;
            let noise = self.noise.as_ref().map_or(0.0, |v| v[j]);
            out.x.extend_from_slice(self.input(j));
            out.y.push(self.y[j]);
            if self.noise.is_some() {
                out.noise.get_or_insert_with(Vec::new).push(noise);
            }
        }
        out
    }
}

/// A data file: every state column, the disturbance column and the optional variances.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub state_columns: Vec<String>,
    /// Rows of state values.
    pub states: Vec<Vec<f64>>,
    pub d: Vec<f64>,
    pub d_var: Option<Vec<f64>>,
}

impl Table {
    /// Parses CSV text; `what` names the source in errors (a path).
    pub fn parse(text: &str, what: &str) -> Result<Table> {
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines.next().ok_or_else(|| Error::input(what, "the data file is empty"))?;
        let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
        let with_var = names.last().map(String::as_str) == Some("d_var");
        let d_at = names.len().checked_sub(1 + with_var as usize);
        let Some(d_at) = d_at.filter(|&at| at > 0 && names[at] == "d") else {
            return Err(Error::input(
                what,
                format!(
                    "the header must be the state columns, then `d` (optionally then `d_var`); got `{}`",
                    header.trim()
                ),
            ));
        };
        let mut table = Table { state_columns: names[..d_at].to_vec(), states: Vec::new(), d: Vec::new(), d_var: None };
        for (i, line) in lines {
            let fields = split_row(line, names.len(), what, i + 1)?;
            let values: Vec<f64> =
                fields.iter().zip(&names).map(|(f, name)| number(f, name, what, i + 1)).collect::<Result<_>>()?;
            if with_var {
                let v = values[d_at + 1];
                if v < 0.0 {
                    return Err(Error::input(format!("{what}:{}", i + 1), "`d_var` must be >= 0"));
                }
                table.d_var.get_or_insert_with(Vec::new).push(v);
            }
            table.states.push(values[..d_at].to_vec());
            table.d.push(values[d_at]);
        }
        if table.d.is_empty() {
            return Err(Error::input(what, "the data file has a header but no samples"));
        }
        Ok(table)
    }

    pub fn read(path: &Path) -> Result<Table> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Table::parse(&text, &path.display().to_string())
    }

    /// The samples over the state columns `inputs` (indices into the state columns); `key`
    /// names the setting in errors.
    pub fn samples(&self, inputs: &[usize], key: &str) -> Result<Samples> {
        if inputs.is_empty() {
            return Err(Error::input(key, "expected at least one input column"));
        }
        if let Some(&bad) = inputs.iter().find(|&&k| k >= self.state_columns.len()) {
            return Err(Error::input(
                key,
                format!(
                    "input {bad} is out of range: the data has {} state columns ({})",
                    self.state_columns.len(),
                    self.state_columns.join(", ")
                ),
            ));
        }
        let mut s = Samples::new(inputs.len());
        for (j, row) in self.states.iter().enumerate() {
            s.x.extend(inputs.iter().map(|&k| row[k]));
            s.y.push(self.d[j]);
        }
        s.noise = self.d_var.clone();
        Ok(s)
    }
}

/// The fields of a data row, which must have as many as the header.
fn split_row<'a>(line: &'a str, columns: usize, what: &str, line_number: usize) -> Result<Vec<&'a str>> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    if fields.len() != columns {
        return Err(Error::input(
            format!("{what}:{line_number}"),
            format!("expected {columns} columns like the header, got {}", fields.len()),
        ));
    }
    Ok(fields)
}

/// A finite number from field `f` of column `name` on line `line` of `what`.
fn number(f: &str, name: &str, what: &str, line: usize) -> Result<f64> {
    match f.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(Error::input(format!("{what}:{line}"), format!("column `{name}`: `{f}` is not a finite number"))),
    }
}

/// Query points: a header and rows of state values. Trailing `d` and `d_var` columns are
/// ignored, so a data file can be its own query.
pub fn read_points(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>)> {
    let what = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| Error::input(&what, "the query file is empty"))?;
    let names: Vec<String> = header.split(',').map(|s| s.trim().to_string()).collect();
    let mut states = names.len();
    for tail in ["d_var", "d"] {
        if states > 0 && names[states - 1] == tail {
            states -= 1;
        }
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        let fields = split_row(line, names.len(), &what, i + 1)?;
        let row = fields[..states]
            .iter()
            .zip(&names)
            .map(|(f, name)| number(f, name, &what, i + 1))
            .collect::<Result<Vec<f64>>>()?;
        rows.push(row);
    }
    Ok((names[..states].to_vec(), rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_reads_states_disturbances_and_variances() {
        let t = Table::parse("px,pz,d,d_var\n0,1,0.5,0.01\n1,2,-0.5,0.02\n", "w.csv").unwrap();
        assert_eq!(t.state_columns, ["px", "pz"]);
        let s = t.samples(&[1], "inputs").unwrap();
        assert_eq!((s.x.as_slice(), s.y.as_slice()), (&[1.0, 2.0][..], &[0.5, -0.5][..]));
        assert_eq!(s.noise, Some(vec![0.01, 0.02]));
    }

    #[test]
    fn bad_files_name_the_line_and_the_column() {
        let e = Table::parse("", "w.csv").unwrap_err();
        assert!(e.message.contains("empty"));
        let e = Table::parse("x,d\n", "w.csv").unwrap_err();
        assert!(e.message.contains("no samples"));
        let e = Table::parse("x,y\n1,2\n", "w.csv").unwrap_err();
        assert!(e.message.contains("`d`"));
        let e = Table::parse("x,d\n1,2\n3\n", "w.csv").unwrap_err();
        assert_eq!(e.key, "w.csv:3");
        let e = Table::parse("x,d\n1,NaN\n", "w.csv").unwrap_err();
        assert!(e.key == "w.csv:2" && e.message.contains("`d`"), "{e}");
        let t = Table::parse("x,d\n1,2\n", "w.csv").unwrap();
        let e = t.samples(&[1], "inputs").unwrap_err();
        assert!(e.key == "inputs" && e.message.contains("out of range"), "{e}");
    }

    #[test]
    fn windows_and_subsets_keep_the_samples_aligned() {
        let mut s = Samples::new(1);
        for j in 0..10 {
            s.push(&[j as f64], 2.0 * j as f64, if j == 3 { 0.1 } else { 0.0 }).unwrap();
        }
        let sub = s.subset(5);
        assert_eq!(sub.x, [0.0, 2.0, 4.0, 6.0, 8.0]);
        assert_eq!(sub.y, [0.0, 4.0, 8.0, 12.0, 16.0]);
        s.keep_last(4);
        assert_eq!((s.x.as_slice(), s.y.as_slice()), (&[6.0, 7.0, 8.0, 9.0][..], &[12.0, 14.0, 16.0, 18.0][..]));
        assert_eq!(s.noise.as_ref().unwrap().len(), 4);
        assert!(s.push(&[f64::NAN], 0.0, 0.0).is_err());
    }
}
