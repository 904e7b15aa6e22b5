//! The JSON messages of the raw log, one struct per channel, and their conversions from and to
//! the core types. Poses use the `{position: {x,y,z}, orientation: {x,y,z,w}}` layout Foxglove
//! recognises. Non-finite numbers are written as `null` and read back as NaN.

use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use unibidex_core::{
    ArmRecord, ArmSample, Bimanual, Buttons, CommandMode, CycleRecord, FollowerState, HapticCue,
    JointCommand, JointVec, Nanos, Pose, Sample, cycle::StageTimes,
};

/// A number that survives JSON even when it is NaN or infinite (written as `null`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Num(pub f64);

impl Serialize for Num {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        if self.0.is_finite() {
            s.serialize_f64(self.0)
        } else {
            s.serialize_none()
        }
    }
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Num(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN)))
    }
}

/// Seven joint values.
pub type Joints = [Num; 7];

fn joints(v: &JointVec) -> Joints {
    let mut out = [Num(0.0); 7];
    for (o, x) in out.iter_mut().zip(v.iter()) {
        *o = Num(*x);
    }
    out
}

fn joint_vec(j: &Joints) -> JointVec {
    JointVec::from_fn(|i, _| j[i].0)
}

/// A 3-vector.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct Vec3 {
    /// x.
    pub x: Num,
    /// y.
    pub y: Num,
    /// z.
    pub z: Num,
}

/// A quaternion.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct Quat {
    /// x.
    pub x: Num,
    /// y.
    pub y: Num,
    /// z.
    pub z: Num,
    /// w.
    pub w: Num,
}

/// A pose (metres, unit quaternion).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct WirePose {
    /// Translation.
    pub position: Vec3,
    /// Rotation.
    pub orientation: Quat,
}

impl From<&Pose> for WirePose {
    fn from(p: &Pose) -> Self {
        let t = &p.translation.vector;
        let q = p.rotation.quaternion();
        Self {
            position: Vec3 {
                x: Num(t.x),
                y: Num(t.y),
                z: Num(t.z),
            },
            orientation: Quat {
                x: Num(q.i),
                y: Num(q.j),
                z: Num(q.k),
                w: Num(q.w),
            },
        }
    }
}

impl WirePose {
    /// Back to a pose (the quaternion is taken as stored, not renormalised).
    pub fn to_pose(&self) -> Pose {
        let o = &self.orientation;
        let q = Quaternion::new(o.w.0, o.x.0, o.y.0, o.z.0);
        Pose::from_parts(
            Translation3::new(self.position.x.0, self.position.y.0, self.position.z.0),
            UnitQuaternion::new_unchecked(q),
        )
    }
}

/// One arm of a device sample.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct WireArmSample {
    /// Device-frame pose.
    pub pose: WirePose,
    /// Leader joints, when the device is a leader arm.
    pub joints: Option<Joints>,
    /// Gripper command 0..1.
    pub gripper: Num,
    /// Clutch.
    pub engaged: bool,
    /// Tracking valid.
    pub tracked: bool,
}

/// Channel `/input/sample`: a fresh device sample.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct WireSample {
    /// Control tick that consumed it.
    pub tick: u64,
    /// Device stamp, ns.
    pub stamp_ns: u64,
    /// Device sequence number.
    pub seq: u64,
    /// Left arm.
    pub left: WireArmSample,
    /// Right arm.
    pub right: WireArmSample,
    /// Operator buttons.
    pub buttons: Buttons,
}

impl WireSample {
    /// From a core sample.
    pub fn new(tick: u64, s: &Sample) -> Self {
        let arm = |a: &ArmSample| WireArmSample {
            pose: WirePose::from(&a.pose),
            joints: a.joints.as_ref().map(joints),
            gripper: Num(a.gripper),
            engaged: a.engaged,
            tracked: a.tracked,
        };
        Self {
            tick,
            stamp_ns: s.stamp.0,
            seq: s.seq,
            left: arm(&s.arms.left),
            right: arm(&s.arms.right),
            buttons: s.buttons,
        }
    }

