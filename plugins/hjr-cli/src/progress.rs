//! A progress line on a terminal (horizon reached, max |ΔV| in the band, ETA); silent
//! otherwise.

use hjr::{Observer, Progress};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;

pub struct Bar {
    bar: Option<ProgressBar>,
    /// One line per convergence check on stderr (for logs and non-terminals).
    log: bool,
}

const TICKS: f64 = 1000.0;

impl Bar {
    pub fn new(enabled: bool, log: bool) -> Bar {
        if log || !(enabled && std::io::stderr().is_terminal()) {
            return Bar { bar: None, log };
        }
        let bar = ProgressBar::with_draw_target(Some(TICKS as u64), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{spinner} {msg} [{bar:20}] eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        Bar { bar: Some(bar), log }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

impl Observer for Bar {
    fn progress(&mut self, p: &Progress) {
        if self.log {
            let window = match p.window {
                Some((anchor, delta, flips)) => format!("; since check {anchor}: max |dV| {delta:.3e}, flips {flips}"),
                None => String::new(),
            };
            eprintln!(
                "t {:.3} s, {} steps{}, max |dV| in band {:.3e} ({} nodes at the tolerance or above), flips {} ({} into the set){}",
                p.horizon_reached,
                p.steps,
                if p.finishing { " (monotone finish)" } else { "" },
                p.max_delta_band,
                p.band_over,
                p.membership_changes,
                p.entered,
                window
            );
        }
        if let Some(b) = &self.bar {
            b.set_position((p.horizon_reached / p.horizon * TICKS) as u64);
            b.set_message(format!(
                "t {:.2}/{:.2} s |dV| {:.1e} flips {}",
                p.horizon_reached, p.horizon, p.max_delta_band, p.membership_changes
            ));
        }
    }
}
