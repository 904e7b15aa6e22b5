//! The latest-value slot between the control thread and the view server.
//!
//! ```text
//! control thread ──ViewObserver: fill a scratch Snapshot, try_lock + copy──▶ [Slot] ◀── viewer tasks: lock + copy at their rate
//! ```
//!
//! The control thread fills its own preallocated [`Snapshot`] and copies it into the slot with
//! `try_lock`: it never waits (if a viewer task holds the lock for its copy, that tick is simply
//! not published and the next one is) and never allocates. A viewer task holds the lock only for
//! the copy of one snapshot (a few kB). Nothing queues: a viewer that reads slowly sees fewer,
//! newer states. With no viewer connected the observer does nothing at all.

use crate::scene::pose7;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use unibidex_core::{Arm, Bimanual, CycleRecord, DOF, Pose, SceneState};

/// One arm's part of a [`Snapshot`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmSnapshot {
    /// Measured joints, rad.
    pub q: [f64; DOF],
    /// Measured gripper state (the follower's unit: 0 open … 1 closed).
    pub gripper: f64,
    /// Tool pose from FK of the measured joints, world frame, `[x, y, z, qx, qy, qz, qw]`.
    pub tool: [f32; 7],
    /// Target tool pose, world frame, `[x, y, z, qx, qy, qz, qw]`.
    pub target: [f32; 7],
    /// Whether the arm follows its target.
    pub engaged: bool,
    /// Tracking error, m.
    pub tracking_error_m: f64,
    /// Tracking error, rad.
    pub tracking_error_rad: f64,
    /// Joints clamped at a position, velocity or acceleration limit this tick.
    pub limit_hits: [u32; 3],
    /// Joint-space distance from the measured joints to this arm's half of the nearest Q_ref
    /// pair (what the null-space term pulls toward), rad; NaN without one.
    pub qref_pull_rad: f64,
    /// Estimated external force at the tool, world frame, N (from the estimated external joint
    /// torques); `None` without a robot model or when not finite.
    pub tool_force_n: Option<[f32; 3]>,
}

impl Default for ArmSnapshot {
    fn default() -> Self {
        Self {
            q: [0.0; DOF],
            gripper: 0.0,
            tool: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            target: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            engaged: false,
            tracking_error_m: 0.0,
            tracking_error_rad: 0.0,
            limit_hits: [0; 3],
            qref_pull_rad: f64::NAN,
            tool_force_n: None,
        }
    }
}

/// What a viewer sees of one control tick. `Copy` and fixed-size, so publishing never
/// allocates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot {
    /// Publication counter (0: nothing published yet).
    pub seq: u64,
    /// The control tick.
    pub tick: u64,
    /// Control-loop time of the tick, ns.
    pub stamp_ns: u64,
    /// The cell's body poses (empty when the follower has no scene).
    pub scene: SceneState,
    /// Per arm.
    pub arms: Bimanual<ArmSnapshot>,
    /// Whether the watchdog holds the arms.
    pub watchdog: bool,
    /// Watchdog trips so far.
    pub watchdog_trips: u32,
    /// Closest distance between the arms' link capsules, m.
    pub inter_arm_distance_m: f64,
    /// Whether the session records.
    pub recording: bool,
    /// Index of the nearest Q_ref pair into [`crate::SceneDesc::qref`], if any.
    pub qref_index: Option<u16>,
    /// Whether `chain` holds this tick's capsule chains (followers without cell geometry).
    pub has_chain: bool,
    /// Per arm, world positions of joint origins 1–7 and of the tool (the robot model's capsule
    /// chain, as the inter-arm distance sees it), m.
    pub chain: Bimanual<[[f32; 3]; 8]>,
}

impl Default for Snapshot {
    fn default() -> Self {
        Self {
            seq: 0,
            tick: 0,
            stamp_ns: 0,
            scene: SceneState::default(),
            arms: Bimanual::new(ArmSnapshot::default(), ArmSnapshot::default()),
            watchdog: false,
            watchdog_trips: 0,
            inter_arm_distance_m: f64::INFINITY,
            recording: false,
            qref_index: None,
            has_chain: false,
            chain: Bimanual::splat([[0.0; 3]; 8]),
        }
    }
}

