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

/// Parameters [`PayloadIdentifier`] fits: the payload's mass and first moment (4), then per joint
/// Coulomb, viscous and offset (21).
const PARAMS: usize = 4 + 3 * 7;

/// The result of [`PayloadIdentifier::fit`]: a payload at the flange and the joint friction,
/// fitted together.
#[derive(Debug, Clone, PartialEq)]
pub struct PayloadFit {
    /// Payload mass, kg (0 when the fit finds less than [`PayloadIdentifier::MIN_MASS_KG`]).
    pub mass_kg: f64,
    /// The payload's centre of mass in the flange frame, m (zero without a payload).
    pub com_m: nalgebra::Vector3<f64>,
    /// The friction, offsets and residuals (as [`FrictionIdentifier::fit`] gives them), with the
    /// payload's torque taken out first.
    pub friction: FrictionFit,
}

/// Identifies an unknown payload at the flange together with the joint friction and offsets
/// from free-space motion.
///
/// A point mass `m` with its centre of mass at `c` (flange frame) adds to the torque the motors
/// spend `−J_vᵀ m g + J_ωᵀ [g]× R (m c)` (flange Jacobian, base-frame gravity `g`, flange
/// rotation `R`): linear in `(m, m c)`. Per sample the seven joints' estimates are regressed on
/// that and on each joint's friction features, all 25 parameters at once by linear least squares.
/// The estimates must come from a stage whose model lacks the payload. The payload's inertia is
/// neglected (the sweeps are slow).
#[derive(Debug, Clone)]
pub struct PayloadIdentifier {
    velocity_scale: f64,
    gravity: nalgebra::Vector3<f64>,
    ata: nalgebra::SMatrix<f64, PARAMS, PARAMS>,
    atb: nalgebra::SVector<f64, PARAMS>,
    joint_ata: [nalgebra::SMatrix<f64, PARAMS, PARAMS>; 7],
    joint_atb: [nalgebra::SVector<f64, PARAMS>; 7],
    btb: [f64; 7],
    samples: u64,
}

impl PayloadIdentifier {
    /// Payload masses below this are reported as no payload, kg.
    pub const MIN_MASS_KG: f64 = 0.05;

    /// An identifier for friction with smooth-sign scale `velocity_scale` (rad/s), with gravity
    /// `gravity` in the arm's base frame (m/s²).
    pub fn new(velocity_scale: f64, gravity: nalgebra::Vector3<f64>) -> Self {
        Self {
            velocity_scale,
            gravity,
            ata: nalgebra::SMatrix::zeros(),
            atb: nalgebra::SVector::zeros(),
            joint_ata: [nalgebra::SMatrix::zeros(); 7],
            joint_atb: [nalgebra::SVector::zeros(); 7],
            btb: [0.0; 7],
            samples: 0,
        }
    }

    /// One free-space sample: the flange pose and its geometric Jacobian (base frame, linear rows
    /// first) at the sample, the joint velocities, and the stage's estimate before the deadband
    /// (without friction, offset and payload). Non-finite samples are skipped.
    pub fn push(
        &mut self,
        flange: &nalgebra::Isometry3<f64>,
        jacobian: &nalgebra::SMatrix<f64, 6, 7>,
        dq: &JointVec,
        estimate: &JointVec,
    ) {
        if !(dq.iter().all(|v| v.is_finite())
            && estimate.iter().all(|v| v.is_finite())
            && jacobian.iter().all(|v| v.is_finite()))
        {
            return;
        }
        let g = self.gravity;
        let jv = jacobian.fixed_rows::<3>(0);
        let jw = jacobian.fixed_rows::<3>(3);
        let mass_col = -(jv.transpose() * g);
        let moment = jw.transpose() * g.cross_matrix() * flange.rotation.to_rotation_matrix();
        for i in 0..7 {
            let mut a = nalgebra::SVector::<f64, PARAMS>::zeros();
            a[0] = mass_col[i];
            for k in 0..3 {
                a[1 + k] = moment[(i, k)];
            }
            let v = dq[i];
            a[4 + 3 * i] = (v / self.velocity_scale).tanh();
            a[5 + 3 * i] = v;
            a[6 + 3 * i] = 1.0;
            let aat = a * a.transpose();
            self.ata += aat;
            self.atb += a * estimate[i];
            self.joint_ata[i] += aat;
            self.joint_atb[i] += a * estimate[i];
            self.btb[i] += estimate[i] * estimate[i];
        }
        self.samples += 1;
    }

