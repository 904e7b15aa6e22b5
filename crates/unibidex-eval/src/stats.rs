//! Small-sample statistics for success counts: confidence intervals of a proportion, exact tests
//! of a difference between a controller and its baseline, multiplicity correction and power.
//!
//! Everything is exact or closed-form and computed in log space (no dependency):
//!
//! - [`wilson`]: the Wilson score interval (Wilson 1927), the default interval of the reports.
//! - [`clopper_pearson`]: the exact (Clopper–Pearson 1934) interval, by bisection on the binomial
//!   tail (the same values as `scipy.stats.binomtest(k, n).proportion_ci(method="exact")`).
//! - [`mcnemar_exact`]: the exact McNemar test on the discordant pairs of a paired comparison —
//!   the two-sided binomial test of `b` successes in `b + c` at p = ½ (as
//!   `scipy.stats.binomtest(b, b + c, 0.5)`). In the suite both controllers of a modality meet the
//!   same trial seeds (scenes and operator draws), so their outcomes are paired per trial.
//! - [`fisher_exact`]: Fisher's exact test of a 2×2 table, two-sided by summing every table at
//!   most as probable as the observed one (as `scipy.stats.fisher_exact`), the unpaired
//!   reference.
//! - [`holm`]: Holm's step-down adjustment of a family of p-values (family-wise error rate).
//! - [`mcnemar_power`] and [`trials_for_power`]: the exact power of the exact McNemar test for
//!   given discordance probabilities.
//!
//! And for the per-trial measurements (tool jerk, time stalled, safety margins, overshoot, clamp
//! counts), continuous or count-valued:
//!
//! - [`mean_t_interval`]: the mean with its Student-t interval (as
//!   `scipy.stats.t.interval(0.95, n − 1, loc=mean, scale=sem)`); applied to the paired
//!   differences it is the paired-t interval of the mean difference.
//! - [`wilcoxon_signed_rank`]: the two-sided Wilcoxon signed-rank test of paired differences
//!   (zero differences dropped, ranks of tied magnitudes averaged): exact null distribution for
//!   up to 50 differences without ties, else the normal approximation with the tie correction and
//!   no continuity correction (as `scipy.stats.wilcoxon(d, zero_method="wilcox",
//!   correction=False, method="exact" | "approx")`).
//! - [`student_t_cdf`], [`student_t_quantile`], [`normal_sf`] and the regularized incomplete
//!   beta and gamma functions they rest on.

use serde::Serialize;

/// The standard normal quantile for a two-sided 95 % interval, z₀.₉₇₅.
pub const Z95: f64 = 1.959_963_984_540_054;

