//! `hjr learn`'s figures: altitude over time with the reference, the live safe set's
//! altitude bounds at the current speed, the steps the filter overrode and the periods the
//! level was contracted — over a training close-up, the whole training and the wind shift.

use crate::plot::register_font;
use hjr::{Error, Result};
use hjr_learn::experiment::Step;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One figure: a file name, a title and a time window.
pub struct Window {
    pub file: &'static str,
    pub title: String,
    pub from: f64,
    pub to: f64,
}

/// The three windows of a run: the last 20 s of training, the whole training, and the wind
/// shift (10 s before it to 30 s after, within the run).
pub fn windows(duration: f64, shift: f64) -> Vec<Window> {
    let end_training = shift.min(duration);
    vec![
        Window {
            file: "training_closeup.png",
            title: "training, close-up".into(),
            from: (end_training - 20.0).max(0.0),
            to: end_training,
        },
        Window { file: "training.png", title: "the whole training".into(), from: 0.0, to: end_training },
        Window {
            file: "wind_shift.png",
            title: format!("the wind shift at t = {shift:.0} s"),
            from: (shift - 10.0).max(0.0),
            to: (shift + 30.0).min(duration),
        },
    ]
}

/// Writes every window's figure into `dir`; returns the paths written.
pub fn figures(dir: &Path, name: &str, steps: &[Step], floor: f64, ceiling: f64, shift: f64) -> Result<Vec<PathBuf>> {
    let duration = steps.last().map_or(0.0, |s| s.t);
    let mut written = Vec::new();
    for w in windows(duration, shift) {
        if w.to <= w.from {
            continue;
        }
        let path = dir.join(w.file);
        let shown: Vec<&Step> = steps.iter().filter(|s| s.t >= w.from && s.t <= w.to).collect();
        draw_atomically(&path, (1200, 520), |root| {
            draw(root, &format!("{name}: {}", w.title), &shown, (w.from, w.to), floor, ceiling, shift)
        })?;
        written.push(path);
    }
    Ok(written)
}

pub(crate) type Drawn = std::result::Result<(), Box<dyn std::error::Error>>;

/// Draws a `size` PNG into a temporary file beside `out`, then renames it into place.
pub(crate) fn draw_atomically(
    out: &Path,
    size: (u32, u32),
    paint: impl FnOnce(&DrawingArea<BitMapBackend, plotters::coord::Shift>) -> Drawn,
) -> Result<()> {
    register_font();
    crate::plot::png_target(out, "--out")?;
    let file = out.file_name().ok_or_else(|| Error::input("--out", "expected a file path"))?.to_string_lossy();
    let tmp = out.with_file_name(format!(".{file}.{}.tmp.png", std::process::id()));
    let result = (|| -> Drawn {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE)?;
        paint(&root)?;
        root.present()?;
        Ok(())
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(out, e.to_string()));
    }
    std::fs::rename(&tmp, out).map_err(|e| Error::io(out, e))
}

/// Consecutive runs of `pred` as `(start, end)` times.
fn spans(steps: &[&Step], pred: impl Fn(&Step) -> bool) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut open: Option<f64> = None;
    for s in steps {
        match (pred(s), open) {
            (true, None) => open = Some(s.t),
            (false, Some(t0)) => {
                out.push((t0, s.t));
                open = None;
            }
            _ => {}
        }
    }
    if let (Some(t0), Some(last)) = (open, steps.last()) {
        out.push((t0, last.t));
    }
    out
}

/// A curve split where it is NaN (no safe altitude at that speed).
fn pieces(steps: &[&Step], f: impl Fn(&Step) -> f64) -> Vec<Vec<(f64, f64)>> {
    let (mut out, mut piece) = (Vec::new(), Vec::new());
    for s in steps {
        let v = f(s);
        if v.is_finite() {
            piece.push((s.t, v));
        } else if !piece.is_empty() {
            out.push(std::mem::take(&mut piece));
        }
    }
    out.push(piece);
    out.retain(|p| p.len() > 1);
    out
}

