//! The external-torque estimate against the simulator's truth: the simulated cell's measured
//! joint torques (servo torque, with the arm's own inertia, Coriolis forces and gravity, and the
//! default 0.05 N·m measurement noise) fed to the haptics stage; the arms in free space, a known
//! force applied at the flange.

use nalgebra::Vector3;
use unibidex_core::{Arm, Bimanual, JointVec};
use unibidex_eval::haptics::{DT, drive, identify_friction};
use unibidex_model::{Data, Model, Xarm7Options, Xarm7Tip, fk_and_jacobian};
use unibidex_pipeline::HapticsEstimator;
use unibidex_pipeline::config::{HapticsConfig, SafetyConfig};
use unibidex_pipeline::haptics::Haptics;
use unibidex_sim::{SimCell, SimConfig};

const HOME: [f64; 7] = [0.0, -0.3, 0.0, 1.0, 0.0, 1.3, 0.0];

/// A cell without the table, the arms far apart: nothing touches them.
fn free_space(seed: u64) -> SimCell {
    let mut cfg = SimConfig::default();
    cfg.table.enabled = false;
    cfg.mounts.left.position = [0.0, 1.5, 0.0];
    cfg.mounts.right.position = [0.0, -1.5, 0.0];
    cfg.gripper.enabled = true;
    cfg.home = Bimanual::splat(HOME);
    cfg.seed = seed;
    SimCell::new(cfg).expect("cell")
}

/// The pipeline's follower model: TCP tip, gripper payload.
fn tcp_model() -> Model {
    Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Tcp,
        gripper_payload: true,
    })
}

/// A haptics stage whose friction and offsets were identified on its own cell first (a separate
/// sweep, not the test motion).
fn identified() -> Haptics {
    let mut cell = free_space(11);
    let mut h = Haptics::new(&HapticsConfig::default(), DT, &tcp_model()).expect("haptics");
    let fit = identify_friction(&mut cell, Arm::Left, &mut h, JointVec::from(HOME), 20.0)
        .expect("identification");
    println!(
        "identified: Coulomb {:.3?} N·m, viscous {:.3?} N·m·s/rad, offset {:.3?} N·m; fit \
         residual RMS {:.3?} N·m (before {:.3?})",
        fit.friction.coulomb.as_slice(),
        fit.friction.viscous.as_slice(),
        fit.offset.as_slice(),
        fit.rms_after.as_slice(),
        fit.rms_before.as_slice()
    );
    h.apply_fit(&fit);
    h
}

/// `−Jᵀ f` for a force `f` (arm base frame) at the flange origin: what the estimate should
/// report (the motors' torque against the force).
fn expected_torque(q: &JointVec, f: &Vector3<f64>) -> JointVec {
    let flange = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Flange,
        gripper_payload: true,
    });
    let mut d = Data::<7>::new(&flange).expect("data");
    fk_and_jacobian(&flange, &mut d, q);
    -(d.jacobian.fixed_rows::<3>(0).transpose() * f)
}

/// Joints 1, 2, 4 and 6 swing together; `scale` sets the speed (1: the tool peaks at about the
/// pipeline's tool-speed limit).
fn swing(scale: f64) -> impl Fn(f64) -> JointVec {
    move |t: f64| {
        let s = (std::f64::consts::TAU * 0.5 * t).sin();
        // Smooth start: the amplitude grows over two seconds without a kink.
        let u = (t / 2.0).clamp(0.0, 1.0);
        let ramp = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
        let amp = JointVec::from([0.52, 0.21, 0.18, 0.29, 0.23, 0.23, 0.29]) * (scale * ramp * s);
        JointVec::from(HOME) + amp
    }
}