    /// Back to a core sample.
    pub fn to_sample(&self) -> Sample {
        let arm = |a: &WireArmSample| ArmSample {
            pose: a.pose.to_pose(),
            joints: a.joints.as_ref().map(joint_vec),
            gripper: a.gripper.0,
            engaged: a.engaged,
            tracked: a.tracked,
        };
        Sample {
            stamp: Nanos(self.stamp_ns),
            seq: self.seq,
            arms: Bimanual::new(arm(&self.left), arm(&self.right)),
            buttons: self.buttons,
        }
    }
}

/// One follower arm's state.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct WireFollower {
    /// Measurement stamp, ns.
    pub stamp_ns: u64,
    /// Joint positions, rad.
    pub q: Joints,
    /// Joint velocities, rad/s.
    pub dq: Joints,
    /// Joint torques, N·m.
    pub tau: Joints,
    /// Gripper 0..1.
    pub gripper: Num,
    /// Error code.
    pub error_code: u8,
    /// Warning code.
    pub warn_code: u8,
    /// Online.
    pub online: bool,
}

impl From<&FollowerState> for WireFollower {
    fn from(s: &FollowerState) -> Self {
        Self {
            stamp_ns: s.stamp.0,
            q: joints(&s.q),
            dq: joints(&s.dq),
            tau: joints(&s.tau),
            gripper: Num(s.gripper),
            error_code: s.error_code,
            warn_code: s.warn_code,
            online: s.online,
        }
    }
}

impl WireFollower {
    /// Back to the core type.
    pub fn to_state(&self) -> FollowerState {
        FollowerState {
            stamp: Nanos(self.stamp_ns),
            q: joint_vec(&self.q),
            dq: joint_vec(&self.dq),
            tau: joint_vec(&self.tau),
            gripper: self.gripper.0,
            error_code: self.error_code,
            warn_code: self.warn_code,
            online: self.online,
        }
    }
}

/// One arm's command.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct WireCommand {
    /// Command mode.
    pub mode: CommandMode,
    /// Joint velocities, rad/s.
    pub velocity: Joints,
    /// Joint positions, rad.
    pub position: Joints,
    /// Gripper 0..1.
    pub gripper: Num,
}

impl From<&JointCommand> for WireCommand {
    fn from(c: &JointCommand) -> Self {
        Self {
            mode: c.mode,
            velocity: joints(&c.velocity),
            position: joints(&c.position),
            gripper: Num(c.gripper),
        }
    }
}

impl WireCommand {
    /// Back to the core type.
    pub fn to_command(&self) -> JointCommand {
        JointCommand {
            mode: self.mode,
            velocity: joint_vec(&self.velocity),
            position: joint_vec(&self.position),
            gripper: self.gripper.0,
        }
    }
}

/// One arm's haptic cue.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct WireHaptic {
    /// Estimated external torque, N·m.
    pub tau_ext: Joints,
    /// Leader torque, N·m.
    pub leader_torque: Joints,
    /// Vibration 0..1.
    pub vibration: Num,
    /// Vibration duration, s.
    pub vibration_s: Num,
}

impl From<&HapticCue> for WireHaptic {
    fn from(h: &HapticCue) -> Self {
        Self {
            tau_ext: joints(&h.tau_ext),
            leader_torque: joints(&h.leader_torque),
            vibration: Num(h.vibration),
            vibration_s: Num(h.vibration_s),
        }
    }
}

impl WireHaptic {
    /// Back to the core type.
    pub fn to_cue(&self) -> HapticCue {
        HapticCue {
            tau_ext: joint_vec(&self.tau_ext),
            leader_torque: joint_vec(&self.leader_torque),
            vibration: self.vibration.0,
            vibration_s: self.vibration_s.0,
            // Not in the raw log's schema.
            ..HapticCue::default()
        }
    }
}

/// A per-arm pair with the tick it belongs to (channels `/follower/state`, `/follower/command`,
/// `/haptic`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct WirePair<T> {
    /// Control tick.
    pub tick: u64,
    /// Left arm.
    pub left: T,
    /// Right arm.
    pub right: T,
}

/// One arm's controller internals.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct WireArmInternals {
    /// Engaged (following its target).
    pub engaged: bool,
    /// IK residual.
    pub ik_residual: Num,
    /// Tracking error, m.
    pub tracking_error_m: Num,
    /// Tracking error, rad.
    pub tracking_error_rad: Num,
    /// Manipulability.
    pub manipulability: Num,
    /// Joints clamped at a position limit.
    pub joint_limit_hits: u32,
    /// Joints clamped at a velocity/acceleration limit.
    pub velocity_limit_hits: u32,
    /// Measured tool pose.
    pub tool: WirePose,
    /// Desired tool pose.
    pub target: WirePose,
}

