//! `hjr learn` on the 10-D demo (`experiment = "quad10d"`): the log, the updates, the
//! summary and three figures — the x–y trajectory seen from above, coloured by phase; each
//! axis's position with its subsystem's safe bounds over time; and what was learned: each
//! wind component measured against its subsystem's live bound, and each subsystem's safe set
//! size with every update's request, landing or failure.

use crate::learn_plot::{draw_atomically, value_range, Chart, Drawn};
use hjr::app::output::write_atomically;
use hjr::{Error, Result};
use hjr_learn::quad10d::{EscapeWhen, Outcome, Quad10DConfig, Step, UpdateRow};
use plotters::prelude::*;
use std::io::Write;
use std::path::Path;

const SUBSYSTEMS: [&str; 3] = ["x", "y", "z"];

pub fn run(config: &Quad10DConfig, out: &Path, quiet: bool) -> Result<()> {
    if out.exists() && !out.is_dir() {
        return Err(Error::input("--out", format!("{} exists and is not a directory", out.display())));
    }
    let bar = crate::learn::progress_bar(quiet);
    let mut progress = |t: f64, total: f64| {
        if let Some(bar) = &bar {
            bar.set_position((t / total * 1000.0) as u64);
            bar.set_message(format!("{}: t {t:.0}/{total:.0} s", config.name));
        }
    };
    let outcome = hjr_learn::quad10d::run(config, &mut progress);
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    let outcome = outcome?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    write_atomically(&out.join("log.csv"), |w| write_log(w, &outcome.steps))?;
    write_atomically(&out.join("updates.csv"), |w| write_updates(w, &outcome.updates))?;
    let json = serde_json::to_string_pretty(&outcome.summary).map_err(|e| Error::io(out, e))?;
    write_atomically(&out.join("summary.json"), |w| w.write_all(json.as_bytes()))?;
    figures(out, &config.name, &outcome)?;
    let s = &outcome.summary;
    println!(
        "{}: {} violations in {} steps; overrides x {:.1}% y {:.1}% z {:.1}%; {} contractions (x {}, y {}, z {}); \
         {} updates (mean {:.2} s, max {:.2} s per decomposed update); tracking RMSE {:.3} m before the wind, {:.3} m \
         after; {:.1} s -> {}",
        config.name,
        s.violations,
        s.steps,
        100.0 * s.override_fraction[0],
        100.0 * s.override_fraction[1],
        100.0 * s.override_fraction[2],
        s.contractions,
        s.contractions_per_subsystem[0],
        s.contractions_per_subsystem[1],
        s.contractions_per_subsystem[2],
        s.updates,
        s.update_seconds_mean,
        s.update_seconds_max,
        s.rmse_before_wind,
        s.rmse_after_wind,
        s.wall_seconds,
        out.display()
    );
    for (name, needed) in ["x", "y", "z"].iter().zip(s.margin_needed) {
        if config.filter.margin < needed {
            eprintln!(
                "note: filter.margin = {} is below {needed:.3}, the most one control period can move V_{name} near its \
                 set's edge: the state may cross the level between two checks (violations counted: {}); raise \
                 filter.margin or shorten run.control_period",
                config.filter.margin, s.violations
            );
        }
    }
    let solved = outcome.updates.iter().filter(|r| !r.failed).count();
    let landed: usize = s.landed_per_subsystem.iter().sum();
    if landed < solved {
        eprintln!(
            "note: {} of {solved} subsystem updates were solved but would land after run.duration = {} s (updates.csv: \
             t_end); the vehicle flew their time on the contracted levels",
            solved - landed,
            config.run.duration
        );
    }
    if s.pinned_samples_max > 0 {
        eprintln!(
            "note: the GPs' data kept up to {} samples past learning.max_samples = {}: their measurements had left a \
             subsystem's bound, and the update that releases its level must have learned them (updates.csv: pinned)",
            s.pinned_samples_max, config.learning.max_samples
        );
    }
    if let Some(at) = s.first_no_safe_set_at {
        eprintln!(
            "warning: the learned bound leaves NO SAFE SET: {} subsystem updates came back empty, the first at t = \
             {at:.2} s (updates.csv: why); {}",
            s.no_safe_set_updates,
            if config.filter.best_effort {
                "those subsystems flew best effort until a safe set landed (log.csv: best_effort_*)"
            } else {
                "the filters flew on the value functions in force, whose guarantee those data break \
                 (filter.best_effort = false)"
            }
        );
    }
    let per: Vec<String> = SUBSYSTEMS.iter().zip(s.best_effort_steps).map(|(n, k)| format!("{n} {k}")).collect();
    crate::learn::best_effort_warning(s.best_effort_from, s.best_effort_cause, &per.join(", "));
    if let (Some(from), Some(altitude), Some(escape)) = (s.escape_from, outcome.escape_altitude, &config.escape) {
        let why = match escape.when {
            EscapeWhen::BestEffort => "x or y flew best effort",
            _ => "a measurement had left x's or y's bound (no update that learned it had landed)",
        };
        eprintln!(
            "note: ESCAPE from t = {from:.2} s: for {} control steps {why}, and z flew to escape.altitude = \
             {altitude} m instead of the figure-eight (log.csv: escape)",
            s.escape_steps
        );
    }
    if s.failed_updates > s.no_safe_set_updates {
        eprintln!(
            "note: {} subsystem updates failed (e.g. did not converge by solve.horizon: their sets could be too large) \
             and were not used; the value functions in force stayed, and so did contracted levels (updates.csv)",
            s.failed_updates - s.no_safe_set_updates
        );
    }
    crate::learn::check_violations(s.violations, s.first_violation_at, config.run.expect_violations)
}

