//! One-sided (upwind) derivative approximations along one axis, applied elementwise to a
//! row of nodes: first order, ENO2, ENO3 (Osher–Fedkiw §3.3), WENO3 and WENO5 (Jiang–Peng,
//! Osher–Fedkiw §3.4).
//!
//! Each function receives a [`Window`]: seven equally long slices holding the values at
//! offsets −3..=3 along the axis for every node of the row (ghost values already filled
//! in), so the loops are plain elementwise code the compiler vectorizes. It writes the
//! left (`D⁻`) and right (`D⁺`) derivatives.

use crate::numerics::scalar::Real;
use serde::{Deserialize, Serialize};

/// Values at offsets −3..=3 along the differentiation axis; `w[3]` is the node itself.
pub type Window<'a, T> = [&'a [T]; 7];

/// Ghost nodes every stencil may read on each side.
pub const GHOST: usize = 3;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Spatial {
    First,
    Eno2,
    Eno3,
    Weno3,
    Weno5,
}

impl Spatial {
    /// Formal order of accuracy in smooth regions.
    pub fn order(self) -> usize {
        match self {
            Spatial::First => 1,
            Spatial::Eno2 => 2,
            Spatial::Eno3 | Spatial::Weno3 => 3,
            Spatial::Weno5 => 5,
        }
    }

    /// Nodes the stencil reads on each side of the node it differentiates.
    pub fn reach(self) -> usize {
        match self {
            Spatial::First => 1,
            Spatial::Eno2 | Spatial::Weno3 => 2,
            Spatial::Eno3 | Spatial::Weno5 => 3,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Spatial::First => "first",
            Spatial::Eno2 => "eno2",
            Spatial::Eno3 => "eno3",
            Spatial::Weno3 => "weno3",
            Spatial::Weno5 => "weno5",
        }
    }

    #[inline(always)]
    pub fn apply<T: Real>(self, w: &Window<T>, inv_dx: T, left: &mut [T], right: &mut [T]) {
        self.apply_fused::<T, false>(w, inv_dx, left, right)
    }

    /// [`apply`](Self::apply), with WENO5's products and sums contracted into fused
    /// multiply-adds where `FUSED` (the vector builds of the kernel, whose CPUs have FMA): about
    /// a fifth fewer operations, values within rounding of the unfused ones (`FUSED = false`
    /// is `apply` exactly).
    #[inline(always)]
    pub fn apply_fused<T: Real, const FUSED: bool>(self, w: &Window<T>, inv_dx: T, left: &mut [T], right: &mut [T]) {
        match self {
            Spatial::First => first_order(w, inv_dx, left, right),
            Spatial::Eno2 => eno2(w, inv_dx, left, right),
            Spatial::Eno3 => eno3(w, inv_dx, left, right),
            Spatial::Weno3 => weno3(w, inv_dx, left, right),
            Spatial::Weno5 => weno5::<T, FUSED>(w, inv_dx, left, right),
        }
    }
}

/// Reslices the window to the row length so the loops below carry no bounds checks.
#[inline(always)]
fn rows<'a, T>(w: &Window<'a, T>, n: usize) -> [&'a [T]; 7] {
    [&w[0][..n], &w[1][..n], &w[2][..n], &w[3][..n], &w[4][..n], &w[5][..n], &w[6][..n]]
}

#[inline(always)]
fn c<T: Real>(v: f64) -> T {
    T::from_f64(v)
}

#[inline(always)]
pub fn first_order<T: Real>(w: &Window<T>, inv_dx: T, left: &mut [T], right: &mut [T]) {
    let n = left.len();
    let [_, _, m1, z, p1, _, _] = rows(w, n);
    let right = &mut right[..n];
    for i in 0..n {
        left[i] = (z[i] - m1[i]) * inv_dx;
        right[i] = (p1[i] - z[i]) * inv_dx;
    }
}

/// The larger argument, without `f64::max`'s NaN handling (a NaN surfaces later anyway).
#[inline(always)]
fn larger<T: Real>(a: T, b: T) -> T {
    if a > b {
        a
    } else {
        b
    }
}

