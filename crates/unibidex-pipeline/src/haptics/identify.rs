//! Identification of the per-joint friction and torque offset from free-space motion.
//!
//! In free space the external torque is zero, so what the estimator reports there (run without
//! friction and offset) is the unmodelled part of the measured torque. Per joint it is fitted, by
//! linear least squares, as `F_c tanh(q̇ / v_s) + F_v q̇ + c`: the Coulomb and viscous friction of
//! [`Friction`] and a constant offset (to add to `torque_offset`). Sweeps should move every joint
//! both ways at several speeds; samples are accumulated as normal equations, so any number of
//! them costs the same memory.

use nalgebra::{Matrix3, Vector3};
use unibidex_core::JointVec;

use super::friction::Friction;

/// The result of [`FrictionIdentifier::fit`].
#[derive(Debug, Clone, PartialEq)]
pub struct FrictionFit {
    /// The identified friction (with the identifier's velocity scale).
    pub friction: Friction,
    /// Constant torque offset of each joint, N·m: add it to `torque_offset`.
    pub offset: JointVec,
    /// RMS of the free-space estimate before the fit, per joint, N·m.
    pub rms_before: JointVec,
    /// RMS of the fit residual (what the estimate keeps after the fit), per joint, N·m.
    pub rms_after: JointVec,
    /// Samples used.
    pub samples: u64,
}

/// Why a fit failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    /// Too few samples, or a joint never moved both ways: the parameters are not determined.
    #[error(
        "joint {joint}: the sweep does not determine its friction (move it both ways at several speeds)"
    )]
    Undetermined {
        /// Joint number, 1-based.
        joint: usize,
    },
}

/// Accumulates free-space samples and fits the friction and offset of each joint.
#[derive(Debug, Clone)]
pub struct FrictionIdentifier {
    velocity_scale: f64,
    ata: [Matrix3<f64>; 7],
    atb: [Vector3<f64>; 7],
    btb: [f64; 7],
    samples: u64,
}

impl FrictionIdentifier {
    /// An identifier for friction with the smooth-sign velocity scale `velocity_scale`, rad/s.
    pub fn new(velocity_scale: f64) -> Self {
        Self {
            velocity_scale,
            ata: [Matrix3::zeros(); 7],
            atb: [Vector3::zeros(); 7],
            btb: [0.0; 7],
            samples: 0,
        }
    }

    fn features(&self, v: f64) -> Vector3<f64> {
        Vector3::new((v / self.velocity_scale).tanh(), v, 1.0)
    }

    /// One free-space sample: the joint velocities and the estimate the haptics stage reported
    /// (before the deadband) with no friction and no offset. Non-finite samples are skipped.
    pub fn push(&mut self, dq: &JointVec, estimate: &JointVec) {
        if !(dq.iter().all(|v| v.is_finite()) && estimate.iter().all(|v| v.is_finite())) {
            return;
        }
        for i in 0..7 {
            let a = self.features(dq[i]);
            self.ata[i] += a * a.transpose();
            self.atb[i] += a * estimate[i];
            self.btb[i] += estimate[i] * estimate[i];
        }
        self.samples += 1;
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The least-squares fit of every joint.
    pub fn fit(&self) -> Result<FrictionFit, IdentifyError> {
        let n = self.samples.max(1) as f64;
        let mut coulomb = JointVec::zeros();
        let mut viscous = JointVec::zeros();
        let mut offset = JointVec::zeros();
        let mut before = JointVec::zeros();
        let mut after = JointVec::zeros();
        for i in 0..7 {
            let a = self.ata[i];
            // A joint that did not move has a singular system; so does one that moved one way.
            let undetermined = Err(IdentifyError::Undetermined { joint: i + 1 });
            if self.samples < 10 {
                return undetermined;
            }
            let Some(chol) = a.cholesky() else {
                return undetermined;
            };
            let x = chol.solve(&self.atb[i]);
            // Conditioning: the smallest eigenvalue per sample must not vanish.
            let eig = a.symmetric_eigenvalues();
            if eig.min() / n < 1e-10 || !x.iter().all(|v| v.is_finite()) {
                return undetermined;
            }
            coulomb[i] = x[0];
            viscous[i] = x[1];
            offset[i] = x[2];
            // |b − A x|² = bᵀb − 2 xᵀAᵀb + xᵀAᵀA x.
            let rss = (self.btb[i] - 2.0 * x.dot(&self.atb[i]) + x.dot(&(a * x))).max(0.0);
            before[i] = (self.btb[i] / n).sqrt();
            after[i] = (rss / n).sqrt();
        }
        Ok(FrictionFit {
            friction: Friction {
                coulomb,
                viscous,
                velocity_scale: self.velocity_scale,
            },
            offset,
            rms_before: before,
            rms_after: after,
            samples: self.samples,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_known_friction_and_offset() {
        let truth = Friction {
            coulomb: JointVec::from([1.0, 2.0, 0.5, 0.8, 0.3, 0.2, 0.1]),
            viscous: JointVec::from([0.5, 0.4, 0.3, 0.2, 0.1, 0.05, 0.02]),
            velocity_scale: 0.02,
        };
        let off = JointVec::from([0.1, -0.2, 0.0, 0.3, 0.0, -0.1, 0.05]);
        let mut id = FrictionIdentifier::new(0.02);
        for k in 0..2000 {
            let t = k as f64 * 0.004;
            let dq = JointVec::from_fn(|i, _| (1.0 + 0.1 * i as f64) * (1.3 * t + i as f64).sin());
            let est = truth.torque(&dq) + off;
            id.push(&dq, &est);
        }
        let fit = id.fit().unwrap();
        assert!((fit.friction.coulomb - truth.coulomb).amax() < 1e-6);
        assert!((fit.friction.viscous - truth.viscous).amax() < 1e-6);
        assert!((fit.offset - off).amax() < 1e-6);
        assert!(fit.rms_after.amax() < 1e-5);
        assert!(fit.rms_before.amax() > 0.1);
    }

    #[test]
    fn a_joint_that_never_moves_is_undetermined() {
        let mut id = FrictionIdentifier::new(0.02);
        for k in 0..100 {
            let mut dq = JointVec::repeat((k as f64 * 0.1).sin());
            dq[3] = 0.0;
            id.push(&dq, &JointVec::zeros());
        }
        assert_eq!(id.fit(), Err(IdentifyError::Undetermined { joint: 4 }));
    }
}
