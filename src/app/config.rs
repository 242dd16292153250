//! Where a config is read: TOML text → [`Config`], with `--set` overrides, every error
//! naming its key path. Validation and resolution into problems is `app::resolve`.

use crate::error::{Error, Result};
use crate::model::disturbance::DisturbanceModel;
use crate::model::shape::Shape;
use crate::numerics::scalar::Precision;
use crate::numerics::scheme::{LaxFriedrichs, Scheme};
use crate::solve::problem::Mode;
use crate::solve::system::DynamicsSpec;
use serde::Deserialize;
use std::path::Path;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub name: String,
    #[serde(default)]
    pub precision: Precision,
    pub dynamics: Box<dyn DynamicsSpec>,
    #[serde(default)]
    pub disturbance: Option<Box<dyn DisturbanceModel>>,
    #[serde(default)]
    pub constraint: Option<Box<dyn Shape>>,
    #[serde(default)]
    pub target: Option<Box<dyn Shape>>,
    /// Reach-avoid: the set to stay out of (`o ≤ 0` inside it).
    #[serde(default)]
    pub obstacle: Option<Box<dyn Shape>>,
    /// Forward modes: where the state starts.
    #[serde(default)]
    pub initial: Option<Box<dyn Shape>>,
    pub grid: GridConfig,
    #[serde(default = "default_scheme")]
    pub scheme: Box<dyn Scheme>,
    pub solve: SolveConfig,
    /// What `hjr table` measures besides the initial solve (every other command ignores it).
    #[serde(default)]
    pub table: Option<TableConfig>,
}

/// `[table]`: the updates `hjr table` measures. Each is a table of the config's top-level
/// keys it replaces, whole: `[table.local_update.disturbance]` is the `[disturbance]` of
/// the local update.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableConfig {
    /// The global update (default: every Box disturbance bound widened by 5/3).
    #[serde(default)]
    pub update: Option<toml::Table>,
    /// An update that changes the problem in one region only (no local rows without it).
    #[serde(default)]
    pub local_update: Option<toml::Table>,
}

