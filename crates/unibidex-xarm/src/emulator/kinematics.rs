//! The emulated controller's kinematics: forward kinematics of the tool centre point (the flange
//! of the built-in xArm-7 model with the controller's TCP offset) and a damped least-squares
//! inverse kinematics on the same model, within the joint limits.
//!
//! Poses on the wire are the controller's: x, y, z in mm and roll, pitch, yaw in rad with
//! `R = Rz(yaw) · Ry(pitch) · Rx(roll)`.

use nalgebra::{
    Isometry3, Matrix3, Matrix6, SVector, Translation3, UnitQuaternion, Vector3, Vector6,
};
use unibidex_model::{Data, Model, Xarm7Options, fk_and_jacobian, se3};

/// Position tolerance of a converged IK solution, m (0.1 µm: far below the f32 of the wire).
const IK_POS_TOL: f64 = 1e-7;
/// Orientation tolerance of a converged IK solution, rad.
const IK_ROT_TOL: f64 = 1e-6;
/// Largest joint step of one IK iteration, rad.
const IK_MAX_STEP: f64 = 0.2;

/// A pose as the controller puts it on the wire: x, y, z mm; roll, pitch, yaw rad.
pub type WirePose = [f64; 6];

/// The pose `p` (mm, rpy rad) as an isometry in metres.
pub fn iso_of(p: &WirePose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0] / 1000.0, p[1] / 1000.0, p[2] / 1000.0),
        UnitQuaternion::from_euler_angles(p[3], p[4], p[5]),
    )
}