/// The latest-value slot, shared by the observer and the server.
#[derive(Debug, Default)]
pub struct Slot {
    latest: Mutex<Snapshot>,
    /// Connected viewers (the observer publishes only while there is one).
    pub(crate) viewers: AtomicUsize,
    /// Ticks not published because a viewer held the slot at that instant.
    pub(crate) contended: AtomicU64,
    /// Set when the session has ended.
    pub(crate) ended: AtomicBool,
}

impl Slot {
    /// A copy of the newest snapshot (`None` if the lock was poisoned).
    pub fn latest(&self) -> Option<Snapshot> {
        self.latest.lock().ok().map(|g| *g)
    }

    /// Number of viewers connected now.
    pub fn viewers(&self) -> usize {
        self.viewers.load(Ordering::Relaxed)
    }

    /// Ticks that were not published because a viewer was copying the slot.
    pub fn contended(&self) -> u64 {
        self.contended.load(Ordering::Relaxed)
    }

    /// Publishes `s` if the slot is free; never waits. Returns whether it was published.
    pub fn try_publish(&self, s: &Snapshot) -> bool {
        match self.latest.try_lock() {
            Ok(mut g) => {
                *g = *s;
                true
            }
            Err(_) => {
                self.contended.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }
}

/// The [`unibidex_runtime::CycleObserver`] that feeds the view from the control thread.
#[derive(Debug)]
pub struct ViewObserver {
    slot: std::sync::Arc<Slot>,
    scratch: Box<Snapshot>,
    bases: Bimanual<Pose>,
    recording: bool,
    /// Shortest interval between two publications, ns.
    min_interval_ns: u64,
    last_published_ns: Option<u64>,
    kinematics: Option<Box<Kinematics>>,
    /// The session's Q_ref pairs (joints, rad), for the null-space pull's size.
    qref: Vec<Bimanual<[f64; DOF]>>,
}

/// The robot model and its scratch data, for the capsule chains of followers without cell
/// geometry.
#[derive(Debug)]
struct Kinematics {
    model: unibidex_model::Model,
    data: unibidex_model::Data<DOF>,
}

impl ViewObserver {
    /// An observer publishing into `slot`; `bases` are the arms' base poses in the world (the
    /// cycle records' tool and target poses are in the base frames).
    pub(crate) fn new(slot: std::sync::Arc<Slot>, bases: Bimanual<Pose>, max_rate_hz: f64) -> Self {
        Self {
            slot,
            scratch: Box::default(),
            bases,
            recording: false,
            min_interval_ns: (1e9 / max_rate_hz.max(1.0)) as u64,
            last_published_ns: None,
            kinematics: None,
            qref: Vec::new(),
        }
    }

    /// Draws followers without cell geometry (real arms, the kinematic cell) as the robot
    /// model's capsule chain at their measured joints. Fails if the model has not 7 joints.
    pub fn set_model(&mut self, model: &unibidex_model::Model) -> Result<(), crate::ViewError> {
        let data = unibidex_model::Data::<DOF>::new(model)
            .map_err(|e| crate::ViewError::Config(format!("robot model: {e}")))?;
        self.kinematics = Some(Box::new(Kinematics {
            model: model.clone(),
            data,
        }));
        Ok(())
    }

    /// The session's Q_ref pairs (both arms' joints, rad, in the order of
    /// [`crate::SceneDesc::qref`]), so a snapshot carries the null-space pull's size.
    pub fn set_qref(&mut self, pairs: Vec<Bimanual<[f64; DOF]>>) {
        self.qref = pairs;
    }

    /// Fills each arm's Q_ref pull and, with a robot model, from one forward-kinematics pass
    /// at the measured joints (into preallocated data: no allocation) its estimated tool force
    /// and, when `chain` (a follower without cell geometry), its capsule chain.
    fn fill_model(&mut self, rec: &CycleRecord, chain: bool) {
        let s = &mut *self.scratch;
        let pair = rec.qref_index.and_then(|k| self.qref.get(usize::from(k)));
        let mut k = self.kinematics.as_deref_mut();
        for arm in Arm::BOTH {
            let a = &mut s.arms[arm];
            a.qref_pull_rad = pair.map_or(f64::NAN, |p| {
                p[arm]
                    .iter()
                    .zip(a.q.iter())
                    .map(|(r, q)| (r - q) * (r - q))
                    .sum::<f64>()
                    .sqrt()
            });
            a.tool_force_n = None;
            let Some(k) = k.as_deref_mut() else { continue };
            crate::kinematics::kinematics(&k.model, &mut k.data, &a.q);
            let base = &self.bases[arm];
            a.tool_force_n =
                crate::kinematics::tool_force(&k.data, &rec.arms[arm].haptic.tau_ext, base);
            if chain {
                s.chain[arm] = crate::kinematics::chain_points(&k.data, base);
            }
        }
        s.has_chain = chain && k.is_some();
    }

    /// Shows the session as recording (or not).
    pub fn set_recording(&mut self, on: bool) {
        self.recording = on;
    }

    fn fill(&mut self, rec: &CycleRecord) {
        let s = &mut *self.scratch;
        s.seq = s.seq.wrapping_add(1);
        s.tick = rec.tick;
        s.stamp_ns = rec.stamp.0;
        for arm in Arm::BOTH {
            let r = &rec.arms[arm];
            let b = &self.bases[arm];
            let a = &mut s.arms[arm];
            for (d, v) in a.q.iter_mut().zip(r.state.q.iter()) {
                *d = *v;
            }
            a.gripper = r.state.gripper;
            a.tool = pose7(&(b * r.tool));
            a.target = pose7(&(b * r.target));
            a.engaged = r.engaged;
            a.tracking_error_m = r.tracking_error_m;
            a.tracking_error_rad = r.tracking_error_rad;
            a.limit_hits = [
                r.joint_limit_hits,
                r.velocity_limit_hits,
                r.acceleration_limit_hits,
            ];
        }
        s.watchdog = rec.watchdog;
        s.watchdog_trips = rec.watchdog_trips;
        s.inter_arm_distance_m = rec.inter_arm_distance_m;
        s.recording = self.recording;
        s.qref_index = rec.qref_index;
    }

    fn due(&mut self, stamp_ns: u64) -> bool {
        if self.slot.viewers.load(Ordering::Relaxed) == 0 {
            return false;
        }
        match self.last_published_ns {
            Some(t) if stamp_ns >= t && stamp_ns - t < self.min_interval_ns => false,
            _ => {
                self.last_published_ns = Some(stamp_ns);
                true
            }
        }
    }
}

impl unibidex_runtime::CycleObserver for ViewObserver {
    fn on_cycle(&mut self, rec: &CycleRecord) {
        if !self.due(rec.stamp.0) {
            return;
        }
        self.fill(rec);
        self.scratch.scene.len = 0;
        self.fill_model(rec, true);
        self.slot.try_publish(&self.scratch);
    }

    fn on_cycle_with(&mut self, rec: &CycleRecord, follower: &dyn unibidex_hal::BimanualFollower) {
        if !self.due(rec.stamp.0) {
            return;
        }
        self.fill(rec);
        let has_scene = follower.scene_state(&mut self.scratch.scene);
        if !has_scene {
            self.scratch.scene.len = 0;
        }
        self.fill_model(rec, !has_scene);
        self.slot.try_publish(&self.scratch);
    }

    fn finish(&mut self) -> Result<(), unibidex_runtime::RuntimeError> {
        self.slot.ended.store(true, Ordering::Release);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;
    use unibidex_runtime::CycleObserver;

    #[test]
    fn publishes_only_with_viewers_and_at_most_at_its_rate() {
        let slot = Arc::new(Slot::default());
        let mut obs = ViewObserver::new(slot.clone(), Bimanual::splat(Pose::identity()), 100.0);
        let mut rec = CycleRecord::default();
        obs.on_cycle(&rec);
        assert_eq!(slot.latest().map(|s| s.seq), Some(0), "no viewer: nothing");
        slot.viewers.store(1, Ordering::Relaxed);
        for k in 0..25 {
            rec.tick = k;
            rec.stamp = unibidex_core::Nanos(k * 4_000_000);
            obs.on_cycle(&rec);
        }
        let s = slot.latest().unwrap_or_default();
        // 25 ticks of 4 ms at most every 10 ms: ticks 0, 3, 6, … 24.
        assert_eq!(s.seq, 9);
        assert_eq!(s.tick, 24);
    }

    #[test]
    fn a_held_slot_is_skipped_not_waited_for() {
        let slot = Arc::new(Slot::default());
        slot.viewers.store(1, Ordering::Relaxed);
        let mut obs = ViewObserver::new(slot.clone(), Bimanual::splat(Pose::identity()), 1e9);
        let rec = CycleRecord::default();
        let guard = slot.latest.lock();
        obs.on_cycle(&rec);
        assert_eq!(slot.contended(), 1);
        drop(guard);
        obs.on_cycle(&CycleRecord {
            tick: 1,
            stamp: unibidex_core::Nanos(1),
            ..CycleRecord::default()
        });
        assert_eq!(slot.latest().map(|s| s.tick), Some(1));
    }

    #[test]
    fn followers_without_geometry_get_the_model_chain_at_their_joints() {
        let slot = Arc::new(Slot::default());
        slot.viewers.store(1, Ordering::Relaxed);
        let base = Pose::translation(0.0, 0.3, 0.0);
        let mut obs = ViewObserver::new(slot.clone(), Bimanual::splat(base), 1e9);
        let model = unibidex_model::Model::xarm7(&unibidex_model::Xarm7Options::default());
        assert!(obs.set_model(&model).is_ok());
        let mut rec = CycleRecord::default();
        obs.on_cycle(&rec);
        let a = slot.latest().unwrap_or_default();
        assert!(a.has_chain);
        // Joint 1 sits on the base, the tool above it (all joints at zero: arm stretched up/out).
        let c = a.chain.left;
        assert!((c[0][1] - 0.3).abs() < 1e-4, "{c:?}");
        assert!(c.iter().flatten().all(|v| v.is_finite()));
        rec.stamp = unibidex_core::Nanos(1);
        rec.arms.left.state.q[1] = 0.8;
        obs.on_cycle(&rec);
        let b = slot.latest().unwrap_or_default();
        assert_ne!(
            b.chain.left[7], a.chain.left[7],
            "the tool moved with joint 2"
        );
        assert_eq!(b.chain.right, a.chain.right, "the other arm did not");
    }

    #[test]
    fn the_nearest_pair_gives_each_arm_its_pull_and_the_model_a_tool_force() {
        let slot = Arc::new(Slot::default());
        slot.viewers.store(1, Ordering::Relaxed);
        let mut obs = ViewObserver::new(slot.clone(), Bimanual::splat(Pose::identity()), 1e9);
        let mut rec = CycleRecord::default();
        obs.on_cycle(&rec);
        let s = slot.latest().unwrap_or_default();
        assert_eq!(s.qref_index, None);
        assert!(s.arms.left.qref_pull_rad.is_nan(), "no set: no pull");
        assert_eq!(s.arms.left.tool_force_n, None, "no model: no force");

        let pair = Bimanual::new([0.3, 0.0, 0.0, 0.4, 0.0, 0.0, 0.0], [0.0; DOF]);
        obs.set_qref(vec![Bimanual::splat([0.0; DOF]), pair]);
        let model = unibidex_model::Model::xarm7(&unibidex_model::Xarm7Options::default());
        assert!(obs.set_model(&model).is_ok());
        rec.stamp = unibidex_core::Nanos(1);
        rec.qref_index = Some(1);
        rec.arms.right.haptic.tau_ext[1] = 2.0;
        obs.on_cycle(&rec);
        let s = slot.latest().unwrap_or_default();
        assert_eq!(s.qref_index, Some(1));
        assert!(
            (s.arms.left.qref_pull_rad - 0.5).abs() < 1e-12,
            "|(0.3, 0.4)| = 0.5"
        );
        assert_eq!(s.arms.right.qref_pull_rad, 0.0);
        let f = s.arms.right.tool_force_n.expect("force");
        assert!(
            f.iter().any(|v| v.abs() > 0.5),
            "a shoulder torque is a force at the tool: {f:?}"
        );
        assert_eq!(s.arms.left.tool_force_n, Some([0.0; 3]));
        // An index past the set (a recording without it) shows no pull.
        rec.stamp = unibidex_core::Nanos(2);
        rec.qref_index = Some(9);
        obs.on_cycle(&rec);
        assert!(
            slot.latest()
                .unwrap_or_default()
                .arms
                .left
                .qref_pull_rad
                .is_nan()
        );
    }
}
