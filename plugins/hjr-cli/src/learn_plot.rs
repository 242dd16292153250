//! `hjr learn`'s figures. Over a training close-up, the whole training and the wind shift,
//! three panels share the time axis: the altitude with the reference, the constraint's limits,
//! the live safe set's altitude bounds at the current speed, the steps the filter overrode and
//! the periods the level was contracted; the measured disturbance against the live bound and
//! the wind; and the safe set's size with each update's request, landing or failure. A fourth
//! figure shows the measurements over the altitude against the bound learned before the shift
//! and at the end.

use crate::plot::register_font;
use hjr::{Error, Result};
use hjr_learn::experiment::{LiveSet, Outcome, Step, UpdateRow};
use plotters::coord::types::RangedCoordf64;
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

/// Writes every window's figure and the disturbance-over-altitude figure into `dir`;
/// returns the paths written.
pub fn figures(dir: &Path, name: &str, outcome: &Outcome, shift: f64) -> Result<Vec<PathBuf>> {
    let steps = &outcome.steps;
    let duration = steps.last().map_or(0.0, |s| s.t);
    let mut written = Vec::new();
    for w in windows(duration, shift) {
        if w.to <= w.from {
            continue;
        }
        let path = dir.join(w.file);
        let shown: Vec<&Step> = steps.iter().filter(|s| s.t >= w.from && s.t <= w.to).collect();
        let run = Run { outcome, shift, window: (w.from, w.to) };
        draw_atomically(&path, (1200, 1000), |root| draw(root, &format!("{name}: {}", w.title), &shown, &run))?;
        written.push(path);
    }
    let path = dir.join("disturbance_over_altitude.png");
    draw_atomically(&path, (1000, 650), |root| over_altitude(root, name, outcome, shift))?;
    written.push(path);
    Ok(written)
}

/// What every panel of a window reads.
struct Run<'a> {
    outcome: &'a Outcome,
    shift: f64,
    window: (f64, f64),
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
    runs(steps.iter().map(|s| (s.t, pred(s))))
}

/// The `(start, end)` times of consecutive `true` flags in a time series.
pub(crate) fn runs(flags: impl Iterator<Item = (f64, bool)>) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut open: Option<f64> = None;
    let mut last = None;
    for (t, flag) in flags {
        match (flag, open) {
            (true, None) => open = Some(t),
            (false, Some(t0)) => {
                out.push((t0, t));
                open = None;
            }
            _ => {}
        }
        last = Some(t);
    }
    if let (Some(t0), Some(last)) = (open, last) {
        out.push((t0, last));
    }
    out
}

const BEST_EFFORT: RGBColor = RGBColor(200, 40, 40);

/// Shades the periods flown in best effort over `[lo, hi]`, with a legend entry when there
/// are any.
pub(crate) fn shade_best_effort<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    spans: &[(f64, f64)],
    (lo, hi): (f64, f64),
) -> Drawn {
    if spans.is_empty() {
        return Ok(());
    }
    let style = BEST_EFFORT.mix(0.18).filled();
    chart
        .draw_series(spans.iter().map(|&(a, b)| Rectangle::new([(a, lo), (b, hi)], style)))?
        .label("best effort (the safety input only: no guarantee)")
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], style));
    Ok(())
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

/// The three panels of a window, stacked.
fn draw(root: &DrawingArea<BitMapBackend, plotters::coord::Shift>, title: &str, steps: &[&Step], run: &Run) -> Drawn {
    let root = root.titled(title, ("sans-serif", 22))?;
    let (top, rest) = root.split_vertically(470);
    let (middle, bottom) = rest.split_vertically(260);
    altitude_panel(&top, steps, run)?;
    disturbance_panel(&middle, steps, run)?;
    set_size_panel(&bottom, steps, run)
}

const CONTRACTED: RGBColor = RGBColor(250, 215, 160);
const SHIFT: RGBColor = RGBColor(120, 120, 120);