/// The isometry `t` (metres) as the controller's pose (mm, rpy rad).
pub fn pose_of(t: &Isometry3<f64>) -> WirePose {
    let v = t.translation.vector * 1000.0;
    let (r, p, y) = t.rotation.euler_angles();
    [v.x, v.y, v.z, r, p, y]
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Forward and inverse kinematics of the xArm-7's tool centre point.
#[derive(Debug, Clone)]
pub struct Kinematics {
    model: Model,
    data: Data<7>,
    /// TCP offset in the flange frame (`set_tcp_offset`).
    tool: Isometry3<f64>,
}

impl Default for Kinematics {
    fn default() -> Self {
        Self::new()
    }
}

impl Kinematics {
    /// The built-in xArm-7 model (flange tip) without a TCP offset.
    pub fn new() -> Self {
        let model = Model::xarm7(&Xarm7Options::default());
        // The built-in model has seven joints, so `Data::<7>` always fits it.
        let data = match Data::<7>::new(&model) {
            Ok(d) => d,
            Err(e) => unreachable!("the built-in xArm-7 model has 7 joints: {e}"),
        };
        Self {
            model,
            data,
            tool: Isometry3::identity(),
        }
    }

    /// Sets the TCP offset (flange frame).
    pub fn set_tool(&mut self, tool: Isometry3<f64>) {
        self.tool = tool;
    }

    /// The TCP offset.
    pub fn tool(&self) -> &Isometry3<f64> {
        &self.tool
    }

    /// Base pose of the TCP at `q`.
    pub fn fk(&mut self, q: &[f64; 7]) -> Isometry3<f64> {
        let qv = SVector::<f64, 7>::from_column_slice(q);
        unibidex_model::forward_kinematics(&self.model, &mut self.data, &qv);
        self.data.tip * self.tool
    }

    /// Pose error `target ⊖ current` (m, rad) in base axes, and the TCP Jacobian at `q`.
    fn error_and_jacobian(
        &mut self,
        q: &[f64; 7],
        target: &Isometry3<f64>,
    ) -> (Vector6<f64>, nalgebra::SMatrix<f64, 6, 7>) {
        let qv = SVector::<f64, 7>::from_column_slice(q);
        fk_and_jacobian(&self.model, &mut self.data, &qv);
        let flange = self.data.tip;
        let tcp = flange * self.tool;
        let mut j = self.data.jacobian;
        // v_tcp = v_flange + ω × r, r = R_flange · t_tool.
        let r = tcp.translation.vector - flange.translation.vector;
        let lin = j.fixed_rows::<3>(0) - skew(&r) * j.fixed_rows::<3>(3);
        j.fixed_rows_mut::<3>(0).copy_from(&lin);
        let ep = target.translation.vector - tcp.translation.vector;
        let er = se3::so3_log(&(target.rotation * tcp.rotation.inverse()));
        let mut e = Vector6::zeros();
        e.fixed_rows_mut::<3>(0).copy_from(&ep);
        e.fixed_rows_mut::<3>(3).copy_from(&er);
        (e, j)
    }

    /// Joint rates (rad/s) that move the TCP at `twist` (linear m/s, angular rad/s, base axes)
    /// at `q`: damped least squares, so that a singular direction gives slow joints, not fast.
    pub fn joint_rates(&mut self, q: &[f64; 7], twist: &Vector6<f64>) -> [f64; 7] {
        let here = self.fk(q);
        let (_, j) = self.error_and_jacobian(q, &here);
        let jjt = j * j.transpose() + Matrix6::identity() * 1e-4;
        let Some(ch) = jjt.cholesky() else {
            return [0.0; 7];
        };
        let dq = j.transpose() * ch.solve(twist);
        let mut out = [0.0; 7];
        out.copy_from_slice(dq.as_slice());
        out
    }

    /// Joint angles that put the TCP at `target`, starting from `seed`, within `[lower, upper]`;
    /// `None` when the iteration does not converge within `max_iter` steps (out of reach, past
    /// a joint limit, or a singular direction it cannot leave).
    pub fn ik(
        &mut self,
        target: &Isometry3<f64>,
        seed: &[f64; 7],
        lower: &[f64; 7],
        upper: &[f64; 7],
        max_iter: usize,
    ) -> Option<[f64; 7]> {
        let mut q = *seed;
        for i in 0..7 {
            q[i] = q[i].clamp(lower[i], upper[i]);
        }
        let mut lambda = 1e-3;
        let (mut e, mut j) = self.error_and_jacobian(&q, target);
        let mut cost = e.norm_squared();
        for _ in 0..max_iter {
            let pos = e.fixed_rows::<3>(0).norm();
            let rot = e.fixed_rows::<3>(3).norm();
            if pos < IK_POS_TOL && rot < IK_ROT_TOL {
                return Some(q);
            }
            let jjt = j * j.transpose() + Matrix6::identity() * (lambda * lambda);
            let Some(ch) = jjt.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let mut dq = j.transpose() * ch.solve(&e);
            let m = dq.amax();
            if m > IK_MAX_STEP {
                dq *= IK_MAX_STEP / m;
            }
            let mut cand = q;
            for i in 0..7 {
                cand[i] = (q[i] + dq[i]).clamp(lower[i], upper[i]);
            }
            let (e2, j2) = self.error_and_jacobian(&cand, target);
            let c2 = e2.norm_squared();
            if c2 < cost {
                q = cand;
                e = e2;
                j = j2;
                cost = c2;
                lambda = (lambda * 0.5).max(1e-6);
            } else {
                lambda = (lambda * 4.0).min(1.0);
                if lambda >= 1.0 && c2 >= cost {
                    // Stuck: a local minimum (out of reach or against a limit).
                    break;
                }
            }
        }
        let pos = e.fixed_rows::<3>(0).norm();
        let rot = e.fixed_rows::<3>(3).norm();
        (pos < IK_POS_TOL * 10.0 && rot < IK_ROT_TOL * 10.0).then_some(q)
    }

    /// [`Kinematics::ik`] from `seed`, then from a few other seeds (the given one with the
    /// elbow and wrist flipped, and the zero pose) when it does not converge.
    pub fn ik_robust(
        &mut self,
        target: &Isometry3<f64>,
        seed: &[f64; 7],
        lower: &[f64; 7],
        upper: &[f64; 7],
    ) -> Option<[f64; 7]> {
        if let Some(q) = self.ik(target, seed, lower, upper, 300) {
            return Some(q);
        }
        let seeds = [
            [0.0, -0.5, 0.0, 0.7, 0.0, 1.2, 0.0],
            [0.0, 0.3, 0.0, 1.2, 0.0, 0.9, 0.0],
            [0.0; 7],
            [
                seed[0], seed[1], seed[2], seed[3], seed[4], -seed[5], seed[6],
            ],
        ];
        for s in seeds {
            if let Some(q) = self.ik(target, &s, lower, upper, 300) {
                return Some(q);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emulator::sim_arm::SimArmConfig;

    #[test]
    fn zero_pose_is_the_controllers_home_pose() {
        let mut k = Kinematics::new();
        let p = pose_of(&k.fk(&[0.0; 7]));
        assert!((p[0] - 206.0).abs() < 0.01 && p[1].abs() < 0.01 && (p[2] - 120.5).abs() < 0.01);
        assert!((p[3].abs() - std::f64::consts::PI).abs() < 1e-4, "{p:?}");
    }

    #[test]
    fn ik_round_trips_fk_with_a_tool_offset() {
        let cfg = SimArmConfig::default();
        let mut k = Kinematics::new();
        k.set_tool(iso_of(&[0.0, 0.0, 172.0, 0.0, 0.0, 0.0]));
        let q = [0.3, -0.2, 0.1, 1.0, -0.2, 1.1, 0.4];
        let target = k.fk(&q);
        let sol = k
            .ik_robust(&target, &cfg.initial_q, &cfg.lower, &cfg.upper)
            .expect("reachable");
        let back = k.fk(&sol);
        assert!((back.translation.vector - target.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&target.rotation) < 1e-5);
    }

    #[test]
    fn out_of_reach_has_no_solution() {
        let cfg = SimArmConfig::default();
        let mut k = Kinematics::new();
        let far = iso_of(&[1500.0, 0.0, 300.0, std::f64::consts::PI, 0.0, 0.0]);
        assert!(
            k.ik_robust(&far, &cfg.initial_q, &cfg.lower, &cfg.upper)
                .is_none()
        );
    }
}
