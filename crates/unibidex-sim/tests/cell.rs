//! Behaviour of the simulated cell against independent references: the project's robot model
//! (FK, Jacobian, gravity) and the commanded motion.

mod common;

use common::*;
use nalgebra::{Isometry3, Translation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unibidex_core::{Arm, Bimanual, CommandMode, JointCommand, JointVec};
use unibidex_hal::BimanualFollower;
use unibidex_model::{Data, Model, Xarm7Options, Xarm7Tip, fk_and_jacobian, forward_kinematics};
use unibidex_sim::{ObjectSpec, SimCell, SimConfig};

/// A random configuration inside the limits (J2/J4/J6 kept away from their stops).
fn random_q(rng: &mut ChaCha8Rng) -> JointVec {
    JointVec::from_fn(|i, _| match i {
        1 => rng.random_range(-1.5..1.5),
        3 => rng.random_range(0.2..2.5),
        5 => rng.random_range(-1.2..2.5),
        _ => rng.random_range(-2.5..2.5),
    })
}

#[test]
fn flange_and_tcp_poses_match_the_model_fk() {
    let mut cell = SimCell::new(free_space_config()).expect("cell");
    let flange_model = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Flange,
        gripper_payload: true,
    });
    let tcp = tcp_model();
    let mut df = Data::<7>::new(&flange_model).expect("data");
    let mut dt = Data::<7>::new(&tcp).expect("data");
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst = (0.0f64, 0.0f64);
    for _ in 0..40 {
        for arm in Arm::BOTH {
            let q = random_q(&mut rng);
            cell.reset_joints(arm, &q).expect("reset");
            let base = cell.base_pose(arm);
            forward_kinematics(&flange_model, &mut df, &q);
            forward_kinematics(&tcp, &mut dt, &q);
            for (sim, model) in [
                (cell.flange_pose(arm), base * df.tip),
                (cell.tool_pose(arm), base * dt.tip),
            ] {
                let dp = (sim.translation.vector - model.translation.vector).norm();
                let dr = (sim.rotation.inverse() * model.rotation).angle();
                worst = (worst.0.max(dp), worst.1.max(dr));
            }
        }
    }
    println!(
        "worst FK difference: {:.2e} m, {:.2e} rad",
        worst.0, worst.1
    );
    assert!(worst.0 < 1e-3, "position difference {} m", worst.0);
    assert!(worst.1 < 1e-3, "rotation difference {} rad", worst.1);
}

#[test]
fn velocity_commands_are_tracked() {
    let mut cell = SimCell::new(SimConfig::default()).expect("cell");
    let q0 = Bimanual::from_fn(|a| cell.joint_positions(a));
    let mut integral = q0;
    let mut worst = 0.0f64;
    let mut worst_dq = 0.0f64;
    let amp = JointVec::from_column_slice(&[0.4, 0.3, 0.5, 0.4, 0.8, 0.6, 1.0]);
    for k in 0..500 {
        let t = k as f64 * 0.004;
        let mut cmd = Bimanual::splat(JointCommand::default());
        for arm in Arm::BOTH {
            let sign = if arm == Arm::Left { 1.0 } else { -1.0 };
            cmd[arm].velocity = amp * (sign * (std::f64::consts::TAU * 0.5 * t).sin());
        }
        cell.command(&cmd).expect("command");
        cell.advance(0.004);
        for arm in Arm::BOTH {
            integral[arm] += cmd[arm].velocity * 0.004;
            let e = (cell.joint_positions(arm) - integral[arm]).amax();
            worst = worst.max(e);
            if k > 25 {
                let ev = (cell.joint_velocities(arm) - cmd[arm].velocity).amax();
                worst_dq = worst_dq.max(ev);
            }
        }
    }
    println!(
        "velocity mode: worst position error {worst:.2e} rad, velocity error {worst_dq:.3} rad/s"
    );
    assert!(worst < 5e-3, "position error {worst}");
    assert!(worst_dq < 0.1, "velocity error {worst_dq}");
}

