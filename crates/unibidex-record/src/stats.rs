//! Per-feature statistics (min, max, mean, std, count and the quantiles q01/q10/q50/q90/q99),
//! as LeRobot stores them in `meta/stats.json` and per episode in `meta/episodes/…parquet`.

use crate::quantile::{self, QUANTILES, QuantileMixture, Quantiles};
use serde_json::{Value, json};

/// Statistics of one feature over a set of frames, per element.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureStats {
    /// Element-wise minimum.
    pub min: Vec<f64>,
    /// Element-wise maximum.
    pub max: Vec<f64>,
    /// Element-wise mean.
    pub mean: Vec<f64>,
    /// Element-wise population standard deviation.
    pub std: Vec<f64>,
    /// Number of frames.
    pub count: u64,
    /// Element-wise quantiles ([`QUANTILES`]): exact for one episode, estimated for a merge of
    /// several (see [`quantile`]). `None` in stats read from a dataset written before quantiles
    /// were stored.
    pub quantiles: Option<Quantiles>,
}

impl FeatureStats {
    /// Stats of `values`, a row-major `[frames × dim]` buffer. Non-finite values are skipped in
    /// every statistic (a frame never contributes NaN to a statistic).
    pub fn compute(values: &[f64], dim: usize) -> Self {
        let dim = dim.max(1);
        let frames = values.len() / dim;
        let mut min = vec![f64::INFINITY; dim];
        let mut max = vec![f64::NEG_INFINITY; dim];
        let mut sum = vec![0.0; dim];
        let mut n = vec![0u64; dim];
        for row in values.chunks_exact(dim) {
            for (j, &v) in row.iter().enumerate() {
                if v.is_finite() {
                    min[j] = min[j].min(v);
                    max[j] = max[j].max(v);
                    sum[j] += v;
                    n[j] += 1;
                }
            }
        }
        let mean: Vec<f64> = (0..dim)
            .map(|j| if n[j] > 0 { sum[j] / n[j] as f64 } else { 0.0 })
            .collect();
        let mut ss = vec![0.0; dim];
        for row in values.chunks_exact(dim) {
            for (j, &v) in row.iter().enumerate() {
                if v.is_finite() {
                    let d = v - mean[j];
                    ss[j] += d * d;
                }
            }
        }
        let std = (0..dim)
            .map(|j| {
                if n[j] > 0 {
                    (ss[j] / n[j] as f64).sqrt()
                } else {
                    0.0
                }
            })
            .collect();
        for j in 0..dim {
            if n[j] == 0 {
                min[j] = 0.0;
                max[j] = 0.0;
            }
        }
        Self {
            min,
            max,
            mean,
            std,
            count: frames as u64,
            quantiles: Some(quantile::exact_columns(values, dim)),
        }
    }

    /// Combines the stats of two disjoint frame sets: exact for min, max, mean and population
    /// variance; the quantiles are the [`QuantileMixture`] estimate of the two parts (a dataset
    /// of many episodes estimates them from all episodes at once instead).
    pub fn merge(&self, other: &Self) -> Self {
        if self.count == 0 {
            return other.clone();
        }
        if other.count == 0 {
            return self.clone();
        }
        let (na, nb) = (self.count as f64, other.count as f64);
        let n = na + nb;
        let dim = self.mean.len().min(other.mean.len());
        let mut out = Self {
            min: Vec::with_capacity(dim),
            max: Vec::with_capacity(dim),
            mean: Vec::with_capacity(dim),
            std: Vec::with_capacity(dim),
            count: self.count + other.count,
            quantiles: None,
        };
        for j in 0..dim {
            let m = (na * self.mean[j] + nb * other.mean[j]) / n;
            let va = self.std[j] * self.std[j] + (self.mean[j] - m).powi(2);
            let vb = other.std[j] * other.std[j] + (other.mean[j] - m).powi(2);
            out.min.push(self.min[j].min(other.min[j]));
            out.max.push(self.max[j].max(other.max[j]));
            out.mean.push(m);
            out.std.push(((na * va + nb * vb) / n).max(0.0).sqrt());
        }
        let mut mix = QuantileMixture::new(dim);
        for s in [self, other] {
            mix.push(s.count, &s.min, &s.max, s.quantiles.as_ref());
        }
        out.quantiles = mix.quantiles();
        out
    }