/// Largest |estimate| before the deadband and largest recorded `tau_ext` over the run (after
/// 0.2 s), and the peak tool speed.
fn free_motion(h: &mut Haptics, scale: f64, secs: f64) -> (f64, f64, f64) {
    let mut cell = free_space(3);
    let (mut peak, mut worst, mut reported) = (0.0f64, 0.0f64, 0.0f64);
    let mut last: Option<Vector3<f64>> = None;
    drive(
        &mut cell,
        Arm::Left,
        h,
        secs,
        0.0,
        &swing(scale),
        &mut |t, cell, _, est, cue| {
            let p = cell.tool_pose(Arm::Left).translation.vector;
            if let Some(l) = last {
                peak = peak.max((p - l).norm() / DT);
            }
            last = Some(p);
            if t > 0.2 {
                worst = worst.max(est.amax());
                reported = reported.max(cue.tau_ext.amax());
            }
        },
    )
    .expect("drive");
    (worst, reported, peak)
}

/// Free motion at the pipeline's tool-speed limit. What the pipeline records (after the deadband
/// and the low-pass) stays near zero; before the deadband the estimate keeps up to about
/// 0.35 N·m on joint 1 at the largest accelerations (about 0.04 N·m per rad/s²: the simulated
/// arm's inertia and the model's differ by a few per cent there), so the raw bound is 0.45 N·m,
/// not the deadband. The static formula reports more than ten times the deadband.
#[test]
fn free_space_motion_at_the_tool_speed_limit_records_next_to_nothing() {
    let cfg = HapticsConfig::default();
    let top = SafetyConfig::default().max_tool_speed_m_s;
    let model = tcp_model();
    let static_cfg = HapticsConfig {
        estimator: HapticsEstimator::Static,
        ..cfg.clone()
    };
    let mut stat = Haptics::new(&static_cfg, DT, &model).expect("haptics");
    let mut plain = Haptics::new(&cfg, DT, &model).expect("haptics");
    let mut ident = identified();
    let (s_raw, s_rec, peak) = free_motion(&mut stat, 1.0, 6.0);
    let (p_raw, p_rec, _) = free_motion(&mut plain, 1.0, 6.0);
    let (i_raw, i_rec, _) = free_motion(&mut ident, 1.0, 6.0);
    println!(
        "peak tool speed {peak:.2} m/s (limit {top} m/s); largest false estimate before the \
         deadband / recorded: static formula {s_raw:.2} / {s_rec:.2} N·m, observer {p_raw:.3} / \
         {p_rec:.3} N·m, observer with identified friction {i_raw:.3} / {i_rec:.3} N·m"
    );
    assert!(peak >= top, "the motion reaches only {peak} m/s");
    for (raw, rec) in [(p_raw, p_rec), (i_raw, i_rec)] {
        assert!(rec < 0.1, "{rec} N·m recorded in free motion");
        assert!(raw < 0.45, "{raw} N·m before the deadband in free motion");
    }
    assert!(s_raw > 10.0 * cfg.deadband_nm, "{s_raw}");
    assert!(s_rec > 10.0 * p_rec.max(0.01), "{s_rec}");
}

#[test]
fn a_known_flange_force_is_recovered_within_ten_percent_at_rest_and_in_motion() {
    let gain = HapticsConfig::default().observer_gain;
    for (force, scale) in [
        (Vector3::new(0.0, 0.0, -20.0), 0.0),
        (Vector3::new(15.0, -10.0, 5.0), 0.0),
        (Vector3::new(0.0, 0.0, -20.0), 0.5),
        (Vector3::new(-12.0, 8.0, 10.0), 0.5),
    ] {
        let mut h = identified();
        let mut cell = free_space(5);
        let q_of_t = swing(scale);
        drive(
            &mut cell,
            Arm::Left,
            &mut h,
            1.0,
            0.0,
            &q_of_t,
            &mut |_, _, _, _, _| {},
        )
        .expect("drive");
        cell.set_flange_force(Arm::Left, Some(force));
        let f_base = cell.base_pose(Arm::Left).rotation.inverse() * force;
        let (mut worst, mut worst_abs) = (0.0f64, 0.0f64);
        drive(
            &mut cell,
            Arm::Left,
            &mut h,
            2.0,
            1.0,
            &q_of_t,
            &mut |t, _, s, est, _| {
                // After five observer time constants.
                if t > 1.0 + 5.0 / gain {
                    let want = expected_torque(&s.q, &f_base);
                    worst = worst.max((est - want).norm() / want.norm());
                    worst_abs = worst_abs.max((est - want).amax());
                }
            },
        )
        .expect("drive");
        println!(
            "force {:?} N, motion scale {scale}: worst relative error {:.1}% (largest joint \
             error {worst_abs:.3} N·m)",
            force.as_slice(),
            100.0 * worst
        );
        assert!(worst < 0.10, "{force:?} at scale {scale}: {worst}");
    }
}