    /// The least-squares fit.
    pub fn fit(&self) -> Result<PayloadFit, IdentifyError> {
        let n = self.samples.max(1) as f64;
        let undetermined = |joint| Err(IdentifyError::Undetermined { joint });
        if self.samples < 30 {
            return undetermined(1);
        }
        let Some(chol) = self.ata.cholesky() else {
            return undetermined(1);
        };
        let x = chol.solve(&self.atb);
        if !x.iter().all(|v| v.is_finite()) {
            return undetermined(1);
        }
        for i in 0..7 {
            let d = self
                .ata
                .fixed_view::<3, 3>(4 + 3 * i, 4 + 3 * i)
                .symmetric_eigenvalues();
            if d.min() / n < 1e-10 {
                return undetermined(i + 1);
            }
        }
        // Below the smallest payload the fit reports none: the joints are fitted again without
        // the payload's parameters (each on its own), so that nothing of a payload that is not
        // there stays in the friction and offsets.
        let mass = x[0];
        let x = if mass >= Self::MIN_MASS_KG {
            x
        } else {
            let mut y = nalgebra::SVector::<f64, PARAMS>::zeros();
            for i in 0..7 {
                let k = 4 + 3 * i;
                let a = self.joint_ata[i].fixed_view::<3, 3>(k, k).into_owned();
                let b = self.joint_atb[i].fixed_rows::<3>(k).into_owned();
                let Some(c) = a.cholesky() else {
                    return undetermined(i + 1);
                };
                y.fixed_rows_mut::<3>(k).copy_from(&c.solve(&b));
            }
            y
        };
        let mut coulomb = JointVec::zeros();
        let mut viscous = JointVec::zeros();
        let mut offset = JointVec::zeros();
        let mut before = JointVec::zeros();
        let mut after = JointVec::zeros();
        for i in 0..7 {
            coulomb[i] = x[4 + 3 * i];
            viscous[i] = x[5 + 3 * i];
            offset[i] = x[6 + 3 * i];
            let rss = (self.btb[i] - 2.0 * x.dot(&self.joint_atb[i])
                + x.dot(&(self.joint_ata[i] * x)))
            .max(0.0);
            before[i] = (self.btb[i] / n).sqrt();
            after[i] = (rss / n).sqrt();
        }
        let (mass_kg, com_m) = if mass >= Self::MIN_MASS_KG {
            (mass, nalgebra::Vector3::new(x[1], x[2], x[3]) / mass)
        } else {
            (0.0, nalgebra::Vector3::zeros())
        };
        Ok(PayloadFit {
            mass_kg,
            com_m,
            friction: FrictionFit {
                friction: Friction {
                    coulomb,
                    viscous,
                    velocity_scale: self.velocity_scale,
                },
                offset,
                rms_before: before,
                rms_after: after,
                samples: self.samples,
            },
        })
    }
}

/// The flange pose (the last joint's frame) and its geometric Jacobian (base frame, linear rows
/// first) of `model` at `q`, whatever the model's tip: the tip's Jacobian moved to the flange.
pub fn flange_jacobian(
    model: &unibidex_model::Model,
    data: &mut unibidex_model::Data<7>,
    q: &JointVec,
) -> (nalgebra::Isometry3<f64>, nalgebra::SMatrix<f64, 6, 7>) {
    unibidex_model::fk_and_jacobian(model, data, q);
    let flange = data.joint_frames[6];
    let r = flange.translation.vector - data.tip.translation.vector;
    let mut j = data.jacobian;
    let jw = data.jacobian.fixed_rows::<3>(3).into_owned();
    let shift = -(r.cross_matrix() * jw);
    for row in 0..3 {
        for col in 0..7 {
            j[(row, col)] += shift[(row, col)];
        }
    }
    (flange, j)
}