/// Shades the contracted periods of `steps` over `[lo, hi]` and draws the wind shift; the
/// legend names both.
fn context<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, steps: &[&Step], run: &Run, (lo, hi): (f64, f64)) -> Drawn {
    chart
        .draw_series(
            spans(steps, |s| s.level < 0.0)
                .into_iter()
                .map(|(a, b)| Rectangle::new([(a, lo), (b, hi)], CONTRACTED.filled())),
        )?
        .label("level contracted (L < 0)")
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], CONTRACTED.filled()));
    shade_best_effort(chart, &spans(steps, |s| s.best_effort), (lo, hi))?;
    let (from, to) = run.window;
    if run.shift > from && run.shift < to {
        chart
            .draw_series(LineSeries::new([(run.shift, lo), (run.shift, hi)], SHIFT.stroke_width(2)))?
            .label(format!("wind shift (t = {:.0} s)", run.shift))
            .legend(move |(x, y)| PathElement::new(vec![(x + 7, y - 6), (x + 7, y + 6)], SHIFT.stroke_width(2)));
    }
    Ok(())
}

/// A panel's chart: time (or altitude) against a value.
pub(crate) type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A panel's legend, upper right, in `size`-point type.
pub(crate) fn legend_sized<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, size: u32) -> Drawn {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", size))
        .draw()?;
    Ok(())
}

fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>) -> Drawn {
    legend_sized(chart, 13)
}

fn altitude_panel(area: &DrawingArea<BitMapBackend, plotters::coord::Shift>, steps: &[&Step], run: &Run) -> Drawn {
    let (floor, ceiling) = run.outcome.constraint_altitudes;
    let (from, to) = run.window;
    let (lo, hi) = (floor - 0.3, ceiling + 0.9);
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(from..to, lo..hi)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .y_desc("z (m)")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 17))
        .draw()?;
    context(&mut chart, steps, run, (lo, hi))?;
    chart
        .draw_series([floor, ceiling].map(|b| PathElement::new(vec![(from, b), (to, b)], BLACK.stroke_width(1))))?
        .label(format!("constraint limits (z = {floor:.2}, {ceiling:.2} m)"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], BLACK.stroke_width(1)));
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
    legend(&mut chart)
}

/// The measured disturbance (every 10th step), the live bound at the state and the wind.
fn disturbance_panel(area: &DrawingArea<BitMapBackend, plotters::coord::Shift>, steps: &[&Step], run: &Run) -> Drawn {
    let (from, to) = run.window;
    let (lo, hi) = value_range(steps.iter().flat_map(|s| [s.d_meas, s.d_lo, s.d_hi, s.wind]), |_, _| (-1.0, 1.0));
    let pad = 0.1 * (hi - lo);
    let (lo, hi) = (lo - pad, hi + 0.8 * (hi - lo));
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(from..to, lo..hi)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .y_desc("d (m/s²)")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 17))
        .draw()?;
    context(&mut chart, steps, run, (lo, hi))?;
    let band = RGBColor(60, 150, 60);
    let upper: Vec<(f64, f64)> = steps.iter().map(|s| (s.t, s.d_hi)).collect();
    let lower: Vec<(f64, f64)> = steps.iter().rev().map(|s| (s.t, s.d_lo)).collect();
    chart
        .draw_series([Polygon::new(upper.iter().chain(&lower).copied().collect::<Vec<_>>(), band.mix(0.25).filled())])?
        .label("live bound at the state (GP mean ± 3σ, or the prior)")
        .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], band.mix(0.25).filled()));
    let wind = RGBColor(150, 60, 160);
    chart
        .draw_series(LineSeries::new(steps.iter().map(|s| (s.t, s.wind)), wind.mix(0.5).stroke_width(1)))?
        .label("wind applied (the simulation's truth)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], wind.stroke_width(2)));
    let measured = RGBColor(33, 102, 172);
    let outside = RGBColor(200, 30, 40);
    let sampled: Vec<&&Step> = steps.iter().step_by(10).collect();
    chart
        .draw_series(
            sampled
                .iter()
                .filter(|s| (s.d_lo..=s.d_hi).contains(&s.d_meas))
                .map(|s| Circle::new((s.t, s.d_meas), 2, measured.filled())),
        )?
        .label("measured disturbance (every 10th step)")
        .legend(move |(x, y)| Circle::new((x + 7, y), 3, measured.filled()));
    chart
        .draw_series(
            sampled
                .iter()
                .filter(|s| !(s.d_lo..=s.d_hi).contains(&s.d_meas))
                .map(|s| Circle::new((s.t, s.d_meas), 3, outside.filled())),
        )?
        .label("measured outside the live bound")
        .legend(move |(x, y)| Circle::new((x + 7, y), 3, outside.filled()));
    legend(&mut chart)
}

