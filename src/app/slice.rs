//! `hjr slice`: a solved value function on a slice of the state space, written as `.npy`.
//! For a decomposed problem it is the full value `V(x) = max_i V_i(x_i)`
//! ([`combined_value`](crate::solve::decomposition::combined_value)), which no solve writes:
//! the full grid is never built.

use crate::app::config::Config;
use crate::app::output::{write_npy, Report};
use crate::error::{Error, Result};
use crate::numerics::grid::Grid;
use crate::numerics::scalar::Values;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One axis of the state space: its range, node count and topology (a `[grid]` column).
#[derive(Debug, Clone, PartialEq)]
pub struct AxisRange {
    pub lo: f64,
    pub hi: f64,
    pub nodes: usize,
    pub periodic: bool,
}

impl AxisRange {
    /// Every axis of a grid.
    pub fn of_grid(grid: &Grid) -> Vec<AxisRange> {
        (0..grid.ndim())
            .map(|k| AxisRange {
                lo: grid.lo()[k],
                hi: grid.hi()[k],
                nodes: grid.shape()[k],
                periodic: grid.is_periodic(k),
            })
            .collect()
    }

    /// Where a slice sits on this axis by default: the node nearest 0, or the middle.
    fn default_position(&self) -> f64 {
        if self.lo <= 0.0 && 0.0 <= self.hi {
            let cells = if self.periodic { self.nodes } else { self.nodes - 1 };
            let spacing = (self.hi - self.lo) / cells as f64;
            let i = ((0.0 - self.lo) / spacing).round().min((self.nodes - 1) as f64);
            self.lo + i * spacing
        } else {
            0.5 * (self.lo + self.hi)
        }
    }
}

/// Resolves an axis given by state name, `x<k>` or `k` (`key` names the option in errors).
pub fn axis_index(token: &str, names: &[String], key: &str) -> Result<usize> {
    let token = token.trim();
    let found = names
        .iter()
        .position(|n| n == token)
        .or_else(|| token.strip_prefix('x').and_then(|k| k.parse().ok()))
        .or_else(|| token.parse().ok())
        .filter(|&k: &usize| k < names.len());
    found.ok_or_else(|| {
        Error::input(
            key,
            format!(
                "unknown axis `{token}`: expected an index 0..{}, x<k>, or one of {}",
                names.len().saturating_sub(1),
                names.join(", ")
            ),
        )
    })
}

/// The slice position of every axis: `--at` values (`NAME=VALUE[,NAME=VALUE]`) for axes not
/// in `sliced`, else each axis's default (the node nearest 0, or the middle).
pub fn slice_position(axes: &[AxisRange], names: &[String], at: Option<&str>, sliced: &[usize]) -> Result<Vec<f64>> {
    let mut x: Vec<f64> = axes.iter().map(AxisRange::default_position).collect();
    for item in at.unwrap_or("").split(',').filter(|s| !s.trim().is_empty()) {
        let (name, value) =
            item.split_once('=').ok_or_else(|| Error::input("--at", format!("expected NAME=VALUE, got `{item}`")))?;
        let k = axis_index(name, names, "--at")?;
        if sliced.contains(&k) {
            return Err(Error::input(
                "--at",
                format!("`{}` is one of --axes: --at fixes only the other axes", names[k]),
            ));
        }
        let v: f64 = value
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| Error::input("--at", format!("expected a number for `{name}`, got `{value}`")))?;
        let AxisRange { lo, hi, periodic, .. } = axes[k];
        if periodic && !(lo..hi).contains(&v) {
            let same = lo + (v - lo).rem_euclid(hi - lo);
            return Err(Error::input(
                "--at",
                format!(
                    "`{name}` = {v} is outside the periodic axis's range [{lo}, {hi}): the same point is {same:.6}"
                ),
            ));
        }
        if !periodic && (v < lo || v > hi) {
            return Err(Error::input("--at", format!("`{name}` = {v} is outside the grid [{lo}, {hi}]")));
        }
        x[k] = v;
    }
    Ok(x)
}

