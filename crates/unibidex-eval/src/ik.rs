//! The operator's own inverse kinematics on the leader-arm model: damped least squares to a tool
//! pose, with a null-space pull toward the posture a person prefers to hold the leader in.

use nalgebra::{Matrix6, SMatrix, Vector6};
use unibidex_core::{JointVec, Pose};
use unibidex_model::{Data, Model, fk_and_jacobian};

/// Solves for leader joints whose tool reaches `target` (leader base frame), starting at `seed`,
/// pulled toward `posture` in the null space. Returns the best configuration found (the person
/// moves the leader toward it even when it does not reach exactly).
pub fn solve_with_posture(
    model: &Model,
    data: &mut Data<7>,
    target: &Pose,
    seed: &JointVec,
    posture: &JointVec,
    posture_gain: f64,
) -> JointVec {
    let joints = model.joints();
    let lower = JointVec::from_fn(|i, _| joints.get(i).map_or(-3.0, |j| j.lower));
    let upper = JointVec::from_fn(|i, _| joints.get(i).map_or(3.0, |j| j.upper));
    let mut q = *seed;
    for _ in 0..60 {
        fk_and_jacobian(model, data, &q);
        let ep = target.translation.vector - data.tip.translation.vector;
        let er = (target.rotation * data.tip.rotation.inverse()).scaled_axis();
        let e = Vector6::new(ep.x, ep.y, ep.z, er.x * 0.3, er.y * 0.3, er.z * 0.3);
        if ep.norm() < 2e-4 && er.norm() < 2e-3 {
            break;
        }
        let mut j: SMatrix<f64, 6, 7> = data.jacobian;
        for r in 3..6 {
            for c in 0..7 {
                j[(r, c)] *= 0.3;
            }
        }
        let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * 1e-3;
        let Some(ch) = jjt.cholesky() else { break };
        let dq_task = j.transpose() * ch.solve(&e);
        // Null-space projection of the posture pull: (I - J⁺J) (posture - q).
        let pull = (posture - q) * posture_gain;
        let jp = j * pull;
        let dq_null = pull - j.transpose() * ch.solve(&jp);
        let step = dq_task * 0.7 + dq_null;
        if !step.iter().all(|v| v.is_finite()) {
            break;
        }
        q += step;
        for i in 0..7 {
            q[i] = q[i].clamp(lower[i] + 0.02, upper[i] - 0.02);
        }
    }
    q
}
