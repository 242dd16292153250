//! Writes the corner-wind measurements that `hjr table examples/configs/quad10d.toml` learns
//! its local update from (`examples/data/corner_wind_d{x,y,z}.csv`).
//!
//! `cargo run --release --example corner_wind_data`
//!
//! A gust in the room's `(−x, −y, low z)` corner pushes towards it: its mean acceleration
//! is `−A·g(p)·(1, 1, ½)` with `g(p) = exp(−|p − c|² / (2 s²))`, centre `c = (−1.9, −1.9,
//! 0.9)`, `A` = [`PEAK`], `s` = [`SPREAD`], plus zero-mean turbulence of std [`NOISE`] per
//! component. The centre sits 0.6 m from the walls, so the gust has died down (to a tenth)
//! at the walls and at the edge of the data. The vehicle measured it while flying near hover in the corner's
//! quarter of the room (`px, py ∈ [−2.5, −0.7]`, `pz ∈ [0.35, 1.6]`), out to where the wind
//! has died down: there the learned band is narrower than the prior, so the prior bound
//! holds and the change starts continuously; beyond the data the bound is the prior. So the
//! change is local, and has no jump at the edge of the data. Every draw comes from one
//! seeded generator: the files are a function of this program.

use hjr::numerics::rng::SplitMix;
use std::path::Path;

/// Peak mean acceleration at the corner (m/s²).
pub const PEAK: f64 = 0.6;
/// How far the wind reaches (m): the mean falls to `e^{-1/2}` of the peak at this distance.
pub const SPREAD: f64 = 0.3;
/// Turbulence: the std of each measured component (m/s²).
pub const NOISE: f64 = 0.03;
/// Measurements per file.
pub const SAMPLES: usize = 250;
const CENTRE: [f64; 3] = [-1.9, -1.9, 0.9];
const COLUMNS: &str = "px,vx,thx,wx,py,vy,thy,wy,pz,vz";

/// The mean wind acceleration `(dx, dy, dz)` at position `p`.
pub fn mean_wind(p: [f64; 3]) -> [f64; 3] {
    let r2: f64 = p.iter().zip(CENTRE).map(|(a, c)| (a - c) * (a - c)).sum();
    let g = PEAK * (-r2 / (2.0 * SPREAD * SPREAD)).exp();
    [-g, -g, -0.5 * g]
}

/// The three data files' contents (dx, dy, dz), each the model's 10 state columns then `d`.
pub fn files() -> [String; 3] {
    let mut rng = SplitMix::new(20_261_215);
    let mut between = |a: f64, b: f64| a + (b - a) * rng.uniform();
    let mut rows: Vec<([f64; 10], [f64; 3])> = Vec::with_capacity(SAMPLES);
    for _ in 0..SAMPLES {
        let (px, py, pz) = (between(-2.5, -0.7), between(-2.5, -0.7), between(0.35, 1.6));
        // Near hover: small velocities, angles and rates (the GP reads position only).
        let mut s = [0.0; 10];
        s[0] = px;
        s[4] = py;
        s[8] = pz;
        for k in [1, 5, 9] {
            s[k] = between(-0.8, 0.8);
        }
        for k in [2, 6] {
            s[k] = between(-0.15, 0.15);
        }
        for k in [3, 7] {
            s[k] = between(-0.5, 0.5);
        }
        let mean = mean_wind([px, py, pz]);
        rows.push((s, mean));
    }
    let mut noise = SplitMix::new(7);
    let mut out = [String::new(), String::new(), String::new()];
    for (j, text) in out.iter_mut().enumerate() {
        text.push_str(COLUMNS);
        text.push_str(",d\n");
        for (s, mean) in &rows {
            let d = mean[j] + NOISE * noise.normal();
            let states: Vec<String> = s.iter().map(|v| format!("{v:.4}")).collect();
            text.push_str(&format!("{},{d:.4}\n", states.join(",")));
        }
    }
    out
}

/// Writes the files into `dir`.
pub fn write(dir: &Path) -> std::io::Result<()> {
    for (text, axis) in files().iter().zip(["dx", "dy", "dz"]) {
        std::fs::write(dir.join(format!("corner_wind_{axis}.csv")), text)?;
    }
    Ok(())
}

#[allow(dead_code)] // the test suite includes this file for `files()`
fn main() -> std::io::Result<()> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/data");
    write(&dir)?;
    println!("wrote {}/corner_wind_d{{x,y,z}}.csv ({SAMPLES} samples each)", dir.display());
    Ok(())
}