/// Channel `/control/cycle`: the controller internals of one tick (written last of the tick).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct WireCycle {
    /// Control tick.
    pub tick: u64,
    /// Control-loop stamp, ns.
    pub stamp_ns: u64,
    /// Whether the device sample was fresh.
    pub input_fresh: bool,
    /// Chosen Q_ref index.
    pub qref_index: Option<u16>,
    /// Watchdog holding.
    pub watchdog: bool,
    /// Watchdog trips so far.
    pub watchdog_trips: u32,
    /// Inter-arm distance, m.
    pub inter_arm_distance_m: Num,
    /// Control step time, ns.
    pub step_ns: u64,
    /// Latency per stage of this tick, ns (absent in older logs: all 0).
    #[serde(default)]
    pub stages: StageTimes,
    /// Left arm.
    pub left: WireArmInternals,
    /// Right arm.
    pub right: WireArmInternals,
}

impl WireCycle {
    /// From a cycle record.
    pub fn new(r: &CycleRecord) -> Self {
        let arm = |a: &ArmRecord| WireArmInternals {
            engaged: a.engaged,
            ik_residual: Num(a.ik_residual),
            tracking_error_m: Num(a.tracking_error_m),
            tracking_error_rad: Num(a.tracking_error_rad),
            manipulability: Num(a.manipulability),
            joint_limit_hits: a.joint_limit_hits,
            velocity_limit_hits: a.velocity_limit_hits,
            tool: WirePose::from(&a.tool),
            target: WirePose::from(&a.target),
        };
        Self {
            tick: r.tick,
            stamp_ns: r.stamp.0,
            input_fresh: r.input_fresh,
            qref_index: r.qref_index,
            watchdog: r.watchdog,
            watchdog_trips: r.watchdog_trips,
            inter_arm_distance_m: Num(r.inter_arm_distance_m),
            step_ns: r.step_ns,
            stages: r.stages,
            left: arm(&r.arms.left),
            right: arm(&r.arms.right),
        }
    }

    /// Writes these fields into `r` (the other streams fill the rest).
    pub fn apply(&self, r: &mut CycleRecord) {
        r.tick = self.tick;
        r.stamp = Nanos(self.stamp_ns);
        r.input_fresh = self.input_fresh;
        r.qref_index = self.qref_index;
        r.watchdog = self.watchdog;
        r.watchdog_trips = self.watchdog_trips;
        r.inter_arm_distance_m = self.inter_arm_distance_m.0;
        r.step_ns = self.step_ns;
        r.stages = self.stages;
        for (w, a) in [
            (&self.left, &mut r.arms.left),
            (&self.right, &mut r.arms.right),
        ] {
            a.engaged = w.engaged;
            a.ik_residual = w.ik_residual.0;
            a.tracking_error_m = w.tracking_error_m.0;
            a.tracking_error_rad = w.tracking_error_rad.0;
            a.manipulability = w.manipulability.0;
            a.joint_limit_hits = w.joint_limit_hits;
            a.velocity_limit_hits = w.velocity_limit_hits;
            a.tool = w.tool.to_pose();
            a.target = w.target.to_pose();
        }
    }
}

/// Channel `/follower/limiter`: the last-line limiter's counts after a tick it intervened in
/// (cumulative since the start of the session).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct WireLimiter {
    /// The tick.
    pub tick: u64,
    /// Its stamp, ns.
    pub stamp_ns: u64,
    /// Commands checked so far (per arm).
    pub checked: u64,
    /// The left arm's interventions, per reason, and its commands replaced by a hold.
    pub left: unibidex_hal::InterventionCounts,
    /// The right arm's.
    pub right: unibidex_hal::InterventionCounts,
}

impl WireLimiter {
    /// The counts of `report` after the tick of `rec`.
    pub fn new(rec: &CycleRecord, report: &unibidex_hal::LimiterReport) -> Self {
        Self {
            tick: rec.tick,
            stamp_ns: rec.stamp.0,
            checked: report.checked,
            left: report.arms.left,
            right: report.arms.right,
        }
    }
}

