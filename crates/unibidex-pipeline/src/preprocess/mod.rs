//! Module 1, input preprocessing.
//!
//! Device samples are checked and filtered before anything moves: non-finite values and non-unit
//! quaternions are rejected, position/rotation/joint spikes beyond a threshold are held instead of
//! followed (a jump that persists is accepted with a re-anchor, so the arm never jumps), stale
//! samples become a dropout (the arm holds), and accepted samples are smoothed with a One-Euro
//! filter. Poses are rotated from the device frame into robot-aligned axes and expressed in the
//! **virtual base frame**: a frame with the robot base's axes whose origin is set at the operator's
//! controller (or leader tool) position at the instant of engaging.

mod one_euro;

pub use one_euro::OneEuro;

use crate::config::PreprocessConfig;
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use unibidex_core::{Arm, ArmSample, Bimanual, Buttons, JointVec, Modality, Nanos, Pose, Sample};

/// One arm after preprocessing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreprocessedArm {
    /// Filtered controller pose in the virtual base frame (robot-aligned axes, origin at the
    /// engage position).
    pub pose: Pose,
    /// Filtered leader joints, when the device provides them.
    pub joints: Option<JointVec>,
    /// Leader joint increment since the previous tick (zero on a re-anchor or without joints).
    pub joint_increment: JointVec,
    /// Gripper command 0..1.
    pub gripper: f64,
    /// The arm should follow its target this tick.
    pub engaged: bool,
    /// The retargeting stage must re-anchor this tick (engage edge, recovery from a dropout, an
    /// accepted persistent jump).
    pub reanchor: bool,
    /// The input for this arm is in a dropout (stale, untracked or rejected): the arm holds.
    pub dropout: bool,
}

impl Default for PreprocessedArm {
    fn default() -> Self {
        Self {
            pose: Pose::identity(),
            joints: None,
            joint_increment: JointVec::zeros(),
            gripper: 0.0,
            engaged: false,
            reanchor: false,
            dropout: true,
        }
    }
}

/// Both arms after preprocessing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Preprocessed {
    /// Per-arm results.
    pub arms: Bimanual<PreprocessedArm>,
    /// Operator buttons of the newest sample (edges only on fresh samples).
    pub buttons: Buttons,
    /// Whether a new sample arrived this tick.
    pub fresh: bool,
}

/// Counters of what preprocessing rejected or held.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PreprocessStats {
    /// Samples with non-finite values.
    pub rejected_non_finite: u64,
    /// Samples with a non-unit quaternion.
    pub rejected_quaternion: u64,
    /// Samples held as spikes.
    pub spikes_held: u64,
    /// Persistent jumps accepted with a re-anchor.
    pub jumps_accepted: u64,
    /// Samples whose time stamp went backwards.
    pub out_of_order: u64,
    /// Ticks spent in a dropout (per arm, summed).
    pub dropout_ticks: u64,
}

#[derive(Debug, Clone, Copy)]
struct ArmFilter {
    /// Last accepted raw pose in robot-aligned axes (device origin).
    accepted: Option<Pose>,
    accepted_joints: Option<JointVec>,
    accepted_stamp: Nanos,
    /// Stamp of the last usable sample (accepted or held as a spike): the spike limits scale
    /// with the time since it, so that held samples do not widen them.
    seen_stamp: Option<Nanos>,
    /// A candidate jump target and how many consecutive samples agreed with it.
    jump_candidate: Option<Pose>,
    jump_count: u32,
    pos_filter: OneEuro<3>,
    rot_filter: OneEuro<4>,
    joint_filter: OneEuro<7>,
    /// Filtered pose in robot-aligned axes, device origin.
    filtered: Pose,
    filtered_joints: Option<JointVec>,
    /// Origin of the virtual base frame (robot-aligned axes), set on engage.
    base_origin: Vector3<f64>,
    was_engaged: bool,
    was_dropout: bool,
    gripper: f64,
    /// The spike limits at the last time scale (the scale rarely changes between samples).
    spike_limit: JumpLimit,
}