fn default_scheme() -> Box<dyn Scheme> {
    Box::new(LaxFriedrichs::default())
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridConfig {
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub shape: Vec<usize>,
    #[serde(default)]
    pub periodic: Vec<usize>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolveConfig {
    pub mode: Mode,
    pub horizon: f64,
    #[serde(default = "default_check_every")]
    pub check_every: f64,
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Half-width of the convergence band in value units; default: the nodes within
    /// `band_cells` cells of the zero level set.
    #[serde(default)]
    pub band: Option<f64>,
    #[serde(default = "two")]
    pub band_cells: usize,
    /// Removed (it let noisy nodes pass the stopping rule, and with them a set still
    /// moving): kept only to refuse it with a message that says what replaced it.
    #[serde(default)]
    pub flip_share: Option<f64>,
    /// How a converging march with a non-monotone stencil settles: `"monotone"` (default,
    /// the defect-corrected monotone finish) or `"none"`.
    #[serde(default)]
    pub finish: FinishConfig,
    /// Viability values are clipped at this level: the largest `c` on the grid by default,
    /// and no lower (a higher cap is allowed). In the continuum any cap `M > 0` leaves the
    /// sub-zero level sets alone; the discrete scheme is not cap-invariant, and on the
    /// double integrator (201², WENO5) caps below max c = 0.5 labelled 7 (0.1), 149 (0.02)
    /// and 387 (0.005) unsafe nodes safe, while max c and every larger cap labelled none.
    #[serde(default)]
    pub value_cap: Option<f64>,
    /// Viability values are clipped from below at `−value_floor` (off by default). Like the
    /// cap, in the continuum the clip leaves every level set `{V ≤ −γ}`, `0 ≤ γ < β`, alone,
    /// and it flattens the deep interior, which active sets then freeze. Discretely a floor
    /// too close to zero moves the front: it must lie at least `FLOOR_CELLS` (16) one-cell
    /// steps of `c` below zero (see `resolve.rs`). The safe-learning loop refuses a floor.
    #[serde(default)]
    pub value_floor: Option<f64>,
    /// Converging solves compute only the tiles where the value still moves (default true).
    #[serde(default = "yes")]
    pub active_set: bool,
    /// How far a node must move in one step to keep its tile active (value units); default:
    /// a tenth of `tolerance` spread over the steps between two checks.
    #[serde(default)]
    pub active_threshold: Option<f64>,
    /// Coarser grid shapes to converge on first, coarsest first (coarse-to-fine).
    #[serde(default)]
    pub refine: Vec<Vec<usize>>,
    /// What a warm start does when the new disturbance bound is tighter than the old.
    #[serde(default)]
    pub on_tighter: crate::solve::warm_start::OnTighter,
    /// Solve a decomposable model per subsystem: by default in viability mode (the only
    /// mode where `V = max_i V_i` holds); `true` in another mode is refused, `false` solves
    /// the model whole.
    #[serde(default)]
    pub decompose: Option<bool>,
    /// `"uniform"` (default, time-accurate) or `"local"` (per-node pseudo-time steps).
    #[serde(default)]
    pub time_steps: crate::solve::problem::TimeSteps,
    /// `true`: the answer must be the converged (infinite-horizon) one, and `horizon` is only
    /// the march's budget; a march that does not converge within it is an error. Local steps
    /// in a tube mode need it (pseudo-time answers no finite-horizon question).
    #[serde(default)]
    pub infinite_horizon: bool,
    /// Times `t` (seconds from the instant the set refers to, `0 ≤ t ≤ horizon`, increasing)
    /// at which `V` is kept besides the end: written as one `.npy` with a leading time axis.
    #[serde(default)]
    pub save_times: Vec<f64>,
}

#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum FinishConfig {
    #[default]
    Monotone,
    None,
}

fn two() -> usize {
    2
}

fn yes() -> bool {
    true
}

fn default_check_every() -> f64 {
    0.1
}
fn default_tolerance() -> f64 {
    1e-4
}

/// Parses a `--set KEY=VALUE` value as TOML (`[0.5]`, `1e-3`, `"weno5"`); a bare word that is
/// not TOML is taken as a string, so `--set scheme.spatial=eno2` works unquoted.
fn parse_override_value(key: &str, text: &str) -> Result<toml::Value> {
    match toml::from_str::<toml::Table>(&format!("v = {text}")) {
        Ok(mut t) => t.remove("v").ok_or_else(|| Error::input(key, format!("`--set` value `{text}` is empty"))),
        Err(_) if !text.is_empty() && text.chars().all(|c| c.is_alphanumeric() || "_-.".contains(c)) => {
            Ok(toml::Value::String(text.to_string()))
        }
        Err(e) => Err(Error::input(
            key,
            format!("`--set` value `{text}` is not a TOML value: {}", plain_message(e.message())),
        )),
    }
}

/// A TOML table, as configs are parsed before deserialization.
pub type TomlTable = toml::Table;

/// Parses config text into a TOML table; syntax errors give the line and column.
pub fn parse_table(text: &str) -> Result<TomlTable> {
    toml::from_str(text).map_err(|e| {
        let at = e.span().map(|s| line_col(text, s.start)).unwrap_or_default();
        Error::input("", format!("invalid TOML{at}: {}", plain_message(e.message())))
    })
}

/// Applies `KEY=VALUE` overrides (dotted key paths, created as needed) to a TOML table.
pub fn apply_overrides(table: &mut toml::Table, overrides: &[String]) -> Result<()> {
    for item in overrides {
        let (key, text) =
            item.split_once('=').ok_or_else(|| Error::input("--set", format!("expected KEY=VALUE, got `{item}`")))?;
        let key = key.trim();
        let value = parse_override_value(key, text.trim())?;
        let parts: Vec<&str> = key.split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err(Error::input("--set", format!("`{key}` is not a dotted key path")));
        }
        let mut node = &mut *table;
        for (depth, part) in parts[..parts.len() - 1].iter().enumerate() {
            let entry = node.entry(part.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
            node = entry.as_table_mut().ok_or_else(|| {
                Error::input(
                    parts[..=depth].join("."),
                    format!("`--set {key}` needs a table here, the config has a value"),
                )
            })?;
        }
        node.insert(parts[parts.len() - 1].to_string(), value);
    }
    Ok(())
}

impl Config {
    /// Reads a config file, applies `--set` overrides and deserializes it.
    pub fn from_file(path: &Path, overrides: &[String]) -> Result<Config> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Config::from_toml(&text, overrides).map_err(|mut e| {
            if e.key.is_empty() {
                e.key = path.display().to_string();
            }
            e
        })
    }

    /// The config text with `overrides` applied, as TOML (what `hjr solve` saves beside
    /// its outputs, so that later commands see exactly what was solved).
    pub fn effective_toml(text: &str, overrides: &[String]) -> Result<String> {
        let mut table = parse_table(text)?;
        apply_overrides(&mut table, overrides)?;
        toml::to_string(&table).map_err(|e| Error::input("", format!("the config cannot be written back: {e}")))
    }

    /// Parses TOML text with overrides.
    pub fn from_toml(text: &str, overrides: &[String]) -> Result<Config> {
        let mut table = parse_table(text)?;
        apply_overrides(&mut table, overrides)?;
        Config::from_table(table)
    }

    /// Deserializes a TOML table, reporting the key path of the first error.
    pub fn from_table(mut table: toml::Table) -> Result<Config> {
        // `[scheme]` may omit `type`: Lax–Friedrichs is the default scheme.
        if let Some(scheme) = table.get_mut("scheme").and_then(toml::Value::as_table_mut) {
            scheme.entry("type").or_insert_with(|| toml::Value::String("LaxFriedrichs".into()));
        }
        let value = toml::Value::Table(table);
        serde_path_to_error::deserialize(value.clone()).map_err(|e| {
            let path = e.path().to_string();
            let key = if path == "." { String::new() } else { path };
            let raw = e.into_inner().message().to_string();
            Error::input(refine_key(&value, key, &raw), plain_message(&raw))
        })
    }
}

