//! `hjr plot`: a 2-D slice of a value function as a heat map with its zero level set.

use hjr::app::output::Report;
use hjr::app::slice::{axis_index, slice_position, AxisRange};
use hjr::{Error, Grid, Result};
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

pub(crate) fn register_font() {
    // Registering twice is harmless; failing only means an unreadable embedded font.
    let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
}

/// Readies `out` for a PNG: the name must end in `.png` (the bytes written are PNG, whatever
/// the name says) and its folder is created if missing.
pub(crate) fn png_target(out: &Path, key: &str) -> Result<()> {
    let png = out.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !png {
        return Err(Error::input(key, format!("expected a .png file (the figures are PNG), got {}", out.display())));
    }
    match out.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(dir) if !dir.is_dir() => std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e)),
        _ => Ok(()),
    }
}

fn parse_axes(text: &str, names: &[String]) -> Result<[usize; 2]> {
    let parts: Vec<&str> = text.split(',').collect();
    if parts.len() != 2 {
        return Err(Error::input("--axes", format!("expected two axes like `0,1`, got `{text}`")));
    }
    let a = axis_index(parts[0], names, "--axes")?;
    let b = axis_index(parts[1], names, "--axes")?;
    if a == b {
        return Err(Error::input("--axes", "expected two different axes"));
    }
    Ok([a, b])
}

/// The slice position of every axis: `--at` values, else the node nearest 0 (or the middle).
fn slice_point(grid: &Grid, names: &[String], at: Option<&str>, plotted: [usize; 2]) -> Result<Vec<f64>> {
    slice_position(&AxisRange::of_grid(grid), names, at, &plotted)
}

/// Zero-level segments of a node field by marching squares (linear interpolation on edges).
fn zero_segments(xs: &[f64], ys: &[f64], v: &[Vec<f64>]) -> Vec<[(f64, f64); 2]> {
    let mut segments = Vec::new();
    let cross = |p: (f64, f64, f64), q: (f64, f64, f64)| {
        let t = p.2 / (p.2 - q.2);
        (p.0 + t * (q.0 - p.0), p.1 + t * (q.1 - p.1))
    };
    for i in 0..xs.len() - 1 {
        for j in 0..ys.len() - 1 {
            let c = [
                (xs[i], ys[j], v[i][j]),
                (xs[i + 1], ys[j], v[i + 1][j]),
                (xs[i + 1], ys[j + 1], v[i + 1][j + 1]),
                (xs[i], ys[j + 1], v[i][j + 1]),
            ];
            let mut points = Vec::with_capacity(4);
            for e in 0..4 {
                let (p, q) = (c[e], c[(e + 1) % 4]);
                if (p.2 <= 0.0) != (q.2 <= 0.0) {
                    points.push(cross(p, q));
                }
            }
            for pair in points.chunks_exact(2) {
                segments.push([pair[0], pair[1]]);
            }
        }
    }
    segments
}

/// Blue below zero, red above, each side scaled on its own (the unsafe side of a viability
/// value is often orders of magnitude larger than the safe side).
fn color(v: f64, (neg, pos): (f64, f64)) -> RGBColor {
    let scale = if v <= 0.0 { neg } else { pos };
    let t = (v.abs() / scale).clamp(0.0, 1.0).powf(0.6);
    let fade = |full: u8| (255.0 - t * (255.0 - full as f64)) as u8;
    if v <= 0.0 {
        RGBColor(fade(33), fade(102), fade(172))
    } else {
        RGBColor(fade(178), fade(24), fade(43))
    }
}

/// The value scale beside the slice: `V` from `−neg` (deepest blue) through 0 to `+pos`
/// (deepest red; larger values are drawn as it), each side on its own scale, as the map.
fn colour_bar(
    area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    (neg, pos): (f64, f64),
) -> std::result::Result<(), Box<dyn std::error::Error>> {
    // Bar coordinate y in [-1, 1]: V = y·neg below 0, y·pos above.
    let value = move |y: f64| if y <= 0.0 { y * neg } else { y * pos };
    let mut chart = ChartBuilder::on(area)
        .margin_top(60)
        .margin_bottom(65)
        .margin_right(10)
        .y_label_area_size(70)
        .caption("V", ("sans-serif", 18))
        .build_cartesian_2d(0.0..1.0, -1.0..1.0)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(9)
        .y_label_formatter(&|y| format!("{:.2e}", value(*y)))
        .label_style(("sans-serif", 13))
        .draw()?;
    let n = 200;
    chart.draw_series((0..n).map(|i| {
        let (y0, y1) = (-1.0 + 2.0 * i as f64 / n as f64, -1.0 + 2.0 * (i + 1) as f64 / n as f64);
        Rectangle::new([(0.0, y0), (1.0, y1)], color(value(0.5 * (y0 + y1)), (neg, pos)).filled())
    }))?;
    chart.draw_series(std::iter::once(PathElement::new(vec![(0.0, 0.0), (1.0, 0.0)], BLACK.stroke_width(2))))?;
    Ok(())
}

