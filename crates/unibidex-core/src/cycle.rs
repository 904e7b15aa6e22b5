//! One record per control cycle: what came in, what the pipeline computed, what went out.
//!
//! The recorder and the trace writer consume these, so they never need the pipeline itself.

use crate::{Bimanual, FollowerState, HapticCue, JointCommand, Nanos, Pose, Sample};
use serde::{Deserialize, Serialize};

/// One arm's part of a cycle record.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmRecord {
    /// The follower state the tick started from.
    pub state: FollowerState,
    /// The command sent this tick.
    pub command: JointCommand,
    /// Tool pose from FK of the measured joints (robot base frame). NaN in every component on a
    /// tick where a follower was offline (no kinematics ran).
    pub tool: Pose,
    /// Desired tool pose (robot base frame). NaN in every component on a tick where a follower
    /// was offline.
    pub target: Pose,
    /// Whether this arm was engaged (following its target).
    pub engaged: bool,
    /// Residual `|J dq - e|` of the IK step.
    pub ik_residual: f64,
    /// Tracking error of the tool vs. target: position (m).
    pub tracking_error_m: f64,
    /// Tracking error of the tool vs. target: rotation (rad).
    pub tracking_error_rad: f64,
    /// Yoshikawa manipulability `sqrt(det(J Jᵀ))` at the measured configuration. NaN on a tick
    /// where a follower was offline.
    pub manipulability: f64,
    /// Number of joints clamped at a position limit this tick.
    pub joint_limit_hits: u32,
    /// Number of joints clamped at a velocity limit this tick.
    pub velocity_limit_hits: u32,
    /// Number of joints clamped at an acceleration limit this tick.
    #[serde(default)]
    pub acceleration_limit_hits: u32,
    /// Haptic cue computed this tick.
    pub haptic: HapticCue,
}

impl Default for ArmRecord {
    fn default() -> Self {
        Self {
            state: FollowerState::default(),
            command: JointCommand::default(),
            tool: Pose::identity(),
            target: Pose::identity(),
            engaged: false,
            ik_residual: 0.0,
            tracking_error_m: 0.0,
            tracking_error_rad: 0.0,
            manipulability: 0.0,
            joint_limit_hits: 0,
            velocity_limit_hits: 0,
            acceleration_limit_hits: 0,
            haptic: HapticCue::default(),
        }
    }
}

/// One control cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CycleRecord {
    /// Cycle counter.
    pub tick: u64,
    /// Control-loop time at the start of the tick.
    pub stamp: Nanos,
    /// The (preprocessed) device sample used this tick.
    pub sample: Sample,
    /// Whether the device sample was fresh this tick.
    pub input_fresh: bool,
    /// Per-arm records.
    pub arms: Bimanual<ArmRecord>,
    /// Index into Q_ref of the reference pair chosen this tick (`None` when the controller does not
    /// use Q_ref, or on a tick where a follower was offline).
    pub qref_index: Option<u16>,
    /// `true` while the watchdog holds the arms.
    pub watchdog: bool,
    /// Total watchdog trips so far.
    pub watchdog_trips: u32,
    /// Minimum distance between the two arms' link capsules this tick, m. NaN on a tick where a
    /// follower was offline (`arms[arm].state.online` is `false` for at least one arm).
    pub inter_arm_distance_m: f64,
    /// Time the control step took, ns.
    pub step_ns: u64,
    /// Where this tick's time went, stage by stage (absent in older logs: all 0).
    #[serde(default)]
    pub stages: StageTimes,
}

/// The latency of one tick's stages, ns: the pipeline fills the step stages, the control loop the
/// input ones. The step stages are timed on one tick in [`STAGE_TIMING_EVERY`] (`step_timed`;
/// on the others they read 0), which keeps the clock reads' cost off most ticks. A stage that
/// did not run on a timed tick (e.g. kinematics with a follower offline) reads 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct StageTimes {
    /// The input sample's origin (the XR frame time on the server clock, the start of the leader
    /// bus read) to its arrival in this process (the server's receipt, the read's completion).
    /// 0 for replayed and scripted input, by definition.
    pub device_to_server_ns: u64,
    /// The sample's arrival to the start of the tick that used it.
    pub sample_age_ns: u64,
    /// Preprocessing (filters, dropout, clutch).
    pub preprocess_ns: u32,
    /// Forward kinematics, Jacobians and link capsules of both arms.
    pub kinematics_ns: u32,
    /// Retargeting (device poses to tool targets).
    pub retarget_ns: u32,
    /// The control law and the PD term of both arms.
    pub control_ns: u32,
    /// The safety layer of both arms (joint position limits with braking, velocity and
    /// acceleration limits, the tool speed limit, the inter-arm distance, the watchdog).
    pub safety_ns: u32,
    /// Whether the step stages above were timed this tick.
    pub step_timed: bool,
    /// Glass to wire, on a tick that used a new sample and whose follower has no wire of its
    /// own (`unibidex_hal::BimanualFollower::wire_origin` false, e.g. the simulated cell): the
    /// sample's origin to the tick's command handed to the follower. 0 otherwise (a follower
    /// with a wire, such as the xArm driver, measures it at its socket write instead).
    pub glass_to_wire_ns: u64,
}

/// The pipeline times its stages on one tick in this many.
pub const STAGE_TIMING_EVERY: u64 = 8;