/// A closed interval of proportions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, 9 terms; relative error about 1e-15).
pub fn ln_gamma(x: f64) -> f64 {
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
        // Reflection: Γ(x) Γ(1 − x) = π / sin(πx).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).abs().ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = C[0];
    let t = x + G + 0.5;
    for (i, c) in C.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// ln of the binomial coefficient C(n, k) (−∞ outside 0 ≤ k ≤ n).
pub fn ln_choose(n: u64, k: u64) -> f64 {
    if k > n {
        return f64::NEG_INFINITY;
    }
    if k == 0 || k == n {
        return 0.0;
    }
    ln_gamma(n as f64 + 1.0) - ln_gamma(k as f64 + 1.0) - ln_gamma((n - k) as f64 + 1.0)
}

/// The binomial probability P(X = k) for X ~ Bin(n, p).
pub fn binom_pmf(k: u64, n: u64, p: f64) -> f64 {
    if k > n {
        return 0.0;
    }
    if p <= 0.0 {
        return if k == 0 { 1.0 } else { 0.0 };
    }
    if p >= 1.0 {
        return if k == n { 1.0 } else { 0.0 };
    }
    (ln_choose(n, k) + k as f64 * p.ln() + (n - k) as f64 * (-p).ln_1p()).exp()
}

/// The binomial lower tail P(X ≤ k) for X ~ Bin(n, p).
pub fn binom_cdf(k: u64, n: u64, p: f64) -> f64 {
    if k >= n {
        return 1.0;
    }
    (0..=k).map(|i| binom_pmf(i, n, p)).sum::<f64>().min(1.0)
}

/// The binomial upper tail P(X ≥ k) for X ~ Bin(n, p).
pub fn binom_sf_ge(k: u64, n: u64, p: f64) -> f64 {
    if k == 0 {
        return 1.0;
    }
    (k..=n).map(|i| binom_pmf(i, n, p)).sum::<f64>().min(1.0)
}

/// The Wilson score interval of `k` successes in `n` trials at normal quantile `z` (use
/// [`Z95`] for 95 %). `n = 0` gives [0, 1].
pub fn wilson(k: u64, n: u64, z: f64) -> Interval {
    if n == 0 {
        return Interval { lo: 0.0, hi: 1.0 };
    }
    let n_f = n as f64;
    let p = k.min(n) as f64 / n_f;
    let z2 = z * z;
    let denom = 1.0 + z2 / n_f;
    let centre = (p + z2 / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z2 / (4.0 * n_f * n_f)).sqrt() / denom;
    Interval {
        lo: (centre - half).max(0.0),
        hi: (centre + half).min(1.0),
    }
}

/// Bisection for the root of a function that is monotone on [lo, hi], to 1e-12.
fn bisect(mut lo: f64, mut hi: f64, f: impl Fn(f64) -> f64) -> f64 {
    let f_lo = f(lo);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if (f(mid) > 0.0) == (f_lo > 0.0) {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-13 {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The exact (Clopper–Pearson) interval of `k` successes in `n` trials at confidence
/// `1 − alpha`: the lower end solves P(X ≥ k; p) = α/2, the upper end P(X ≤ k; p) = α/2.
pub fn clopper_pearson(k: u64, n: u64, alpha: f64) -> Interval {
    if n == 0 {
        return Interval { lo: 0.0, hi: 1.0 };
    }
    let k = k.min(n);
    let a2 = alpha / 2.0;
    let lo = if k == 0 {
        0.0
    } else {
        bisect(0.0, 1.0, |p| binom_sf_ge(k, n, p) - a2)
    };
    let hi = if k == n {
        1.0
    } else {
        bisect(0.0, 1.0, |p| binom_cdf(k, n, p) - a2)
    };
    Interval { lo, hi }
}

/// The two-sided exact McNemar test of a paired comparison: `b` pairs where only the first
/// succeeded, `c` where only the second did. The p-value is `min(1, 2 P(X ≤ min(b, c)))` for
/// X ~ Bin(b + c, ½); 1 without discordant pairs.
pub fn mcnemar_exact(b: u64, c: u64) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    (2.0 * binom_cdf(b.min(c), n, 0.5)).min(1.0)
}

/// ln of the hypergeometric probability of `x` in the top-left cell of a 2×2 table with row
/// sums `r1`, `r2` and first-column sum `c1`.
fn ln_hypergeom(x: u64, r1: u64, r2: u64, c1: u64) -> f64 {
    if x > r1 || x > c1 || c1 - x > r2 {
        return f64::NEG_INFINITY;
    }
    ln_choose(r1, x) + ln_choose(r2, c1 - x) - ln_choose(r1 + r2, c1)
}

/// Fisher's exact test, two-sided, of the 2×2 table `[[a, b], [c, d]]` (rows: the two
/// controllers, columns: successes and failures): the sum of the probabilities of every table
/// with the same margins that is at most as probable as the observed one (relative tolerance
/// 1e-7, as scipy).
pub fn fisher_exact(a: u64, b: u64, c: u64, d: u64) -> f64 {
    let (r1, r2, c1) = (a + b, c + d, a + c);
    if r1 == 0 || r2 == 0 || c1 == 0 || c1 == r1 + r2 {
        return 1.0;
    }
    let x_lo = c1.saturating_sub(r2);
    let x_hi = r1.min(c1);
    let observed = ln_hypergeom(a, r1, r2, c1);
    let cut = observed + (1.0 + 1e-7f64).ln();
    let p: f64 = (x_lo..=x_hi)
        .map(|x| ln_hypergeom(x, r1, r2, c1))
        .filter(|&l| l <= cut)
        .map(f64::exp)
        .sum();
    p.min(1.0)
}

/// Holm's step-down adjustment: adjusted p-values, in the input's order, that control the
/// family-wise error rate of the whole family (a hypothesis is rejected at level α when its
/// adjusted p-value is ≤ α).
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&i, &j| p[i].total_cmp(&p[j]));
    let mut out = vec![1.0; m];
    let mut running: f64 = 0.0;
    for (rank, &i) in order.iter().enumerate() {
        let adj = ((m - rank) as f64 * p[i]).min(1.0);
        running = running.max(adj);
        out[i] = running;
    }
    out
}

/// The power of the two-sided exact McNemar test at level `alpha` with `n` pairs, when a pair
/// is discordant in the first controller's favour with probability `p10` and in the second's
/// with `p01` (exact: the discordant count is Bin(n, p10 + p01), and given it, the first's
/// share is Bin(D, p10 / (p10 + p01))).
pub fn mcnemar_power(n: u64, p10: f64, p01: f64, alpha: f64) -> f64 {
    let pd = (p10 + p01).clamp(0.0, 1.0);
    if pd <= 0.0 || n == 0 {
        return 0.0;
    }
    let share = (p10 / (p10 + p01)).clamp(0.0, 1.0);
    let mut power = 0.0;
    for d in 1..=n {
        let w = binom_pmf(d, n, pd);
        if w < 1e-16 {
            continue;
        }
        // The smallest tail k with 2 P(X ≤ k) ≤ α at p = ½ (X ~ Bin(d, ½)); reject when
        // min(b, c) ≤ k.
        let mut k_crit: Option<u64> = None;
        let mut tail = 0.0;
        for k in 0..=d / 2 {
            tail += binom_pmf(k, d, 0.5);
            if 2.0 * tail <= alpha {
                k_crit = Some(k);
            } else {
                break;
            }
        }
        let Some(k) = k_crit else { continue };
        // P(b ≤ k) + P(b ≥ d − k), b ~ Bin(d, share) (disjoint since k < d/2).
        let rej = binom_cdf(k, d, share) + binom_sf_ge(d - k, d, share);
        power += w * rej.min(1.0);
    }
    power.min(1.0)
}

/// The smallest number of pairs (up to `max_n`) at which [`mcnemar_power`] reaches `target`,
/// searched on a grid: every `n` up to 100, every 5th up to 1000, every 50th beyond. The exact
/// test's power is not monotone in `n` (it saw-tooths), so this is the first grid point that
/// reaches it. `None` without a difference (`p10 = p01`) or when `max_n` is not enough.
pub fn trials_for_power(p10: f64, p01: f64, alpha: f64, target: f64, max_n: u64) -> Option<u64> {
    if p10 + p01 <= 0.0 || (p10 - p01).abs() < 1e-12 {
        return None;
    }
    let mut n = 1;
    while n <= max_n {
        if mcnemar_power(n, p10, p01, alpha) >= target {
            return Some(n);
        }
        n += match n {
            0..100 => 1,
            100..1000 => 5,
            _ => 50,
        };
    }
    None
}

/// The regularized incomplete beta function I_x(a, b) (continued fraction, modified Lentz;
/// relative error about 1e-14).
pub fn inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (-x).ln_1p();
    // The continued fraction converges fast for x < (a + 1) / (a + b + 2); use the symmetry
    // I_x(a, b) = 1 − I_{1−x}(b, a) beyond.
    if x < (a + 1.0) / (a + b + 2.0) {
        ln_front.exp() * beta_cf(a, b, x) / a
    } else {
        1.0 - ln_front.exp() * beta_cf(b, a, 1.0 - x) / b
    }
}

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
    for m in 1..1000 {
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
        if (del - 1.0).abs() < 1e-16 {
            break;
        }
    }
    h
}

