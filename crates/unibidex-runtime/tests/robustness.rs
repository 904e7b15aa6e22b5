//! The pipeline under bad input, near singularities, and the null-space pull (issue: control
//! stack, "Proof (tests)"). Everything runs the real pipeline on the kinematic cell.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use unibidex_core::{Arm, Bimanual, CycleRecord, FollowerState, JointVec, Modality, Nanos, Sample};
use unibidex_hal::{BimanualFollower, InputDevice, Poll};
use unibidex_model::{Data, Model, Xarm7Options, forward_kinematics};

use unibidex_pipeline::{CellGeometry, ControllerKind, Pipeline, PipelineConfig, QRefSet};
use unibidex_runtime::kinematic::KinematicCell;
use unibidex_runtime::scripted::{ScriptedConfig, ScriptedOperator};

const DT: f64 = 0.004;

fn model() -> Model {
    Model::xarm7(&Xarm7Options::default())
}

fn home() -> Bimanual<JointVec> {
    Bimanual::splat(JointVec::from([0.0, -0.2, 0.0, 0.8, 0.0, 1.0, 0.0]))
}

fn pipeline(kind: ControllerKind, m: Modality) -> Pipeline {
    let cfg = PipelineConfig {
        controller: kind,
        ..PipelineConfig::default()
    };
    Pipeline::new(
        &cfg,
        model(),
        QRefSet::default_xarm7(),
        &CellGeometry::default(),
        m,
    )
    .unwrap()
}

fn scripted(m: Modality) -> ScriptedOperator {
    let qref = QRefSet::default_xarm7();
    let named = qref.named_pairs();
    ScriptedOperator::new(
        ScriptedConfig {
            modality: m,
            rate_hz: 90.0,
            device_to_robot: unibidex_pipeline::preprocess::Preprocessor::new(
                &Default::default(),
                m,
            )
            .device_to_robot(),
            noise_m: 0.0,
            seed: 3,
            repeats: 1,
        },
        model(),
        &named,
        home(),
    )
    .unwrap()
}

/// Runs `ticks` ticks; `corrupt(tick, &mut sample, &mut fresh)` may damage each sample.
/// Returns the records.
fn run(
    kind: ControllerKind,
    m: Modality,
    ticks: usize,
    input: &mut dyn InputDevice,
    mut corrupt: impl FnMut(usize, &mut Sample, &mut bool),
) -> Vec<CycleRecord> {
    let mut p = pipeline(kind, m);
    let mut cell = KinematicCell::new(model(), home()).unwrap();
    let mut state = Bimanual::<FollowerState>::default();
    let mut sample = Sample::default();
    let mut out = Vec::with_capacity(ticks);
    for k in 0..ticks {
        let now = Nanos::from_secs_f64(k as f64 * DT);
        cell.read(&mut state).unwrap();
        let mut fresh = input.poll(now, &mut sample) == Poll::Fresh;
        let mut s = sample;
        corrupt(k, &mut s, &mut fresh);
        let mut rec = CycleRecord::default();
        let cmd = p.step(now, &s, fresh, &state, &mut rec);
        cell.command(&cmd).unwrap();
        cell.advance(DT);
        out.push(rec);
    }
    out
}

/// No measured joint leaves its limits, and no joint moves faster than its speed limit between two
/// ticks (no jumps); the tool never moves more than 4 mm in one tick (1 m/s).
fn assert_safe(recs: &[CycleRecord], what: &str) {
    let m = model();
    let j = m.joints();
    for w in recs.windows(2) {
        for arm in Arm::BOTH {
            let (a, b) = (&w[0].arms[arm], &w[1].arms[arm]);
            for (i, ji) in j.iter().enumerate() {
                let q = b.state.q[i];
                assert!(q >= ji.lower && q <= ji.upper, "{what}: joint {i} at {q}");
                let step = (b.state.q[i] - a.state.q[i]).abs();
                assert!(
                    step <= ji.velocity * DT + 1e-9,
                    "{what}: joint {i} jumped {step}"
                );
                assert!(
                    b.command.velocity[i].is_finite(),
                    "{what}: non-finite command"
                );
            }
            let d = (b.tool.translation.vector - a.tool.translation.vector).norm();
            // 1 m/s tool speed limit, plus the curvature of one tick of joint motion.
            assert!(
                d < 0.0041,
                "{what}: tool jumped {d} m in one tick at tick {}",
                w[1].tick
            );
        }
    }
}

