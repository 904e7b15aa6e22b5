//! The One-Euro filter (Casiez et al., CHI 2012): a low-pass whose cutoff rises with speed, so
//! slow motion is smoothed and fast motion is not delayed.

use std::f64::consts::PI;

/// A One-Euro filter over `N` channels.
#[derive(Debug, Clone, Copy)]
pub struct OneEuro<const N: usize> {
    min_cutoff: f64,
    beta: f64,
    d_cutoff: f64,
    x: [f64; N],
    dx: [f64; N],
    primed: bool,
    /// The period the two cached factors below belong to (the control tick, in practice).
    cached_dt: f64,
    cached_a_d: f64,
    cached_inv_dt: f64,
}

/// The smoothing factor `1 / (1 + τ/dt)` with `τ = 1/(2π f)`, written with one division.
fn alpha(cutoff_hz: f64, dt: f64) -> f64 {
    let w = 2.0 * PI * cutoff_hz * dt;
    w / (w + 1.0)
}

impl<const N: usize> OneEuro<N> {
    /// A filter with the given minimum cutoff (Hz), speed coefficient and derivative cutoff (Hz).
    /// A non-positive minimum cutoff disables filtering.
    pub fn new(min_cutoff: f64, beta: f64, d_cutoff: f64) -> Self {
        Self {
            min_cutoff,
            beta,
            d_cutoff,
            x: [0.0; N],
            dx: [0.0; N],
            primed: false,
            cached_dt: f64::NAN,
            cached_a_d: 0.0,
            cached_inv_dt: 0.0,
        }
    }

    /// Forgets the history: the next sample passes through unchanged.
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// Filters one sample taken `dt` seconds after the previous one, in place.
    pub fn filter(&mut self, v: &mut [f64; N], dt: f64) {
        if !self.primed || self.min_cutoff <= 0.0 || dt <= 0.0 || !dt.is_finite() {
            self.x = *v;
            self.dx = [0.0; N];
            self.primed = true;
            return;
        }
        // The derivative's factor and 1/dt depend on dt only: computed once per period.
        if dt != self.cached_dt {
            self.cached_dt = dt;
            self.cached_a_d = alpha(self.d_cutoff, dt);
            self.cached_inv_dt = 1.0 / dt;
        }
        let (a_d, inv_dt) = (self.cached_a_d, self.cached_inv_dt);
        let mut speed2 = 0.0;
        for ((x, dx), vi) in self.x.iter().zip(self.dx.iter_mut()).zip(v.iter()) {
            let d = (vi - x) * inv_dt;
            *dx += a_d * (d - *dx);
            speed2 += *dx * *dx;
        }
        // One cutoff for all channels (they describe one physical quantity), driven by its speed.
        let cutoff = self.min_cutoff + self.beta * speed2.sqrt();
        let a = alpha(cutoff, dt);
        for (x, vi) in self.x.iter_mut().zip(v.iter_mut()) {
            *x += a * (*vi - *x);
            *vi = *x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converges_to_a_constant_and_smooths_noise() {
        let mut f = OneEuro::<1>::new(3.0, 0.5, 1.0);
        let mut out = [0.0];
        for i in 0..2000 {
            let noise = if i % 2 == 0 { 0.001 } else { -0.001 };
            out = [1.0 + noise];
            f.filter(&mut out, 0.004);
        }
        assert!((out[0] - 1.0).abs() < 3e-4, "{out:?}");
    }

    #[test]
    fn follows_fast_motion_with_little_lag() {
        let mut f = OneEuro::<1>::new(3.0, 0.5, 1.0);
        let mut last = 0.0;
        for i in 0..500 {
            let t = i as f64 * 0.004;
            let mut v = [t]; // 1 m/s ramp
            f.filter(&mut v, 0.004);
            last = t - v[0];
        }
        assert!(last < 0.03, "lag {last}");
    }
}