/// What to slice.
#[derive(Debug, Clone, Default)]
pub struct SliceSpec<'a> {
    /// The sliced axes, comma-separated (1 to 6 of them).
    pub axes: &'a str,
    /// Where the other axes sit (`NAME=VALUE,...`).
    pub at: Option<&'a str>,
    /// Nodes along each sliced axis (default: the config's `[grid]` shape there).
    pub shape: Option<&'a [usize]>,
    /// One problem of the directory (default: the whole problem, or every subsystem combined).
    pub name: Option<&'a str>,
}

/// A value function on a slice.
#[derive(Debug, Clone, Serialize)]
pub struct Slice {
    /// The sliced axes' state names, in order, and their node coordinates.
    pub axes: Vec<String>,
    pub coordinates: Vec<Vec<f64>>,
    /// Where the other axes sit, by state name.
    pub fixed: Vec<(String, f64)>,
    /// The problems whose values were combined (`max` over them), each with the states it reads.
    pub parts: Vec<(String, Vec<String>)>,
    /// Row-major over `coordinates` (the last axis contiguous).
    #[serde(skip)]
    pub values: Vec<f64>,
}

impl Slice {
    pub fn shape(&self) -> Vec<usize> {
        self.coordinates.iter().map(Vec::len).collect()
    }
}

/// The value of a solve in `dir` on a slice: interpolated from the problem's grid, or for a
/// decomposed solve `max_i V_i(x_i)` over its subsystems (each interpolated on its own grid).
pub fn slice_dir(dir: &Path, spec: &SliceSpec) -> Result<Slice> {
    let config_path = dir.join("config.toml");
    let text = std::fs::read_to_string(&config_path).map_err(|_| {
        Error::input(
            config_path.display().to_string(),
            "missing: `hjr slice` reads the config that `hjr solve` saves beside its outputs (re-run the solve)",
        )
    })?;
    let config = Config::from_toml(&text, &[])?;
    let system = config.dynamics.build()?;
    let names = system.state_names();
    let g = &config.grid;
    let full: Vec<AxisRange> = (0..names.len())
        .map(|k| AxisRange { lo: g.lo[k], hi: g.hi[k], nodes: g.shape[k], periodic: g.periodic.contains(&k) })
        .collect();
    let report = Report::read(dir)?;
    // Each problem of the directory with the full-state indices it reads.
    let mut known: Vec<(String, Vec<usize>)> = vec![(config.name.clone(), (0..names.len()).collect())];
    for (sub, _) in system.subsystems()? {
        known.push((format!("{}_{}", config.name, sub.name), sub.states));
    }
    let solved: Vec<&str> = report.problems.iter().map(|p| p.name.as_str()).collect();
    let parts: Vec<(String, Vec<usize>)> = match spec.name {
        Some(n) => {
            if !solved.contains(&n) {
                return Err(Error::input(
                    "--name",
                    format!("no problem `{n}` in {}; it has {}", dir.display(), solved.join(", ")),
                ));
            }
            vec![known.iter().find(|(k, _)| k == n).cloned().ok_or_else(|| {
                Error::input("--name", format!("`{n}` is neither the saved config's problem nor one of its subsystems"))
            })?]
        }
        None if solved.contains(&config.name.as_str()) => vec![known[0].clone()],
        None => {
            let subs: Vec<(String, Vec<usize>)> =
                known[1..].iter().filter(|(k, _)| solved.contains(&&**k)).cloned().collect();
            if subs.is_empty() || subs.len() != solved.len() {
                return Err(Error::input(
                    "--name",
                    format!(
                        "{} holds {}, which are not the saved config's subsystems: pick one with --name",
                        dir.display(),
                        solved.join(", ")
                    ),
                ));
            }
            subs
        }
    };
    let tokens: Vec<&str> = spec.axes.split(',').collect();
    let sliced = tokens.iter().map(|t| axis_index(t, &names, "--axes")).collect::<Result<Vec<usize>>>()?;
    if (1..sliced.len()).any(|i| sliced[..i].contains(&sliced[i])) {
        return Err(Error::input("--axes", format!("expected different axes, got `{}`", spec.axes)));
    }
    let reads: Vec<usize> = parts.iter().flat_map(|(_, s)| s.iter().copied()).collect();
    if let Some(&k) = sliced.iter().find(|k| !reads.contains(k)) {
        return Err(Error::input("--axes", format!("`{}` is not a state of {}", names[k], parts[0].0)));
    }
    let shape: Vec<usize> = match spec.shape {
        Some(s) if s.len() != sliced.len() => {
            return Err(Error::input(
                "--shape",
                format!("expected one node count per sliced axis ({}), got {}", sliced.len(), s.len()),
            ))
        }
        Some(s) if s.iter().any(|&n| n < crate::numerics::grid::MIN_NODES) => {
            return Err(Error::input(
                "--shape",
                format!("expected at least {} nodes per sliced axis, got {s:?}", crate::numerics::grid::MIN_NODES),
            ))
        }
        Some(s) => s.to_vec(),
        None => sliced.iter().map(|&k| full[k].nodes).collect(),
    };
    let lo: Vec<f64> = sliced.iter().map(|&k| full[k].lo).collect();
    let hi: Vec<f64> = sliced.iter().map(|&k| full[k].hi).collect();
    let periodic: Vec<usize> = (0..sliced.len()).filter(|&j| full[sliced[j]].periodic).collect();
    let plane = Grid::new(&lo, &hi, &shape, &periodic)?;
    let base = slice_position(&full, &names, spec.at, &sliced)?;
    let loaded = parts
        .iter()
        .map(|(n, states)| {
            let (_, grid, values) = Report::load(dir, Some(n))?;
            if grid.ndim() != states.len() {
                return Err(Error::input(n.clone(), "the value file's grid differs from the saved config's"));
            }
            Ok((grid, values.to_f64(), states.clone()))
        })
        .collect::<Result<Vec<_>>>()?;
    let subsystems: Vec<crate::model::dynamics::Subsystem> = loaded
        .iter()
        .map(|(_, _, states)| crate::model::dynamics::Subsystem {
            name: String::new(),
            states: states.clone(),
            controls: Vec::new(),
            disturbances: Vec::new(),
        })
        .collect();
    let values = plane.map_nodes(|y| {
        let mut x = base.clone();
        sliced.iter().zip(y).for_each(|(&k, &v)| x[k] = v);
        crate::solve::decomposition::combined_value(&subsystems, &x, |i, xi| loaded[i].0.interpolate(&loaded[i].1, xi))
    });
    Ok(Slice {
        axes: sliced.iter().map(|&k| names[k].clone()).collect(),
        coordinates: (0..sliced.len()).map(|j| plane.axis_coordinates(j)).collect(),
        fixed: (0..names.len())
            .filter(|k| !sliced.contains(k) && reads.contains(k))
            .map(|k| (names[k].clone(), base[k]))
            .collect(),
        parts: parts.iter().map(|(n, s)| (n.clone(), s.iter().map(|&k| names[k].clone()).collect())).collect(),
        values,
    })
}