#[test]
fn bad_vr_input_never_moves_an_arm_past_a_limit_or_makes_it_jump() {
    type Corrupt = Box<dyn FnMut(usize, &mut Sample, &mut bool)>;
    let mut cases: Vec<(&str, Corrupt)> = vec![
        (
            "NaN pose",
            Box::new(|k, s: &mut Sample, f: &mut bool| {
                if k % 7 == 0 && k > 300 {
                    s.arms.left.pose.translation.x = f64::NAN;
                    s.arms.right.pose.rotation = UnitQuaternion::new_unchecked(
                        nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0),
                    );
                    *f = true;
                }
            }),
        ),
        (
            "10 m spike",
            Box::new(|k, s: &mut Sample, f: &mut bool| {
                if (800..804).contains(&k) || k == 1500 {
                    s.arms.left.pose.translation.vector += Vector3::new(10.0, -3.0, 2.0);
                    s.arms.right.pose.translation.vector += Vector3::new(-10.0, 0.0, 0.0);
                    *f = true;
                }
            }),
        ),
        (
            "frozen timestamps",
            Box::new(|k, s: &mut Sample, _f: &mut bool| {
                if (600..1400).contains(&k) {
                    s.stamp = Nanos::from_secs_f64(600.0 * DT);
                }
            }),
        ),
        (
            "1 s dropout",
            Box::new(|k, s: &mut Sample, f: &mut bool| {
                if (500..750).contains(&k) {
                    *f = false;
                    s.arms.left.tracked = false;
                }
            }),
        ),
        (
            "quaternion sign flips",
            Box::new(|k, s: &mut Sample, _f: &mut bool| {
                if k % 2 == 0 {
                    for arm in Arm::BOTH {
                        let q = *s.arms[arm].pose.rotation.quaternion();
                        s.arms[arm].pose.rotation = UnitQuaternion::new_unchecked(-q);
                    }
                }
            }),
        ),
        (
            "engage storm",
            Box::new(|k, s: &mut Sample, f: &mut bool| {
                if (400..1600).contains(&k) {
                    s.arms.left.engaged = k % 2 == 0;
                    s.arms.right.engaged = (k / 3) % 2 == 0;
                    *f = true;
                }
            }),
        ),
        (
            "non-unit quaternion",
            Box::new(|k, s: &mut Sample, f: &mut bool| {
                if k % 5 == 0 {
                    let q = *s.arms.left.pose.rotation.quaternion();
                    s.arms.left.pose.rotation = UnitQuaternion::new_unchecked(q * 3.0);
                    *f = true;
                }
            }),
        ),
    ];
    for kind in [ControllerKind::Unibidex, ControllerKind::NaiveVr] {
        for (name, c) in cases.iter_mut() {
            let mut op = scripted(Modality::Vr);
            let recs = run(kind, Modality::Vr, 2500, &mut op, |k, s, f| c(k, s, f));
            assert_safe(&recs, &format!("{kind} / {name}"));
            assert_eq!(
                recs.last().unwrap().watchdog_trips,
                0,
                "{kind} / {name}: watchdog"
            );
        }
    }
}