    /// The JSON form used in `meta/stats.json`.
    pub fn to_json(&self) -> Value {
        let mut v = json!({
            "min": self.min, "max": self.max, "mean": self.mean, "std": self.std,
            "count": [self.count],
        });
        if let (Some(q), Some(m)) = (&self.quantiles, v.as_object_mut()) {
            for ((name, _), values) in QUANTILES.iter().zip(q) {
                m.insert((*name).to_string(), json!(values));
            }
        }
        v
    }

    /// The JSON form of an image feature's stats: each per-channel list shaped `(3, 1, 1)`, as
    /// LeRobot stores image and video statistics.
    pub fn to_json_image(&self) -> Value {
        let mut v = self.to_json();
        if let Some(m) = v.as_object_mut() {
            for (k, val) in m.iter_mut() {
                if k == "count" {
                    continue;
                }
                if let Some(a) = val.as_array() {
                    *val = Value::Array(a.iter().map(|x| json!([[x]])).collect());
                }
            }
        }
        v
    }

    /// Parses the JSON form (nested image-shaped lists are flattened).
    pub fn from_json(v: &Value) -> Option<Self> {
        fn flat(v: &Value, out: &mut Vec<f64>) -> Option<()> {
            match v {
                Value::Array(a) => a.iter().try_for_each(|x| flat(x, out)),
                x => {
                    out.push(x.as_f64()?);
                    Some(())
                }
            }
        }
        let arr = |k: &str| -> Option<Vec<f64>> {
            let mut out = Vec::new();
            flat(v.get(k)?, &mut out)?;
            Some(out)
        };
        let q: Option<Vec<Vec<f64>>> = QUANTILES.iter().map(|(name, _)| arr(name)).collect();
        Some(Self {
            min: arr("min")?,
            max: arr("max")?,
            mean: arr("mean")?,
            std: arr("std")?,
            count: v.get("count")?.as_array()?.first()?.as_u64()?,
            quantiles: q.and_then(|q| q.try_into().ok()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_equals_stats_of_the_concatenation() {
        let a: Vec<f64> = (0..30).map(|i| (i as f64 * 0.37).sin()).collect();
        let b: Vec<f64> = (0..14).map(|i| (i as f64 * 1.3).cos() * 3.0).collect();
        let sa = FeatureStats::compute(&a, 2);
        let sb = FeatureStats::compute(&b, 2);
        let all: Vec<f64> = a.iter().chain(&b).copied().collect();
        let s = FeatureStats::compute(&all, 2);
        let m = sa.merge(&sb);
        assert_eq!(m.count, 22);
        for j in 0..2 {
            assert!((m.mean[j] - s.mean[j]).abs() < 1e-12);
            assert!((m.std[j] - s.std[j]).abs() < 1e-12);
            assert_eq!(m.min[j], s.min[j]);
            assert_eq!(m.max[j], s.max[j]);
        }
    }

    #[test]
    fn quantiles_are_per_element_and_round_trip_through_json() {
        let v: Vec<f64> = (0..=100)
            .flat_map(|i| [f64::from(i), -f64::from(i)])
            .collect();
        let s = FeatureStats::compute(&v, 2);
        let q = s.quantiles.clone().unwrap();
        assert_eq!(q[0], vec![1.0, -99.0]);
        assert_eq!(q[2], vec![50.0, -50.0]);
        assert_eq!(q[4], vec![99.0, -1.0]);
        let j = s.to_json();
        assert_eq!(j["q10"], json!([10.0, -90.0]));
        assert_eq!(FeatureStats::from_json(&j), Some(s));
        let mut old = j.clone();
        old.as_object_mut().unwrap().remove("q50");
        assert_eq!(FeatureStats::from_json(&old).unwrap().quantiles, None);
    }

    #[test]
    fn nan_values_are_skipped() {
        let s = FeatureStats::compute(&[1.0, f64::NAN, 3.0], 1);
        assert_eq!(s.count, 3);
        assert_eq!(s.mean, vec![2.0]);
        assert_eq!(s.min, vec![1.0]);
    }
}