fn write_log(w: &mut dyn Write, steps: &[Step]) -> std::io::Result<()> {
    let states = ["px", "vx", "thx", "wx", "py", "vy", "thy", "wy", "pz", "vz"];
    let mut header: Vec<String> = vec!["t".into()];
    header.extend(states.iter().map(|s| s.to_string()));
    header.extend(["Sx", "Sy", "Tz", "Sx_perf", "Sy_perf", "Tz_perf", "ref_x", "ref_y", "ref_z"].map(String::from));
    header.extend(["wind_x", "wind_y", "wind_z"].map(String::from));
    for what in ["value", "level", "override", "outside", "safe_lo", "safe_hi", "d_meas", "d_lo", "d_hi", "best_effort"]
    {
        header.extend(SUBSYSTEMS.iter().map(|s| format!("{what}_{s}")));
    }
    header.push("escape".into());
    writeln!(w, "{}", header.join(","))?;
    for s in steps {
        let mut row = vec![format!("{:.2}", s.t)];
        row.extend(s.x.iter().map(|v| format!("{v:.6}")));
        row.extend(s.u.iter().chain(&s.u_perf).chain(&s.reference).chain(&s.wind).map(|v| format!("{v:.6}")));
        row.extend(s.value.iter().chain(&s.level).map(|v| format!("{v:.6}")));
        row.extend(s.overridden.iter().chain(&s.outside).map(|&o| (o as u8).to_string()));
        row.extend(s.safe_lo.iter().chain(&s.safe_hi).map(|v| format!("{v:.4}")));
        row.extend(s.d_meas.iter().chain(&s.d_lo).chain(&s.d_hi).map(|v| format!("{v:.5}")));
        row.extend(s.best_effort.iter().map(|&b| (b as u8).to_string()));
        row.push((s.escape as u8).to_string());
        writeln!(w, "{}", row.join(","))?;
    }
    Ok(())
}