/// The regularized upper incomplete gamma function Q(a, x) (series below a + 1, continued
/// fraction above).
pub fn inc_gamma_upper(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let ln_front = -x + a * x.ln() - ln_gamma(a);
    if x < a + 1.0 {
        let (mut ap, mut sum, mut del) = (a, 1.0 / a, 1.0 / a);
        for _ in 0..10_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-17 {
                break;
            }
        }
        1.0 - sum * ln_front.exp()
    } else {
        const TINY: f64 = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / TINY;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < TINY {
                d = TINY;
            }
            c = b + an / c;
            if c.abs() < TINY {
                c = TINY;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        ln_front.exp() * h
    }
}

/// The standard normal upper tail P(Z > z).
pub fn normal_sf(z: f64) -> f64 {
    // erfc(u) = Q(½, u²) for u ≥ 0; P(Z > z) = erfc(z / √2) / 2.
    let u2 = z * z / 2.0;
    let tail = 0.5 * inc_gamma_upper(0.5, u2);
    if z >= 0.0 { tail } else { 1.0 - tail }
}

/// The Student-t distribution function P(T ≤ t) with `nu` degrees of freedom.
pub fn student_t_cdf(t: f64, nu: f64) -> f64 {
    if t.is_nan() || nu <= 0.0 {
        return f64::NAN;
    }
    let tail = 0.5 * inc_beta(nu / 2.0, 0.5, nu / (nu + t * t));
    if t >= 0.0 { 1.0 - tail } else { tail }
}