/// Channel `/recorder/episode`: an episode command as the recorder executed it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct WireEpisode {
    /// Tick of the last record before the command.
    pub tick: u64,
    /// Its stamp, ns.
    pub stamp_ns: u64,
    /// `"start"`, `"stop"` or `"discard"`.
    pub event: String,
    /// The task, for `"start"`.
    pub task: Option<String>,
    /// For a `"stop"`: the episode did not end by a stop command but was cut off by the end of
    /// the recording (the session's duration or input ran out, or a signal stopped it).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub cut_off: bool,
}

/// One mesh of `/scene/model`: flat vertex positions (m, 3 per vertex, in the body's frame or,
/// for a fixed mesh, the world's) and triangle indices (3 per triangle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireMesh {
    /// `[x0, y0, z0, x1, …]`, m.
    pub positions: Vec<f32>,
    /// `[a0, b0, c0, a1, …]`.
    pub indices: Vec<u32>,
    /// Base colour, `RGB8`.
    pub color: [u8; 3],
    /// The mesh bounds a solid (back faces may be skipped).
    #[serde(default)]
    pub closed: bool,
}

impl WireMesh {
    /// The wire form of `m`.
    pub fn of(m: &unibidex_camera::render::Mesh) -> Self {
        Self {
            positions: m.positions.iter().flatten().copied().collect(),
            indices: m.triangles.iter().flatten().copied().collect(),
            color: m.color,
            closed: m.closed,
        }
    }

    /// The mesh again; `None` when it is malformed (lengths not multiples of 3, an index out of
    /// range, a position not finite).
    pub fn to_mesh(&self) -> Option<unibidex_camera::render::Mesh> {
        if !self.positions.len().is_multiple_of(3) || !self.indices.len().is_multiple_of(3) {
            return None;
        }
        let positions = self
            .positions
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        let triangles = self
            .indices
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        unibidex_camera::render::Mesh::new(positions, triangles, self.color, self.closed).ok()
    }
}

/// Channel `/scene/model`: the cell's geometry (one message, at the start of the log).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireSceneModel {
    /// What each posed body is, parallel to `bodies`.
    pub labels: Vec<String>,
    /// One mesh per posed body, in the order of `/scene/poses`.
    pub bodies: Vec<WireMesh>,
    /// Meshes fixed in the world.
    pub statics: Vec<WireMesh>,
    /// Colour where no mesh is, `RGB8`.
    pub background: [u8; 3],
}

impl WireSceneModel {
    /// The wire form of `m`.
    pub fn of(m: &unibidex_camera::render::SceneModel) -> Self {
        Self {
            labels: m.labels.clone(),
            bodies: m.bodies.iter().map(WireMesh::of).collect(),
            statics: m.statics.iter().map(WireMesh::of).collect(),
            background: m.background,
        }
    }

    /// The scene model again; `None` when a mesh is malformed or the labels do not match the
    /// bodies.
    pub fn to_model(&self) -> Option<unibidex_camera::render::SceneModel> {
        if self.labels.len() != self.bodies.len() {
            return None;
        }
        Some(unibidex_camera::render::SceneModel {
            bodies: self
                .bodies
                .iter()
                .map(WireMesh::to_mesh)
                .collect::<Option<_>>()?,
            labels: self.labels.clone(),
            statics: self
                .statics
                .iter()
                .map(WireMesh::to_mesh)
                .collect::<Option<_>>()?,
            background: self.background,
        })
    }
}

/// Channel `/scene/poses`: the world pose of every body of `/scene/model` at one tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WireScenePoses {
    /// The control tick.
    pub tick: u64,
    /// Its stamp, ns.
    pub stamp_ns: u64,
    /// `[x, y, z, qx, qy, qz, qw]` per body, m and unit quaternions (`null`: not finite).
    pub poses: Vec<Option<f32>>,
}

impl WireScenePoses {
    /// The wire form of `s` (its first `len` bodies).
    pub fn of(s: &unibidex_core::SceneState) -> Self {
        let finite = |v: f32| v.is_finite().then_some(v);
        Self {
            tick: s.tick,
            stamp_ns: s.stamp.0,
            poses: s
                .bodies()
                .iter()
                .flat_map(|p| [p.t[0], p.t[1], p.t[2], p.q[0], p.q[1], p.q[2], p.q[3]].map(finite))
                .collect(),
        }
    }

