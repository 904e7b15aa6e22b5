//! Quantiles of a feature: exact per episode, and the dataset-wide estimate from the episodes'
//! summaries.
//!
//! LeRobot v3 stores `q01`, `q10`, `q50`, `q90` and `q99` next to min/max/mean/std, per episode
//! (`stats/<key>/q01` … in `meta/episodes`) and for the whole dataset (`meta/stats.json`).
//!
//! - Per episode the quantiles are exact: numpy's default (`np.quantile(x, q, axis=0)`, linear
//!   interpolation between order statistics), computed with selection, O(frames) per element.
//! - Dataset-wide quantiles cannot be recovered exactly from per-episode summaries, and the
//!   frames of every episode are not kept in memory. [`QuantileMixture`] estimates them: each
//!   episode's distribution is taken as the piecewise-linear CDF through its knots
//!   `(min, 0), (q01, 0.01), …, (q99, 0.99), (max, 1)`; the frame-weighted mixture of those CDFs
//!   is inverted exactly. The estimate equals the exact value for a single episode and always
//!   lies between the smallest and the largest per-episode value of the same quantile (the
//!   bounds LeRobot's own aggregation writes). It depends only on the episodes' metadata, so a
//!   dataset appended to over several sessions gets the same numbers as one written at once.

/// The quantiles stored, as `(name, probability)`, in ascending order.
pub const QUANTILES: [(&str, f64); 5] = [
    ("q01", 0.01),
    ("q10", 0.10),
    ("q50", 0.50),
    ("q90", 0.90),
    ("q99", 0.99),
];

/// Number of stored quantiles.
pub const NQ: usize = QUANTILES.len();

/// Per-element quantiles of a feature: `values[k][j]` is quantile `QUANTILES[k]` of element `j`.
pub type Quantiles = [Vec<f64>; NQ];

/// Knot probabilities of an episode's CDF: min, the stored quantiles, max.
const KNOT_P: [f64; NQ + 2] = [0.0, 0.01, 0.10, 0.50, 0.90, 0.99, 1.0];

/// The quantiles of `values` (any order; reordered in place), numpy's `linear` method. `values`
/// must hold only finite numbers; an empty slice gives zeros.
///
/// Selection, not sorting: the median first, then each outer quantile within the part the
/// previous selection left on its side, so the work is about 2.2 passes of `select_nth` and one
/// of finding each next-larger value, instead of a sort.
pub fn exact(values: &mut [f64]) -> [f64; NQ] {
    let n = values.len();
    let mut out = [0.0; NQ];
    if n == 0 {
        return out;
    }
    let pos = |q: f64| {
        let h = (n - 1) as f64 * q;
        let lo = (h.floor() as usize).min(n - 1);
        (lo, h - lo as f64)
    };
    // (quantile index, the range it is searched in, given as indices of earlier selections or
    // the ends): q50 in all, q10 left of q50, q01 left of q10, q90 right of q50, q99 right of
    // q90. Everything left of a selected position is ≤ it and everything right is ≥ it, so the
    // next order statistic after `lo` is the minimum of `lo + 1 .. end of its range`.
    let mut lo_of = [0usize; NQ];
    for (k, lo_k, hi_k) in [
        (2usize, None, None),
        (1, None, Some(2usize)),
        (0, None, Some(1)),
        (3, Some(2usize), None),
        (4, Some(3), None),
    ] {
        let (lo, frac) = pos(QUANTILES[k].1);
        lo_of[k] = lo;
        let start = lo_k.map_or(0, |i| lo_of[i]).min(lo);
        let end = hi_k.map_or(n, |i| lo_of[i] + 1).max(lo + 1);
        let part = &mut values[start..end];
        let (_, at, _) = part.select_nth_unstable_by(lo - start, f64::total_cmp);
        let a = *at;
        let b = if frac > 0.0 && lo + 1 < n {
            // Within this range when it reaches past lo; else (tiny inputs, where two
            // quantiles share a position) everything right of lo.
            let stop = if lo + 1 < end { end } else { n };
            values[lo + 1..stop]
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min)
        } else {
            a
        };
        out[k] = if b.is_finite() { lerp(a, b, frac) } else { a };
    }
    out
}

/// numpy's `_lerp`: exact at both ends.
fn lerp(a: f64, b: f64, t: f64) -> f64 {
    let d = b - a;
    if t >= 0.5 {
        b - d * (1.0 - t)
    } else {
        a + d * t
    }
}

