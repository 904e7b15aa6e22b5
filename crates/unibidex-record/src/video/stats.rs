//! Per-episode image statistics of a video feature: per channel (R, G, B), values in [0, 1] as
//! LeRobot normalises them, over every frame the episode's rows use (each pixel of a 4×4 grid
//! cell's corner: a sixteenth of the pixels, every frame).

use crate::quantile::QUANTILES;
use crate::stats::FeatureStats;

/// Pixel stride of the statistics in both directions.
pub const STATS_STRIDE: usize = 4;

/// Accumulates per-channel histograms.
#[derive(Debug, Clone)]
pub struct ImageStatsAcc {
    hist: [[u64; 256]; 3],
    frames: u64,
}

impl Default for ImageStatsAcc {
    fn default() -> Self {
        Self {
            hist: [[0; 256]; 3],
            frames: 0,
        }
    }
}

impl ImageStatsAcc {
    /// Adds one RGB8 frame.
    pub fn add(&mut self, rgb: &[u8], width: usize, height: usize) {
        for y in (0..height).step_by(STATS_STRIDE) {
            let row = y * width * 3;
            for x in (0..width).step_by(STATS_STRIDE) {
                let i = row + x * 3;
                if let Some(px) = rgb.get(i..i + 3) {
                    self.hist[0][px[0] as usize] += 1;
                    self.hist[1][px[1] as usize] += 1;
                    self.hist[2][px[2] as usize] += 1;
                }
            }
        }
        self.frames += 1;
    }

    /// Frames added.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The statistics (`count` = frames; quantiles at the histogram's 1/255 resolution).
    pub fn finish(&self) -> FeatureStats {
        let mut min = vec![0.0; 3];
        let mut max = vec![0.0; 3];
        let mut mean = vec![0.0; 3];
        let mut std = vec![0.0; 3];
        let mut q: [Vec<f64>; 5] = std::array::from_fn(|_| vec![0.0; 3]);
        for c in 0..3 {
            let h = &self.hist[c];
            let n: u64 = h.iter().sum();
            if n == 0 {
                continue;
            }
            let v = |i: usize| i as f64 / 255.0;
            min[c] = v(h.iter().position(|&k| k > 0).unwrap_or(0));
            max[c] = v(h.iter().rposition(|&k| k > 0).unwrap_or(255));
            let s: f64 = h.iter().enumerate().map(|(i, &k)| v(i) * k as f64).sum();
            let m = s / n as f64;
            let var: f64 = h
                .iter()
                .enumerate()
                .map(|(i, &k)| (v(i) - m).powi(2) * k as f64)
                .sum::<f64>()
                / n as f64;
            mean[c] = m;
            std[c] = var.max(0.0).sqrt();
            for (qi, (_, p)) in QUANTILES.iter().enumerate() {
                // numpy's default (linear) quantile of the sorted values.
                let pos = p * (n - 1) as f64;
                let lo = pos.floor() as u64;
                let frac = pos - lo as f64;
                let at = |rank: u64| -> f64 {
                    let mut acc = 0u64;
                    for (i, &k) in h.iter().enumerate() {
                        acc += k;
                        if acc > rank {
                            return v(i);
                        }
                    }
                    1.0
                };
                let a = at(lo);
                let b = if frac > 0.0 { at(lo + 1) } else { a };
                q[qi][c] = a + (b - a) * frac;
            }
        }
        FeatureStats {
            min,
            max,
            mean,
            std,
            count: self.frames,
            quantiles: Some(q),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_image_has_zero_std_and_its_value_everywhere() {
        let mut a = ImageStatsAcc::default();
        let img: Vec<u8> = (0..16 * 8).flat_map(|_| [255u8, 0, 51]).collect();
        a.add(&img, 16, 8);
        a.add(&img, 16, 8);
        let s = a.finish();
        assert_eq!(s.count, 2);
        assert_eq!(s.mean, vec![1.0, 0.0, 0.2]);
        assert_eq!(s.std, vec![0.0; 3]);
        assert_eq!(s.min, s.max);
        let q = s.quantiles.expect("quantiles");
        assert!(q.iter().all(|v| (v[2] - 0.2).abs() < 1e-12));
    }
}
