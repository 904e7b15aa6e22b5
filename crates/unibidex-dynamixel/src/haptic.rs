//! Force feedback on the leader: the followers' haptic cue (joint torques) becomes goal currents,
//! written to all servos with one Sync Write per tick by the reader thread.
//!
//! Torque → current uses the servo's torque constant ([`ServoModel::torque_to_current_units`]:
//! XL330-M288 0.354 N·m/A, XM430-W350 1.78 N·m/A) and is clamped to the servo's Current Limit
//! (address 38) and to [`LeaderHaptics::max_current_fraction`] of it. The gripper servo gets no
//! current.

use crate::leader::{ArmShared, HapticMode};
use std::sync::Arc;
use unibidex_core::{Arm, Bimanual, HapticCue};
use unibidex_hal::HapticOutput;

/// Goal-current output to two leader arms.
#[derive(Debug)]
pub struct LeaderHaptics {
    arms: Bimanual<Arc<ArmShared>>,
    mode: HapticMode,
    /// Fraction of the Current Limit the output may use (default 0.5).
    pub max_current_fraction: f64,
    last: Bimanual<[i16; 8]>,
}

impl LeaderHaptics {
    /// Output to the arms' reader threads in `mode` (Current or CurrentBasedPosition).
    pub fn new(arms: Bimanual<Arc<ArmShared>>, mode: HapticMode) -> Self {
        Self {
            arms,
            mode,
            max_current_fraction: 0.5,
            last: Bimanual::default(),
        }
    }

    /// The goal currents last sent to an arm (IDs 1..8), current units.
    pub fn last_currents(&self, arm: Arm) -> [i16; 8] {
        self.last[arm]
    }
}

impl HapticOutput for LeaderHaptics {
    fn render(&mut self, cue: &Bimanual<HapticCue>) {
        for arm in Arm::BOTH {
            let s = &self.arms[arm];
            let frac = if self.max_current_fraction.is_finite() {
                self.max_current_fraction.clamp(0.0, 1.0)
            } else {
                0.0
            };
            let limit = (f64::from(s.current_limit) * frac) as u16;
            let mut cur = [0i16; 8];
            for j in 0..7 {
                // Robot joint torque → servo shaft torque: the calibration sign.
                let tau = cue[arm].leader_torque[j] * s.signs[j];
                cur[j] = s.joint_model.torque_to_current_units(tau, limit);
            }
            self.last[arm] = cur;
            s.command_currents(self.mode, &cur);
        }
    }

    fn silence(&mut self) {
        for arm in Arm::BOTH {
            self.last[arm] = [0; 8];
            self.arms[arm].command_currents(HapticMode::Off, &[0; 8]);
        }
    }
}