fn draw(
    root: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    title: &str,
    steps: &[&Step],
    (from, to): (f64, f64),
    floor: f64,
    ceiling: f64,
    shift: f64,
) -> Drawn {
    let (lo, hi) = (floor - 0.3, ceiling + 0.7);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(from..to, lo..hi)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .x_desc("t (s)")
        .y_desc("z (m)")
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 18))
        .draw()?;
    let contracted = RGBColor(250, 215, 160);
    chart
        .draw_series(
            spans(steps, |s| s.level < 0.0)
                .into_iter()
                .map(|(a, b)| Rectangle::new([(a, lo), (b, hi)], contracted.filled())),
        )?
        .label("level contracted (L < 0)")
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], contracted.filled()));
    for bound in [floor, ceiling] {
        chart.draw_series(LineSeries::new([(from, bound), (to, bound)], BLACK.stroke_width(1)))?;
    }
    if shift > from && shift < to {
        chart.draw_series(LineSeries::new([(shift, lo), (shift, hi)], RGBColor(120, 120, 120).stroke_width(2)))?;
    }
    let safe = RGBColor(60, 150, 60);
    for (k, piece) in pieces(steps, |s| s.z_safe_lo).into_iter().chain(pieces(steps, |s| s.z_safe_hi)).enumerate() {
        let series = chart.draw_series(LineSeries::new(piece, safe.stroke_width(1)))?;
        if k == 0 {
            series
                .label("live safe set's altitudes at the current speed")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], safe.stroke_width(2)));
        }
    }
    let reference = RGBColor(120, 120, 120);
    chart
        .draw_series(LineSeries::new(steps.iter().map(|s| (s.t, s.reference)), reference.stroke_width(2)))?
        .label("reference")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], reference.stroke_width(2)));
    let flown = RGBColor(33, 102, 172);
    chart
        .draw_series(LineSeries::new(steps.iter().map(|s| (s.t, s.z)), flown.stroke_width(2)))?
        .label("altitude")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], flown.stroke_width(2)));
    let overridden = RGBColor(200, 30, 40);
    chart
        .draw_series(steps.iter().filter(|s| s.overridden).map(|s| Circle::new((s.t, s.z), 2, overridden.filled())))?
        .label("filter overrode")
        .legend(move |(x, y)| Circle::new((x + 7, y), 3, overridden.filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(t: f64, level: f64) -> Step {
        Step {
            t,
            z: 1.0,
            vz: 0.0,
            reference: 1.0,
            u_perf: 0.5,
            u: 0.5,
            overridden: false,
            value: -1.0,
            level,
            d_meas: 0.0,
            d_lo: -0.3,
            d_hi: 0.3,
            wind: 0.0,
            z_safe_lo: if t == 0.2 { f64::NAN } else { 0.4 },
            z_safe_hi: 2.7,
        }
    }

    #[test]
    fn contraction_spans_and_nan_gaps() {
        let steps: Vec<Step> = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
            .iter()
            .map(|&t| step(t, if (0.1..0.35).contains(&t) { -0.2 } else { 0.0 }))
            .collect();
        let refs: Vec<&Step> = steps.iter().collect();
        assert_eq!(spans(&refs, |s| s.level < 0.0), vec![(0.1, 0.4)]);
        let lo = pieces(&refs, |s| s.z_safe_lo);
        assert_eq!(lo.len(), 2, "split at the NaN: {lo:?}");
        assert_eq!(lo[0].len(), 2);
        assert_eq!(lo[1].len(), 3);
    }

    #[test]
    fn windows_stay_inside_the_run() {
        let w = windows(120.0, 90.0);
        assert_eq!((w[0].from, w[0].to), (70.0, 90.0));
        assert_eq!((w[2].from, w[2].to), (80.0, 120.0));
        let w = windows(10.0, 200.0);
        assert_eq!((w[1].from, w[1].to), (0.0, 10.0));
    }
}