/// The live safe set's share of the grid over time, with each update's request and landing.
fn set_size_panel(area: &DrawingArea<BitMapBackend, plotters::coord::Shift>, steps: &[&Step], run: &Run) -> Drawn {
    let (from, to) = run.window;
    let sets = &run.outcome.live_sets;
    let updates: Vec<&UpdateRow> = run.outcome.updates.iter().filter(|u| u.t_end >= from && u.t_start <= to).collect();
    let fractions = sets.iter().map(|l| l.safe_fraction).chain(updates.iter().map(|u| u.safe_fraction));
    let (lo, hi) = value_range(fractions, |lo, hi| (lo.min(0.5) - 0.05, hi.max(0.5) + 0.05));
    // Below the curve a strip for the requests and failures, above it the legend.
    let span = hi - lo;
    let (lo, hi) = (lo - 0.6 * span, hi + 1.3 * span);
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(from..to, lo..hi)?;
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .x_desc("t (s)")
        .y_desc("safe share")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 17))
        .draw()?;
    context(&mut chart, steps, run, (lo, hi))?;
    let line = RGBColor(60, 150, 60);
    chart
        .draw_series(LineSeries::new(step_curve(sets, (from, to)), line.stroke_width(2)))?
        .label("live safe set's share of the grid (V <= 0)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], line.stroke_width(2)));
    let strip = lo + 0.25 * span;
    let grey = RGBColor(110, 110, 110);
    chart
        .draw_series(
            updates
                .iter()
                .filter(|u| u.t_start >= from)
                .map(|u| TriangleMarker::new((u.t_start, strip), 5, grey.filled())),
        )?
        .label("update requested")
        .legend(move |(x, y)| TriangleMarker::new((x + 7, y), 5, grey.filled()));
    let landed = RGBColor(30, 120, 40);
    chart
        .draw_series(
            updates
                .iter()
                .filter(|u| u.method == "warm" && u.t_end <= to)
                .map(|u| Circle::new((u.t_end, u.safe_fraction), 4, landed.filled())),
        )?
        .label("update landed (warm start), its set's share")
        .legend(move |(x, y)| Circle::new((x + 7, y), 4, landed.filled()));
    let failed = RGBColor(200, 30, 40);
    let failures: Vec<&&UpdateRow> = updates.iter().filter(|u| u.method == "failed" && u.t_end <= to).collect();
    chart
        .draw_series(failures.iter().map(|u| Cross::new((u.t_end, strip), 6, failed.stroke_width(2))))?
        .label(format!("update failed ({} here; reason beside it)", failures.len()))
        .legend(move |(x, y)| Cross::new((x + 7, y), 5, failed.stroke_width(2)));
    chart.draw_series(failures.iter().map(|u| {
        let why: String = u.why.chars().take(48).collect();
        Text::new(format!("  {why}"), (u.t_end, strip + 0.2 * span), ("sans-serif", 12).into_font().color(&failed))
    }))?;
    legend(&mut chart)
}

/// The least and largest finite values, or `empty(lo, hi)` of them when they span nothing.
pub(crate) fn value_range(values: impl IntoIterator<Item = f64>, empty: impl Fn(f64, f64) -> (f64, f64)) -> (f64, f64) {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if lo < hi {
        (lo, hi)
    } else {
        empty(lo, hi)
    }
}

/// The live sets' shares as a step curve over `(from, to)`.
fn step_curve(sets: &[LiveSet], (from, to): (f64, f64)) -> Vec<(f64, f64)> {
    let mut curve = Vec::new();
    for (i, set) in sets.iter().enumerate() {
        let end = sets.get(i + 1).map_or(to, |next| next.t);
        let (a, b) = (set.t.max(from), end.min(to));
        if a < b || (a == b && curve.is_empty()) {
            curve.push((a, set.safe_fraction));
            curve.push((b, set.safe_fraction));
        }
    }
    curve
}

