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

/// What one arm's servos were given, as the control thread saw it tick by tick (allocation-free
/// bookkeeping in [`LeaderHaptics::render`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct RenderStats {
    /// Ticks on which the reader thread's newest rendering used a cue without contact.
    pub free_ticks: u64,
    /// The largest contact torque rendered on those ticks, N·m (0: only the compensation).
    pub free_contact_max_nm: f64,
    /// Ticks on which it used a cue in contact.
    pub contact_ticks: u64,
    /// The largest contact torque rendered in contact, N·m.
    pub contact_max_nm: f64,
    /// The largest difference between the contact torque rendered and the scaled cue it used,
    /// N·m (matched by the command's version, so it is exact whatever the threads' timing).
    pub contact_error_max_nm: f64,
    /// Ticks whose newest rendering used a cue older than the last [`RING`] (not compared).
    pub stale_ticks: u64,
    /// The largest gravity torque rendered, N·m.
    pub gravity_max_nm: f64,
}

/// Commands remembered to match the reader thread's renderings with.
pub const RING: usize = 16;

/// Torque output to two leader arms.
#[derive(Debug)]
pub struct LeaderHaptics {
    arms: Bimanual<Arc<ArmShared>>,
    mode: HapticMode,
    contact_gain: Bimanual<f64>,
    /// The last [`RING`] commands: version, scaled contact torque, contact flag.
    recent: Bimanual<[(u64, [f64; 7], bool); RING]>,
    stats: Bimanual<RenderStats>,
}

impl LeaderHaptics {
    /// Output to the arms' reader threads in `mode` (Current or CurrentBasedPosition).
    pub fn new(arms: Bimanual<Arc<ArmShared>>, mode: HapticMode) -> Self {
        Self::with_gains(arms, mode, Bimanual::splat(1.0))
    }

    /// As [`LeaderHaptics::new`], with the arms' `contact_gain` (for [`RenderStats`]).
    pub fn with_gains(
        arms: Bimanual<Arc<ArmShared>>,
        mode: HapticMode,
        contact_gain: Bimanual<f64>,
    ) -> Self {
        Self {
            arms,
            mode,
            contact_gain,
            recent: Bimanual::splat([(0, [0.0; 7], false); RING]),
            stats: Bimanual::default(),
        }
    }

    /// What each arm was given so far.
    pub fn stats(&self) -> Bimanual<RenderStats> {
        self.stats
    }

    /// Remembers the command just published (version `v`) and compares the reader thread's
    /// newest rendering with the command it used.
    fn account(&mut self, arm: Arm, v: u64, tau: &[f64; 7], contact: bool) {
        let g = self.contact_gain[arm];
        let mut scaled = [0.0; 7];
        for j in 0..7 {
            scaled[j] = g * tau[j];
        }
        self.recent[arm][(v % RING as u64) as usize] = (v, scaled, contact);
        let Some(r) = self.arms[arm].rendered() else {
            return;
        };
        let st = &mut self.stats[arm];
        let amax = |v: &[f64; 7]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        st.gravity_max_nm = st.gravity_max_nm.max(amax(&r.gravity));
        let (cv, used, in_contact) = self.recent[arm][(r.cue % RING as u64) as usize];
        if cv != r.cue || r.cue == 0 {
            st.stale_ticks += 1;
        } else if in_contact {
            st.contact_ticks += 1;
            st.contact_max_nm = st.contact_max_nm.max(amax(&r.contact));
            let err = (0..7).fold(0.0f64, |m, j| m.max((r.contact[j] - used[j]).abs()));
            st.contact_error_max_nm = st.contact_error_max_nm.max(err);
        } else {
            st.free_ticks += 1;
            st.free_contact_max_nm = st.free_contact_max_nm.max(amax(&r.contact));
        }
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

/// The leader arms' command-out stage: a tick's contact torque handed to the reader threads, to
/// the end of the first goal-current Sync Write that carries it (both arms in one distribution).
#[derive(Debug)]
pub struct LeaderHapticStage {
    arms: Bimanual<Arc<ArmShared>>,
}

impl unibidex_hal::HapticStage for LeaderHapticStage {
    fn haptic_out(&self) -> unibidex_hal::StageSource {
        let h = unibidex_hal::SharedHistogram::merged(&[
            self.arms.left.haptic_out(),
            self.arms.right.haptic_out(),
        ]);
        if h.is_empty() {
            unibidex_hal::StageSource::NotMeasured(
                "no goal currents written yet (torque off, or no bus read succeeded)",
            )
        } else {
            unibidex_hal::StageSource::Measured(h)
        }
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
            let v = self.arms[arm].command_version();
            self.account(arm, v, &tau, cue[arm].contact);
        }
    }

    fn silence(&mut self) {
        for arm in Arm::BOTH {
            self.arms[arm].command_torques(HapticMode::Off, &[0.0; 7]);
        }
    }

    fn stage(&self) -> Option<Arc<dyn unibidex_hal::HapticStage>> {
        Some(Arc::new(LeaderHapticStage {
            arms: self.arms.clone(),
        }))
    }
}

impl Drop for LeaderHaptics {
    fn drop(&mut self) {
        for arm in Arm::BOTH {
            let s = self.stats[arm];
            if s.free_ticks + s.contact_ticks == 0 {
                continue;
            }
            tracing::info!(
                arm = arm.name(),
                free_ticks = s.free_ticks,
                free_contact_max_nm = s.free_contact_max_nm,
                contact_ticks = s.contact_ticks,
                contact_max_nm = s.contact_max_nm,
                contact_error_max_nm = s.contact_error_max_nm,
                stale_ticks = s.stale_ticks,
                gravity_max_nm = s.gravity_max_nm,
                "leader bus rendering"
            );
        }
    }
}