#[test]
fn a_payload_is_absorbed_once_it_is_set() {
    // A 1.5 kg payload at the flange, simulated by its weight acting there. The cell can apply
    // a force but not add the payload's inertia, so the arm holds still: in motion the model's
    // payload inertia would be missing from the simulated arm.
    let mass = 1.5;
    let mut h = identified();
    let mut cell = free_space(7);
    let q_of_t = swing(0.0);
    drive(
        &mut cell,
        Arm::Left,
        &mut h,
        0.5,
        0.0,
        &q_of_t,
        &mut |_, _, _, _, _| {},
    )
    .expect("drive");
    cell.set_flange_force(Arm::Left, Some(Vector3::new(0.0, 0.0, -9.81 * mass)));
    let mut seen: f64 = 0.0;
    drive(
        &mut cell,
        Arm::Left,
        &mut h,
        1.5,
        0.5,
        &q_of_t,
        &mut |t, _, _, est, _| {
            if t > 1.0 {
                seen = seen.max(est.amax());
            }
        },
    )
    .expect("drive");
    h.set_payload(mass, &Vector3::zeros()).expect("payload");
    let mut after: f64 = 0.0;
    drive(
        &mut cell,
        Arm::Left,
        &mut h,
        2.0,
        2.0,
        &q_of_t,
        &mut |t, _, _, est, _| {
            if t > 2.2 {
                after = after.max(est.amax());
            }
        },
    )
    .expect("drive");
    println!("payload {mass} kg: {seen:.2} N·m before it is set, {after:.3} N·m after");
    assert!(
        seen > 3.0,
        "the unknown payload shows as contact: {seen} N·m"
    );
    assert!(after < HapticsConfig::default().deadband_nm, "{after}");
}

/// The tool force the estimate implies ([`Haptics::tool_force`]: the force at the model's tip
/// that explains the joint estimate), against a force the cell applies at the flange: a stage
/// whose model's tip is the flange recovers it within 10%, at rest and in motion.
#[test]
fn the_estimated_tool_force_matches_a_known_flange_force_within_ten_percent() {
    let flange = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Flange,
        gripper_payload: true,
    });
    let gain = HapticsConfig::default().observer_gain;
    for (force, scale) in [
        (Vector3::new(0.0, 0.0, -20.0), 0.0),
        (Vector3::new(12.0, -8.0, -10.0), 0.0),
        (Vector3::new(0.0, 0.0, -20.0), 0.5),
    ] {
        let mut h = Haptics::new(&HapticsConfig::default(), DT, &flange).expect("haptics");
        let mut cell = free_space(9);
        let q_of_t = swing(scale);
        drive(
            &mut cell,
            Arm::Left,
            &mut h,
            1.0,
            0.0,
            &q_of_t,
            &mut |_, _, _, _, _| {},
        )
        .expect("drive");
        cell.set_flange_force(Arm::Left, Some(force));
        let f_base = cell.base_pose(Arm::Left).rotation.inverse() * force;
        let mut worst = 0.0f64;
        let mut probe = h.clone();
        drive(
            &mut cell,
            Arm::Left,
            &mut h,
            1.5,
            1.0,
            &q_of_t,
            &mut |t, _, s, _, _| {
                // A copy of the stage fed the same measurements has the same estimate; the drive
                // holds the stage itself.
                probe.estimate(&s.q, &s.dq, &s.tau);
                if t > 1.0 + 5.0 / gain {
                    let f = probe.tool_force(&s.q);
                    worst = worst.max((f - f_base).norm() / f_base.norm());
                }
            },
        )
        .expect("drive");
        println!(
            "flange force {:?} N, motion scale {scale}: worst tool-force error {:.1}%",
            force.as_slice(),
            100.0 * worst
        );
        assert!(worst < 0.10, "{force:?} at scale {scale}: {worst}");
    }
}

