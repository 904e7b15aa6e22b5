//! Force feedback on the leader: the followers' haptic cue (joint torques) is published to each
//! arm's reader thread, which adds the leader's own compensation
//! ([`crate::compensation::Compensator`]: gravity, damping, the joint-limit fade, the current
//! bound) and writes the goal currents to all servos with one Sync Write after every read.
//!
//! Torque → current uses the servo's torque constant ([`ServoModel::torque_to_current_units`]:
//! XL330-M288 0.354 N·m/A, XM430-W350 1.78 N·m/A) and is clamped to the servo's Current Limit
//! (address 38) times [`crate::compensation::LeaderCompensation::max_current_fraction`]. The
//! gripper servo gets no current.
//!
//! [`ServoModel::torque_to_current_units`]: crate::control_table::ServoModel::torque_to_current_units

use crate::leader::{ArmShared, HapticMode};
use std::sync::Arc;
use unibidex_core::{Arm, Bimanual, HapticCue};
use unibidex_hal::HapticOutput;

/// Torque output to two leader arms.
#[derive(Debug)]
pub struct LeaderHaptics {
    arms: Bimanual<Arc<ArmShared>>,
    mode: HapticMode,
}

impl LeaderHaptics {
    /// Output to the arms' reader threads in `mode` (Current or CurrentBasedPosition).
    pub fn new(arms: Bimanual<Arc<ArmShared>>, mode: HapticMode) -> Self {
        Self { arms, mode }
    }

    /// The goal currents an arm's reader thread last wrote to its servos (IDs 1..8), current
    /// units; zero before the first write.
    pub fn last_currents(&self, arm: Arm) -> [i16; 8] {
        self.arms[arm]
            .rendered()
            .map(|r| r.currents)
            .unwrap_or_default()
    }
}

impl HapticOutput for LeaderHaptics {
    fn render(&mut self, cue: &Bimanual<HapticCue>) {
        for arm in Arm::BOTH {
            let mut tau = [0.0; 7];
            for (j, t) in tau.iter_mut().enumerate() {
                *t = cue[arm].leader_torque[j];
            }
            self.arms[arm].command_torques(self.mode, &tau);
        }
    }

    fn silence(&mut self) {
        for arm in Arm::BOTH {
            self.arms[arm].command_torques(HapticMode::Off, &[0.0; 7]);
        }
    }
}
