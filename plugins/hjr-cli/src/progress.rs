//! A progress line on a terminal (horizon reached, max |ΔV| in the band, ETA); silent
//! otherwise.

use hjr::{Observer, Progress};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;

pub struct Bar(Option<ProgressBar>);

const TICKS: f64 = 1000.0;

impl Bar {
    pub fn new(enabled: bool) -> Bar {
        if !(enabled && std::io::stderr().is_terminal()) {
            return Bar(None);
        }
        let bar = ProgressBar::with_draw_target(Some(TICKS as u64), ProgressDrawTarget::stderr());
        bar.set_style(
            ProgressStyle::with_template("{spinner} {msg} [{bar:20}] eta {eta}")
                .expect("the template is valid")
                .progress_chars("=> "),
        );
        Bar(Some(bar))
    }

    pub fn finish(&self) {
        if let Some(b) = &self.0 {
            b.finish_and_clear();
        }
    }
}

impl Observer for Bar {
    fn progress(&mut self, p: &Progress) {
        if let Some(b) = &self.0 {
            b.set_position((p.horizon_reached / p.horizon * TICKS) as u64);
            b.set_message(format!(
                "t {:.2}/{:.2} s |dV| {:.1e} flips {}",
                p.horizon_reached, p.horizon, p.max_delta_band, p.membership_changes
            ));
        }
    }
}
