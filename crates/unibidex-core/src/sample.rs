//! Device input samples: one type for every input device.
//!
//! A VR controller and a leader arm differ only in which fields they fill: both give a pose per
//! arm in the device's own frame; a leader arm also gives its joint angles (the pose then comes
//! from forward kinematics of the leader's own model).

use crate::{Bimanual, JointVec, Nanos, Pose};
use serde::{Deserialize, Serialize};

/// Which kind of device produced a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Modality {
    /// VR controllers: poses only, the joint-matching increment is zero.
    #[default]
    Vr,
    /// Leader arms: joint angles (and the pose from their FK).
    Lf,
}

impl Modality {
    /// `"vr"` or `"lf"`.
    pub fn name(self) -> &'static str {
        match self {
            Modality::Vr => "vr",
            Modality::Lf => "lf",
        }
    }
}

/// One arm's part of a device sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ArmSample {
    /// The controller (or leader tool) pose in the device's own frame.
    pub pose: Pose,
    /// Leader joint angles in radians, when the device is a leader arm.
    pub joints: Option<JointVec>,
    /// Gripper command, 0 = open, 1 = closed.
    pub gripper: f64,
    /// Clutch: `true` while the operator engages this arm.
    pub engaged: bool,
    /// `false` when the device lost tracking of this arm for this sample.
    pub tracked: bool,
}

impl Default for ArmSample {
    fn default() -> Self {
        Self {
            pose: Pose::identity(),
            joints: None,
            gripper: 0.0,
            engaged: false,
            tracked: false,
        }
    }
}

/// Discrete operator requests carried with a sample (edge-triggered by the device).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Buttons {
    /// Start or stop recording an episode.
    pub record_toggle: bool,
    /// Discard the current episode.
    pub discard: bool,
    /// Emergency stop.
    pub estop: bool,
}

/// A complete device sample for both arms.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Sample {
    /// When the device measured this sample (same clock as the control loop).
    pub stamp: Nanos,
    /// Device sequence number (monotonic per device connection).
    pub seq: u64,
    /// The two arms.
    pub arms: Bimanual<ArmSample>,
    /// Operator buttons.
    pub buttons: Buttons,
}
