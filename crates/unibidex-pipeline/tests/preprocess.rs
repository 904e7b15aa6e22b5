//! The preprocessing stage on its own: what it refuses, holds, re-anchors and smooths, through
//! its public API (the samples a device would deliver, tick by tick).

use nalgebra::{Quaternion, Translation3, UnitQuaternion, Vector3};
use unibidex_core::{Arm, ArmSample, Modality, Nanos, Pose, Sample};
use unibidex_pipeline::config::PreprocessConfig;
use unibidex_pipeline::preprocess::Preprocessor;

const DT: f64 = 0.004;

fn tick(k: u64) -> Nanos {
    Nanos(k * 4_000_000)
}

/// Both hands tracked and engaged at `(x, y, z)` (device frame), identity orientation.
fn sample(k: u64, p: [f64; 3]) -> Sample {
    let mut s = Sample {
        stamp: tick(k),
        seq: k + 1,
        ..Sample::default()
    };
    for arm in Arm::BOTH {
        let a: &mut ArmSample = s.arms.get_mut(arm);
        a.pose = Pose::from_parts(
            Translation3::new(p[0], p[1], p[2]),
            UnitQuaternion::identity(),
        );
        a.tracked = true;
        a.engaged = true;
        a.gripper = 0.5;
    }
    s
}

/// A preprocessor without smoothing (the filter passes samples through) unless asked.
fn pre(smooth: bool) -> Preprocessor {
    let mut c = PreprocessConfig::default();
    if !smooth {
        c.one_euro_min_cutoff_hz = 0.0;
    }
    Preprocessor::new(&c, Modality::Vr)
}

fn position(p: &mut Preprocessor, k: u64, s: &Sample, fresh: bool) -> Vector3<f64> {
    p.step(tick(k), s, fresh, DT)
        .arms
        .left
        .pose
        .translation
        .vector
}

#[test]
fn the_first_engaged_sample_anchors_the_virtual_base_and_motion_is_relative_to_it() {
    let mut p = pre(false);
    let out = p.step(tick(0), &sample(0, [0.1, 1.2, -0.3]), true, DT);
    assert!(out.arms.left.engaged && out.arms.left.reanchor);
    assert!(out.arms.left.pose.translation.vector.norm() < 1e-12);
    // 1 cm up in WebXR (y) is 1 cm up for the robot (z).
    let v = position(&mut p, 1, &sample(1, [0.1, 1.21, -0.3]), true);
    assert!((v - Vector3::new(0.0, 0.0, 0.01)).norm() < 1e-9, "{v}");
    assert!(
        !p.step(tick(2), &sample(2, [0.1, 1.21, -0.3]), true, DT)
            .arms
            .left
            .reanchor
    );
}

#[test]
fn non_finite_and_non_unit_samples_are_refused_and_counted() {
    let mut p = pre(false);
    let _ = p.step(tick(0), &sample(0, [0.0, 1.0, 0.0]), true, DT);
    let mut nan = sample(1, [0.0, 1.0, 0.0]);
    nan.arms.left.pose.translation.vector.x = f64::NAN;
    let out = p.step(tick(1), &nan, true, DT);
    assert!(
        out.arms
            .left
            .pose
            .translation
            .vector
            .iter()
            .all(|v| v.is_finite())
    );
    let mut skew = sample(2, [0.0, 1.0, 0.0]);
    skew.arms.right.pose.rotation =
        UnitQuaternion::new_unchecked(Quaternion::new(2.0, 0.0, 0.0, 0.0));
    let _ = p.step(tick(2), &skew, true, DT);
    let st = p.stats();
    assert_eq!(st.rejected_non_finite, 1);
    assert_eq!(st.rejected_quaternion, 1);
}

#[test]
fn a_spike_is_held_and_a_jump_that_persists_is_accepted_with_a_reanchor() {
    let c = PreprocessConfig {
        one_euro_min_cutoff_hz: 0.0,
        ..PreprocessConfig::default()
    };
    let mut p = Preprocessor::new(&c, Modality::Vr);
    let _ = p.step(tick(0), &sample(0, [0.0, 1.0, 0.0]), true, DT);
    // One sample half a metre away: held, the output stays.
    let v = position(&mut p, 1, &sample(1, [0.5, 1.0, 0.0]), true);
    assert!(v.norm() < 1e-12, "{v}");
    assert_eq!(p.stats().spikes_held, 2, "one per arm");
    // It stays there: after `spike_persist_samples` agreeing samples it is taken, re-anchored
    // (the arm does not jump).
    let mut reanchored = false;
    for k in 2..(2 + u64::from(c.spike_persist_samples) + 1) {
        let out = p.step(tick(k), &sample(k, [0.5, 1.0, 0.0]), true, DT);
        reanchored |= out.arms.left.reanchor;
        assert!(out.arms.left.pose.translation.vector.norm() < 1e-9);
    }
    assert!(reanchored);
    assert_eq!(p.stats().jumps_accepted, 2, "one per arm");
}

#[test]
fn out_of_order_samples_are_dropped_and_a_silent_device_drops_out() {
    let mut p = pre(false);
    let _ = p.step(tick(10), &sample(10, [0.0, 1.0, 0.0]), true, DT);
    let old = sample(5, [0.2, 1.0, 0.0]);
    let out = p.step(tick(11), &old, true, DT);
    assert!(!out.fresh);
    assert_eq!(p.stats().out_of_order, 1);
    // No fresh sample for longer than the stale timeout: a dropout, disengaged.
    let timeout_ticks = (PreprocessConfig::default().stale_timeout_s / DT).ceil() as u64 + 2;
    let s = sample(10, [0.0, 1.0, 0.0]);
    let out = p.step(tick(11 + timeout_ticks), &s, false, DT);
    assert!(out.arms.left.dropout && !out.arms.left.engaged);
    assert!(p.stats().dropout_ticks > 0);
    // The device comes back: engaged again, re-anchored where the hand now is.
    let k = 12 + timeout_ticks;
    let out = p.step(tick(k), &sample(k, [0.3, 1.1, 0.0]), true, DT);
    assert!(out.arms.left.engaged && out.arms.left.reanchor);
    assert!(out.arms.left.pose.translation.vector.norm() < 1e-9);
}

#[test]
fn smoothing_lags_a_step_and_converges() {
    let mut p = pre(true);
    let _ = p.step(tick(0), &sample(0, [0.0, 1.0, 0.0]), true, DT);
    // A 1 cm step, kept: the filtered output moves part of the way at once, then converges.
    let first = position(&mut p, 1, &sample(1, [0.0, 1.01, 0.0]), true).z;
    assert!(first > 0.0 && first < 0.01, "{first}");
    let mut last = first;
    for k in 2..500 {
        last = position(&mut p, k, &sample(k, [0.0, 1.01, 0.0]), true).z;
    }
    assert!((last - 0.01).abs() < 1e-4, "{last}");
}

#[test]
fn a_disengaged_hand_is_followed_but_flagged_and_gives_no_joint_increment() {
    let mut p = pre(false);
    let mut s = sample(0, [0.0, 1.0, 0.0]);
    s.arms.left.engaged = false;
    let out = p.step(tick(0), &s, true, DT);
    assert!(!out.arms.left.engaged && !out.arms.left.dropout);
    assert!(out.arms.left.joint_increment.iter().all(|&v| v == 0.0));
    assert!(out.arms.right.engaged);
}
