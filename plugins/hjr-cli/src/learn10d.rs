//! `hjr learn` on the 10-D demo (`experiment = "quad10d"`): the log, the updates, the
//! summary and two figures — the x–y trajectory seen from above, coloured by phase, and each
//! axis's position with its subsystem's safe bounds over time.

use crate::learn_plot::{draw_atomically, Drawn};
use hjr::app::output::write_atomically;
use hjr::{Error, Result};
use hjr_learn::quad10d::{Outcome, Quad10DConfig, Step, UpdateRow};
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
    if s.failed_updates > 0 {
        eprintln!(
            "note: {} subsystem updates failed (e.g. did not converge by solve.horizon: their sets could be too large) \
             and were not used; the value functions in force stayed, and so did contracted levels (updates.csv)",
            s.failed_updates
        );
    }
    Ok(())
}

fn write_log(w: &mut dyn Write, steps: &[Step]) -> std::io::Result<()> {
    let states = ["px", "vx", "thx", "wx", "py", "vy", "thy", "wy", "pz", "vz"];
    let mut header: Vec<String> = vec!["t".into()];
    header.extend(states.iter().map(|s| s.to_string()));
    header.extend(["Sx", "Sy", "Tz", "Sx_perf", "Sy_perf", "Tz_perf", "ref_x", "ref_y", "ref_z"].map(String::from));
    header.extend(["wind_x", "wind_y", "wind_z"].map(String::from));
    for what in ["value", "level", "override", "outside", "safe_lo", "safe_hi"] {
        header.extend(SUBSYSTEMS.iter().map(|s| format!("{what}_{s}")));
    }
    writeln!(w, "{}", header.join(","))?;
    for s in steps {
        let mut row = vec![format!("{:.2}", s.t)];
        row.extend(s.x.iter().map(|v| format!("{v:.6}")));
        row.extend(s.u.iter().chain(&s.u_perf).chain(&s.reference).chain(&s.wind).map(|v| format!("{v:.6}")));
        row.extend(s.value.iter().chain(&s.level).map(|v| format!("{v:.6}")));
        row.extend(s.overridden.iter().chain(&s.outside).map(|&o| (o as u8).to_string()));
        row.extend(s.safe_lo.iter().chain(&s.safe_hi).map(|v| format!("{v:.4}")));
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
    } else if s.level.iter().any(|&l| l < 0.0) {
        1
    } else {
        2
    }
}

const PHASES: [(&str, RGBColor); 3] = [
    ("before the wind", RGBColor(40, 90, 200)),
    ("contracted", RGBColor(220, 60, 40)),
    ("after the update", RGBColor(30, 150, 60)),
];

fn figures(dir: &Path, name: &str, o: &Outcome) -> Result<()> {
    draw_atomically(&dir.join("trajectory.png"), (900, 900), |root| top_down(root, name, o))?;
    draw_atomically(&dir.join("axes.png"), (1200, 900), |root| per_axis(root, name, o))?;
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
    let rows = root.split_evenly((3, 1));
    let t1 = o.steps.last().map_or(1.0, |s| s.t);
    for (i, area) in rows.iter().enumerate() {
        let k = [0usize, 4, 8][i];
        let (lo, hi) = o.room[i];
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!(
                    "{name}: p{} (black), reference (dashed), subsystem {}'s safe span at its other states (green)",
                    SUBSYSTEMS[i], SUBSYSTEMS[i]
                ),
                ("sans-serif", 16),
            )
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t1, (lo - 0.3)..(hi + 0.3))?;
        chart.configure_mesh().x_desc("t (s)").y_desc(format!("p{} (m)", SUBSYSTEMS[i])).draw()?;
        for bound in [lo, hi] {
            chart.draw_series(DashedLineSeries::new(
                [(0.0, bound), (t1, bound)],
                6,
                4,
                ShapeStyle::from(&RGBColor(120, 120, 120)),
            ))?;
        }
        let green = RGBColor(30, 150, 60);
        for side in [0, 1] {
            let pieces = o.steps.iter().map(|s| (s.t, if side == 0 { s.safe_lo[i] } else { s.safe_hi[i] }));
            chart.draw_series(pieces.filter(|p| p.1.is_finite()).map(|p| Circle::new(p, 1, green.filled())))?;
        }
        chart.draw_series(DashedLineSeries::new(
            o.steps.iter().map(|s| (s.t, s.reference[i])),
            5,
            5,
            ShapeStyle::from(&BLACK),
        ))?;
        chart.draw_series(LineSeries::new(
            o.steps.iter().map(|s| (s.t, s.x[k])),
            ShapeStyle::from(&BLACK).stroke_width(2),
        ))?;
        chart.draw_series([PathElement::new(
            vec![(o.wind_start, lo - 0.3), (o.wind_start, hi + 0.3)],
            RGBColor(200, 120, 0),
        )])?;
    }
    Ok(())
}