#[test]
fn servo_targets_are_tracked() {
    let mut cell = SimCell::new(SimConfig::default()).expect("cell");
    let q0 = cell.joint_positions(Arm::Right);
    let amp = JointVec::from_column_slice(&[0.3, 0.2, 0.3, 0.3, 0.5, 0.4, 0.8]);
    let mut worst = 0.0f64;
    let mut target = q0;
    for k in 0..500 {
        let t = (k + 1) as f64 * 0.004;
        target = q0 + amp * (1.0 - (std::f64::consts::TAU * 0.5 * t).cos());
        let mut cmd = Bimanual::splat(JointCommand::hold());
        cmd.right = JointCommand {
            mode: CommandMode::ServoJoint,
            position: target,
            ..JointCommand::default()
        };
        cell.command(&cmd).expect("command");
        cell.advance(0.004);
        worst = worst.max((cell.joint_positions(Arm::Right) - target).amax());
    }
    hold_servo(&mut cell, Arm::Right, &target, 0.5);
    let final_err = (cell.joint_positions(Arm::Right) - target).amax();
    println!("servo mode: worst lag {worst:.2e} rad, settled error {final_err:.2e} rad");
    assert!(worst < 0.02, "servo lag {worst}");
    assert!(final_err < 1e-3, "settled error {final_err}");
}

fn hold_servo(cell: &mut SimCell, arm: Arm, q: &JointVec, secs: f64) {
    for _ in 0..(secs / 0.004) as usize {
        let mut cmd = Bimanual::splat(JointCommand::hold());
        cmd[arm] = JointCommand {
            mode: CommandMode::ServoJoint,
            position: *q,
            ..JointCommand::default()
        };
        cell.command(&cmd).expect("command");
        cell.advance(0.004);
    }
}

#[test]
fn joint_speed_is_limited_to_pi_rad_per_s() {
    let mut cell = SimCell::new(free_space_config()).expect("cell");
    let mut cmd = Bimanual::splat(JointCommand::hold());
    cmd.left = JointCommand {
        mode: CommandMode::JointVelocity,
        velocity: JointVec::from_column_slice(&[10.0, 0.0, -8.0, 0.0, 6.0, 0.0, -20.0]),
        ..JointCommand::default()
    };
    let mut peak = 0.0f64;
    for _ in 0..100 {
        cell.command(&cmd).expect("command");
        cell.advance(0.004);
        peak = peak.max(cell.joint_velocities(Arm::Left).amax());
    }
    let pi = std::f64::consts::PI;
    let speed = cell.joint_velocities(Arm::Left);
    println!(
        "peak speed {peak:.4} rad/s, final speeds {:?}",
        speed.transpose()
    );
    assert!(peak < pi * 1.03, "peak {peak}");
    for (i, sign) in [(0, 1.0), (2, -1.0), (4, 1.0), (6, -1.0)] {
        assert!(
            (speed[i] - sign * pi).abs() < 0.03 * pi,
            "joint {i} speed {}",
            speed[i]
        );
    }
    assert!(cell.counters().velocity_limit_hits.left >= 400);
}