/// Exact per-element quantiles of a row-major `[frames × dim]` buffer, skipping non-finite
/// values (as `np.nanquantile`; an element with no finite value gets zeros).
pub fn exact_columns(values: &[f64], dim: usize) -> Quantiles {
    let dim = dim.max(1);
    let mut out: Quantiles = std::array::from_fn(|_| Vec::with_capacity(dim));
    let mut scratch = Vec::with_capacity(values.len() / dim);
    for j in 0..dim {
        scratch.clear();
        scratch.extend(
            values
                .iter()
                .skip(j)
                .step_by(dim)
                .copied()
                .filter(|v| v.is_finite()),
        );
        let q = exact(&mut scratch);
        for (k, v) in q.into_iter().enumerate() {
            out[k].push(v);
        }
    }
    out
}

/// The per-episode summaries of one feature, for the dataset-wide quantile estimate (see the
/// module docs). Stores 7 numbers per element per episode.
#[derive(Debug, Clone, Default)]
pub struct QuantileMixture {
    dim: usize,
    /// Episode-major: for each episode, `dim` groups of 7 knots.
    knots: Vec<f64>,
    weights: Vec<f64>,
    /// Per episode: it had quantiles of the right dim (else there is no estimate).
    complete: Vec<bool>,
}

impl QuantileMixture {
    /// An empty mixture of `dim`-element summaries.
    pub fn new(dim: usize) -> Self {
        Self {
            dim,
            ..Self::default()
        }
    }

    /// Episodes added.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// `true` when no episode was added.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Adds one episode's summary. An episode without quantiles (a dataset written before they
    /// were stored) or of another dim makes the estimate unavailable.
    pub fn push(&mut self, count: u64, min: &[f64], max: &[f64], q: Option<&Quantiles>) {
        let ok = q.is_some_and(|q| {
            min.len() == self.dim && max.len() == self.dim && q.iter().all(|v| v.len() == self.dim)
        });
        self.complete.push(ok);
        self.weights.push(count as f64);
        let Some(q) = q.filter(|_| ok) else {
            self.knots.extend(std::iter::repeat_n(0.0, self.dim * 7));
            return;
        };
        for j in 0..self.dim {
            let mut last = f64::NEG_INFINITY;
            let get = |v: &[f64]| v.get(j).copied().unwrap_or(0.0);
            let row = std::iter::once(get(min))
                .chain(q.iter().map(|v| get(v)))
                .chain(std::iter::once(get(max)));
            for x in row {
                // Knots of a CDF never decrease; guard against rounding in stored summaries.
                let x = if x.is_finite() { x.max(last) } else { last };
                let x = if x.is_finite() { x } else { 0.0 };
                self.knots.push(x);
                last = x;
            }
        }
    }

    /// Drops the episodes added after the first `len` (undoes [`push`](Self::push)).
    pub fn truncate(&mut self, len: usize) {
        if len < self.weights.len() {
            self.weights.truncate(len);
            self.complete.truncate(len);
            self.knots.truncate(len * self.dim * 7);
        }
    }

    fn episode_knots(&self, e: usize, j: usize) -> &[f64] {
        let at = (e * self.dim + j) * 7;
        self.knots.get(at..at + 7).unwrap_or(&[])
    }

    /// The dataset-wide estimate, or `None` when some episode has no quantiles (or none was
    /// added).
    pub fn quantiles(&self) -> Option<Quantiles> {
        if self.is_empty() || self.complete.iter().any(|c| !c) {
            return None;
        }
        let mut out: Quantiles = std::array::from_fn(|_| Vec::with_capacity(self.dim));
        let mut events = Vec::with_capacity(self.len() * 7);
        for j in 0..self.dim {
            let q = self.element(j, &mut events);
            for (k, v) in q.into_iter().enumerate() {
                out[k].push(v);
            }
        }
        Some(out)
    }

