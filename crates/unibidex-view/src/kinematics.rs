//! What the view computes from the robot model: an arm's capsule chain (the points the page
//! draws link capsules between) and the external force at the tool that explains the estimated
//! external joint torques. Both run on the control thread into preallocated data.

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use unibidex_core::{DOF, JointVec, Pose};
use unibidex_model::{Data, Model};

/// Regularisation of the force solve, N²·m² scale (keeps the solve finite at a singularity).
const FORCE_DAMPING: f64 = 1e-4;

/// World positions of joint origins 1–7 and of the tool from `data` after forward kinematics
/// of an arm based at `base`.
pub(crate) fn chain_points(data: &Data<DOF>, base: &Pose) -> [[f32; 3]; 8] {
    let world = |p: &Isometry3<f64>| {
        let w = base * Point3::from(p.translation.vector);
        [w.x as f32, w.y as f32, w.z as f32]
    };
    let mut out = [[0.0f32; 3]; 8];
    for (o, f) in out.iter_mut().zip(data.joint_frames.iter()) {
        *o = world(f);
    }
    out[7] = world(&data.tip);
    out
}

/// Forward kinematics and the tip Jacobian of `model` at joints `q` into `data`.
pub(crate) fn kinematics(model: &Model, data: &mut Data<DOF>, q: &[f64; DOF]) {
    unibidex_model::fk_and_jacobian(model, data, &JointVec::from(*q));
}

/// The force at the tool, world frame, N, that best explains the external joint torques
/// `tau_ext` (with `data` holding the arm's [`kinematics`]) if the contact is a pure force at
/// the tool centre point: `τ = J_vᵀ f`, solved as `f = (J_v J_vᵀ + λ I)⁻¹ J_v τ`. `None` when
/// it is not finite.
pub(crate) fn tool_force(data: &Data<DOF>, tau_ext: &JointVec, base: &Pose) -> Option<[f32; 3]> {
    let jv = data.jacobian.fixed_rows::<3>(0);
    let a: Matrix3<f64> = jv * jv.transpose() + Matrix3::identity() * FORCE_DAMPING;
    let b: Vector3<f64> = jv * tau_ext;
    let f = a.cholesky()?.solve(&b);
    let w = base.rotation * f;
    w.iter()
        .all(|v| v.is_finite())
        .then(|| [w.x as f32, w.y as f32, w.z as f32])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_force_at_the_tool_is_recovered_from_its_joint_torques() {
        let model = Model::xarm7(&unibidex_model::Xarm7Options::default());
        let mut data = Data::<DOF>::new(&model).expect("data");
        let q = [0.1, -0.4, 0.05, 0.9, 0.0, 1.2, 0.0];
        let base = Pose::translation(0.0, 0.3, 0.0);
        // 10 N pressing down (world −z) and 4 N sideways at the tool.
        let f_world = Vector3::new(0.0, 4.0, -10.0);
        let f_base = base.rotation.inverse() * f_world;
        kinematics(&model, &mut data, &q);
        let tau = data.jacobian.fixed_rows::<3>(0).transpose() * f_base;
        let got = tool_force(&data, &tau, &base).expect("finite");
        for k in 0..3 {
            assert!((f64::from(got[k]) - f_world[k]).abs() < 0.05, "{got:?}");
        }
        // No torque, no force.
        let zero = tool_force(&data, &JointVec::zeros(), &base).expect("finite");
        assert_eq!(zero, [0.0; 3]);
    }
}