#[test]
fn joint_position_limits_are_enforced() {
    let mut cell = SimCell::new(free_space_config()).expect("cell");
    let upper6 = cell.arm_spec().upper[5];
    let lower4 = cell.arm_spec().lower[3];
    let mut cmd = Bimanual::splat(JointCommand::hold());
    let mut v = JointVec::zeros();
    v[5] = 2.0; // joint 6 toward its upper stop (π)
    cmd.left = JointCommand {
        mode: CommandMode::JointVelocity,
        velocity: v,
        ..JointCommand::default()
    };
    let mut q = JointVec::zeros();
    q[3] = -1.0; // joint 4 below its lower limit: the servo target is clamped
    cmd.right = JointCommand {
        mode: CommandMode::ServoJoint,
        position: cell.joint_positions(Arm::Right) + q * 3.0,
        ..JointCommand::default()
    };
    let mut max6 = f64::MIN;
    let mut min4 = f64::MAX;
    for _ in 0..500 {
        cell.command(&cmd).expect("command");
        cell.advance(0.004);
        max6 = max6.max(cell.joint_positions(Arm::Left)[5]);
        min4 = min4.min(cell.joint_positions(Arm::Right)[3]);
    }
    println!(
        "joint 6 peak {max6:.4} (limit {upper6:.4}), joint 4 low {min4:.4} (limit {lower4:.4})"
    );
    // The reference stops at the limit; the mechanical stop sits 2 mrad beyond it.
    assert!(
        max6 <= upper6 + 3e-3 && max6 > upper6 - 5e-3,
        "joint 6 {max6}"
    );
    assert!(
        min4 >= lower4 - 3e-3 && min4 < lower4 + 5e-3,
        "joint 4 {min4}"
    );
    assert!(cell.counters().position_limit_hits.left > 0);
    assert!(cell.counters().position_limit_hits.right > 0);
}

#[test]
fn torque_at_rest_is_the_model_gravity_torque() {
    let mut cell = SimCell::new(free_space_config()).expect("cell");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut worst_rel = 0.0f64;
    for _ in 0..6 {
        for arm in Arm::BOTH {
            let q = random_q(&mut rng);
            cell.reset_joints(arm, &q).expect("reset");
        }
        hold_for(&mut cell, 0.4);
        let st = read(&mut cell);
        for arm in Arm::BOTH {
            let q = cell.joint_positions(arm);
            let g = cell.model_gravity(arm, &q);
            let tau = st[arm].tau;
            for i in 0..7 {
                let err = (tau[i] - g[i]).abs();
                assert!(
                    err < 0.02 * g[i].abs() + 0.05,
                    "joint {i}: tau {} vs g {} at {:?}",
                    tau[i],
                    g[i],
                    q.transpose()
                );
                if g[i].abs() > 1.0 {
                    worst_rel = worst_rel.max(err / g[i].abs());
                }
            }
        }
    }
    println!(
        "torque at rest: worst relative error {:.3} %",
        worst_rel * 100.0
    );
}

#[test]
fn external_flange_force_shows_up_as_minus_j_transpose_f() {
    let mut cell = SimCell::new(free_space_config()).expect("cell");
    let model = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Flange,
        gripper_payload: true,
    });
    let mut data = Data::<7>::new(&model).expect("data");
    let q = JointVec::from_column_slice(&[0.3, 0.2, -0.4, 1.1, 0.5, 0.9, -0.3]);
    cell.reset_joints(Arm::Left, &q).expect("reset");
    let f_world = Vector3::new(6.0, -4.0, -12.0);
    cell.set_flange_force(Arm::Left, Some(f_world));
    hold_for(&mut cell, 1.0);
    let st = read(&mut cell);
    let qm = cell.joint_positions(Arm::Left);
    let g = cell.model_gravity(Arm::Left, &qm);
    fk_and_jacobian(&model, &mut data, &qm);
    let f_base = cell.base_pose(Arm::Left).rotation.inverse() * f_world;
    let jv = data.jacobian.fixed_rows::<3>(0);
    let expected = -(jv.transpose() * f_base);
    let measured = st.left.tau - g;
    println!(
        "tau - g = {:?}\n-J^T f  = {:?}",
        measured.transpose(),
        expected.transpose()
    );
    for i in 0..7 {
        let err = (measured[i] - expected[i]).abs();
        assert!(
            err < 0.03 * expected[i].abs() + 0.05,
            "joint {i}: {} vs {}",
            measured[i],
            expected[i]
        );
    }
    // Removing the force returns the torque to g(q).
    cell.set_flange_force(Arm::Left, None);
    hold_for(&mut cell, 0.5);
    let st = read(&mut cell);
    let qm = cell.joint_positions(Arm::Left);
    let g = cell.model_gravity(Arm::Left, &qm);
    assert!((st.left.tau - g).amax() < 0.05);
}