/// Position and rotation limits of [`is_jump`], in the form it compares against.
#[derive(Debug, Clone, Copy)]
struct JumpLimit {
    /// The time scale these limits were computed for.
    scale: f64,
    /// Squared position limit, m².
    max_m2: f64,
    /// `cos(max/2)` of the rotation limit (−1 when the limit is 180° or more: never exceeded).
    cos_half: f64,
}

impl JumpLimit {
    fn new(max_m: f64, max_deg: f64, scale: f64) -> Self {
        let half = 0.5 * (max_deg * scale).to_radians();
        Self {
            scale,
            max_m2: (max_m * scale) * (max_m * scale),
            cos_half: if half >= std::f64::consts::FRAC_PI_2 {
                -1.0
            } else {
                half.cos()
            },
        }
    }

    /// The limits at time scale `scale`, recomputed only when it changed.
    fn at(&mut self, c: &PreprocessConfig, scale: f64) -> Self {
        if scale != self.scale {
            *self = Self::new(c.spike_position_m, c.spike_rotation_deg, scale);
        }
        *self
    }
}

impl ArmFilter {
    fn new(c: &PreprocessConfig) -> Self {
        Self {
            accepted: None,
            accepted_joints: None,
            accepted_stamp: Nanos::ZERO,
            seen_stamp: None,
            jump_candidate: None,
            jump_count: 0,
            pos_filter: OneEuro::new(
                c.one_euro_min_cutoff_hz,
                c.one_euro_beta,
                c.one_euro_d_cutoff_hz,
            ),
            rot_filter: OneEuro::new(
                c.one_euro_min_cutoff_hz,
                c.one_euro_beta,
                c.one_euro_d_cutoff_hz,
            ),
            joint_filter: OneEuro::new(
                c.one_euro_min_cutoff_hz,
                c.one_euro_beta,
                c.one_euro_d_cutoff_hz,
            ),
            filtered: Pose::identity(),
            filtered_joints: None,
            base_origin: Vector3::zeros(),
            was_engaged: false,
            was_dropout: true,
            gripper: 0.0,
            spike_limit: JumpLimit::new(c.spike_position_m, c.spike_rotation_deg, 1.0),
        }
    }
}

/// The preprocessing stage: configuration plus per-arm filter state.
#[derive(Debug, Clone)]
pub struct Preprocessor {
    config: PreprocessConfig,
    to_robot: UnitQuaternion<f64>,
    modality: Modality,
    arms: Bimanual<ArmFilter>,
    last_seq: Option<u64>,
    last_stamp: Option<Nanos>,
    stats: PreprocessStats,
    out: Preprocessed,
    /// The spike limits at the control rate (for the persistence check of a jump).
    unscaled_limit: JumpLimit,
}

fn rpy_deg(rpy: [f64; 3]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(
        rpy[0].to_radians(),
        rpy[1].to_radians(),
        rpy[2].to_radians(),
    )
}

fn finite_sample(a: &ArmSample) -> bool {
    let q = a.pose.rotation.quaternion();
    a.pose.translation.vector.iter().all(|v| v.is_finite())
        && q.coords.iter().all(|v| v.is_finite())
        && a.joints.is_none_or(|j| j.iter().all(|v| v.is_finite()))
}

fn unit_quaternion(a: &ArmSample) -> bool {
    (a.pose.rotation.quaternion().norm() - 1.0).abs() < 1e-3
}

impl Preprocessor {
    /// A preprocessor for a device of the given modality.
    pub fn new(config: &PreprocessConfig, modality: Modality) -> Self {
        let to_robot = match modality {
            Modality::Vr => rpy_deg(config.vr_to_robot_rpy_deg),
            Modality::Lf => rpy_deg(config.leader_to_robot_rpy_deg),
        };
        Self {
            config: config.clone(),
            to_robot,
            modality,
            arms: Bimanual::splat(ArmFilter::new(config)),
            last_seq: None,
            last_stamp: None,
            stats: PreprocessStats::default(),
            out: Preprocessed::default(),
            unscaled_limit: JumpLimit::new(config.spike_position_m, config.spike_rotation_deg, 1.0),
        }
    }