fn write_updates(w: &mut dyn Write, updates: &[UpdateRow]) -> std::io::Result<()> {
    writeln!(
        w,
        "subsystem,trigger,t_start,t_end,bound_seconds,solve_seconds,steps,safe_fraction,failed,why,samples,pinned,released"
    )?;
    for u in updates {
        writeln!(
            w,
            "{},{},{:.2},{:.3},{:.4},{:.4},{},{:.5},{},\"{}\",{},{},{}",
            u.subsystem,
            u.trigger,
            u.t_start,
            u.t_end,
            u.bound_seconds,
            u.seconds,
            u.steps,
            u.safe_fraction,
            u.failed as u8,
            u.why.replace('"', "\"\""),
            u.data.len(),
            u.pinned,
            u.released as u8
        )?;
    }
    Ok(())
}

/// The phase of a step: before the wind, contracted (some subsystem's level below 0), or
/// flying on (after the wind, no level contracted).
fn phase(s: &Step, wind_start: f64) -> usize {
    if s.t < wind_start {
        0
    } else if s.best_effort.iter().any(|&b| b) {
        3
    } else if s.level.iter().any(|&l| l < 0.0) {
        1
    } else {
        2
    }
}

const PHASES: [(&str, RGBColor); 4] = [
    ("before the wind", RGBColor(40, 90, 200)),
    ("contracted", RGBColor(220, 60, 40)),
    ("after the update", RGBColor(30, 150, 60)),
    ("best effort (some subsystem)", RGBColor(120, 30, 30)),
];

/// The periods subsystem `i` flew in best effort.
fn best_effort_spans(o: &Outcome, i: usize) -> Vec<(f64, f64)> {
    crate::learn_plot::runs(o.steps.iter().map(|s| (s.t, s.best_effort[i])))
}

fn figures(dir: &Path, name: &str, o: &Outcome) -> Result<()> {
    draw_atomically(&dir.join("trajectory.png"), (900, 900), |root| top_down(root, name, o))?;
    draw_atomically(&dir.join("axes.png"), (1200, 900), |root| per_axis(root, name, o))?;
    draw_atomically(&dir.join("learning.png"), (1200, 1150), |root| learning(root, name, o))?;
    Ok(())
}

fn top_down(root: &DrawingArea<BitMapBackend, plotters::coord::Shift>, name: &str, o: &Outcome) -> Drawn {
    let [(x0, x1), (y0, y1), _] = o.room;
    let pad = 0.3;
    let mut chart = ChartBuilder::on(root)
        .caption(format!("{name}: px-py from above (room dashed grey, wind corner marked)"), ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), (y0 - pad)..(y1 + pad))?;
    chart.configure_mesh().x_desc("px (m)").y_desc("py (m)").draw()?;
    let room = [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)];
    chart.draw_series(DashedLineSeries::new(room, 6, 4, ShapeStyle::from(&RGBColor(120, 120, 120)).stroke_width(2)))?;
    let reference: Vec<(f64, f64)> = o.steps.iter().map(|s| (s.reference[0], s.reference[1])).collect();
    chart
        .draw_series(DashedLineSeries::new(reference, 5, 5, ShapeStyle::from(&BLACK).stroke_width(1)))?
        .label("reference")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    for (p, (label, colour)) in PHASES.iter().enumerate() {
        let points: Vec<(f64, f64)> =
            o.steps.iter().filter(|s| phase(s, o.wind_start) == p).map(|s| (s.x[0], s.x[4])).collect();
        chart
            .draw_series(points.iter().map(|&(x, y)| Circle::new((x, y), 1, colour.filled())))?
            .label(*label)
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
    }
    let c = o.wind_corner;
    chart
        .draw_series([TriangleMarker::new((c[0], c[1]), 10, RGBColor(200, 120, 0).filled())])?
        .label(format!("wind corner (from t = {:.0} s)", o.wind_start))
        .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, RGBColor(200, 120, 0).filled()));
    chart.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
    Ok(())
}

