//! Follower state and commands.

use crate::{JointVec, Nanos};
use serde::{Deserialize, Serialize};

/// How a follower arm is commanded (mirrors the xArm's modes 1 and 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CommandMode {
    /// Joint velocity commands (xArm mode 4).
    #[default]
    JointVelocity,
    /// Servo joint position targets (xArm mode 1).
    ServoJoint,
    /// Hold the current position (no motion).
    Hold,
}

/// One control tick's command to one follower arm.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct JointCommand {
    /// Which field below is meaningful.
    pub mode: CommandMode,
    /// Joint velocity command in rad/s (mode `JointVelocity`).
    pub velocity: JointVec,
    /// Joint position target in rad (mode `ServoJoint`; also the PD target in velocity mode).
    pub position: JointVec,
    /// Gripper command, 0 = open, 1 = closed.
    pub gripper: f64,
}

impl JointCommand {
    /// A hold command.
    pub fn hold() -> Self {
        Self {
            mode: CommandMode::Hold,
            ..Self::default()
        }
    }
}

/// What a follower arm reports each tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowerState {
    /// When this state was measured.
    pub stamp: Nanos,
    /// Joint positions, rad.
    pub q: JointVec,
    /// Joint velocities, rad/s.
    pub dq: JointVec,
    /// Measured (estimated) joint torques in N·m, including gravity and contact.
    pub tau: JointVec,
    /// Gripper opening, 0 = open, 1 = closed.
    pub gripper: f64,
    /// Controller error code (0 = none).
    pub error_code: u8,
    /// Controller warning code (0 = none).
    pub warn_code: u8,
    /// `true` when the follower is connected and reporting.
    pub online: bool,
}