    /// The modality this preprocessor was built for.
    pub fn modality(&self) -> Modality {
        self.modality
    }

    /// What was rejected or held so far.
    pub fn stats(&self) -> PreprocessStats {
        self.stats
    }

    /// The rotation from the device frame into robot-aligned axes.
    pub fn device_to_robot(&self) -> UnitQuaternion<f64> {
        self.to_robot
    }

    /// Processes the newest device sample at control time `now`; `fresh` says whether the device
    /// delivered a new sample since the last tick. `dt` is the control period in seconds.
    pub fn step(&mut self, now: Nanos, sample: &Sample, fresh: bool, dt: f64) -> &Preprocessed {
        let mut fresh = fresh;
        if fresh {
            // Out-of-order (or repeated) samples are dropped and counted.
            let backwards = self.last_stamp.is_some_and(|s| sample.stamp < s)
                || self
                    .last_seq
                    .is_some_and(|s| sample.seq != 0 && sample.seq < s);
            if backwards {
                self.stats.out_of_order += 1;
                fresh = false;
            } else {
                self.last_stamp = Some(sample.stamp);
                self.last_seq = Some(sample.seq);
            }
        }
        // Stale: no fresh sample for too long, or the newest one is itself old (a frozen device
        // clock keeps delivering the same stamp).
        let newest = self.last_stamp.unwrap_or(Nanos::ZERO);
        let stale = now.saturating_sub(newest).as_secs_f64() > self.config.stale_timeout_s
            || self.last_stamp.is_none();
        self.out.fresh = fresh;
        self.out.buttons = if fresh {
            sample.buttons
        } else {
            Buttons::default()
        };
        for arm in Arm::BOTH {
            self.step_arm(arm, &sample.arms[arm], fresh, stale, dt, sample.stamp);
        }
        &self.out
    }