fn per_axis(root: &DrawingArea<BitMapBackend, plotters::coord::Shift>, name: &str, o: &Outcome) -> Drawn {
    let root = root.titled(&format!("{name}: each axis over time"), ("sans-serif", 20))?;
    let rows = root.split_evenly((3, 1));
    let t1 = o.steps.last().map_or(1.0, |s| s.t);
    for (i, area) in rows.iter().enumerate() {
        let k = [0usize, 4, 8][i];
        let (lo, hi) = o.room[i];
        let axis = SUBSYSTEMS[i];
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t1, (lo - 0.3)..(hi + 0.3 + 0.6 * (hi - lo)))?;
        chart.configure_mesh().x_desc("t (s)").y_desc(format!("p{axis} (m)")).draw()?;
        let grey = RGBColor(120, 120, 120);
        chart
            .draw_series(
                [lo, hi].map(|b| PathElement::new(vec![(0.0, b), (t1, b)], ShapeStyle::from(&grey).stroke_width(1))),
            )?
            .label(format!("constraint limits (the room: {lo:.1} to {hi:.1} m)"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], grey));
        let green = RGBColor(30, 150, 60);
        for side in [0, 1] {
            let pieces = o.steps.iter().map(|s| (s.t, if side == 0 { s.safe_lo[i] } else { s.safe_hi[i] }));
            let series =
                chart.draw_series(pieces.filter(|p| p.1.is_finite()).map(|p| Circle::new(p, 1, green.filled())))?;
            if side == 0 {
                series
                    .label(format!("subsystem {axis}'s safe span at its other states"))
                    .legend(move |(x, y)| Circle::new((x + 7, y), 3, green.filled()));
            }
        }
        chart
            .draw_series(DashedLineSeries::new(
                o.steps.iter().map(|s| (s.t, s.reference[i])),
                5,
                5,
                ShapeStyle::from(&BLACK),
            ))?
            .label("reference")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], BLACK));
        chart
            .draw_series(LineSeries::new(
                o.steps.iter().map(|s| (s.t, s.x[k])),
                ShapeStyle::from(&BLACK).stroke_width(2),
            ))?
            .label(format!("p{axis}"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], BLACK.stroke_width(2)));
        if let (2, Some(altitude)) = (i, o.escape_altitude) {
            escape(&mut chart, o, altitude)?;
        }
        wind_start(&mut chart, o, (lo - 0.3, hi + 0.3 + 0.6 * (hi - lo)))?;
        crate::learn_plot::shade_best_effort(
            &mut chart,
            &best_effort_spans(o, i),
            (lo - 0.3, hi + 0.3 + 0.6 * (hi - lo)),
        )?;
        legend(&mut chart)?;
    }
    Ok(())
}

const WIND: RGBColor = RGBColor(200, 120, 0);

/// The escape altitude, drawn where z tracked it.
fn escape<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, o: &Outcome, altitude: f64) -> Drawn {
    let spans = crate::learn_plot::runs(o.steps.iter().map(|s| (s.t, s.escape)));
    if spans.is_empty() {
        return Ok(());
    }
    let blue = RGBColor(40, 90, 200);
    chart
        .draw_series(spans.iter().map(|&(a, b)| {
            PathElement::new(vec![(a, altitude), (b, altitude)], ShapeStyle::from(&blue).stroke_width(4))
        }))?
        .label(format!("z's target while escaping (a lateral bound broken): {altitude} m"))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], blue.stroke_width(4)));
    Ok(())
}

fn wind_start<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>, o: &Outcome, (lo, hi): (f64, f64)) -> Drawn {
    chart
        .draw_series([PathElement::new(vec![(o.wind_start, lo), (o.wind_start, hi)], WIND.stroke_width(2))])?
        .label(format!("wind starts (t = {:.0} s)", o.wind_start))
        .legend(|(x, y)| PathElement::new(vec![(x + 7, y - 6), (x + 7, y + 6)], WIND.stroke_width(2)));
    Ok(())
}

fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>) -> Drawn {
    crate::learn_plot::legend_sized(chart, 12)
}

/// Each wind component measured against its subsystem's live bound, then the subsystems'
/// safe-set sizes with every update's request, landing and failure.
fn learning(root: &DrawingArea<BitMapBackend, plotters::coord::Shift>, name: &str, o: &Outcome) -> Drawn {
    let root = root.titled(&format!("{name}: what was learned, and when it landed"), ("sans-serif", 20))?;
    let (winds, shares) = root.split_vertically(780);
    let rows = winds.split_evenly((3, 1));
    let t1 = o.steps.last().map_or(1.0, |s| s.t);
    for (i, area) in rows.iter().enumerate() {
        let axis = SUBSYSTEMS[i];
        let values = o.steps.iter().flat_map(|s| [s.d_meas[i], s.d_lo[i], s.d_hi[i], s.wind[i]]);
        let (lo, hi) = value_range(values, |_, _| (-1.0, 1.0));
        let (lo, hi) = (lo - 0.1 * (hi - lo), hi + 0.9 * (hi - lo));
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t1, lo..hi)?;
        chart.configure_mesh().y_desc(format!("d{axis} (m/s²)")).draw()?;
        let band = RGBColor(60, 150, 60);
        let upper: Vec<(f64, f64)> = o.steps.iter().map(|s| (s.t, s.d_hi[i])).filter(|p| p.1.is_finite()).collect();
        let lower: Vec<(f64, f64)> =
            o.steps.iter().rev().map(|s| (s.t, s.d_lo[i])).filter(|p| p.1.is_finite()).collect();
        chart
            .draw_series([Polygon::new(
                upper.iter().chain(&lower).copied().collect::<Vec<_>>(),
                band.mix(0.25).filled(),
            )])?
            .label(format!("subsystem {axis}'s live bound at the state"))
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], band.mix(0.25).filled()));
        let wind = RGBColor(150, 60, 160);
        chart
            .draw_series(LineSeries::new(o.steps.iter().map(|s| (s.t, s.wind[i])), wind.mix(0.5)))?
            .label("wind applied (the simulation's truth)")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], wind.stroke_width(2)));
        let measured = RGBColor(33, 102, 172);
        let outside = RGBColor(200, 30, 40);
        let inside = |s: &Step| (s.d_lo[i]..=s.d_hi[i]).contains(&s.d_meas[i]);
        chart
            .draw_series(
                o.steps
                    .iter()
                    .step_by(10)
                    .filter(|s| inside(s))
                    .map(|s| Circle::new((s.t, s.d_meas[i]), 2, measured.filled())),
            )?
            .label("measured (every 10th step)")
            .legend(move |(x, y)| Circle::new((x + 7, y), 3, measured.filled()));
        chart
            .draw_series(
                o.steps
                    .iter()
                    .step_by(10)
                    .filter(|s| !inside(s))
                    .map(|s| Circle::new((s.t, s.d_meas[i]), 3, outside.filled())),
            )?
            .label("measured outside the live bound")
            .legend(move |(x, y)| Circle::new((x + 7, y), 3, outside.filled()));
        wind_start(&mut chart, o, (lo, hi))?;
        crate::learn_plot::shade_best_effort(&mut chart, &best_effort_spans(o, i), (lo, hi))?;
        legend(&mut chart)?;
    }
    let fractions = o.live_shares.iter().map(|l| l.safe_fraction);
    let (lo, hi) = value_range(fractions, |lo, hi| (lo.min(0.5) - 0.05, hi.max(0.5) + 0.05));
    let span = hi - lo;
    let (lo, hi) = (lo - 0.6 * span, hi + 1.4 * span);
    let mut chart = ChartBuilder::on(&shares)
        .margin(8)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t1, lo..hi)?;
    chart.configure_mesh().x_desc("t (s)").y_desc("safe share").draw()?;
    let colours = [RGBColor(40, 90, 200), RGBColor(30, 150, 60), RGBColor(150, 60, 160)];
    for (i, colour) in colours.into_iter().enumerate() {
        let name = o.live_shares.iter().find(|l| l.subsystem.ends_with(SUBSYSTEMS[i])).map(|l| l.subsystem.clone());
        let Some(name) = name else { continue };
        let mine: Vec<&hjr_learn::quad10d::LiveShare> = o.live_shares.iter().filter(|l| l.subsystem == name).collect();
        let mut curve = Vec::new();
        for (k, l) in mine.iter().enumerate() {
            let end = mine.get(k + 1).map_or(t1, |n| n.t);
            curve.extend([(l.t, l.safe_fraction), (end, l.safe_fraction)]);
        }
        chart
            .draw_series(LineSeries::new(curve, colour.stroke_width(2)))?
            .label(format!("subsystem {name}'s safe share of its grid; dots: landings"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 15, y)], colour.stroke_width(2)));
        chart.draw_series(
            o.updates
                .iter()
                .filter(|u| u.subsystem == name && !u.failed)
                .map(|u| Circle::new((u.t_end, u.safe_fraction), 3, colour.filled())),
        )?;
    }
    let strip = lo + 0.25 * span;
    let grey = RGBColor(110, 110, 110);
    let mut requested: Vec<f64> = o.updates.iter().map(|u| u.t_start).collect();
    requested.dedup();
    chart
        .draw_series(requested.iter().map(|&t| TriangleMarker::new((t, strip), 4, grey.filled())))?
        .label("update requested (every subsystem at once)")
        .legend(move |(x, y)| TriangleMarker::new((x + 7, y), 4, grey.filled()));
    let failed = RGBColor(200, 30, 40);
    let failures: Vec<&UpdateRow> = o.updates.iter().filter(|u| u.failed).collect();
    chart
        .draw_series(failures.iter().map(|u| Cross::new((u.t_end, strip), 6, failed.stroke_width(2))))?
        .label(format!("update failed ({}; reason beside it)", failures.len()))
        .legend(move |(x, y)| Cross::new((x + 7, y), 5, failed.stroke_width(2)));
    let labels = failure_labels(&failures, t1);
    chart.draw_series(labels.iter().enumerate().map(|(k, (t, text))| {
        // Neighbouring labels alternate between two rows so that they do not overprint.
        let near = k > 0 && t - labels[k - 1].0 < 0.3 * t1;
        let row = if near { (k % 2) as f64 } else { 0.0 };
        Text::new(text.clone(), (*t, strip + (0.2 + 0.12 * row) * span), ("sans-serif", 11).into_font().color(&failed))
    }))?;
    wind_start(&mut chart, o, (lo, hi))?;
    legend(&mut chart)
}