/// Contact detection on a 10 N push at the flange: the detector turns on within the observer's
/// predicted latency (the estimate's first-order rise crossing `contact_on_nm`, plus a tick), not
/// before the push, and off once the push ends, without chatter in between.
#[test]
fn a_push_is_detected_within_the_observers_latency_and_released() {
    let cfg = HapticsConfig::default();
    let mut h = Haptics::new(&cfg, DT, &tcp_model()).expect("haptics");
    let mut cell = free_space(13);
    let q_of_t = swing(0.0);
    let mut early = 0;
    drive(
        &mut cell,
        Arm::Left,
        &mut h,
        0.5,
        0.0,
        &q_of_t,
        &mut |_, _, _, _, cue| {
            early += cue.contact as u32;
        },
    )
    .expect("drive");
    assert_eq!(early, 0, "contact reported before the push");
    let force = Vector3::new(0.0, 0.0, -10.0);
    cell.set_flange_force(Arm::Left, Some(force));
    let f_base = cell.base_pose(Arm::Left).rotation.inverse() * force;
    let mut state = Bimanual::<unibidex_core::FollowerState>::default();
    unibidex_hal::BimanualFollower::read(&mut cell, &mut state).expect("read");
    let step = expected_torque(&state.left.q, &f_base).amax();
    let predicted = -(1.0 - cfg.contact_on_nm / step).ln() / cfg.observer_gain + DT;
    let mut on_at = None;
    drive(
        &mut cell,
        Arm::Left,
        &mut h,
        1.0,
        0.5,
        &q_of_t,
        &mut |t, _, _, _, cue| {
            if cue.contact && on_at.is_none() {
                on_at = Some(t - 0.5);
            }
        },
    )
    .expect("drive");
    let latency = on_at.expect("the push was not detected");
    println!(
        "10 N push ({step:.2} N·m on the largest joint): detected after {:.1} ms (predicted {:.1} ms)",
        1e3 * latency,
        1e3 * predicted
    );
    assert!(latency <= predicted + DT + 1e-9, "{latency} > {predicted}");
    cell.set_flange_force(Arm::Left, None);
    let mut off_at = None;
    let mut flips = 0;
    let mut last = true;
    drive(
        &mut cell,
        Arm::Left,
        &mut h,
        1.0,
        1.5,
        &q_of_t,
        &mut |t, _, _, _, cue| {
            if cue.contact != last {
                flips += 1;
                last = cue.contact;
                if !cue.contact && off_at.is_none() {
                    off_at = Some(t - 1.5);
                }
            }
        },
    )
    .expect("drive");
    assert_eq!(flips, 1, "the contact state chattered");
    assert!(off_at.expect("never released") < 0.2, "{off_at:?}");
}