#[test]
fn bad_leader_input_is_held_too() {
    for kind in ControllerKind::ALL {
        let mut op = scripted(Modality::Lf);
        let recs = run(kind, Modality::Lf, 2500, &mut op, |k, s, f| {
            if k % 11 == 0 && k > 200 {
                if let Some(j) = s.arms.left.joints.as_mut() {
                    j[3] = f64::NAN;
                }
                *f = true;
            }
            if (900..903).contains(&k) {
                if let Some(j) = s.arms.right.joints.as_mut() {
                    j[1] += 2.5;
                }
                *f = true;
            }
            if (1200..1450).contains(&k) {
                *f = false;
            }
        });
        assert_safe(&recs, &format!("{kind} / leader faults"));
    }
}

/// A device that holds both hands still at a pose, engaged, and then moves the left hand at a
/// constant speed along `dir` (robot axes) for as long as the test runs.
struct Pusher {
    dir: Vector3<f64>,
    speed: f64,
    start: f64,
    rot_rate: Vector3<f64>,
    max_travel: f64,
}

impl InputDevice for Pusher {
    fn modality(&self) -> Modality {
        Modality::Vr
    }
    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
        let t = now.as_secs_f64();
        let r = unibidex_pipeline::preprocess::Preprocessor::new(&Default::default(), Modality::Vr)
            .device_to_robot();
        let travel = (t - self.start).clamp(0.0, self.max_travel);
        let p_robot = self.dir * self.speed * travel;
        let rot = UnitQuaternion::from_scaled_axis(self.rot_rate * travel);
        let mut s = Sample {
            stamp: now,
            seq: (t / DT) as u64 + 1,
            ..Sample::default()
        };
        for arm in Arm::BOTH {
            s.arms[arm].engaged = true;
            s.arms[arm].tracked = true;
            s.arms[arm].pose = nalgebra::Isometry3::from_parts(
                Translation3::from(
                    r.inverse()
                        * if arm == Arm::Left {
                            p_robot
                        } else {
                            Vector3::zeros()
                        },
                ),
                r.inverse()
                    * if arm == Arm::Left {
                        rot
                    } else {
                        UnitQuaternion::identity()
                    }
                    * r,
            );
        }
        *out = s;
        Poll::Fresh
    }
}

