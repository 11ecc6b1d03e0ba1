//! Aggregation of a cell's rounds: success rate, its 95% confidence interval, the maximal
//! and mean walking distance.
//!
//! Each round i contributes its credited walking distance d_i ∈ [0, L] (see
//! [`super::runner`]: the distance from the start to the first fall, L when the robot
//! reached the platform's end), L the course length. The success rate is
//! mean(d_i) / L, i.e. the mean of the per-round fractions f_i = d_i / L.
//!
//! Confidence interval: a Student-t interval on the per-round fractions,
//! mean ± t_{0.975, n−1} · s / √n (s the sample standard deviation), clipped to [0, 1].
//! It needs n ≥ 2 (with one round both ends equal the estimate); when every round gives
//! the same fraction (e.g. all reach the end) it has zero width — read it together with the
//! number of rounds (with n rounds all complete, the one-sided 95% "rule of three" bound
//! on the failure probability is 3/n).

use serde::Serialize;

/// What one cell measured, over its rounds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellSummary {
    pub rounds: usize,
    /// mean(d_i) / course length.
    pub success_rate: f64,
    /// 95% Student-t interval of the success rate, clipped to [0, 1].
    pub ci_low: f64,
    pub ci_high: f64,
    /// Largest credited distance over the rounds (m).
    pub max_distance_m: f64,
    /// Mean credited distance (m).
    pub mean_distance_m: f64,
    /// Rounds that ended in a fall.
    pub falls: usize,
    /// Rounds that reached the platform's end.
    pub completed: usize,
}

/// Summarises credited distances `distances_m` (each in [0, course]) of one cell.
/// `falls` and `completed` are passed through. Panics never: an empty slice gives a
/// summary with `rounds = 0` and NaN-free zeros, which callers never produce.
pub fn summarise(
    distances_m: &[f64],
    course_length_m: f64,
    falls: usize,
    completed: usize,
) -> CellSummary {
    let n = distances_m.len();
    if n == 0 {
        return CellSummary {
            rounds: 0,
            success_rate: 0.0,
            ci_low: 0.0,
            ci_high: 0.0,
            max_distance_m: 0.0,
            mean_distance_m: 0.0,
            falls,
            completed,
        };
    }
    let max_distance_m = distances_m
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    // Rounding can put a sum of equal distances a few ulps above the largest one (three
    // full courses of 1.645 m averaged 1.6450000000000002): the bounds hold exactly.
    let mean_distance_m = (distances_m.iter().sum::<f64>() / n as f64).min(max_distance_m);
    let fractions: Vec<f64> = distances_m.iter().map(|d| d / course_length_m).collect();
    let success_rate = (fractions.iter().sum::<f64>() / n as f64).clamp(0.0, 1.0);
    let (ci_low, ci_high) = t_interval_95(&fractions, success_rate);
    CellSummary {
        rounds: n,
        success_rate,
        ci_low,
        ci_high,
        max_distance_m,
        mean_distance_m,
        falls,
        completed,
    }
}

/// The 95% Student-t interval of the mean of `values` (whose mean is `mean`), clipped
/// to [0, 1].
fn t_interval_95(values: &[f64], mean: f64) -> (f64, f64) {
    let n = values.len();
    if n < 2 {
        return (mean, mean);
    }
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
    let half = student_t_quantile(0.975, (n - 1) as f64) * (var / n as f64).sqrt();
    ((mean - half).clamp(0.0, 1.0), (mean + half).clamp(0.0, 1.0))
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, 9 terms; relative error ~1e-15).
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x)Γ(1−x) = π / sin(πx).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Continued fraction of the incomplete beta function (modified Lentz).
fn beta_cf(a: f64, b: f64, x: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 - qab * x / qap;
    if d.abs() < TINY {
        d = TINY;
    }
    d = 1.0 / d;
    let mut h = d;
    for m in 1..=300 {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 + aa * d;
        if d.abs() < TINY {
            d = TINY;
        }
        c = 1.0 + aa / c;
        if c.abs() < TINY {
            c = TINY;
        }
        d = 1.0 / d;
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// The regularised incomplete beta function I_x(a, b), x in [0, 1].
fn incomplete_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * beta_cf(a, b, x) / a
    } else {
        1.0 - ln_front.exp() * beta_cf(b, a, 1.0 - x) / b
    }
}