/// Writes a slice as `OUT` (`.npy`, the values over the sliced axes), `<stem>.axis<j>.npy`
/// (the coordinates of the `j`-th sliced axis) and `<stem>.json` (what was sliced where);
/// returns the files written.
pub fn write_slice(slice: &Slice, out: &Path) -> Result<Vec<PathBuf>> {
    if !out.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy")) {
        return Err(Error::input("--out", format!("expected a .npy file, got {}", out.display())));
    }
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty() && !p.is_dir()) {
        std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    }
    let stem = out.with_extension("");
    let sibling = |suffix: &str| PathBuf::from(format!("{}{suffix}", stem.display()));
    let mut written = vec![out.to_path_buf()];
    write_npy(out, &slice.shape(), &Values::F64(slice.values.clone()))?;
    for (j, c) in slice.coordinates.iter().enumerate() {
        let path = sibling(&format!(".axis{j}.npy"));
        write_npy(&path, &[c.len()], &Values::F64(c.clone()))?;
        written.push(path);
    }
    let json = serde_json::to_string_pretty(slice).map_err(|e| Error::io(out, e))?;
    let path = sibling(".json");
    crate::app::output::write_atomically(&path, |w| std::io::Write::write_all(w, json.as_bytes()))?;
    written.push(path);
    Ok(written)
}