/// A payload change absorbed by identification: a 1.5 kg load (its weight at the flange, which is
/// how the cell applies it) reads as contact until the free-space sweeps are run again with it;
/// the identification then finds its mass, and the estimate at a pose away from the sweeps'
/// centre falls below the deadband (a torque offset alone could not do that at every pose).
#[test]
fn a_payload_change_is_absorbed_after_identification() {
    use unibidex_eval::haptics::sweep;
    use unibidex_pipeline::haptics::friction::Friction;
    use unibidex_pipeline::haptics::identify::{PayloadIdentifier, flange_jacobian};
    use unibidex_pipeline::haptics::store::ArmIdentification;
    let mass = 1.5;
    let cfg = HapticsConfig::default();
    let model = tcp_model();
    let elsewhere = JointVec::from(HOME) + JointVec::from([0.4, 0.3, -0.3, 0.3, 0.4, -0.3, 0.5]);
    let hold = move |_: f64| elsewhere;
    let weight = Vector3::new(0.0, 0.0, -9.81 * mass);
    // The peak estimate at rest at `elsewhere`, after the observer settled.
    let at_rest = |h: &mut Haptics, seed: u64| -> f64 {
        let mut cell = free_space(seed);
        cell.set_flange_force(Arm::Left, Some(weight));
        let mut peak = 0.0f64;
        drive(
            &mut cell,
            Arm::Left,
            h,
            2.0,
            0.0,
            &hold,
            &mut |t, _, _, est, _| {
                if t > 1.5 {
                    peak = peak.max(est.amax());
                }
            },
        )
        .expect("drive");
        peak
    };
    let mut h = Haptics::new(&cfg, DT, &model).expect("haptics");
    let before = at_rest(&mut h, 21);
    // Identification sweeps with the payload on.
    let mut cell = free_space(23);
    cell.set_flange_force(Arm::Left, Some(weight));
    let mut probe = Haptics::new(&cfg, DT, &model).expect("haptics");
    probe.set_friction(Friction {
        velocity_scale: cfg.friction_velocity_rad_s,
        ..Friction::none()
    });
    let mut id =
        PayloadIdentifier::new(cfg.friction_velocity_rad_s, cell.gravity_in_base(Arm::Left));
    let mut data = Data::<7>::new(&model).expect("data");
    let motion = sweep(JointVec::from(HOME));
    drive(
        &mut cell,
        Arm::Left,
        &mut probe,
        12.0,
        0.0,
        &motion,
        &mut |t, _, s, est, _| {
            if t > 1.0 {
                let (flange, j) = flange_jacobian(&model, &mut data, &s.q);
                id.push(&flange, &j, &s.dq, est);
            }
        },
    )
    .expect("drive");
    let fit = id.fit().expect("fit");
    let entry = ArmIdentification::from_payload_fit(
        &fit,
        &cfg.torque_offset,
        cfg.payload_mass_kg,
        &cfg.payload_com_m,
        "simulated cell",
    );
    h.apply_identification(&entry).expect("apply");
    let after = at_rest(&mut h, 21);
    println!(
        "payload {mass} kg: identified {:.3} kg at {:.3?} m; estimate at another pose {before:.2} N·m \
         before, {after:.3} N·m after",
        fit.mass_kg,
        fit.com_m.as_slice()
    );
    assert!(
        before > 3.0,
        "the unknown payload shows as contact: {before}"
    );
    assert!((fit.mass_kg - mass).abs() < 0.1 * mass, "{}", fit.mass_kg);
    assert!(fit.com_m.norm() < 0.02, "{:?}", fit.com_m);
    assert!(after < cfg.deadband_nm, "{after}");
}

/// The flange frame and Jacobian the identification uses, from a TCP-tipped model, are the
/// flange-tipped model's.
#[test]
fn the_flange_jacobian_of_a_tcp_model_is_the_flange_models() {
    let flange = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Flange,
        gripper_payload: true,
    });
    let tcp = tcp_model();
    let q = JointVec::from([0.3, -0.4, 0.2, 1.1, -0.5, 0.9, 0.7]);
    let mut d = Data::<7>::new(&flange).expect("data");
    fk_and_jacobian(&flange, &mut d, &q);
    let mut d2 = Data::<7>::new(&tcp).expect("data");
    let (pose, j) = unibidex_pipeline::haptics::identify::flange_jacobian(&tcp, &mut d2, &q);
    assert!((pose.translation.vector - d.tip.translation.vector).norm() < 1e-12);
    assert!((j - d.jacobian).amax() < 1e-12, "{}", j - d.jacobian);
}