/// CDF of Student's t with `dof` degrees of freedom.
fn student_t_cdf(t: f64, dof: f64) -> f64 {
    let tail = 0.5 * incomplete_beta(0.5 * dof, 0.5, dof / (dof + t * t));
    if t >= 0.0 {
        1.0 - tail
    } else {
        tail
    }
}

/// The `p` quantile (0.5 < p < 1) of Student's t with `dof` ≥ 1 degrees of freedom, by
/// bisection on the CDF.
pub fn student_t_quantile(p: f64, dof: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    while student_t_cdf(hi, dof) < p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if student_t_cdf(mid, dof) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-13 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_the_tables() {
        // Two-sided 95% critical values from standard t tables.
        for (dof, expected) in [
            (1.0, 12.706_204_736),
            (2.0, 4.302_652_730),
            (4.0, 2.776_445_105),
            (9.0, 2.262_157_163),
            (29.0, 2.045_229_642),
            (99.0, 1.984_216_952),
            (1e6, 1.959_966_0),
        ] {
            let q = student_t_quantile(0.975, dof);
            assert!(
                (q - expected).abs() < 2e-6 * expected,
                "dof {dof}: {q} vs {expected}"
            );
        }
        // dof 1 is the Cauchy distribution: CDF(t) = 1/2 + atan(t)/π.
        for t in [-3.0, -0.5, 0.0, 0.7, 10.0] {
            let exact = 0.5 + f64::atan(t) / std::f64::consts::PI;
            assert!((student_t_cdf(t, 1.0) - exact).abs() < 1e-12);
        }
    }

    #[test]
    fn summary_is_mean_over_course_with_a_t_interval() {
        let course = 2.0;
        let d = [2.0, 1.0, 0.5, 1.5];
        let s = summarise(&d, course, 3, 1);
        assert_eq!(s.rounds, 4);
        assert!((s.mean_distance_m - 1.25).abs() < 1e-15);
        assert!((s.success_rate - 0.625).abs() < 1e-15);
        assert_eq!(s.max_distance_m, 2.0);
        // Fractions 1, .5, .25, .75: s² = 0.3125/3·... computed by hand:
        // deviations .375, -.125, -.375, .125 → Σ² = 0.3125, s² = 0.104166…, s/√4.
        let half = 3.182_446_305 * (0.3125f64 / 3.0).sqrt() / 2.0;
        assert!((s.ci_low - (0.625 - half)).abs() < 1e-8, "{s:?}");
        assert!((s.ci_high - (0.625 + half).min(1.0)).abs() < 1e-8, "{s:?}");
        // All rounds complete: rate 1, zero-width interval; a wide one is clipped.
        let all = summarise(&[2.0, 2.0, 2.0], course, 0, 3);
        assert_eq!((all.success_rate, all.ci_low, all.ci_high), (1.0, 1.0, 1.0));
        // A course whose length does not add up exactly still gives exactly 1.
        let full = summarise(&[1.645; 3], 1.645, 0, 3);
        assert_eq!(
            (full.success_rate, full.ci_low, full.ci_high),
            (1.0, 1.0, 1.0)
        );
        assert_eq!(full.mean_distance_m, 1.645);
        let wide = summarise(&[0.0, 2.0], course, 1, 1);
        assert_eq!((wide.ci_low, wide.ci_high), (0.0, 1.0));
        let one = summarise(&[0.4], course, 1, 0);
        assert_eq!((one.ci_low, one.ci_high), (0.2, 0.2));
    }
}
