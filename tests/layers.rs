//! The layer rule of `src/`: a module imports only from layers below its own (and from
//! `error`), bottom to top `model < numerics < gp < solve < safety < app`. Read from the
//! sources themselves, so a new upward import fails here, naming the file and the path.

use std::path::{Path, PathBuf};

/// The layers, bottom first; `error` is below them all.
const LAYERS: [&str; 7] = ["error", "model", "numerics", "gp", "solve", "safety", "app"];

fn rank(layer: &str) -> Option<usize> {
    LAYERS.iter().position(|l| *l == layer)
}

/// The layer a source file belongs to: its folder under `src/`, or `error` for `error.rs`.
/// `lib.rs` sits above every layer.
fn layer_of(relative: &Path) -> Option<&str> {
    let mut parts = relative.iter().map(|p| p.to_str().expect("UTF-8 paths"));
    match (parts.next(), parts.next()) {
        (Some("error.rs"), None) => Some("error"),
        (Some("lib.rs"), None) => None,
        (Some(folder), Some(_)) => Some(folder),
        (Some(other), None) => panic!("src/{other}: a module outside the layer folders"),
        _ => None,
    }
}

/// Code without its comments (doc links may point anywhere).
fn code(text: &str) -> String {
    text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
}

/// Every `crate::…` path in `text` that a module of layer `layer` may not use, as
/// `(line, path, why)`.
fn violations(layer: &str, text: &str) -> Vec<(usize, String, String)> {
    let own = rank(layer).unwrap_or_else(|| panic!("unknown layer `{layer}`"));
    let mut out = Vec::new();
    for (n, line) in code(text).lines().enumerate() {
        if line.contains("super::super") {
            out.push((n + 1, "super::super".into(), "reaches past its layer; name it by `crate::` path".into()));
        }
        let mut rest = line;
        while let Some(at) = rest.find("crate::") {
            let path: String = rest[at + 7..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            rest = &rest[at + 7..];
            let why = match rank(&path) {
                None => format!("`crate::{path}` is not a layer: use the defining layer's path"),
                Some(r) if r > own => format!("layer `{layer}` imports from `{path}`, a layer above it"),
                Some(_) => continue,
            };
            out.push((n + 1, format!("crate::{path}"), why));
        }
    }
    out
}

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn no_module_imports_from_a_layer_above_its_own() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    files.sort();
    let mut problems = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for file in &files {
        let relative = file.strip_prefix(&src).unwrap();
        let Some(layer) = layer_of(relative) else { continue };
        seen.insert(layer.to_string());
        let text = std::fs::read_to_string(file).unwrap();
        for (line, path, why) in violations(layer, &text) {
            problems.push(format!("src/{}:{line}: {path}: {why}", relative.display()));
        }
    }
    assert!(problems.is_empty(), "upward imports:\n{}", problems.join("\n"));
    for layer in LAYERS {
        assert!(seen.contains(layer), "no module in layer `{layer}`");
    }
}

#[test]
fn an_upward_import_is_caught() {
    // What the test above would report for a model that reached into the solver, or a
    // kernel that took a type from the root's re-exports.
    let found = violations("model", "use crate::error::Result;\nuse crate::solve::system::System;\n");
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!((found[0].0, found[0].1.as_str()), (2, "crate::solve"));
    assert_eq!(violations("numerics", "fn f(d: crate::Dims) {}").len(), 1);
    assert!(violations("app", "use crate::safety::verify::verify;\nuse crate::model::shape::Shape;").is_empty());
    assert!(violations("solve", "/// See [`crate::app::run`].\nfn f() {}").is_empty(), "comments do not count");
}