    fn step_arm(
        &mut self,
        arm: Arm,
        raw: &ArmSample,
        fresh: bool,
        stale: bool,
        dt: f64,
        stamp: Nanos,
    ) {
        let c = &self.config;
        let f = &mut self.arms[arm];
        let out = &mut self.out.arms[arm];
        out.reanchor = false;
        out.joint_increment = JointVec::zeros();
        let mut jump_accepted = false;
        if fresh && raw.tracked {
            if !finite_sample(raw) {
                self.stats.rejected_non_finite += 1;
            } else if !unit_quaternion(raw) {
                self.stats.rejected_quaternion += 1;
            } else {
                let rot = normalized(raw.pose.rotation.quaternion());
                let pose = Pose::from_parts(
                    Translation3::from(self.to_robot * raw.pose.translation.vector),
                    self.to_robot * rot,
                );
                // Spike thresholds scale with the time between samples (a 72 Hz device moves
                // farther per sample than the 250 Hz tick): the time since the previous usable
                // sample, not since the last accepted one, or a held jump would widen the limit
                // tick by tick until it passed as motion, without the re-anchor below.
                let since = stamp
                    .saturating_sub(f.seen_stamp.unwrap_or(f.accepted_stamp))
                    .as_secs_f64();
                f.seen_stamp = Some(stamp);
                let scale = (since / dt).clamp(1.0, 10.0);
                let limit = f.spike_limit.at(c, scale);
                let spike = match f.accepted {
                    None => false,
                    Some(prev) => {
                        is_jump(&prev, &pose, &limit)
                            || joint_jump(f.accepted_joints, raw.joints, c.spike_joint_rad * scale)
                    }
                };
                if spike && !f.was_dropout {
                    self.stats.spikes_held += 1;
                    // A jump that stays put for long enough is real (tracking recovered, leader
                    // re-seated): accept it with a re-anchor.
                    let consistent = f
                        .jump_candidate
                        .is_some_and(|cand| !is_jump(&cand, &pose, &self.unscaled_limit));
                    f.jump_count = if consistent { f.jump_count + 1 } else { 1 };
                    f.jump_candidate = Some(pose);
                    if f.jump_count >= c.spike_persist_samples {
                        jump_accepted = true;
                        self.stats.jumps_accepted += 1;
                    }
                }
                if !spike || f.was_dropout || jump_accepted {
                    f.jump_candidate = None;
                    f.jump_count = 0;
                    f.accepted = Some(pose);
                    f.accepted_joints = raw.joints;
                    f.accepted_stamp = stamp;
                    if raw.gripper.is_finite() {
                        f.gripper = raw.gripper.clamp(0.0, 1.0);
                    }
                }
            }
        }
        let dropout = stale || !raw.tracked || f.accepted.is_none();
        if dropout {
            self.stats.dropout_ticks += 1;
        }
        let recovering = f.was_dropout && !dropout;
        // The filter runs every tick on the newest accepted sample, which resamples the device's
        // own rate onto the control tick (a 72–120 Hz device otherwise moves the target in steps).
        if !dropout && let Some(pose) = f.accepted {
            if recovering || jump_accepted {
                f.pos_filter.reset();
                f.rot_filter.reset();
                f.joint_filter.reset();
            }
            let mut p = [pose.translation.x, pose.translation.y, pose.translation.z];
            f.pos_filter.filter(&mut p, dt);
            let mut qv = *pose.rotation.quaternion();
            // Keep the quaternion in the hemisphere of the filtered one (q and −q are the same
            // rotation; a sign flip must not look like a jump to the filter).
            if qv.dot(f.filtered.rotation.quaternion()) < 0.0 {
                qv = -qv;
            }
            let mut r = [qv.w, qv.i, qv.j, qv.k];
            f.rot_filter.filter(&mut r, dt);
            let q = nalgebra::Quaternion::new(r[0], r[1], r[2], r[3]);
            let rot = if q.norm() > 1e-9 {
                normalized(&q)
            } else {
                pose.rotation
            };
            f.filtered = Pose::from_parts(Translation3::new(p[0], p[1], p[2]), rot);
            if let Some(j) = f.accepted_joints {
                let mut jv = [0.0; 7];
                jv.copy_from_slice(j.as_slice());
                f.joint_filter.filter(&mut jv, dt);
                let jv = JointVec::from_column_slice(&jv);
                if let Some(prev) = f.filtered_joints {
                    out.joint_increment = jv - prev;
                }
                f.filtered_joints = Some(jv);
            } else {
                f.filtered_joints = None;
            }
        }
        let engaged = raw.engaged && !dropout;
        let engage_edge = engaged && !f.was_engaged;
        if engage_edge || (engaged && (recovering || jump_accepted)) {
            out.reanchor = true;
            out.joint_increment = JointVec::zeros();
            f.base_origin = f.filtered.translation.vector;
        }
        f.was_engaged = engaged;
        f.was_dropout = dropout;
        out.engaged = engaged;
        out.dropout = dropout;
        out.gripper = f.gripper;
        out.joints = f.filtered_joints;
        out.pose = Pose::from_parts(
            Translation3::from(f.filtered.translation.vector - f.base_origin),
            f.filtered.rotation,
        );
        if dropout || !engaged {
            out.joint_increment = JointVec::zeros();
        }
    }
}

/// `q / |q|` with one division (the caller has checked `|q|` is well away from zero).
fn normalized(q: &nalgebra::Quaternion<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(q * (1.0 / q.norm()))
}

/// Whether `b` is farther than the limit's distance or angle from `a`. The angle between two unit
/// quaternions is `2 acos(|⟨q_a, q_b⟩|)`, so the rotation test compares the dot product with
/// `cos(max/2)` (no trigonometry per sample).
fn is_jump(a: &Pose, b: &Pose, limit: &JumpLimit) -> bool {
    let dp2 = (a.translation.vector - b.translation.vector).norm_squared();
    let dot = a.rotation.quaternion().dot(b.rotation.quaternion()).abs();
    dp2 > limit.max_m2 || dot < limit.cos_half
}

fn joint_jump(a: Option<JointVec>, b: Option<JointVec>, max_rad: f64) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => (a - b).amax() > max_rad,
        _ => false,
    }
}