fn velocity_reversals(recs: &[CycleRecord]) -> usize {
    let mut n = 0;
    for w in recs.windows(2) {
        for i in 0..7 {
            let (a, b) = (
                w[0].arms.left.command.velocity[i],
                w[1].arms.left.command.velocity[i],
            );
            if a * b < 0.0 && a.abs().max(b.abs()) > 0.05 {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn near_the_stretched_arm_singularity_the_controller_stays_bounded_and_smooth() {
    // Pull the tool 1 m forward and up: far beyond reach, so the arm stretches out and stays at
    // the workspace boundary while the target keeps going.
    let mut dev = Pusher {
        dir: Vector3::new(1.0, 0.0, 0.4).normalize(),
        speed: 0.25,
        start: 0.2,
        rot_rate: Vector3::zeros(),
        max_travel: f64::INFINITY,
    };
    let recs = run(
        ControllerKind::Unibidex,
        Modality::Vr,
        2500,
        &mut dev,
        |_, _, _| {},
    );
    assert_safe(&recs, "stretched");
    let tail = &recs[1800..];
    let min_w = tail
        .iter()
        .map(|r| r.arms.left.manipulability)
        .fold(f64::INFINITY, f64::min);
    // It did reach the boundary (manipulability collapsed) ...
    let w0 = recs[0].arms.left.manipulability;
    assert!(
        min_w < 0.5 * w0,
        "the arm did not stretch out: w = {min_w} (start {w0})"
    );
    let err = tail.last().unwrap().arms.left.tracking_error_m;
    assert!(err > 0.3, "the target should be out of reach: error {err}");
    // ... and the commands stay bounded, without chatter.
    let vmax = tail
        .iter()
        .map(|r| r.arms.left.command.velocity.amax())
        .fold(0.0, f64::max);
    assert!(vmax < 0.5, "commands at the boundary: {vmax} rad/s");
    assert!(
        velocity_reversals(tail) < 20,
        "chatter: {}",
        velocity_reversals(tail)
    );
    assert_eq!(recs.last().unwrap().watchdog_trips, 0);
}

#[test]
fn with_the_wrist_aligned_the_controller_stays_bounded_and_smooth() {
    // Wrist singularity: joint 6 at zero aligns the axes of joints 5 and 7. Start there and ask
    // for a rotation about an axis the aligned wrist cannot produce directly.
    let mut p = pipeline(ControllerKind::Unibidex, Modality::Vr);
    let q0 = JointVec::from([0.0, 0.3, 0.0, 1.2, 0.0, 0.0, 0.0]);
    let mut cell = KinematicCell::new(model(), Bimanual::new(q0, home().right)).unwrap();
    let mut dev = Pusher {
        dir: Vector3::x(),
        speed: 0.0,
        start: 0.2,
        rot_rate: Vector3::new(0.0, 0.6, 0.0),
        max_travel: 1.0,
    };
    let mut state = Bimanual::<FollowerState>::default();
    let mut sample = Sample::default();
    let mut recs = vec![];
    for k in 0..1500 {
        let now = Nanos::from_secs_f64(k as f64 * DT);
        cell.read(&mut state).unwrap();
        let fresh = dev.poll(now, &mut sample) == Poll::Fresh;
        let mut rec = CycleRecord::default();
        let cmd = p.step(now, &sample, fresh, &state, &mut rec);
        cell.command(&cmd).unwrap();
        cell.advance(DT);
        recs.push(rec);
    }
    assert_safe(&recs, "wrist aligned");
    let vmax = recs
        .iter()
        .map(|r| r.arms.left.command.velocity.amax())
        .fold(0.0, f64::max);
    assert!(vmax <= std::f64::consts::PI + 1e-9);
    assert!(
        velocity_reversals(&recs) < 20,
        "chatter: {}",
        velocity_reversals(&recs)
    );
    assert_eq!(recs.last().unwrap().watchdog_trips, 0);
    // It still tracks the rotation reasonably (within 0.1 rad at the end).
    assert!(recs.last().unwrap().arms.left.tracking_error_rad < 0.1);
}

#[test]
fn the_nullspace_term_pulls_toward_the_nearest_qref_pair_without_moving_the_tip() {
    // Start both arms away from the "ready" pair along the redundancy (elbow rotated), hold the
    // hands still, and compare with the naive IK (no pull).
    let qref = QRefSet::default_xarm7();
    let (ql, qr) = qref.pair(0);
    let (ql, qr) = (*ql, *qr);
    // Walk each arm 0.35 rad along its self-motion manifold (the tip stays put).
    let walk = |q0: JointVec, sign: f64| {
        let m = model();
        let mut d = Data::<7>::new(&m).unwrap();
        let mut q = q0;
        for _ in 0..35 {
            unibidex_model::fk_and_jacobian(&m, &mut d, &q);
            let j = d.jacobian;
            let f =
                unibidex_pipeline::control::dls::Factor::new(&(j * j.transpose()), 1e-10).unwrap();
            let z = JointVec::from([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
            let n = unibidex_pipeline::control::dls::nullspace_apply(&j, &f, &z);
            q += n.normalize() * 0.01 * sign;
        }
        q
    };
    let start = Bimanual::new(walk(ql, 1.0), walk(qr, -1.0));
    let d0 = (start.left - ql).norm() + (start.right - qr).norm();
    let dist = |kind: ControllerKind| {
        let mut p = pipeline(kind, Modality::Vr);
        let mut cell = KinematicCell::new(model(), start).unwrap();
        let mut dev = Pusher {
            dir: Vector3::x(),
            speed: 0.0,
            start: 0.0,
            rot_rate: Vector3::zeros(),
            max_travel: 0.0,
        };
        let mut state = Bimanual::<FollowerState>::default();
        let mut sample = Sample::default();
        let mut rec = CycleRecord::default();
        let mut data = Data::<7>::new(&model()).unwrap();
        forward_kinematics(&model(), &mut data, &start.left);
        let tip0 = data.tip;
        let mut worst_tip: f64 = 0.0;
        for k in 0..2500 {
            let now = Nanos::from_secs_f64(k as f64 * DT);
            cell.read(&mut state).unwrap();
            let fresh = dev.poll(now, &mut sample) == Poll::Fresh;
            let cmd = p.step(now, &sample, fresh, &state, &mut rec);
            cell.command(&cmd).unwrap();
            cell.advance(DT);
            worst_tip = worst_tip
                .max((rec.arms.left.tool.translation.vector - tip0.translation.vector).norm());
        }
        cell.read(&mut state).unwrap();
        (
            (state.left.q - ql).norm() + (state.right.q - qr).norm(),
            worst_tip,
            rec.qref_index,
        )
    };
    let (d_uni, tip_uni, idx) = dist(ControllerKind::Unibidex);
    let (d_naive, _, _) = dist(ControllerKind::NaiveVr);
    assert_eq!(idx, Some(0), "nearest pair");
    assert!(
        d_naive > 0.9 * d0,
        "the naive IK should not move in the null space: {d_naive} vs {d0}"
    );
    assert!(
        d_uni < 0.5 * d0,
        "the pull should close at least half the gap in 10 s: {d_uni} vs {d0}"
    );
    assert!(
        tip_uni < 0.003,
        "the tip moved {tip_uni} m while the posture changed"
    );
}

/// Both hands drive the tools straight at each other, far past the middle.
struct Clap;

impl InputDevice for Clap {
    fn modality(&self) -> Modality {
        Modality::Vr
    }
    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
        let t = now.as_secs_f64();
        let r = unibidex_pipeline::preprocess::Preprocessor::new(&Default::default(), Modality::Vr)
            .device_to_robot();
        let d = (0.15 * (t - 0.2)).clamp(0.0, 0.6);
        let mut s = Sample {
            stamp: now,
            seq: (t / DT) as u64 + 1,
            ..Sample::default()
        };
        for (arm, sign) in [(Arm::Left, -1.0), (Arm::Right, 1.0)] {
            s.arms[arm].engaged = true;
            s.arms[arm].tracked = true;
            s.arms[arm].pose = nalgebra::Isometry3::from_parts(
                Translation3::from(r.inverse() * Vector3::new(0.0, sign * d, 0.0)),
                UnitQuaternion::identity(),
            );
        }
        *out = s;
        Poll::Fresh
    }
}

#[test]
fn arms_driven_at_each_other_slow_down_and_stop_short_of_contact() {
    let cfg = PipelineConfig::default();
    for kind in [ControllerKind::Unibidex, ControllerKind::NaiveVr] {
        let recs = run(kind, Modality::Vr, 2500, &mut Clap, |_, _, _| {});
        assert_safe(&recs, "clap");
        let min = recs
            .iter()
            .map(|r| r.inter_arm_distance_m)
            .fold(f64::INFINITY, f64::min);
        assert!(
            min > cfg.safety.inter_arm_stop_m * 0.5,
            "{kind}: the arms came within {min} m (stop at {})",
            cfg.safety.inter_arm_stop_m
        );
        // They did try to pass through: in the world (bases at y = ±0.3) the targets crossed.
        let last = recs.last().unwrap();
        let left_y = last.arms.left.target.translation.y + 0.3;
        let right_y = last.arms.right.target.translation.y - 0.3;
        assert!(
            left_y < right_y,
            "targets did not cross: {left_y} vs {right_y}"
        );
        assert!(
            min < cfg.safety.inter_arm_slow_m,
            "{kind}: the arms never got close ({min})"
        );
    }
}
