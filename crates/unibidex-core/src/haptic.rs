//! Haptic cues sent back to the operator's devices.

use crate::JointVec;
use serde::{Deserialize, Serialize};

/// One arm's haptic output for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct HapticCue {
    /// Estimated external joint torque of the follower, N·m (measured minus model gravity).
    pub tau_ext: JointVec,
    /// Torque to render on the leader arm's joints, N·m (already scaled and limited).
    pub leader_torque: JointVec,
    /// Vibration intensity for a VR controller, 0..1.
    pub vibration: f64,
    /// Vibration duration, seconds.
    pub vibration_s: f64,
    /// The follower is in contact (the estimate crossed the contact threshold, with hysteresis).
    #[serde(default)]
    pub contact: bool,
}