/// One label per run of failures with the same reason, each within a tenth of the run of the
/// first (the subsystems' updates of one request fail together): where it starts, and the
/// subsystems with the reason (short for an empty set; `updates.csv` has it in full).
fn failure_labels(failures: &[&UpdateRow], t1: f64) -> Vec<(f64, String)> {
    let reason = |u: &UpdateRow| -> String {
        if u.no_safe_set {
            "no safe set under the learned bound".into()
        } else {
            u.why.chars().take(48).collect()
        }
    };
    let mut sorted: Vec<&UpdateRow> = failures.to_vec();
    sorted.sort_by(|a, b| a.t_end.total_cmp(&b.t_end));
    let mut groups: Vec<(f64, Vec<String>, String)> = Vec::new();
    for u in sorted {
        let why = reason(u);
        match groups.last_mut() {
            Some((t, names, w)) if *w == why && u.t_end - *t < 0.1 * t1 => names.push(u.subsystem.clone()),
            _ => groups.push((u.t_end, vec![u.subsystem.clone()], why)),
        }
    }
    groups.into_iter().map(|(t, names, why)| (t, format!("  {}: {why}", names.join(", ")))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use hjr_learn::quad10d::LiveShare;

    #[test]
    fn failures_of_one_request_share_a_label() {
        let row = |subsystem: &str, t_end: f64, no_safe_set: bool| UpdateRow {
            subsystem: subsystem.into(),
            trigger: "schedule".into(),
            t_start: t_end,
            t_end,
            seconds: 0.0,
            bound_seconds: 0.0,
            steps: 0,
            safe_fraction: f64::NAN,
            failed: true,
            no_safe_set,
            why: if no_safe_set { "no safe set under this bound: …".into() } else { "did not converge".into() },
            data: Vec::new(),
            pinned: 0,
            released: false,
        };
        let rows = [row("y", 41.3, true), row("x", 42.5, true), row("z", 42.6, false), row("x", 55.0, true)];
        let failures: Vec<&UpdateRow> = rows.iter().collect();
        let labels = failure_labels(&failures, 60.0);
        assert_eq!(
            labels,
            vec![
                (41.3, "  y, x: no safe set under the learned bound".to_string()),
                (42.6, "  z: did not converge".to_string()),
                (55.0, "  x: no safe set under the learned bound".to_string()),
            ]
        );
    }

    #[test]
    fn the_three_figures_are_drawn_with_failures_and_their_reasons() {
        let step = |t: f64| Step {
            t,
            x: [0.1 * t, 0.0, 0.0, 0.0, -0.1 * t, 0.0, 0.0, 0.0, 1.0, 0.0],
            u: [0.0; 3],
            u_perf: [0.0; 3],
            reference: [0.0, 0.0, 1.0],
            wind: [0.05, -0.05, 0.0],
            value: [-0.1; 3],
            level: [if t > 1.0 { -0.05 } else { 0.0 }; 3],
            overridden: [false; 3],
            outside: [false; 3],
            safe_lo: [-2.0, -2.0, 0.4],
            safe_hi: [2.0, 2.0, 2.7],
            d_meas: [0.04, if t > 1.5 { 0.5 } else { -0.04 }, 0.0],
            d_lo: [-0.3; 3],
            d_hi: [0.3; 3],
            best_effort: [false, t > 1.5, false],
            escape: t > 1.2,
        };
        let row = |subsystem: &str, failed: bool| UpdateRow {
            subsystem: subsystem.into(),
            trigger: "schedule".into(),
            t_start: 1.0,
            t_end: if failed { 1.0 } else { 1.4 },
            seconds: 0.4,
            bound_seconds: 0.1,
            steps: 20,
            safe_fraction: if failed { f64::NAN } else { 0.18 },
            failed,
            no_safe_set: failed,
            why: if failed { "the set came out empty".into() } else { String::new() },
            data: Vec::new(),
            pinned: 0,
            released: false,
        };
        let share =
            |subsystem: &str, t: f64, safe_fraction: f64| LiveShare { subsystem: subsystem.into(), t, safe_fraction };
        let outcome = Outcome {
            steps: (0..=200).map(|i| step(i as f64 * 0.01)).collect(),
            updates: vec![row("q_x", false), row("q_y", false), row("q_z", true)],
            live_shares: vec![
                share("q_x", 0.0, 0.2),
                share("q_y", 0.0, 0.2),
                share("q_z", 0.0, 0.48),
                share("q_x", 1.4, 0.18),
            ],
            summary: Default::default(),
            room: [(-2.5, 2.5), (-2.5, 2.5), (0.35, 2.8)],
            wind_start: 0.5,
            wind_corner: [2.0, 2.0, 2.0],
            escape_altitude: Some(2.4),
        };
        let dir = std::env::temp_dir().join(format!("hjr_learn10d_figures_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        figures(&dir, "test", &outcome).unwrap();
        for png in ["trajectory.png", "axes.png", "learning.png"] {
            assert!(std::fs::metadata(dir.join(png)).unwrap().len() > 10_000, "{png}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
