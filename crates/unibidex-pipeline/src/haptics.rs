//! Module 4, haptic feedback.
//!
//! The follower's external joint torque is estimated as the measured joint torque (from motor
//! currents on the real arm) minus the model's gravity torque `g(q)`:
//! `τ_ext = s ⊙ τ_meas − g(q) − offset` (per-joint calibration `s`, `offset`), with a deadband and a
//! light low-pass. In a static contact `τ_meas = g(q) − Jᵀ f_env`, so `τ_ext = −Jᵀ f_env`. For the
//! operator to feel the environment's force on an isomorphic leader, the leader renders
//! `τ_leader = −k τ_ext = k Jᵀ f_env` (clamped), and the VR controller vibrates with an intensity
//! proportional to `|τ_ext|`.

use crate::config::HapticsConfig;
use unibidex_core::{HapticCue, JointVec};

/// The haptics stage for one arm.
#[derive(Debug, Clone)]
pub struct Haptics {
    c: HapticsConfig,
    dt: f64,
    filtered: JointVec,
}

impl Haptics {
    /// A haptics stage running at period `dt`.
    pub fn new(config: &HapticsConfig, dt: f64) -> Self {
        Self {
            c: config.clone(),
            dt,
            filtered: JointVec::zeros(),
        }
    }

    /// Computes one tick's cue from the measured torque and the model gravity at the measured
    /// configuration.
    pub fn step(&mut self, tau_measured: &JointVec, gravity: &JointVec) -> HapticCue {
        let c = &self.c;
        let a = if c.smoothing_s > 0.0 {
            self.dt / (c.smoothing_s + self.dt)
        } else {
            1.0
        };
        let mut ext = JointVec::zeros();
        for i in 0..7 {
            let mut t = tau_measured[i] * c.torque_scale[i] - gravity[i] - c.torque_offset[i];
            if !t.is_finite() {
                t = 0.0;
            }
            // Deadband without a step at its edge.
            t = if t.abs() <= c.deadband_nm {
                0.0
            } else {
                t - c.deadband_nm * t.signum()
            };
            self.filtered[i] += a * (t - self.filtered[i]);
            ext[i] = self.filtered[i];
        }
        let leader = ext.map(|t| (-c.leader_gain * t).clamp(-c.leader_max_nm, c.leader_max_nm));
        let vibration = if c.vibration_full_scale_nm > 0.0 {
            (ext.norm() / c.vibration_full_scale_nm).clamp(0.0, 1.0)
        } else {
            0.0
        };
        HapticCue {
            tau_ext: ext,
            leader_torque: leader,
            vibration,
            vibration_s: if vibration > 0.0 { 2.0 * self.dt } else { 0.0 },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gravity_alone_gives_no_cue_and_contact_gives_an_opposing_leader_torque() {
        let mut h = Haptics::new(&HapticsConfig::default(), 0.004);
        let g = JointVec::from([0.0, -7.39, 0.0, 4.3, 0.0, -0.97, 0.0]);
        let mut cue = HapticCue::default();
        for _ in 0..100 {
            cue = h.step(&g, &g);
        }
        assert_eq!(cue.tau_ext, JointVec::zeros());
        assert_eq!(cue.vibration, 0.0);
        let mut push = g;
        push[1] += 5.0;
        for _ in 0..200 {
            cue = h.step(&push, &g);
        }
        assert!(
            (cue.tau_ext[1] - (5.0 - 0.3)).abs() < 1e-3,
            "{}",
            cue.tau_ext[1]
        );
        assert!(cue.leader_torque[1] < 0.0);
        assert!(cue.vibration > 0.0);
        let nan = JointVec::repeat(f64::NAN);
        let cue = h.step(&nan, &g);
        assert!(cue.tau_ext.iter().all(|v| v.is_finite()));
    }
}
