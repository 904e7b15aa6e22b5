//! The released leader: when the emulated operator lets go ([`Motion::Released`]), the GELLO
//! arm moves under its own gravity, the torque of the servos that are on in current mode, and
//! gearbox friction, instead of following the operator's hand.
//!
//! `M(q) q̈ = τ_servo − g(q) − b q̇`, on the same leader model the compensation uses (by default
//! [`crate::compensation::GELLO_XARM7_URDF`]), with each joint's reflected rotor inertia added to
//! `M`'s diagonal and the damping integrated implicitly (stable at any step), in steps of at most
//! 0.5 ms, with hard stops at the model's joint limits. The servo's torque is its Goal Current
//! (clamped to its Current Limit) times the model's torque constant, through its mounting sign;
//! servos that are off, or in another mode, give none.
//!
//! Emulator policies (the e-Manual gives no figure): the gearbox's viscous friction
//! [`LeaderGravity::friction_nm_s_per_rad`] 0.02 N·m·s/rad and reflected inertia
//! [`LeaderGravity::armature_kg_m2`] 2·10⁻⁵ kg·m² per joint; no static friction, so a released
//! leader without compensation always sags.
//!
//! [`Motion::Released`]: super::Motion::Released

use super::motion::ArmFrame;
use super::servo::{EmulatedServo, Shaft};
use crate::DxlError;
use nalgebra::{SMatrix, SVector};
use unibidex_model::{Data, Model, gravity_torque, mass_matrix};

/// The longest integration step, s.
const MAX_STEP_S: f64 = 0.0005;
/// The longest gap integrated at once (a longer pause between bus accesses is cut to this), s.
const MAX_GAP_S: f64 = 0.1;

/// The leader arm's own dynamics while released.
#[derive(Debug, Clone)]
pub struct LeaderGravity {
    model: Model,
    data: Data<7>,
    q: [f64; 7],
    dq: [f64; 7],
    last_t: Option<f64>,
    lower: [f64; 7],
    upper: [f64; 7],
    /// Viscous friction of each joint, N·m·s/rad.
    pub friction_nm_s_per_rad: f64,
    /// Reflected rotor inertia added to each joint, kg·m².
    pub armature_kg_m2: f64,
}

impl LeaderGravity {
    /// Dynamics of `model` (7 movable joints, the robot's joint convention).
    pub fn new(model: Model) -> Result<Self, DxlError> {
        if model.dof() != 7 {
            return Err(DxlError::Config(format!(
                "leader model {} has {} movable joints, not 7",
                model.name(),
                model.dof()
            )));
        }
        let data =
            Data::<7>::new(&model).map_err(|e| DxlError::Config(format!("leader model: {e}")))?;
        let mut lower = [0.0; 7];
        let mut upper = [0.0; 7];
        for (j, info) in model.joints().iter().enumerate() {
            lower[j] = info.lower;
            upper[j] = info.upper;
        }
        Ok(Self {
            model,
            data,
            q: super::motion::WORK_POSE,
            dq: [0.0; 7],
            last_t: None,
            lower,
            upper,
            friction_nm_s_per_rad: 0.02,
            armature_kg_m2: 2e-5,
        })
    }

    /// The built-in GELLO xArm-7 leader.
    pub fn gello_xarm7() -> Result<Self, DxlError> {
        Self::new(crate::compensation::gello_xarm7_model()?)
    }

    /// The operator holds the arm at `frame`: a later release starts there, at rest.
    pub fn hold(&mut self, frame: &ArmFrame) {
        if frame.q.iter().all(|v| v.is_finite()) {
            self.q = frame.q;
        }
        self.dq = [0.0; 7];
        self.last_t = None;
    }

    /// The joint angles now, rad.
    pub fn q(&self) -> [f64; 7] {
        self.q
    }

    /// Each joint's torque from the servos at this moment (robot convention, N·m).
    pub fn servo_torques(servos: &[EmulatedServo]) -> [f64; 7] {
        let mut tau = [0.0; 7];
        for s in servos {
            if let Shaft::Joint(j, m) = s.shaft
                && j < 7
                && s.torque_on()
                && s.operating_mode() == 0
            {
                let lim = s.model.current_limit.min(i16::MAX as u16) as i16;
                let units = s.goal_current().clamp(-lim, lim);
                tau[j] = m.sign * s.model.current_units_to_torque(units);
            }
        }
        tau
    }

    /// Advances the released arm to time `t` (s, the emulator's clock) under the servos' torques;
    /// returns the arm's state.
    pub fn step(&mut self, t: f64, servos: &[EmulatedServo], gripper: f64) -> ArmFrame {
        let tau = Self::servo_torques(servos);
        let gap = match self.last_t {
            Some(t0) => (t - t0).clamp(0.0, MAX_GAP_S),
            None => 0.0,
        };
        self.last_t = Some(t);
        let n = (gap / MAX_STEP_S).ceil().max(0.0) as usize;
        let h = if n > 0 { gap / n as f64 } else { 0.0 };
        let b = self.friction_nm_s_per_rad.max(0.0);
        for _ in 0..n {
            let q = SVector::<f64, 7>::from_column_slice(&self.q);
            let dq = SVector::<f64, 7>::from_column_slice(&self.dq);
            let g = *gravity_torque(&self.model, &mut self.data, &q);
            let mut m: SMatrix<f64, 7, 7> = *mass_matrix(&self.model, &mut self.data, &q);
            for j in 0..7 {
                m[(j, j)] += self.armature_kg_m2.max(1e-9);
            }
            // (M + h b I) q̇' = M q̇ + h (τ − g): the damping implicit.
            let rhs = m * dq + (SVector::<f64, 7>::from_column_slice(&tau) - g) * h;
            let mut a = m;
            for j in 0..7 {
                a[(j, j)] += h * b;
            }
            let Some(dq1) = a.cholesky().map(|c| c.solve(&rhs)) else {
                self.dq = [0.0; 7];
                break;
            };
            for j in 0..7 {
                let v = if dq1[j].is_finite() { dq1[j] } else { 0.0 };
                let mut p = self.q[j] + h * v;
                let mut v = v;
                if p > self.upper[j] {
                    p = self.upper[j];
                    v = v.min(0.0);
                } else if p < self.lower[j] {
                    p = self.lower[j];
                    v = v.max(0.0);
                }
                self.q[j] = p;
                self.dq[j] = v;
            }
        }
        ArmFrame {
            q: self.q,
            dq: self.dq,
            gripper: gripper.clamp(0.0, 1.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn released_without_torque_sags_and_stops_at_rest_hanging() {
        let mut g = LeaderGravity::gello_xarm7().expect("model");
        let start = ArmFrame {
            q: [0.0, 0.2, 0.0, 1.0, 0.0, 0.8, 0.0],
            ..ArmFrame::default()
        };
        g.hold(&start);
        g.step(0.0, &[], 0.0);
        let f = g.step(0.05, &[], 0.0);
        let moved: f64 = (0..7).map(|j| (f.q[j] - start.q[j]).abs()).sum();
        assert!(moved > 1e-3, "sagged {moved} rad in 50 ms");
        assert!(f.q.iter().all(|v| v.is_finite()));
        // Within the joint limits whatever happens.
        let mut t = 0.05;
        for _ in 0..100 {
            t += 0.05;
            let f = g.step(t, &[], 0.0);
            for j in 0..7 {
                assert!(f.q[j] >= g.lower[j] && f.q[j] <= g.upper[j]);
            }
        }
    }
}
