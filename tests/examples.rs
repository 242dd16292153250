//! Every example runs as users run it, and its summary is held by a snapshot.

#[path = "../examples/corner_wind_data.rs"]
mod corner_wind_data;
#[path = "../examples/custom_dynamics.rs"]
mod custom_dynamics;
#[path = "../examples/solve_config.rs"]
mod solve_config;

use std::path::Path;

#[test]
fn custom_dynamics_example_solves_a_user_defined_pendulum() {
    let summary = custom_dynamics::run().expect("the example runs");
    insta::assert_snapshot!(summary);
}

#[test]
fn solve_config_example_loads_any_config() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/configs/double_integrator.toml");
    let summary = solve_config::summarize(&path, &["grid.shape=[101,101]".to_string()]).expect("the example runs");
    insta::assert_snapshot!(summary);
}

/// The shipped corner-wind data are what `examples/corner_wind_data.rs` writes, and they
/// measure the wind it describes.
#[test]
fn corner_wind_data_are_the_generators_output() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/data");
    for (text, axis) in corner_wind_data::files().iter().zip(["dx", "dy", "dz"]) {
        let shipped = std::fs::read_to_string(dir.join(format!("corner_wind_{axis}.csv"))).unwrap();
        assert!(shipped == *text, "examples/data/corner_wind_{axis}.csv: rerun `cargo run --example corner_wind_data`");
    }
    // The strongest measured lateral wind is near the peak, and every sample inside the corner.
    let table = hjr::gp::Table::parse(&corner_wind_data::files()[0], "dx").unwrap();
    let strongest = table.d.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(strongest < -0.6 * corner_wind_data::PEAK, "{strongest}");
    assert!(table.states.iter().all(|s| s[0] <= -0.7 && s[4] <= -0.7 && s[8] <= 1.6));
    let at_corner = corner_wind_data::mean_wind([-1.9, -1.9, 0.9]);
    assert_eq!(at_corner, [-corner_wind_data::PEAK, -corner_wind_data::PEAK, -0.5 * corner_wind_data::PEAK]);
}

/// GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || matches!(c, '-' | '_' | ' '))
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The README and `docs/`: every relative link reaches a file, and every `#anchor` a heading
/// of it; the README stays a front door (at most 300 lines).
#[test]
fn the_readme_and_the_guide_link_only_to_what_exists() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![root.join("README.md")];
    let mut docs: Vec<_> = std::fs::read_dir(root.join("docs")).unwrap().map(|e| e.unwrap().path()).collect();
    docs.sort();
    files.extend(docs.into_iter().filter(|p| p.extension().is_some_and(|e| e == "md")));
    let headings = |path: &Path| -> Vec<String> {
        let text = std::fs::read_to_string(path).unwrap();
        text.lines().filter(|l| l.starts_with('#')).map(|l| anchor(l.trim_start_matches('#'))).collect()
    };
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    assert!(readme.lines().count() <= 300, "README.md has {} lines: move the detail to docs/", readme.lines().count());
    for file in &files {
        let text = std::fs::read_to_string(file).unwrap();
        // Links inside code blocks are code, not links.
        let prose: String = text.split("```").step_by(2).collect::<Vec<_>>().join("\n");
        for link in prose.split("](").skip(1) {
            let Some(target) = link.split(')').next().filter(|t| !t.contains(' ')) else { continue };
            if target.starts_with("http") {
                continue;
            }
            let (path, fragment) = target.split_once('#').unwrap_or((target, ""));
            let resolved = if path.is_empty() { file.clone() } else { file.parent().unwrap().join(path) };
            assert!(resolved.exists(), "{}: link to `{target}`: no such file", file.display());
            if !fragment.is_empty() && path.ends_with(".md") || path.is_empty() && !fragment.is_empty() {
                assert!(
                    headings(&resolved).contains(&fragment.to_string()),
                    "{}: link to `{target}`: no such heading",
                    file.display()
                );
            }
        }
    }
}