#[test]
fn gripper_grasps_lifts_carries_and_releases_a_box() {
    let mut cfg = SimConfig::default();
    cfg.noise.tau = 0.0;
    let mut cell = SimCell::new(cfg).expect("cell");
    let arm = Arm::Left;
    let base = cell.base_pose(arm);
    let half = 0.02;
    let box_world = Isometry3::translation(0.45, 0.30, half + 0.0005);
    let item = cell
        .add_object(ObjectSpec::cuboid("cube", [half; 3], box_world, 0.1))
        .expect("object");
    let tcp = tcp_model();
    let pose_at = |x: f64, y: f64, z: f64| {
        base.inverse() * Isometry3::from_parts(Translation3::new(x, y, z), down(0.0))
    };
    let seed = cell.joint_positions(arm);
    let above = ik(&tcp, &pose_at(0.45, 0.30, 0.15), &seed).expect("ik above");
    let grasp = ik(&tcp, &pose_at(0.45, 0.30, half), &above).expect("ik grasp");
    let carry = ik(&tcp, &pose_at(0.40, 0.10, 0.20), &above).expect("ik carry");
    let drop = ik(&tcp, &pose_at(0.40, 0.10, 0.10), &carry).expect("ik drop");

    hold_for(&mut cell, 0.3); // let the cube settle
    servo_to(&mut cell, arm, &above, 0.0, 1.0, 0.2);
    servo_to(&mut cell, arm, &grasp, 0.0, 0.8, 0.3);
    servo_to(&mut cell, arm, &grasp, 1.0, 0.6, 0.3); // close
    let gap = cell.gripper_gap(arm);
    let st = read(&mut cell);
    println!(
        "closed on the cube: gap {gap:.4} m, reported closure {:.3}",
        st.left.gripper
    );
    assert!((gap - 2.0 * half).abs() < 3e-3, "gap {gap}");
    assert_eq!(cell.held_object(arm), Some(item));

    servo_to(&mut cell, arm, &above, 1.0, 0.8, 0.2); // lift
    let lifted = cell.object_pose(item).expect("pose");
    println!("lifted cube to z = {:.4}", lifted.translation.z);
    assert!(
        lifted.translation.z > 0.10,
        "cube z {}",
        lifted.translation.z
    );
    servo_to(&mut cell, arm, &carry, 1.0, 1.0, 0.2); // carry
    let carried = cell.object_pose(item).expect("pose");
    let tool = cell.tool_pose(arm);
    println!(
        "carried cube to {:?}, tool at {:?}",
        carried.translation.vector.transpose(),
        tool.translation.vector.transpose()
    );
    assert!((carried.translation.vector - tool.translation.vector).norm() < 0.02);
    assert_eq!(cell.held_object(arm), Some(item));

    servo_to(&mut cell, arm, &drop, 1.0, 0.5, 0.1);
    servo_to(&mut cell, arm, &drop, 0.0, 0.5, 0.0); // release
    servo_to(&mut cell, arm, &carry, 0.0, 0.5, 0.5); // move away
    let dropped = cell.object_pose(item).expect("pose");
    println!(
        "released cube rests at {:?}",
        dropped.translation.vector.transpose()
    );
    assert!(
        (dropped.translation.z - half).abs() < 5e-3,
        "z {}",
        dropped.translation.z
    );
    assert!((dropped.translation.y - 0.10).abs() < 0.03);
    assert_eq!(cell.held_object(arm), None);
    let st = read(&mut cell);
    assert!(
        st.left.gripper < 0.02,
        "open gripper reports {}",
        st.left.gripper
    );
}

