//! The generalised-momentum observer of external joint torque.
//!
//! With `M(q) q̈ + C(q, q̇) q̇ + g(q) + τ_f(q̇) = τ_m + τ_env`, the momentum `p = M(q) q̇` obeys
//! `ṗ = τ_m + C(q, q̇)ᵀ q̇ − g(q) − τ_f(q̇) + τ_env` (because `Ṁ = C + Cᵀ`). The residual
//!
//! `r(t) = K_O (p(t) − p(0) − ∫₀ᵗ (τ_m + Cᵀq̇ − g − τ_f + r) ds)`
//!
//! obeys `ṙ = K_O (τ_env − r)`: a first-order filter of the external torque with time constant
//! `1/K_O`, needing neither the joint accelerations nor a differentiated velocity.

use unibidex_core::JointVec;

/// The observer's state for one arm. [`MomentumObserver::update`] allocates nothing.
#[derive(Debug, Clone)]
pub struct MomentumObserver {
    gain: f64,
    dt: f64,
    started: bool,
    p0: JointVec,
    integral: JointVec,
    previous_input: JointVec,
    residual: JointVec,
}

impl MomentumObserver {
    /// An observer with gain `gain` (1/s) sampled every `dt` s. `gain · dt` must stay below 1 for
    /// the discrete observer to settle without ringing (the configuration checks it).
    pub fn new(gain: f64, dt: f64) -> Self {
        Self {
            gain,
            dt,
            started: false,
            p0: JointVec::zeros(),
            integral: JointVec::zeros(),
            previous_input: JointVec::zeros(),
            residual: JointVec::zeros(),
        }
    }

    /// The observer gain `K_O`, 1/s.
    pub fn gain(&self) -> f64 {
        self.gain
    }

    /// Forgets the history: the next update starts again from zero residual.
    pub fn reset(&mut self) {
        self.started = false;
        self.residual = JointVec::zeros();
    }

    /// The current estimate of `τ_env`.
    pub fn residual(&self) -> &JointVec {
        &self.residual
    }

    /// One sample: the momentum `p = M(q) q̇` and `input = τ_m + C(q, q̇)ᵀ q̇ − g(q) − τ_f(q̇)`,
    /// both at the sample time. The integral uses the trapezoidal rule over the input. Returns the
    /// new residual (the `τ_env` estimate); a non-finite sample resets the observer.
    pub fn update(&mut self, p: &JointVec, input: &JointVec) -> &JointVec {
        if !(p.iter().all(|v| v.is_finite()) && input.iter().all(|v| v.is_finite())) {
            self.reset();
            return &self.residual;
        }
        if !self.started {
            self.started = true;
            self.p0 = *p;
            self.integral = JointVec::zeros();
            self.previous_input = *input;
            self.residual = JointVec::zeros();
            return &self.residual;
        }
        let half = 0.5 * self.dt;
        for i in 0..p.len() {
            self.integral[i] +=
                half * (input[i] + self.previous_input[i]) + self.dt * self.residual[i];
            self.residual[i] = self.gain * (p[i] - self.p0[i] - self.integral[i]);
        }
        self.previous_input = *input;
        &self.residual
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A single joint of inertia `m` driven by a known motor torque, with an external torque step
    /// at 0.1 s that the observer is not told about.
    #[test]
    fn converges_to_a_step_of_external_torque_with_the_stated_time_constant() {
        let (m, dt, gain) = (0.5, 0.001, 50.0);
        let mut obs = MomentumObserver::new(gain, dt);
        let mut v = 0.0;
        let ext = 2.0;
        let mut r = 0.0;
        let mut at_tau = None;
        for k in 0..2000 {
            let t = k as f64 * dt;
            let motor = (3.0 * t).sin();
            let on = if t >= 0.1 { ext } else { 0.0 };
            // m v̇ = motor + ext, integrated with the trapezoid the observer uses.
            let next_motor = (3.0 * (t + dt)).sin();
            let p = JointVec::repeat(m * v);
            r = obs.update(&p, &JointVec::repeat(motor))[0];
            if t >= 0.1 + 1.0 / gain && at_tau.is_none() {
                at_tau = Some(r);
            }
            v += dt * (0.5 * (motor + next_motor) + on) / m;
        }
        assert!((r - ext).abs() < 1e-3 * ext, "{r}");
        // After one time constant the first-order response has reached about 63%.
        let a = at_tau.unwrap_or(0.0) / ext;
        assert!((a - 0.63).abs() < 0.05, "{a}");
    }

    #[test]
    fn non_finite_samples_reset() {
        let mut obs = MomentumObserver::new(10.0, 0.01);
        obs.update(&JointVec::zeros(), &JointVec::zeros());
        obs.update(&JointVec::repeat(1.0), &JointVec::zeros());
        assert!(obs.residual()[0] > 0.0);
        obs.update(&JointVec::repeat(f64::NAN), &JointVec::zeros());
        assert_eq!(*obs.residual(), JointVec::zeros());
    }
}