/// The Student-t quantile: the `t` with P(T ≤ t) = `p` for `nu` degrees of freedom (bisection).
pub fn student_t_quantile(p: f64, nu: f64) -> f64 {
    if !(0.0..=1.0).contains(&p) || nu <= 0.0 {
        return f64::NAN;
    }
    if p == 0.5 {
        return 0.0;
    }
    if p < 0.5 {
        return -student_t_quantile(1.0 - p, nu);
    }
    // P(T ≤ t) − p is increasing in t; bracket it, then bisect.
    let mut hi = 1.0;
    while student_t_cdf(hi, nu) < p && hi < 1e12 {
        hi *= 2.0;
    }
    let (mut lo, mut hi) = (0.0f64, hi);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if student_t_cdf(mid, nu) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-14 * hi.max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// A mean with its two-sided confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanInterval {
    /// Values.
    pub n: usize,
    /// Their mean.
    pub mean: f64,
    /// Lower end of the interval.
    pub lo: f64,
    /// Upper end of the interval.
    pub hi: f64,
}

/// The mean of `v` with its Student-t interval at confidence `conf` (0.95 for 95 %):
/// mean ± t₍₁₊conf₎/₂,ₙ₋₁ · s/√n. One value gives a degenerate interval at the value; none gives
/// `None`.
pub fn mean_t_interval(v: &[f64], conf: f64) -> Option<MeanInterval> {
    if v.is_empty() {
        return None;
    }
    let n = v.len();
    let nf = n as f64;
    let mean = v.iter().sum::<f64>() / nf;
    if n == 1 {
        return Some(MeanInterval {
            n,
            mean,
            lo: mean,
            hi: mean,
        });
    }
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (nf - 1.0);
    let half = student_t_quantile(0.5 + conf / 2.0, nf - 1.0) * (var / nf).sqrt();
    Some(MeanInterval {
        n,
        mean,
        lo: mean - half,
        hi: mean + half,
    })
}

/// The result of a Wilcoxon signed-rank test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Wilcoxon {
    /// Non-zero differences (the test's sample size).
    pub n: usize,
    /// Sum of the ranks of the positive differences, W⁺.
    pub w_plus: f64,
    /// Sum of the ranks of the negative differences, W⁻.
    pub w_minus: f64,
    /// Two-sided p-value (1 without non-zero differences).
    pub p: f64,
    /// Whether the exact null distribution was used (else the normal approximation).
    pub exact: bool,
}