/// The argument of smaller magnitude (the smoother ENO candidate); ties pick `a`.
#[inline(always)]
fn smaller<T: Real>(a: T, b: T) -> T {
    if a.abs() <= b.abs() {
        a
    } else {
        b
    }
}

#[inline(always)]
pub fn eno2<T: Real>(w: &Window<T>, inv_dx: T, left: &mut [T], right: &mut [T]) {
    // D⁻ = Δ⁻/h + m(s_{i−1}, s_i)/(2h), D⁺ = Δ⁺/h − m(s_i, s_{i+1})/(2h), with s_j the second
    // undivided difference and m the smaller in magnitude: exact for quadratics.
    let n = left.len();
    let [_, m2, m1, z, p1, p2, _] = rows(w, n);
    let right = &mut right[..n];
    let half = c::<T>(0.5);
    for i in 0..n {
        let s_m = z[i] - c::<T>(2.0) * m1[i] + m2[i];
        let s_0 = p1[i] - c::<T>(2.0) * z[i] + m1[i];
        let s_p = p2[i] - c::<T>(2.0) * p1[i] + z[i];
        left[i] = (z[i] - m1[i] + half * smaller(s_m, s_0)) * inv_dx;
        right[i] = (p1[i] - z[i] - half * smaller(s_0, s_p)) * inv_dx;
    }
}

#[inline(always)]
pub fn eno3<T: Real>(w: &Window<T>, inv_dx: T, left: &mut [T], right: &mut [T]) {
    // Newton form on undivided differences: d1_{j+½} = φ_{j+1} − φ_j, d2_j = d1_{j+½} − d1_{j−½},
    // d3_{j+½} = d2_{j+1} − d2_j. With the divided differences of Osher–Fedkiw (D2 = d2/(2h²),
    // D3 = d3/(6h³)) the ENO3 derivative is Q1' + Q2' + Q3' with Q2' = D2·(2(i−k)−1)h and
    // Q3' = D3·(3(i−k*)² − 6(i−k*) + 2)h².
    let n = left.len();
    let [m3, m2, m1, z, p1, p2, p3] = rows(w, n);
    let right = &mut right[..n];
    let (half, sixth) = (c::<T>(0.5), c::<T>(1.0 / 6.0));
    let two = c::<T>(2.0);
    for i in 0..n {
        let d2 = |a: T, b: T, c: T| a - two * b + c;
        // second differences centred at i−2 .. i+2
        let s_m2 = d2(m1[i], m2[i], m3[i]);
        let s_m1 = d2(z[i], m1[i], m2[i]);
        let s_0 = d2(p1[i], z[i], m1[i]);
        let s_p1 = d2(p2[i], p1[i], z[i]);
        let s_p2 = d2(p3[i], p2[i], p1[i]);
        // Left derivative: k = i−1, Q1' = (φ_i − φ_{i−1})/h.
        let (c2, shift_left) = if s_m1.abs() <= s_0.abs() { (s_m1, true) } else { (s_0, false) };
        // k* = k−1 = i−2 (shift_left) or k* = k = i−1. Candidates D3_{k*+½}, D3_{k*+3/2}.
        let (t_a, t_b, factor) = if shift_left {
            // i − k* = 2 → 3·4 − 12 + 2 = 2
            (s_m1 - s_m2, s_0 - s_m1, c::<T>(2.0))
        } else {
            // i − k* = 1 → 3 − 6 + 2 = −1
            (s_0 - s_m1, s_p1 - s_0, c::<T>(-1.0))
        };
        let c3 = smaller(t_a, t_b);
        left[i] = (z[i] - m1[i] + half * c2 + sixth * factor * c3) * inv_dx;
        // Right derivative: k = i, Q1' = (φ_{i+1} − φ_i)/h, Q2' = −D2·h.
        let (c2, shift_left) = if s_0.abs() <= s_p1.abs() { (s_0, true) } else { (s_p1, false) };
        let (t_a, t_b, factor) = if shift_left {
            // k* = i−1 → i − k* = 1 → −1
            (s_0 - s_m1, s_p1 - s_0, c::<T>(-1.0))
        } else {
            // k* = i → i − k* = 0 → 2
            (s_p1 - s_0, s_p2 - s_p1, c::<T>(2.0))
        };
        let c3 = smaller(t_a, t_b);
        right[i] = (p1[i] - z[i] - half * c2 + sixth * factor * c3) * inv_dx;
    }
}