/// The measurements over the altitude, before and after the wind shift, against the bound
/// learned by the last landing before it and by the end.
fn over_altitude(
    root: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
    name: &str,
    o: &Outcome,
    shift: f64,
) -> Drawn {
    let (floor, ceiling) = o.constraint_altitudes;
    let before = o.live_sets.iter().rev().find(|l| l.t < shift);
    let last = o.live_sets.last().filter(|l| l.t >= shift);
    let values = o
        .steps
        .iter()
        .map(|s| s.d_meas)
        .chain([before, last].into_iter().flatten().flat_map(|l| l.d_lo.iter().chain(&l.d_hi).copied()));
    let (lo, hi) = value_range(values, |_, _| (-1.0, 1.0));
    let pad = 0.1 * (hi - lo);
    let z: Vec<f64> = o.live_sets.first().map(|l| l.z.clone()).unwrap_or_default();
    let (z0, z1) = (z.first().copied().unwrap_or(floor - 0.3), z.last().copied().unwrap_or(ceiling + 0.3));
    let mut chart = ChartBuilder::on(root)
        .caption(format!("{name}: the disturbance over the altitude, measured and learned"), ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(z0..z1, (lo - pad)..(hi + 4.0 * pad))?;
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .x_desc("z (m)")
        .y_desc("d (m/s²)")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 17))
        .draw()?;
    chart
        .draw_series([floor, ceiling].map(|b| PathElement::new(vec![(b, lo - pad), (b, hi + 4.0 * pad)], BLACK)))?
        .label(format!("constraint limits (z = {floor:.2}, {ceiling:.2} m)"))
        .legend(|(x, y)| PathElement::new(vec![(x + 7, y - 6), (x + 7, y + 6)], BLACK));
    let phases = [
        (
            "before the shift",
            RGBColor(33, 102, 172),
            before,
            o.steps.iter().filter(|s| s.t < shift).collect::<Vec<_>>(),
        ),
        ("after the shift", RGBColor(220, 120, 20), last, o.steps.iter().filter(|s| s.t >= shift).collect()),
    ];
    for (when, colour, set, steps) in phases {
        if steps.is_empty() {
            continue;
        }
        chart
            .draw_series(steps.iter().step_by(10).map(|s| Circle::new((s.z, s.d_meas), 2, colour.mix(0.5).filled())))?
            .label(format!("measured {when} (every 10th step)"))
            .legend(move |(x, y)| Circle::new((x + 7, y), 3, colour.filled()));
        if let Some(set) = set {
            for (k, side) in [&set.d_lo, &set.d_hi].into_iter().enumerate() {
                let series = chart.draw_series(LineSeries::new(
                    set.z.iter().copied().zip(side.iter().copied()),
                    colour.stroke_width(3),
                ))?;
                if k == 0 {
                    series
                        .label(format!("bound flown from t = {:.1} s ({when})", set.t))
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], colour.stroke_width(3)));
                }
            }
        }
    }
    legend(&mut chart)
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
            best_effort: t >= 0.3,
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
    fn the_set_size_steps_at_each_landing_and_failures_are_drawn_with_their_reason() {
        let set = |t: f64, share: f64| LiveSet {
            t,
            safe_fraction: share,
            z: vec![0.0, 1.0, 2.0],
            d_lo: vec![-0.3; 3],
            d_hi: vec![0.3; 3],
        };
        let sets = vec![set(0.0, 0.5), set(0.3, 0.45)];
        assert_eq!(step_curve(&sets, (0.1, 0.5)), vec![(0.1, 0.5), (0.3, 0.5), (0.3, 0.45), (0.5, 0.45)]);
        assert_eq!(step_curve(&sets, (0.35, 0.5)), vec![(0.35, 0.45), (0.5, 0.45)]);
        let row = |t: f64, method: &'static str, why: &str| UpdateRow {
            t_start: t - 0.05,
            t_end: t,
            seconds: 0.05,
            method,
            steps: 10,
            safe_fraction: if method == "failed" { f64::NAN } else { 0.45 },
            trigger: "schedule".into(),
            why: why.into(),
            data: Vec::new(),
            pinned: 0,
            released: false,
        };
        let outcome = Outcome {
            steps: (0..=50).map(|i| step(i as f64 * 0.01, if i > 20 { -0.1 } else { 0.0 })).collect(),
            constraint_altitudes: (0.35, 2.8),
            updates: vec![row(0.3, "warm", ""), row(0.4, "failed", "did not converge by solve.horizon")],
            live_sets: sets,
            summary: Default::default(),
        };
        let dir = std::env::temp_dir().join(format!("hjr_learn_figures_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let written = figures(&dir, "test", &outcome, 0.25).unwrap();
        let names: Vec<String> =
            written.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert!(
            names.contains(&"wind_shift.png".to_string())
                && names.contains(&"disturbance_over_altitude.png".to_string())
        );
        assert!(written.iter().all(|p| std::fs::metadata(p).unwrap().len() > 10_000));
        std::fs::remove_dir_all(&dir).unwrap();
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
