//! Per-joint friction: Coulomb with a smooth sign, and viscous.

use unibidex_core::JointVec;

/// Joint friction `τ_f(q̇) = F_c ⊙ tanh(q̇ / v_s) + F_v ⊙ q̇`: the torque the motors spend on
/// friction at joint velocity `q̇`.
///
/// `tanh(q̇ / v_s)` is a smooth sign: the Coulomb term reaches 76% of `F_c` at `q̇ = v_s` and has
/// no step at rest, where a measured velocity is mostly noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friction {
    /// Coulomb friction of each joint, N·m.
    pub coulomb: JointVec,
    /// Viscous friction of each joint, N·m·s/rad.
    pub viscous: JointVec,
    /// Velocity scale `v_s` of the smooth sign, rad/s (positive).
    pub velocity_scale: f64,
}

impl Friction {
    /// No friction.
    pub fn none() -> Self {
        Self {
            coulomb: JointVec::zeros(),
            viscous: JointVec::zeros(),
            velocity_scale: 0.02,
        }
    }

    /// The friction torque at joint velocity `dq`. A non-positive or non-finite velocity scale
    /// turns the Coulomb term into a hard sign.
    pub fn torque(&self, dq: &JointVec) -> JointVec {
        let vs = self.velocity_scale;
        JointVec::from_fn(|i, _| {
            let v = dq[i];
            let sign = if vs > 0.0 && vs.is_finite() {
                (v / vs).tanh()
            } else if v > 0.0 {
                1.0
            } else if v < 0.0 {
                -1.0
            } else {
                0.0
            };
            self.coulomb[i] * sign + self.viscous[i] * v
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opposes_motion_smoothly_and_is_zero_at_rest() {
        let f = Friction {
            coulomb: JointVec::repeat(1.0),
            viscous: JointVec::repeat(2.0),
            velocity_scale: 0.01,
        };
        assert_eq!(f.torque(&JointVec::zeros()), JointVec::zeros());
        let t = f.torque(&JointVec::repeat(0.5));
        assert!((t[0] - (1.0 + 1.0)).abs() < 1e-9, "{}", t[0]);
        let t = f.torque(&JointVec::repeat(-0.5));
        assert!((t[3] + 2.0).abs() < 1e-9);
        // Inside the smoothing band the Coulomb term is a fraction of F_c.
        let t = f.torque(&JointVec::repeat(0.01));
        assert!((t[6] - (0.01f64 / 0.01).tanh() - 0.02).abs() < 1e-12);
    }
}