#[inline(always)]
pub fn weno3<T: Real>(w: &Window<T>, inv_dx: T, left: &mut [T], right: &mut [T]) {
    // Two second-order candidates on first differences v1..v3, ideal weights 1/3, 2/3.
    let n = left.len();
    let [_, m2, m1, z, p1, p2, _] = rows(w, n);
    let right = &mut right[..n];
    let weno = |v1: T, v2: T, v3: T| {
        let eps = c::<T>(1e-6) * larger(larger(v1 * v1, v2 * v2), v3 * v3) + T::TINY;
        let a1 = c::<T>(1.0 / 3.0) / (eps + (v2 - v1) * (v2 - v1)).powi(2);
        let a2 = c::<T>(2.0 / 3.0) / (eps + (v3 - v2) * (v3 - v2)).powi(2);
        let phi1 = c::<T>(0.5) * (c::<T>(3.0) * v2 - v1);
        let phi2 = c::<T>(0.5) * (v2 + v3);
        (a1 * phi1 + a2 * phi2) / (a1 + a2)
    };
    for i in 0..n {
        let d_m2 = (m1[i] - m2[i]) * inv_dx;
        let d_m1 = (z[i] - m1[i]) * inv_dx;
        let d_p1 = (p1[i] - z[i]) * inv_dx;
        let d_p2 = (p2[i] - p1[i]) * inv_dx;
        left[i] = weno(d_m2, d_m1, d_p1);
        right[i] = weno(d_p2, d_p1, d_m1);
    }
}

/// Both fifth-order WENO derivatives of a node from its six first differences `d1..d6`
/// (`d_j = D⁺φ_{i−4+j}`): `D⁻` reconstructs from `d1..d5`, `D⁺` from `d6..d2` (the mirror).
///
/// The two share most of their smoothness work: each indicator is a symmetric part
/// `13/12·(a − 2b + c)²` over three consecutive differences plus a one-sided part, and the
/// three middle triples serve both sides (`D⁻`'s second and third are `D⁺`'s third and
/// second); the squared differences behind ε are shared the same way. Four symmetric parts
/// instead of six, six squares instead of ten.
#[inline(always)]
fn weno5_pair<T: Real, const FUSED: bool>(d1: T, d2: T, d3: T, d4: T, d5: T, d6: T) -> (T, T) {
    let k = |v: f64| c::<T>(v);
    let sq = |a: T| a * a;
    let two = k(2.0);
    let sym = |a: T, b: T, c: T| {
        if FUSED {
            let t = (-two).mul_add(b, a) + c;
            (k(13.0 / 12.0) * t) * t
        } else {
            k(13.0 / 12.0) * sq(a - two * b + c)
        }
    };
    let (a1, a2, a3, a4) = (sym(d1, d2, d3), sym(d2, d3, d4), sym(d3, d4, d5), sym(d4, d5, d6));
    let quarter = k(0.25);
    // One-sided parts: `(a − 4b + 3c)²/4` leads into the node, `(a − c)²/4` is centred.
    let lead = |a: T, b: T, c: T| {
        if FUSED {
            let t = k(3.0).mul_add(c, k(-4.0).mul_add(b, a));
            (quarter * t) * t
        } else {
            quarter * sq(a - k(4.0) * b + k(3.0) * c)
        }
    };
    let centred = |a: T, c: T| quarter * sq(a - c);
    // ε scaled by the data (Osher–Fedkiw): keeps the weights meaningful at any magnitude.
    let middle = larger(larger(sq(d2), sq(d3)), larger(sq(d4), sq(d5)));
    let eps_left = k(1e-6) * larger(middle, sq(d1)) + T::TINY;
    let eps_right = k(1e-6) * larger(middle, sq(d6)) + T::TINY;
    let left = weno5_weigh::<T, FUSED>(
        eno_candidates::<T, FUSED>(d1, d2, d3, d4, d5),
        [a1 + lead(d1, d2, d3), a2 + centred(d2, d4), a3 + lead(d5, d4, d3)],
        eps_left,
    );
    let right = weno5_weigh::<T, FUSED>(
        eno_candidates::<T, FUSED>(d6, d5, d4, d3, d2),
        [a4 + lead(d6, d5, d4), a3 + centred(d5, d3), a2 + lead(d2, d3, d4)],
        eps_right,
    );
    (left, right)
}