pub fn plot(dir: &Path, name: Option<&str>, axes: &str, at: Option<&str>, out: &Path) -> Result<()> {
    plot_with_paths(dir, name, axes, at, out, &[])
}

/// Checks a slice plot's arguments without drawing: for commands that plot after a long run.
pub fn check_slice(dir: &Path, name: Option<&str>, axes: &str, at: Option<&str>, out: &Path) -> Result<()> {
    let (entry, grid, _) = Report::load(dir, name)?;
    let names = if entry.grid.axes.len() == grid.ndim() {
        entry.grid.axes.clone()
    } else {
        (0..grid.ndim()).map(|k| format!("x{k}")).collect()
    };
    let plotted = parse_axes(axes, &names)?;
    slice_point(&grid, &names, at, plotted)?;
    png_target(out, "--plot")
}

/// The slice plot with state trajectories (full states per step) projected onto its axes.
pub fn plot_with_paths(
    dir: &Path,
    name: Option<&str>,
    axes: &str,
    at: Option<&str>,
    out: &Path,
    paths: &[Vec<Vec<f64>>],
) -> Result<()> {
    let (entry, grid, values) = Report::load(dir, name)?;
    if grid.ndim() < 2 {
        return Err(Error::input("--axes", "plots need a value function of at least 2 dimensions"));
    }
    let names = if entry.grid.axes.len() == grid.ndim() {
        entry.grid.axes.clone()
    } else {
        (0..grid.ndim()).map(|k| format!("x{k}")).collect()
    };
    let [a, b] = parse_axes(axes, &names)?;
    let base = slice_point(&grid, &names, at, [a, b])?;
    png_target(out, "--out")?;
    let values = values.to_f64();
    let xs = grid.axis_coordinates(a);
    let ys = grid.axis_coordinates(b);
    let field = slice_field(&xs, &ys, &base, [a, b], |x| grid.interpolate(&values, x));
    let neg = field.iter().flatten().fold(0.0f64, |m, v| m.max(-v)).max(1e-12);
    let mut positive: Vec<f64> = field.iter().flatten().filter(|v| **v > 0.0).cloned().collect();
    positive.sort_by(f64::total_cmp);
    let pos = positive.get(positive.len() * 95 / 100).cloned().unwrap_or(1.0).max(1e-12);
    let scale = (neg, pos);
    let sliced: Vec<String> =
        (0..grid.ndim()).filter(|k| *k != a && *k != b).map(|k| format!("{} = {:.3}", names[k], base[k])).collect();
    let mode = hjr::solve::problem::Mode::from_name(&entry.mode);
    let set_meaning = mode.map_or("the computed set", |m| m.set_meaning());
    // Outside viability the target (or initial set) and the obstacle are drawn as outlines,
    // from the config `hjr solve` saved beside the values (at t = 0 where they move).
    let outlines = match mode {
        Some(m) if m != hjr::solve::problem::Mode::Viability => set_outlines(dir, m, &xs, &ys, &base, [a, b]),
        _ => Vec::new(),
    };
    let title = match (sliced.is_empty(), paths.is_empty()) {
        (true, _) => entry.name.clone(),
        (false, true) => format!("{}: slice at {} (fixed)", entry.name, sliced.join(", ")),
        (false, false) => format!(
            "{}: slice at {} (fixed); rollouts projected onto ({}, {})",
            entry.name,
            sliced.join(", "),
            names[a],
            names[b]
        ),
    };

    register_font();
    let file = out.file_name().ok_or_else(|| Error::input("--out", "expected a file path"))?.to_string_lossy();
    let tmp = out.with_file_name(format!(".{file}.{}.tmp.png", std::process::id()));
    let draw = || -> std::result::Result<(), Box<dyn std::error::Error>> {
        let whole = BitMapBackend::new(&tmp, (1000, 720)).into_drawing_area();
        whole.fill(&WHITE)?;
        let (root, bar) = whole.split_horizontally(880);
        colour_bar(&bar, scale)?;
        let (x_step, y_step) = (grid.spacing()[a], grid.spacing()[b]);
        let (x_range_lo, y_range_lo) = (xs[0] - 0.5 * x_step, ys[0] - 0.5 * y_step);
        let x_range = x_range_lo..xs[xs.len() - 1] + 0.5 * x_step;
        let y_range = y_range_lo..ys[ys.len() - 1] + 0.5 * y_step;
        let mut chart = ChartBuilder::on(&root)
            .caption(title.as_str(), ("sans-serif", 20))
            .margin(15)
            .x_label_area_size(50)
            .y_label_area_size(65)
            .build_cartesian_2d(x_range, y_range)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(names[a].as_str())
            .y_desc(names[b].as_str())
            .label_style(("sans-serif", 16))
            .axis_desc_style(("sans-serif", 20))
            .draw()?;
        chart.draw_series(xs.iter().enumerate().flat_map(|(i, &x)| {
            let field = &field;
            ys.iter().enumerate().map(move |(j, &y)| {
                Rectangle::new(
                    [(x - 0.5 * x_step, y - 0.5 * y_step), (x + 0.5 * x_step, y + 0.5 * y_step)],
                    color(field[i][j], scale).filled(),
                )
            })
        }))?;
        let safe = color(-0.6 * scale.0, scale);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x_range_lo, y_range_lo), (x_range_lo, y_range_lo)],
                safe.filled(),
            )))?
            .label(format!("V <= 0: {}", set_meaning))
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], safe.filled()));
        chart
            .draw_series(
                zero_segments(&xs, &ys, &field)
                    .into_iter()
                    .map(|s| PathElement::new(s.to_vec(), BLACK.stroke_width(2))),
            )?
            .label("V = 0")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLACK.stroke_width(2)));
        for (label, colour, segments) in &outlines {
            let colour = *colour;
            chart
                .draw_series(segments.iter().map(|s| PathElement::new(s.to_vec(), colour.stroke_width(2))))?
                .label(label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2)));
        }
        let trace = RGBColor(230, 140, 0);
        for (i, path) in paths.iter().enumerate() {
            let points: Vec<(f64, f64)> = path.iter().map(|x| (x[a], x[b])).collect();
            let line = chart.draw_series(std::iter::once(PathElement::new(points.clone(), trace.stroke_width(2))))?;
            if i == 0 {
                let who = if mode == Some(hjr::solve::problem::Mode::Viability) { "the safety" } else { "the value's" };
                line.label(format!("rollout under {who} controller (dot: its start)"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], trace.stroke_width(2)));
            }
            if let Some(&start) = points.first() {
                chart.draw_series(std::iter::once(Circle::new(start, 4, trace.filled())))?;
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
        whole.present()?;
        Ok(())
    };
    let result = draw().map_err(|e| Error::io(out, e.to_string()));
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, out).map_err(|e| Error::io(out, e))
}