fn run_session(seed: u64) -> Vec<u64> {
    let mut cfg = SimConfig {
        seed,
        ..SimConfig::default()
    };
    cfg.noise.q = 1e-4;
    cfg.noise.dq = 1e-3;
    cfg.noise.tau = 0.05;
    let mut cell = SimCell::new(cfg).expect("cell");
    cell.add_object(ObjectSpec::cuboid(
        "cube",
        [0.02; 3],
        Isometry3::translation(0.45, -0.3, 0.0205),
        0.1,
    ))
    .expect("object");
    let mut bits = Vec::new();
    let mut st = Bimanual::default();
    for k in 0..200 {
        let t = k as f64 * 0.004;
        let mut cmd = Bimanual::splat(JointCommand::default());
        cmd.left.velocity = JointVec::repeat(0.3 * (3.0 * t).sin());
        cmd.right.velocity = JointVec::repeat(-0.2 * (2.0 * t).cos());
        cmd.right.gripper = (t * 2.0).min(1.0);
        cell.command(&cmd).expect("command");
        cell.advance(0.004);
        cell.read(&mut st).expect("read");
        for arm in Arm::BOTH {
            let s: &unibidex_core::FollowerState = &st[arm];
            bits.extend(
                s.q.iter()
                    .chain(s.dq.iter())
                    .chain(s.tau.iter())
                    .map(|v| v.to_bits()),
            );
            bits.push(s.gripper.to_bits());
        }
    }
    bits
}

#[test]
fn same_seed_and_commands_give_bit_identical_states() {
    let a = run_session(42);
    let b = run_session(42);
    assert_eq!(a, b);
    let c = run_session(43);
    assert_ne!(a, c, "a different seed changes the noise");
}

#[test]
fn arms_touching_each_other_is_detected() {
    let mut cfg = SimConfig::default();
    cfg.noise.tau = 0.0;
    let mut cell = SimCell::new(cfg).expect("cell");
    assert!(!cell.arms_in_contact());
    let ql = cell.joint_positions(Arm::Left);
    let qr = cell.joint_positions(Arm::Right);
    let mut touched = false;
    for k in 1..=400 {
        let s = (k as f64 / 400.0).min(1.0);
        let mut cmd = Bimanual::splat(JointCommand::hold());
        let mut tl = ql;
        tl[0] = -1.2 * s;
        let mut tr = qr;
        tr[0] = 1.2 * s;
        cmd.left = JointCommand {
            mode: CommandMode::ServoJoint,
            position: tl,
            ..JointCommand::default()
        };
        cmd.right = JointCommand {
            mode: CommandMode::ServoJoint,
            position: tr,
            ..JointCommand::default()
        };
        cell.command(&cmd).expect("command");
        cell.advance(0.004);
        if cell.arms_in_contact() {
            touched = true;
            break;
        }
    }
    println!(
        "contact ticks {}, pairs {}",
        cell.counters().inter_arm_contact_ticks,
        cell.contacts().inter_arm_pairs
    );
    assert!(
        touched,
        "sweeping the arms into each other must register contact"
    );
}

#[test]
fn non_finite_commands_are_rejected_and_the_arm_holds() {
    let mut cell = SimCell::new(SimConfig::default()).expect("cell");
    let q0 = cell.joint_positions(Arm::Left);
    let mut cmd = Bimanual::splat(JointCommand::default());
    cmd.left.velocity[2] = f64::NAN;
    cmd.right.velocity[0] = 0.1;
    assert!(cell.command(&cmd).is_err());
    for _ in 0..50 {
        cell.advance(0.004);
    }
    assert!((cell.joint_positions(Arm::Left) - q0).amax() < 1e-4);
    assert_eq!(cell.counters().rejected_commands, 1);
    // Bad time steps are ignored rather than corrupting the state.
    let t = cell.time();
    cell.advance(f64::NAN);
    cell.advance(-1.0);
    assert_eq!(cell.time(), t);
    // A huge step is cut short (never integrated with a longer step than configured).
    cell.advance(1e12);
    assert!(
        cell.time() - t <= 5.0 + 1e-9,
        "advanced {}",
        cell.time() - t
    );
    let st = read(&mut cell);
    assert!(
        st.left
            .q
            .iter()
            .chain(st.right.tau.iter())
            .all(|v| v.is_finite())
    );
    assert!((cell.joint_positions(Arm::Left) - q0).amax() < 1e-3);
    // Absurd test forces are capped rather than blowing the simulation up.
    cell.set_flange_force(Arm::Right, Some(Vector3::new(0.0, 0.0, 1e12)));
    cell.advance(0.004);
    assert!(read(&mut cell).right.q.iter().all(|v| v.is_finite()));
}