/// The three third-order ENO candidates from `v1..v5` (upwind first).
#[inline(always)]
fn eno_candidates<T: Real, const FUSED: bool>(v1: T, v2: T, v3: T, v4: T, v5: T) -> [T; 3] {
    let k = |v: f64| c::<T>(v);
    if FUSED {
        return [
            k(11.0 / 6.0).mul_add(v3, k(-7.0 / 6.0).mul_add(v2, k(1.0 / 3.0) * v1)),
            k(1.0 / 3.0).mul_add(v4, k(5.0 / 6.0).mul_add(v3, k(-1.0 / 6.0) * v2)),
            k(-1.0 / 6.0).mul_add(v5, k(5.0 / 6.0).mul_add(v4, k(1.0 / 3.0) * v3)),
        ];
    }
    [
        k(1.0 / 3.0) * v1 - k(7.0 / 6.0) * v2 + k(11.0 / 6.0) * v3,
        k(-1.0 / 6.0) * v2 + k(5.0 / 6.0) * v3 + k(1.0 / 3.0) * v4,
        k(1.0 / 3.0) * v3 + k(5.0 / 6.0) * v4 - k(1.0 / 6.0) * v5,
    ]
}

/// The WENO5 combination of the candidates `phi` with smoothness indicators `s`.
#[inline(always)]
fn weno5_weigh<T: Real, const FUSED: bool>(phi: [T; 3], s: [T; 3], eps: T) -> T {
    let k = |v: f64| c::<T>(v);
    let sq = |a: T| a * a;
    let (q1, q2, q3) = (sq(s[0] + eps), sq(s[1] + eps), sq(s[2] + eps));
    let (a1, a2, a3) = if T::WIDE_EXPONENT {
        // αᵢ = dᵢ/qᵢ scaled by q1·q2·q3: one division per evaluation instead of four.
        // Safe in f64: each qᵢ ≥ TINY² = 1e-140, so products of two stay normal.
        (k(0.1) * q2 * q3, k(0.6) * q1 * q3, k(0.3) * q1 * q2)
    } else {
        (k(0.1) / q1, k(0.6) / q2, k(0.3) / q3)
    };
    let sum = if FUSED {
        a3.mul_add(phi[2], a2.mul_add(phi[1], a1 * phi[0]))
    } else {
        a1 * phi[0] + a2 * phi[1] + a3 * phi[2]
    };
    sum / (a1 + a2 + a3)
}