    /// Inverts the mixture CDF of element `j` at every stored probability.
    fn element(&self, j: usize, events: &mut Vec<Event>) -> [f64; NQ] {
        let total: f64 = self.weights.iter().sum();
        let live: Vec<usize> = (0..self.len()).filter(|&e| self.weights[e] > 0.0).collect();
        if let [only] = live[..] {
            // One episode: its own (exact) quantiles, not a round trip through the CDF.
            let k = self.episode_knots(only, j);
            return std::array::from_fn(|i| k.get(i + 1).copied().unwrap_or(0.0));
        }
        if total <= 0.0 {
            return [0.0; NQ];
        }
        events.clear();
        for &e in &live {
            let w = self.weights[e];
            let k = self.episode_knots(e, j);
            // One event per knot: the slope of the segment starting there minus that of the
            // one ending there, and a point mass for a zero-width segment starting there.
            let mut prev_slope = 0.0;
            for i in 0..k.len() {
                let (mut slope, mut jump) = (0.0, 0.0);
                if let Some(&x1) = k.get(i + 1) {
                    let mass = w * (KNOT_P[i + 1] - KNOT_P[i]);
                    if x1 > k[i] {
                        slope = mass / (x1 - k[i]);
                    } else {
                        jump = mass;
                    }
                }
                events.push(Event {
                    x: k[i],
                    slope: slope - prev_slope,
                    jump,
                });
                prev_slope = slope;
            }
        }
        events.sort_unstable_by(|a, b| a.x.total_cmp(&b.x));
        let mut out = [0.0; NQ];
        let mut k = 0;
        // A target reached within rounding counts as reached (a gap between episodes whose mass
        // sums exactly to the target resolves to the gap's left end).
        let eps = total * 1e-12;
        let targets: [f64; NQ] = std::array::from_fn(|i| QUANTILES[i].1 * total - eps);
        let (mut x, mut mass, mut slope) = (events.first().map_or(0.0, |e| e.x), 0.0, 0.0);
        let mut i = 0;
        while i < events.len() && k < NQ {
            let ex = events[i].x;
            // The linear stretch from x to ex.
            let reach = mass + slope * (ex - x);
            while k < NQ && reach >= targets[k] && slope > 0.0 {
                out[k] = (x + (targets[k] + eps - mass) / slope).clamp(x, ex);
                k += 1;
            }
            mass = reach;
            x = ex;
            // Every event at ex: point masses first, then slope changes.
            let mut jump = 0.0;
            let mut dslope = 0.0;
            while i < events.len() && events[i].x == ex {
                jump += events[i].jump;
                dslope += events[i].slope;
                i += 1;
            }
            mass += jump;
            while k < NQ && mass >= targets[k] {
                out[k] = ex;
                k += 1;
            }
            slope = (slope + dslope).max(0.0);
        }
        // Rounding can leave the top targets a hair above the accumulated mass.
        for v in out.iter_mut().skip(k) {
            *v = x;
        }
        out
    }
}

#[derive(Debug, Clone, Copy)]
struct Event {
    x: f64,
    slope: f64,
    jump: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// numpy's `np.quantile(x, q)` (method "linear") by sorting: the reference.
    fn reference(v: &[f64], q: f64) -> f64 {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let h = (s.len() - 1) as f64 * q;
        let lo = h.floor() as usize;
        let hi = (lo + 1).min(s.len() - 1);
        s[lo] + (h - lo as f64) * (s[hi] - s[lo])
    }

    fn wave(n: usize, seed: f64) -> Vec<f64> {
        (0..n)
            .map(|i| (i as f64 * 0.731 + seed).sin() * (1.0 + seed) + (i % 7) as f64 * 0.1)
            .collect()
    }

    #[test]
    fn exact_matches_sorting_for_every_length() {
        for n in (1..=40).chain([99, 100, 101, 1000, 4567]) {
            let v = wave(n, n as f64 * 0.01);
            let got = exact(&mut v.clone());
            for (k, (_, q)) in QUANTILES.iter().enumerate() {
                let want = reference(&v, *q);
                assert!(
                    (got[k] - want).abs() <= 1e-12 * want.abs().max(1.0),
                    "n={n} q={q}"
                );
            }
        }
    }

    #[test]
    fn exact_matches_sorting_with_many_equal_values() {
        for n in (1..=30).chain([257, 1000]) {
            let v: Vec<f64> = (0..n).map(|i| ((i * 7) % 4) as f64).collect();
            let got = exact(&mut v.clone());
            for (k, (_, q)) in QUANTILES.iter().enumerate() {
                assert_eq!(got[k], reference(&v, *q), "n={n} q={q}");
            }
        }
    }

    #[test]
    fn known_values() {
        let mut v: Vec<f64> = (0..=100).map(f64::from).rev().collect();
        assert_eq!(exact(&mut v), [1.0, 10.0, 50.0, 90.0, 99.0]);
        assert_eq!(exact(&mut [4.0]), [4.0; NQ]);
        assert_eq!(exact(&mut [0.0, 1.0]), [0.01, 0.1, 0.5, 0.9, 0.99]);
        assert_eq!(exact(&mut [3.0, 3.0, 3.0]), [3.0; NQ]);
        assert_eq!(exact(&mut []), [0.0; NQ]);
    }

