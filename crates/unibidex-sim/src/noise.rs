//! Seeded Gaussian measurement noise (deterministic for a given seed and call sequence).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unibidex_core::JointVec;

/// A seeded normal-distribution generator (Box–Muller on ChaCha8).
#[derive(Debug, Clone)]
pub struct Gaussian {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Gaussian {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            spare: None,
        }
    }

    /// One standard-normal sample.
    pub fn standard(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        // u1 in (0, 1] so the log is finite.
        let u1: f64 = 1.0 - self.rng.random::<f64>();
        let u2: f64 = self.rng.random::<f64>();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }

    /// Adds zero-mean noise of standard deviation `sigma` to every component of `v` (nothing
    /// when `sigma` is zero or not finite, so the random stream only advances when noise is on).
    pub fn perturb(&mut self, v: &mut JointVec, sigma: f64) {
        if sigma > 0.0 && sigma.is_finite() {
            for x in v.iter_mut() {
                *x += sigma * self.standard();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_are_standard_normal() {
        let mut g = Gaussian::new(7);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = g.standard();
            s += x;
            s2 += x * x;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.02, "{var}");
    }

    #[test]
    fn same_seed_same_stream() {
        let mut a = Gaussian::new(3);
        let mut b = Gaussian::new(3);
        for _ in 0..100 {
            assert_eq!(a.standard().to_bits(), b.standard().to_bits());
        }
    }
}
