//! Helpers shared by the simulator tests: a reference IK on the project's model, and scripted
//! motions.

#![allow(dead_code)]

use nalgebra::{Isometry3, Matrix6, SMatrix, UnitQuaternion, Vector3, Vector6};
use unibidex_core::{Arm, Bimanual, CommandMode, FollowerState, JointCommand, JointVec};
use unibidex_hal::BimanualFollower;
use unibidex_model::{Data, Model, Xarm7Options, Xarm7Tip, fk_and_jacobian};
use unibidex_sim::{SimCell, SimConfig};

/// The TCP model of the simulated arm (gripper payload, TCP tip).
pub fn tcp_model() -> Model {
    Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Tcp,
        gripper_payload: true,
    })
}

/// A tool-down orientation (tool z along world −z), rotated by `yaw` about world z.
pub fn down(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

/// Damped least-squares IK of the TCP to `target` (arm base frame), from `seed`.
pub fn ik(model: &Model, target: &Isometry3<f64>, seed: &JointVec) -> Option<JointVec> {
    let mut data = Data::<7>::new(model).ok()?;
    let mut q = *seed;
    let lower = JointVec::from_fn(|i, _| model.joints()[i].lower);
    let upper = JointVec::from_fn(|i, _| model.joints()[i].upper);
    for _ in 0..500 {
        fk_and_jacobian(model, &mut data, &q);
        let p = data.tip.translation.vector;
        let r = data.tip.rotation;
        let ep = target.translation.vector - p;
        let er = (target.rotation * r.inverse()).scaled_axis();
        let e = Vector6::new(ep.x, ep.y, ep.z, er.x, er.y, er.z);
        if ep.norm() < 1e-5 && er.norm() < 1e-4 {
            return Some(q);
        }
        let j: SMatrix<f64, 6, 7> = data.jacobian;
        let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * 1e-4;
        let dq = j.transpose() * jjt.cholesky()?.solve(&e);
        q += dq * 0.5;
        for i in 0..7 {
            q[i] = q[i].clamp(lower[i], upper[i]);
        }
    }
    None
}

/// Drives `arm` with servo targets linearly interpolated from the current reference to `goal`
/// over `secs` (then holds for `settle` s), other arm holding. Gripper command as given.
pub fn servo_to(
    cell: &mut SimCell,
    arm: Arm,
    goal: &JointVec,
    gripper: f64,
    secs: f64,
    settle: f64,
) {
    let start = cell.joint_reference(arm);
    let n = (secs / 0.004).ceil() as usize;
    let m = (settle / 0.004).ceil() as usize;
    let other = arm_other(arm);
    for k in 1..=(n + m) {
        let s = (k.min(n) as f64 / n.max(1) as f64).clamp(0.0, 1.0);
        let s = s * s * (3.0 - 2.0 * s);
        let mut cmd = Bimanual::splat(JointCommand::hold());
        cmd[arm] = JointCommand {
            mode: CommandMode::ServoJoint,
            position: start + (goal - start) * s,
            gripper,
            ..JointCommand::default()
        };
        cmd[other].gripper = 0.0;
        cell.command(&cmd).expect("finite command");
        cell.advance(0.004);
    }
}

/// The other arm.
pub fn arm_other(arm: Arm) -> Arm {
    match arm {
        Arm::Left => Arm::Right,
        Arm::Right => Arm::Left,
    }
}

/// Holds both arms for `secs`.
pub fn hold_for(cell: &mut SimCell, secs: f64) {
    let cmd = Bimanual::splat(JointCommand::hold());
    for _ in 0..(secs / 0.004).ceil() as usize {
        cell.command(&cmd).expect("hold");
        cell.advance(0.004);
    }
}

/// A cell without the table and with the arms far apart, noise off: nothing but gravity acts.
pub fn free_space_config() -> SimConfig {
    let mut cfg = SimConfig::default();
    cfg.table.enabled = false;
    cfg.mounts.left.position = [0.0, 1.5, 0.0];
    cfg.mounts.right.position = [0.0, -1.5, 0.0];
    cfg.noise.tau = 0.0;
    cfg
}

/// Reads the state.
pub fn read(cell: &mut SimCell) -> Bimanual<FollowerState> {
    let mut st = Bimanual::<FollowerState>::default();
    cell.read(&mut st).expect("read");
    st
}