    #[test]
    fn columns_skip_non_finite_values() {
        let v = [0.0, 5.0, f64::NAN, 5.0, 1.0, 5.0, 2.0, 5.0];
        let q = exact_columns(&v, 2);
        assert_eq!(q[2], vec![1.0, 5.0]);
        assert_eq!(q[0][1], 5.0);
    }

    fn summary(v: &[f64]) -> (u64, f64, f64, Quantiles) {
        let q = exact_columns(v, 1);
        let min = v.iter().copied().fold(f64::INFINITY, f64::min);
        let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (v.len() as u64, min, max, q)
    }

    #[test]
    fn one_episode_gives_its_exact_quantiles() {
        let v = wave(300, 0.3);
        let (n, lo, hi, q) = summary(&v);
        let mut m = QuantileMixture::new(1);
        m.push(n, &[lo], &[hi], Some(&q));
        assert_eq!(m.quantiles(), Some(q));
    }

    #[test]
    fn identical_episodes_give_the_same_quantiles() {
        let v = wave(500, 0.7);
        let (n, lo, hi, q) = summary(&v);
        let mut m = QuantileMixture::new(1);
        for _ in 0..5 {
            m.push(n, &[lo], &[hi], Some(&q));
        }
        let got = m.quantiles().unwrap();
        for k in 0..NQ {
            assert!((got[k][0] - q[k][0]).abs() < 1e-9, "{k}: {got:?} vs {q:?}");
        }
    }

    #[test]
    fn mixture_estimate_is_close_to_the_exact_quantiles_and_within_the_bounds() {
        // Episodes of different lengths and ranges.
        let parts: Vec<Vec<f64>> = (0..12)
            .map(|e| {
                wave(200 + 37 * e, e as f64 * 0.4)
                    .into_iter()
                    .map(|x| x + e as f64 * 0.2)
                    .collect()
            })
            .collect();
        let mut m = QuantileMixture::new(1);
        let mut per: Vec<Quantiles> = Vec::new();
        for p in &parts {
            let (n, lo, hi, q) = summary(p);
            m.push(n, &[lo], &[hi], Some(&q));
            per.push(q);
        }
        let got = m.quantiles().unwrap();
        let all: Vec<f64> = parts.concat();
        let mut sorted = all.clone();
        sorted.sort_by(f64::total_cmp);
        for (k, (_, q)) in QUANTILES.iter().enumerate() {
            let est = got[k][0];
            let lo = per.iter().map(|p| p[k][0]).fold(f64::INFINITY, f64::min);
            let hi = per
                .iter()
                .map(|p| p[k][0])
                .fold(f64::NEG_INFINITY, f64::max);
            assert!(
                est >= lo - 1e-12 && est <= hi + 1e-12,
                "q={q}: {est} ∉ [{lo}, {hi}]"
            );
            // Rank error: the fraction of all frames at or below the estimate is close to q
            // (this arcsine-like shape is the hard case of the piecewise-linear model: 0.023 at
            // q10; LeRobot's min/max envelope is off by up to 0.09 here).
            let rank = sorted.partition_point(|&x| x <= est) as f64 / sorted.len() as f64;
            assert!(
                (rank - q).abs() < 0.03,
                "q={q}: estimate {est} has rank {rank}"
            );
        }
    }

    #[test]
    fn point_masses_and_constant_episodes() {
        // Engaged flags: 0/1 values, with one constant episode.
        let a = [0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let b = [1.0; 30];
        let mut m = QuantileMixture::new(1);
        for p in [&a[..], &b[..]] {
            let (n, lo, hi, q) = summary(p);
            m.push(n, &[lo], &[hi], Some(&q));
        }
        let got = m.quantiles().unwrap();
        // 2 zeros in 40 frames: q01 and q10 between 0 and 1 (the model spreads the first
        // episode's q10..q50 mass over the gap), the rest at 1.
        assert!(got[0][0] >= 0.0 && got[0][0] <= got[1][0] && got[1][0] <= 1.0);
        for k in 2..NQ {
            assert!((got[k][0] - 1.0).abs() < 1e-9, "{k}: {got:?}");
        }
    }

    #[test]
    fn an_episode_without_quantiles_disables_the_estimate_until_dropped() {
        let (n, lo, hi, q) = summary(&wave(50, 0.1));
        let mut m = QuantileMixture::new(1);
        m.push(n, &[lo], &[hi], Some(&q));
        m.push(10, &[0.0], &[1.0], None);
        assert_eq!(m.quantiles(), None);
        m.truncate(1);
        assert_eq!(m.quantiles(), Some(q));
    }
}