/// `f` at every node of the slice through `base` over axes `a` (rows) and `b` (columns).
fn slice_field(xs: &[f64], ys: &[f64], base: &[f64], [a, b]: [usize; 2], f: impl Fn(&[f64]) -> f64) -> Vec<Vec<f64>> {
    let mut x = base.to_vec();
    xs.iter()
        .map(|&xa| {
            ys.iter()
                .map(|&yb| {
                    x[a] = xa;
                    x[b] = yb;
                    f(&x)
                })
                .collect()
        })
        .collect()
}

/// The zero contours of the saved config's target (or initial set) and obstacle on the
/// slice, with their legend labels; none when the config is missing or its shapes do not
/// read the slice's dimension.
type Outline = (String, RGBColor, Vec<[(f64, f64); 2]>);
fn set_outlines(
    dir: &Path,
    mode: hjr::solve::problem::Mode,
    xs: &[f64],
    ys: &[f64],
    base: &[f64],
    [a, b]: [usize; 2],
) -> Vec<Outline> {
    let Ok(config) = hjr::app::config::Config::from_file(&dir.join("config.toml"), &[]) else {
        return Vec::new();
    };
    let key = mode.set_key();
    let g = &config.grid;
    let Ok(grid) = hjr::Grid::new(&g.lo, &g.hi, &g.shape, &g.periodic) else {
        return Vec::new();
    };
    let set = if key == "initial" { config.initial } else { config.target };
    let shapes = [(set, key, RGBColor(20, 150, 60)), (config.obstacle, "obstacle", RGBColor(90, 90, 90))];
    shapes
        .into_iter()
        .filter_map(|(shape, key, colour)| {
            let shape = shape?;
            shape.validate(base.len()).ok()?;
            // On the circle where an axis is periodic, as the solve sampled it.
            let field =
                slice_field(xs, ys, base, [a, b], |x| hjr::numerics::sampling::value_on_grid(&grid, &*shape, x, 0.0));
            let moves = if shape.time_rate() > 0.0 { " at t = 0" } else { "" };
            Some((format!("{key}{moves}"), colour, zero_segments(xs, ys, &field)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marching_squares_finds_a_circle() {
        let xs: Vec<f64> = (0..41).map(|i| -2.0 + 0.1 * i as f64).collect();
        let field: Vec<Vec<f64>> =
            xs.iter().map(|x| xs.iter().map(|y| (x * x + y * y).sqrt() - 1.0).collect()).collect();
        let segments = zero_segments(&xs, &xs, &field);
        assert!(!segments.is_empty());
        for s in segments {
            for (x, y) in s {
                assert!(((x * x + y * y).sqrt() - 1.0).abs() < 0.01);
            }
        }
    }

    #[test]
    fn axes_resolve_by_name_prefix_or_index() {
        let names = vec!["x".to_string(), "y".to_string(), "psi".to_string()];
        assert_eq!(axis_index("psi", &names, "--at").unwrap(), 2);
        assert_eq!(axis_index("x1", &names, "--at").unwrap(), 1);
        assert_eq!(axis_index("0", &names, "--at").unwrap(), 0);
        assert_eq!(axis_index("theta", &names, "--at").unwrap_err().key, "--at");
    }
}
