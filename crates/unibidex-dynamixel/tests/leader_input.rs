//! The GELLO leader input end to end on two emulated arms: reader threads, mapping, FK,
//! health, haptic goal currents.

use std::time::{Duration, Instant};
use unibidex_core::{Arm, Bimanual, HapticCue, JointVec, Modality, Nanos, Sample};
use unibidex_dynamixel::calib;
use unibidex_dynamixel::control_table::XL330_M288;
use unibidex_dynamixel::emulator::{Faults, Motion, motion::WORK_POSE};
use unibidex_dynamixel::{HapticMode, LeaderInput};
use unibidex_hal::{HapticOutput, InputDevice, Poll};
use unibidex_model::xarm7_tool_pose;

fn poll_fresh(li: &mut LeaderInput, out: &mut Sample) {
    let t = Instant::now();
    loop {
        if li.poll(Nanos::ZERO, out) == Poll::Fresh {
            return;
        }
        assert!(t.elapsed() < Duration::from_secs(2), "no fresh sample");
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn settle(li: &mut LeaderInput, out: &mut Sample, d: Duration) {
    let t = Instant::now();
    while t.elapsed() < d {
        let _ = li.poll(Nanos::ZERO, out);
        std::thread::sleep(Duration::from_millis(1));
    }
    poll_fresh(li, out);
}

#[test]
fn emulated_leaders_track_the_operator_with_fk_health_and_haptics() {
    let mut li = LeaderInput::emulated(11).expect("builds");
    assert_eq!(li.modality(), Modality::Lf);
    let h = li.emulator_handles().expect("emulated").clone();
    let mut q = WORK_POSE;
    q[0] = 0.4;
    q[2] = -0.3;
    for arm in Arm::BOTH {
        h[arm].set_motion(Motion::Hold { q, gripper: 0.5 });
    }
    let mut out = Sample::default();
    settle(&mut li, &mut out, Duration::from_millis(50));
    for arm in Arm::BOTH {
        let a = &out.arms[arm];
        let joints = a.joints.expect("leader gives joints");
        for j in 0..7 {
            // The assembly errors (≤ 2°) stay in the mapping, as on a real GELLO.
            assert!(
                (joints[j] - q[j]).abs() < 2.5f64.to_radians(),
                "{arm:?} joint {j}: {} vs {}",
                joints[j],
                q[j]
            );
        }
        assert!((a.gripper - 0.5).abs() < 0.05, "{}", a.gripper);
        assert!(a.engaged && a.tracked);
        let mut qa = [0.0; 7];
        qa.copy_from_slice(joints.as_slice());
        let pose = xarm7_tool_pose(&qa).expect("fk");
        assert!((a.pose.translation.vector - pose.translation.vector).norm() < 1e-12);
    }
    assert!(out.seq > 0);

    // Both arms read concurrently (paced to ≤ 1 kHz; the ≥ 500 Hz free-running rate is measured
    // by the `sync_read` benchmark). A loose bound keeps this stable on a loaded machine.
    let c0 = li.cycles();
    std::thread::sleep(Duration::from_millis(500));
    let c1 = li.cycles();
    for arm in Arm::BOTH {
        let rate = (c1[arm] - c0[arm]) as f64 / 0.5;
        assert!(
            rate > 250.0 && rate < 1100.0,
            "{arm:?} reads at {rate:.0} Hz"
        );
    }

    // A servo that stops answering makes only its arm unhealthy; it recovers.
    h.left.set_faults(Faults {
        silent: vec![3],
        ..Faults::default()
    });
    settle(&mut li, &mut out, Duration::from_millis(60));
    assert!(!out.arms.left.engaged && !out.arms.left.tracked);
    assert!(out.arms.right.engaged);
    let err = li.shared(Arm::Left).last_error().expect("an error is kept");
    assert!(err.contains("servo 3"), "{err}");
    h.left.set_faults(Faults::default());
    settle(&mut li, &mut out, Duration::from_millis(60));
    assert!(out.arms.left.engaged);

    // Haptics: joint torques become goal currents in current mode, within the bound (0.8 of the
    // Current Limit, 1400 mA, by default).
    let mut hap = li.haptics(HapticMode::Current);
    let mut cue = Bimanual::<HapticCue>::default();
    cue.left.leader_torque = JointVec::from_element(0.1);
    cue.right.leader_torque = JointVec::from_element(-100.0);
    hap.render(&cue);
    settle(&mut li, &mut out, Duration::from_millis(60));
    let left = li.shared(Arm::Left);
    let (r, _) = left.reading();
    for j in 0..7 {
        let want = XL330_M288.torque_to_current_units(0.1 * left.signs[j], 1400);
        assert_eq!(r.current[j], want, "joint {j}");
        assert_eq!(hap.last_currents(Arm::Left)[j], want);
    }
    let (r, _) = li.shared(Arm::Right).reading();
    assert!(
        r.current.iter().all(|c| c.unsigned_abs() == 1400),
        "{:?}",
        r.current
    );
    hap.silence();
    settle(&mut li, &mut out, Duration::from_millis(60));
    let (r, _) = li.shared(Arm::Left).reading();
    assert!(r.current.iter().all(|c| *c == 0));

    // The teleop start's check passes only in the check pose.
    assert!(li.verify_check_pose().is_err());
    for arm in Arm::BOTH {
        h[arm].set_motion(Motion::Hold {
            q: calib::CHECK_POSE,
            gripper: 1.0,
        });
    }
    settle(&mut li, &mut out, Duration::from_millis(60));
    li.verify_check_pose().expect("check pose matches");
}

#[test]
fn poll_is_stale_without_new_data_and_never_blocks() {
    let mut li = LeaderInput::emulated(2).expect("builds");
    // Right after opening, the check waits for the first reading (the scripted operator is not
    // in the check pose, so it refuses, naming a joint).
    let e = li.verify_check_pose().expect_err("not in the check pose");
    assert!(e.to_string().contains("joint"), "{e}");
    let mut out = Sample::default();
    poll_fresh(&mut li, &mut out);
    let t = Instant::now();
    let mut stale = 0;
    for _ in 0..1000 {
        if li.poll(Nanos::ZERO, &mut out) == Poll::Stale {
            stale += 1;
        }
    }
    assert!(t.elapsed() < Duration::from_millis(50));
    assert!(stale > 900);
}