#[test]
fn config_round_trips_and_rejects_unknown_fields() {
    let cfg = SimConfig::default();
    let json = serde_json::to_string(&cfg).expect("serialize");
    let back: SimConfig = serde_json::from_str(&json).expect("deserialize");
    assert_eq!(cfg, back);
    let partial: SimConfig = serde_json::from_str(r#"{"seed": 9, "noise": {"tau": 0.1}}"#)
        .expect("partial config uses defaults");
    assert_eq!(partial.seed, 9);
    assert_eq!(partial.noise.tau, 0.1);
    assert_eq!(partial.noise.q, cfg.noise.q);
    assert!(serde_json::from_str::<SimConfig>(r#"{"sede": 9}"#).is_err());
    assert!(serde_json::from_str::<SimConfig>(r#"{"noise": {"torque": 1}}"#).is_err());
    let mut bad = SimConfig::default();
    bad.physics.substep = f64::NAN;
    assert!(SimCell::new(bad).is_err());
    let mut bad = SimConfig::default();
    bad.home.left[3] = 5.0; // beyond joint 4's upper limit
    assert!(SimCell::new(bad).is_err());
}

#[test]
fn pressing_the_tool_on_the_table_shows_up_as_minus_j_transpose_f() {
    let mut cfg = SimConfig::default();
    cfg.noise.tau = 0.0;
    let mut cell = SimCell::new(cfg).expect("cell");
    let arm = Arm::Left;
    let base = cell.base_pose(arm);
    let tcp = tcp_model();
    let pose_at = |z: f64| {
        base.inverse() * Isometry3::from_parts(Translation3::new(0.45, 0.30, z), down(0.0))
    };
    let seed = cell.joint_positions(arm);
    let above = ik(&tcp, &pose_at(0.05), &seed).expect("ik above");
    // The finger tips reach 5 mm past the TCP: aim them 4 mm into the table.
    let press = ik(&tcp, &pose_at(0.001), &above).expect("ik press");
    servo_to(&mut cell, arm, &above, 1.0, 1.0, 0.2);
    servo_to(&mut cell, arm, &press, 1.0, 0.5, 0.8);
    let st = read(&mut cell);
    let q = cell.joint_positions(arm);
    let g = cell.model_gravity(arm, &q);
    let mut data = Data::<7>::new(&tcp).expect("data");
    fk_and_jacobian(&tcp, &mut data, &q);
    // Least-squares wrench w at the TCP (base frame) with tau - g = -J^T w.
    let j = data.jacobian;
    let rhs = -(st.left.tau - g);
    let jjt = j * j.transpose();
    let w = jjt.try_inverse().expect("regular") * (j * rhs);
    let residual = (j.transpose() * w - rhs).norm();
    let f_contact = Vector3::from(cell.contacts().environment_normal_force[arm]);
    let f_contact_base = base.rotation.inverse() * f_contact;
    println!(
        "wrench from torques {:?}, table normal force {:?}, residual {residual:.3} N·m",
        w.transpose(),
        f_contact_base.transpose()
    );
    assert!(f_contact_base.z > 5.0, "the tool must press on the table");
    assert!(
        (w[2] - f_contact_base.z).abs() < 0.05 * f_contact_base.z + 0.5,
        "vertical force from torques {} vs contact {}",
        w[2],
        f_contact_base.z
    );
    assert!(residual < 0.05 * rhs.norm() + 0.05);
}