    /// The poses as a scene state (at most [`unibidex_core::MAX_SCENE_BODIES`] bodies; a pose
    /// with a missing component is the identity).
    pub fn to_state(&self) -> unibidex_core::SceneState {
        let mut s = unibidex_core::SceneState {
            stamp: unibidex_core::Nanos(self.stamp_ns),
            tick: self.tick,
            ..unibidex_core::SceneState::default()
        };
        let mut n = 0;
        for (dst, c) in s.poses.iter_mut().zip(self.poses.chunks_exact(7)) {
            if let [
                Some(x),
                Some(y),
                Some(z),
                Some(qx),
                Some(qy),
                Some(qz),
                Some(qw),
            ] = *c
            {
                *dst = unibidex_core::ScenePose {
                    t: [x, y, z],
                    q: [qx, qy, qz, qw],
                };
            }
            n += 1;
        }
        s.len = n as u16;
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cycle_channel_carries_the_stage_latencies() {
        let r = CycleRecord {
            stages: StageTimes {
                device_to_server_ns: 3_100_000,
                sample_age_ns: 1_200_000,
                preprocess_ns: 90,
                kinematics_ns: 410,
                retarget_ns: 70,
                control_ns: 820,
                safety_ns: 210,
                step_timed: true,
                glass_to_wire_ns: 4_350_000,
            },
            ..CycleRecord::default()
        };
        let json = serde_json::to_string(&WireCycle::new(&r)).expect("json");
        let back: WireCycle = serde_json::from_str(&json).expect("parse");
        let mut out = CycleRecord::default();
        back.apply(&mut out);
        assert_eq!(out.stages, r.stages);
        // A log written before the stages existed reads them as 0.
        let mut v: serde_json::Value = serde_json::from_str(&json).expect("value");
        v.as_object_mut().expect("object").remove("stages");
        let old: WireCycle = serde_json::from_value(v).expect("old form");
        assert_eq!(old.stages, StageTimes::default());
    }

    #[test]
    fn scene_poses_and_model_round_trip() {
        let mut st = unibidex_core::SceneState {
            tick: 42,
            stamp: unibidex_core::Nanos(168_000_000),
            len: 2,
            ..unibidex_core::SceneState::default()
        };
        st.poses[1] = unibidex_core::ScenePose {
            t: [0.4, -0.1, 0.02],
            q: [
                0.0,
                0.0,
                std::f32::consts::FRAC_1_SQRT_2,
                std::f32::consts::FRAC_1_SQRT_2,
            ],
        };
        let w = WireScenePoses::of(&st);
        assert_eq!(w.poses.len(), 14);
        let json = serde_json::to_string(&w).expect("json");
        let back: WireScenePoses = serde_json::from_str(&json).expect("parse");
        let s2 = back.to_state();
        assert_eq!((s2.tick, s2.stamp, s2.len), (42, st.stamp, 2));
        assert_eq!(s2.poses[1], st.poses[1]);
        // A truncated or oversized message is bounded by the state's capacity.
        let huge = WireScenePoses {
            tick: 0,
            stamp_ns: 0,
            poses: vec![Some(0.0); 7 * (unibidex_core::MAX_SCENE_BODIES + 5) + 3],
        };
        assert_eq!(
            usize::from(huge.to_state().len),
            unibidex_core::MAX_SCENE_BODIES
        );

        let mesh = unibidex_camera::render::Mesh::cuboid([0.1, 0.2, 0.3], [9, 8, 7]);
        let model = unibidex_camera::render::SceneModel {
            bodies: vec![mesh.clone()],
            labels: vec!["table".into()],
            statics: vec![mesh],
            background: [1, 2, 3],
        };
        let w = WireSceneModel::of(&model);
        let back: WireSceneModel =
            serde_json::from_str(&serde_json::to_string(&w).expect("json")).expect("parse");
        let m = back.to_model().expect("valid");
        assert_eq!(m.labels, model.labels);
        assert_eq!(m.bodies[0].positions, model.bodies[0].positions);
        assert_eq!(m.bodies[0].triangles, model.bodies[0].triangles);
        // An index past the vertices, or labels that do not match the bodies: refused.
        let mut bad = back.clone();
        bad.bodies[0].indices[0] = 10_000;
        assert!(bad.to_model().is_none());
        let mut bad = back;
        bad.labels.push("extra".into());
        assert!(bad.to_model().is_none());
    }
}