#[inline(always)]
pub fn weno5<T: Real, const FUSED: bool>(w: &Window<T>, inv_dx: T, left: &mut [T], right: &mut [T]) {
    let n = left.len();
    let [m3, m2, m1, z, p1, p2, p3] = rows(w, n);
    let right = &mut right[..n];
    for i in 0..n {
        let d1 = (m2[i] - m3[i]) * inv_dx; // D⁺φ_{i−3}
        let d2 = (m1[i] - m2[i]) * inv_dx;
        let d3 = (z[i] - m1[i]) * inv_dx;
        let d4 = (p1[i] - z[i]) * inv_dx;
        let d5 = (p2[i] - p1[i]) * inv_dx;
        let d6 = (p3[i] - p2[i]) * inv_dx;
        (left[i], right[i]) = weno5_pair::<T, FUSED>(d1, d2, d3, d4, d5, d6);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numerics::rng::SplitMix;

    /// Jiang–Shu WENO5 written out per side (Osher–Fedkiw (3.28)–(3.39)), the oracle for
    /// the shared evaluation.
    fn textbook(v: [f64; 5]) -> f64 {
        let [v1, v2, v3, v4, v5] = v;
        let phi = [
            v1 / 3.0 - 7.0 * v2 / 6.0 + 11.0 * v3 / 6.0,
            -v2 / 6.0 + 5.0 * v3 / 6.0 + v4 / 3.0,
            v3 / 3.0 + 5.0 * v4 / 6.0 - v5 / 6.0,
        ];
        let s = [
            13.0 / 12.0 * (v1 - 2.0 * v2 + v3).powi(2) + 0.25 * (v1 - 4.0 * v2 + 3.0 * v3).powi(2),
            13.0 / 12.0 * (v2 - 2.0 * v3 + v4).powi(2) + 0.25 * (v2 - v4).powi(2),
            13.0 / 12.0 * (v3 - 2.0 * v4 + v5).powi(2) + 0.25 * (3.0 * v3 - 4.0 * v4 + v5).powi(2),
        ];
        let eps = 1e-6 * v.iter().map(|x| x * x).fold(0.0, f64::max) + 1e-70;
        let a: Vec<f64> = [0.1, 0.6, 0.3].iter().zip(s).map(|(d, s)| d / (s + eps).powi(2)).collect();
        (a[0] * phi[0] + a[1] * phi[1] + a[2] * phi[2]) / a.iter().sum::<f64>()
    }

    #[test]
    fn the_shared_weno5_pair_is_the_textbook_reconstruction_on_both_sides() {
        let mut rng = SplitMix::new(5);
        for case in 0..20_000 {
            // Smooth data, kinks, jumps and flat stretches, at magnitudes 1e-8..1e8.
            let scale = 10f64.powi(case % 17 - 8);
            let d: Vec<f64> = (0..6)
                .map(|j| match case % 4 {
                    0 => scale * (0.3 * j as f64 + rng.uniform()).sin(),
                    1 => scale * if j < 3 { 1.0 } else { -0.5 },
                    2 => scale * (rng.normal() * if rng.uniform() < 0.3 { 50.0 } else { 1.0 }),
                    _ => scale * if rng.uniform() < 0.5 { 0.0 } else { rng.uniform() },
                })
                .collect();
            let want_left = textbook([d[0], d[1], d[2], d[3], d[4]]);
            let want_right = textbook([d[5], d[4], d[3], d[2], d[1]]);
            let size = d.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let f = d.iter().map(|&x| x as f32).collect::<Vec<_>>();
            // Unfused (the portable build, and `Spatial::apply`) and fused (the vector builds).
            let pairs = [
                (weno5_pair::<f64, false>(d[0], d[1], d[2], d[3], d[4], d[5]), {
                    let (l, r) = weno5_pair::<f32, false>(f[0], f[1], f[2], f[3], f[4], f[5]);
                    (l as f64, r as f64)
                }),
                (weno5_pair::<f64, true>(d[0], d[1], d[2], d[3], d[4], d[5]), {
                    let (l, r) = weno5_pair::<f32, true>(f[0], f[1], f[2], f[3], f[4], f[5]);
                    (l as f64, r as f64)
                }),
            ];
            for (fused, ((left, right), (l32, r32))) in pairs.into_iter().enumerate() {
                for (got, want) in [(left, want_left), (right, want_right)] {
                    assert!(
                        (got - want).abs() <= 1e-12 * size,
                        "case {case}, fused {fused}: {got} vs {want} from {d:?}"
                    );
                }
                if (1e-4..=1e4).contains(&scale) {
                    for (got, want) in [(l32, want_left), (r32, want_right)] {
                        assert!(
                            (got - want).abs() <= 2e-5 * size,
                            "f32 case {case}, fused {fused}: {got} vs {want} from {d:?}"
                        );
                    }
                }
            }
        }
    }
}