/// A deserializer's message in the user's words, on one line: Rust's type names become what
/// a config holds (`f64` a number, `usize` a whole number, `struct SolveConfig` a table, a
/// sequence an array), and the lines of a multi-line message are joined.
pub fn plain_message(message: &str) -> String {
    let one_line = message.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(": ");
    let mut out = String::with_capacity(one_line.len());
    let mut rest = one_line.as_str();
    // `struct Name` / `tuple struct Name` / `enum Name`: the name is the code's, not the config's.
    while let Some(at) =
        ["tuple struct ", "struct ", "enum "].iter().filter_map(|p| rest.find(p).map(|i| (i, *p))).min()
    {
        let (i, prefix) = at;
        out.push_str(&rest[..i]);
        let after = &rest[i + prefix.len()..];
        let name_len = after.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(after.len());
        out.push_str(if prefix == "enum " { "one of its names" } else { "a table" });
        rest = &after[name_len..];
    }
    out.push_str(rest);
    let words = [
        ("expected f64", "expected a number"),
        ("expected f32", "expected a number"),
        ("expected usize", "expected a whole number >= 0"),
        ("expected u64", "expected a whole number >= 0"),
        ("expected u32", "expected a whole number >= 0"),
        ("expected u8", "expected a whole number >= 0"),
        ("expected i64", "expected a whole number"),
        ("expected i32", "expected a whole number"),
        ("expected a sequence", "expected an array"),
        ("expected a map", "expected a table"),
        ("floating point `", "number `"),
        ("invalid type: sequence", "invalid type: array"),
        ("invalid type: map", "invalid type: table"),
    ];
    words.iter().fold(out, |m, (from, to)| m.replace(from, to))
}

/// Plugin tables (`type = "..."`) are buffered by typetag, which hides the inner key from
/// the path tracker; recover it from the message where it names the field or the value.
fn refine_key(root: &toml::Value, key: String, message: &str) -> String {
    let quoted = |prefix: &str| message.strip_prefix(prefix).and_then(|m| m.split('`').next()).map(str::to_string);
    if let Some(field) = quoted("unknown field `").or_else(|| quoted("missing field `")) {
        if key.rsplit('.').next() == Some(field.as_str()) {
            return key; // the path tracker already reached the field
        }
    }
    let mut node = root;
    for part in key.split('.').filter(|p| !p.is_empty()) {
        match node.get(part) {
            Some(next) => node = next,
            None => return key,
        }
    }
    let Some(table) = node.as_table() else { return key };
    let join = |field: &str| if key.is_empty() { field.to_string() } else { format!("{key}.{field}") };
    if let Some(field) = quoted("unknown field `").or_else(|| quoted("missing field `")) {
        return join(&field);
    }
    if let Some(variant) = quoted("unknown variant `") {
        if let Some((field, _)) = table.iter().find(|(_, v)| v.as_str() == Some(variant.as_str())) {
            return join(field);
        }
    }
    // `invalid type: floating point `0.5`, expected a sequence`: the one field holding that
    // value (`--set disturbance.hi=0.5` names `disturbance.hi`, not `disturbance`).
    let shown = quoted("invalid type: floating point `")
        .or_else(|| quoted("invalid type: integer `"))
        .or_else(|| quoted("invalid value: floating point `"))
        .or_else(|| quoted("invalid value: integer `"))
        .or_else(|| {
            message.strip_prefix("invalid type: string \"").and_then(|m| m.split('"').next()).map(str::to_string)
        });
    if let Some(shown) = shown {
        let holds = |v: &toml::Value| match v {
            toml::Value::Float(f) => f.to_string() == shown || format!("{f:?}") == shown,
            toml::Value::Integer(i) => i.to_string() == shown,
            toml::Value::String(s) => *s == shown,
            _ => false,
        };
        let fields: Vec<&String> = table.iter().filter(|(_, v)| holds(v)).map(|(k, _)| k).collect();
        if let [field] = fields[..] {
            return join(field);
        }
    }
    key
}

fn line_col(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    format!(" at line {line}, column {col}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_set_nested_keys_with_toml_values() {
        let mut t: toml::Table = toml::from_str("[disturbance]\nlo = [-0.2]\n").unwrap();
        apply_overrides(
            &mut t,
            &["disturbance.hi=[0.5]".into(), "scheme.spatial=eno2".into(), "solve.horizon = 3".into()],
        )
        .unwrap();
        assert_eq!(t["disturbance"]["hi"].as_array().unwrap()[0].as_float(), Some(0.5));
        assert_eq!(t["scheme"]["spatial"].as_str(), Some("eno2"));
        assert_eq!(t["solve"]["horizon"].as_integer(), Some(3));
    }

    #[test]
    fn overrides_reject_paths_through_values() {
        let mut t: toml::Table = toml::from_str("name = \"x\"\n").unwrap();
        let e = apply_overrides(&mut t, &["name.inner=1".into()]).unwrap_err();
        assert_eq!(e.key, "name");
        assert_eq!(apply_overrides(&mut t, &["novalue".into()]).unwrap_err().key, "--set");
    }
}
