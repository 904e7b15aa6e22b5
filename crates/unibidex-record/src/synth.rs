//! Synthetic cycle records with known, smooth content, for tests, benchmarks and the `synth`
//! example (a stand-in for a control loop).

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use unibidex_core::{Arm, CommandMode, CycleRecord, DOF, Nanos, Pose};

/// Control period of the synthetic loop (250 Hz).
pub const PERIOD_NS: u64 = 4_000_000;
/// Stamp of tick 0.
pub const START_NS: u64 = 1_000_000_000;

/// The synthetic joint angle of `arm`, joint `j`, at time `t` seconds (tick · 4 ms).
pub fn joint(arm: Arm, j: usize, t: f64) -> f64 {
    let a = arm.index() as f64;
    0.3 * (std::f64::consts::TAU * 0.5 * t + j as f64 * 0.3 + a).sin() + 0.1 * j as f64
}

/// The synthetic record of control tick `tick`.
pub fn record(tick: u64) -> CycleRecord {
    let t = tick as f64 * PERIOD_NS as f64 * 1e-9;
    let stamp = Nanos(START_NS + tick * PERIOD_NS);
    let mut r = CycleRecord {
        tick,
        stamp,
        input_fresh: tick.is_multiple_of(2),
        qref_index: Some(((tick / 250) % 10) as u16),
        watchdog: tick % 1000 < 5,
        watchdog_trips: (tick / 1000) as u32,
        inter_arm_distance_m: 0.3 + 0.05 * t.sin(),
        step_ns: 20_000 + tick % 7 * 1000,
        ..CycleRecord::default()
    };
    r.sample.stamp = Nanos(stamp.0.saturating_sub(1_000_000));
    r.sample.seq = tick / 2;
    for arm in Arm::BOTH {
        let side = if arm == Arm::Left { 1.0 } else { -1.0 };
        let a = &mut r.arms[arm];
        for j in 0..DOF {
            a.state.q[j] = joint(arm, j, t);
            a.state.dq[j] = 0.3
                * std::f64::consts::TAU
                * 0.5
                * (std::f64::consts::TAU * 0.5 * t + j as f64 * 0.3).cos();
            a.state.tau[j] = 2.0 + j as f64;
            a.command.position[j] = a.state.q[j] + 0.01;
            a.command.velocity[j] = a.state.dq[j];
            a.haptic.tau_ext[j] = 0.1 * j as f64 * t.cos();
        }
        a.state.stamp = stamp;
        a.state.online = true;
        a.state.gripper = 0.5 + 0.5 * t.sin();
        a.command.mode = CommandMode::JointVelocity;
        a.command.gripper = a.state.gripper;
        a.tool = Pose::from_parts(
            Translation3::new(0.3 + 0.1 * t.sin(), 0.2 * side, 0.4),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.1 * t),
        );
        a.target = a.tool;
        a.engaged = tick % 500 > 10;
        a.ik_residual = 1e-4 * (1.0 + t.sin());
        a.manipulability = 0.08;
        a.tracking_error_m = 1e-3;
        let s = &mut r.sample.arms[arm];
        s.pose = a.tool;
        s.gripper = a.state.gripper;
        s.engaged = a.engaged;
        s.tracked = true;
    }
    r
}