/// The two-sided Wilcoxon signed-rank test of the paired differences `d` (zeros dropped, tied
/// magnitudes given their mean rank): exact for at most 50 non-zero differences without ties,
/// else the normal approximation with the tie correction (no continuity correction). Non-finite
/// differences are ignored.
pub fn wilcoxon_signed_rank(d: &[f64]) -> Wilcoxon {
    let mut nz: Vec<f64> = d
        .iter()
        .copied()
        .filter(|x| x.is_finite() && *x != 0.0)
        .collect();
    let n = nz.len();
    if n == 0 {
        return Wilcoxon {
            n,
            w_plus: 0.0,
            w_minus: 0.0,
            p: 1.0,
            exact: true,
        };
    }
    nz.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    // Mean ranks of tied magnitudes, and the tie correction Σ (t³ − t).
    let mut ranks = vec![0.0; n];
    let mut ties = 0.0;
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && nz[j].abs() == nz[i].abs() {
            j += 1;
        }
        let r = (i + 1 + j) as f64 / 2.0;
        for x in &mut ranks[i..j] {
            *x = r;
        }
        let t = (j - i) as f64;
        ties += t * t * t - t;
        i = j;
    }
    let w_plus: f64 = nz
        .iter()
        .zip(&ranks)
        .filter(|(x, _)| **x > 0.0)
        .map(|(_, r)| r)
        .sum();
    let total = (n * (n + 1)) as f64 / 2.0;
    let w_minus = total - w_plus;
    let nf = n as f64;
    if n <= 50 && ties == 0.0 {
        // Exact: the number of subsets of the ranks 1..n with each sum.
        let max = n * (n + 1) / 2;
        let mut ways = vec![0.0f64; max + 1];
        ways[0] = 1.0;
        for k in 1..=n {
            for s in (k..=max).rev() {
                ways[s] += ways[s - k];
            }
        }
        let all = 2f64.powi(n as i32);
        let w = w_plus.min(w_minus).round() as usize;
        let tail: f64 = ways[..=w.min(max)].iter().sum::<f64>() / all;
        return Wilcoxon {
            n,
            w_plus,
            w_minus,
            p: (2.0 * tail).min(1.0),
            exact: true,
        };
    }
    let mean = nf * (nf + 1.0) / 4.0;
    let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - ties / 48.0;
    let p = if var > 0.0 {
        let z = (w_plus.min(w_minus) - mean) / var.sqrt();
        (2.0 * normal_sf(z.abs())).min(1.0)
    } else {
        1.0
    };
    Wilcoxon {
        n,
        w_plus,
        w_minus,
        p,
        exact: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-300) || (a - b).abs() < 1e-15
    }

    #[test]
    fn ln_gamma_matches_factorials() {
        let mut f = 1.0f64;
        for n in 1..30u32 {
            f *= n as f64;
            assert!(close(ln_gamma(n as f64 + 1.0), f.ln(), 1e-13), "{n}");
        }
        // Γ(½) = √π.
        assert!(close(
            ln_gamma(0.5),
            std::f64::consts::PI.sqrt().ln(),
            1e-13
        ));
    }

    #[test]
    fn wilson_known_values() {
        // Hand-derived: k = 25, n = 40, z = 1.959964: p̂ = 0.625, interval (0.470324, 0.757770).
        let w = wilson(25, 40, Z95);
        assert!(close(w.lo, 0.470_324_391_373_011, 1e-8), "{w:?}");
        assert!(close(w.hi, 0.757_770_208_327_667, 1e-8), "{w:?}");
        // Edge cases: 0 and n successes.
        let w0 = wilson(0, 10, Z95);
        assert_eq!(w0.lo, 0.0);
        assert!(close(w0.hi, 0.277_532_799_862_889, 1e-8), "{w0:?}");
        let wn = wilson(10, 10, Z95);
        assert!(close(wn.lo, 0.722_467_200_137_111, 1e-8), "{wn:?}");
        assert!(close(wn.hi, 1.0, 1e-12), "{wn:?}");
    }

    #[test]
    fn clopper_pearson_known_values() {
        // scipy.stats.binomtest(k, n).proportion_ci(method="exact").
        let c = clopper_pearson(25, 40, 0.05);
        assert!(close(c.lo, 0.458_014_752_232_611, 1e-8), "{c:?}");
        assert!(close(c.hi, 0.772_737_277_518_174, 1e-8), "{c:?}");
        // 0 of 10: upper end 1 − 0.025^(1/10).
        let c0 = clopper_pearson(0, 10, 0.05);
        assert_eq!(c0.lo, 0.0);
        assert!(close(c0.hi, 1.0 - 0.025f64.powf(0.1), 1e-9), "{c0:?}");
        let cn = clopper_pearson(10, 10, 0.05);
        assert!(close(cn.lo, 0.025f64.powf(0.1), 1e-9), "{cn:?}");
    }

    #[test]
    fn mcnemar_known_values() {
        // 2 P(X ≤ 1), X ~ Bin(10, ½) = 2 × 11/1024.
        assert!(close(mcnemar_exact(9, 1), 22.0 / 1024.0, 1e-12));
        assert!(close(mcnemar_exact(1, 9), 22.0 / 1024.0, 1e-12));
        assert_eq!(mcnemar_exact(3, 3), 1.0);
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        // 2 × (1/2)^5.
        assert!(close(mcnemar_exact(5, 0), 0.0625, 1e-12));
    }

    #[test]
    fn fisher_known_values() {
        // Fisher's tea-tasting table: two-sided p = 34/70.
        assert!(close(fisher_exact(3, 1, 1, 3), 0.485_714_285_7, 1e-9));
        // scipy.stats.fisher_exact([[36, 4], [31, 9]]).
        assert!(close(
            fisher_exact(36, 4, 31, 9),
            0.224_684_869_343_017,
            1e-8
        ));
        assert!(close(fisher_exact(8, 2, 1, 5), 0.034_965_035_0, 1e-8));
        assert_eq!(fisher_exact(5, 5, 5, 5), 1.0);
        assert_eq!(fisher_exact(0, 0, 3, 4), 1.0);
    }

    #[test]
    fn holm_adjusts_in_order() {
        let a = holm(&[0.01, 0.04, 0.03, 0.5]);
        let want = [0.04, 0.09, 0.09, 0.5];
        for (x, y) in a.iter().zip(want) {
            assert!(close(*x, y, 1e-12), "{a:?}");
        }
    }

    #[test]
    fn power_grows_with_trials_and_effect() {
        let small = mcnemar_power(40, 0.15, 0.025, 0.05);
        let large = mcnemar_power(200, 0.15, 0.025, 0.05);
        assert!(small < large && large > 0.95, "{small} {large}");
        assert_eq!(mcnemar_power(100, 0.0, 0.0, 0.05), 0.0);
        // No effect: the power is the test's size, at most α.
        assert!(mcnemar_power(100, 0.1, 0.1, 0.05) <= 0.05);
        let n = trials_for_power(0.15, 0.025, 0.05, 0.8, 10_000).expect("n");
        assert!(mcnemar_power(n, 0.15, 0.025, 0.05) >= 0.8);
        assert!(mcnemar_power(n - 1, 0.15, 0.025, 0.05) < 0.8);
        assert_eq!(trials_for_power(0.1, 0.1, 0.05, 0.8, 1000), None);
    }

    #[test]
    fn t_quantiles_and_normal_tail_known_values() {
        // Tables: t₀.₉₇₅ for 1, 9 and 199 degrees of freedom.
        assert!(close(
            student_t_quantile(0.975, 1.0),
            12.706_204_736_174_7,
            1e-10
        ));
        assert!(close(
            student_t_quantile(0.975, 9.0),
            2.262_157_162_798_2,
            1e-10
        ));
        assert!(close(
            student_t_quantile(0.975, 199.0),
            1.971_956_544_251_753,
            1e-10
        ));
        assert!(close(
            student_t_quantile(0.025, 9.0),
            -2.262_157_162_798_2,
            1e-10
        ));
        assert!(close(normal_sf(1.959_963_984_540_054), 0.025, 1e-12));
        assert!(close(normal_sf(0.0), 0.5, 1e-14));
        assert!(close(normal_sf(-1.0), 0.841_344_746_068_543, 1e-12));
        assert!(close(normal_sf(6.0), 9.865_876_450_377e-10, 1e-9));
    }

    #[test]
    fn mean_interval_known_values() {
        // 1..=10: mean 5.5, s = 3.02765, sem = 0.957427, t₀.₉₇₅,₉ = 2.262157.
        let v: Vec<f64> = (1..=10).map(f64::from).collect();
        let m = mean_t_interval(&v, 0.95).expect("values");
        assert!(close(m.mean, 5.5, 1e-15));
        assert!(close(m.lo, 3.334_149_410_331_831, 1e-10), "{m:?}");
        assert!(close(m.hi, 7.665_850_589_668_169, 1e-10), "{m:?}");
        assert!(mean_t_interval(&[], 0.95).is_none());
        let one = mean_t_interval(&[2.0], 0.95).expect("one value");
        assert_eq!((one.lo, one.hi), (2.0, 2.0));
    }

    #[test]
    fn wilcoxon_known_values() {
        // All 6 differences positive, no ties: exact p = 2 / 2⁶.
        let w = wilcoxon_signed_rank(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert!(w.exact && close(w.p, 2.0 / 64.0, 1e-14), "{w:?}");
        assert_eq!((w.w_plus, w.w_minus), (21.0, 0.0));
        // Zeros are dropped; nothing left: p = 1.
        assert_eq!(wilcoxon_signed_rank(&[0.0, 0.0]).p, 1.0);
        // Symmetric in the sign.
        let a = wilcoxon_signed_rank(&[0.5, -1.5, 2.5, 3.5, -4.5, 5.5, 6.5]);
        let b = wilcoxon_signed_rank(&[-0.5, 1.5, -2.5, -3.5, 4.5, -5.5, -6.5]);
        assert!(close(a.p, b.p, 1e-14));
        // Ties: the normal approximation with the tie correction.
        let t = wilcoxon_signed_rank(&[1.0, 1.0, 1.0, -1.0, 2.0, 2.0, 3.0]);
        assert!(!t.exact && t.p > 0.0 && t.p < 1.0, "{t:?}");
    }
}
