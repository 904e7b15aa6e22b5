//! Operator controls: how controller buttons map onto a [`Sample`].
//!
//! Defaults (Meta Quest Touch Plus, `xr-standard` mapping):
//!
//! | control | default | effect |
//! |---|---|---|
//! | squeeze (`buttons[1]`) held | both hands | that arm is engaged (clutch); releasing it holds the arm, engaging again re-anchors |
//! | trigger (`buttons[0]`) | both hands | gripper 0 (open) .. 1 (closed) |
//! | A (right `buttons[4]`) | press | start / stop recording |
//! | B (right `buttons[5]`) | press | discard the current episode |
//! | both thumbsticks pressed (`buttons[3]` on both) | together | emergency stop |
//!
//! A controller whose position the browser marks as emulated (`XRPose.emulatedPosition`: optical
//! tracking lost, IMU-only dead reckoning) is a dropout too, unless `emulated_position_is_lost`
//! is off (needed for runtimes that flag every controller pose as emulated, such as Meta's IWER
//! emulator).
//!
//! A controller that is absent or untracked becomes a dropout: `tracked = false`, not engaged, and
//! its pose stays the last valid one (never zeros).

use crate::protocol::PoseFrame;
use serde::{Deserialize, Serialize};
use unibidex_core::{Arm, Buttons, Sample};

/// A button on one controller (`gamepad.buttons[index]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ButtonRef {
    /// Which controller.
    pub hand: Arm,
    /// Index in `gamepad.buttons` (xr-standard: 0 trigger, 1 squeeze, 3 thumbstick, 4 A/X, 5 B/Y).
    pub index: u8,
}

/// The operator's controls (configurable in the `[vr.controls]` table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Controls {
    /// Squeeze value at or above which an arm becomes engaged.
    pub engage_threshold: f32,
    /// Squeeze value below which an engaged arm is released (hysteresis).
    pub release_threshold: f32,
    /// Trigger values below this read as an open gripper.
    pub trigger_deadzone: f32,
    /// Button that starts / stops a recording.
    pub record: ButtonRef,
    /// Button that discards the current episode.
    pub discard: ButtonRef,
    /// Buttons that, all held together, trigger the emergency stop.
    pub estop: [ButtonRef; 2],
    /// Treat a controller pose with an emulated position as lost (a dropout).
    pub emulated_position_is_lost: bool,
}

impl Default for Controls {
    fn default() -> Self {
        Self {
            engage_threshold: 0.6,
            release_threshold: 0.4,
            trigger_deadzone: 0.05,
            record: ButtonRef {
                hand: Arm::Right,
                index: 4,
            },
            discard: ButtonRef {
                hand: Arm::Right,
                index: 5,
            },
            estop: [
                ButtonRef {
                    hand: Arm::Left,
                    index: 3,
                },
                ButtonRef {
                    hand: Arm::Right,
                    index: 3,
                },
            ],
            emulated_position_is_lost: true,
        }
    }
}

fn button_name(b: ButtonRef) -> String {
    let side = b.hand.name();
    let name = match (b.hand, b.index) {
        (_, 0) => "trigger",
        (_, 1) => "squeeze",
        (_, 3) => "thumbstick press",
        (Arm::Right, 4) => "A",
        (Arm::Right, 5) => "B",
        (Arm::Left, 4) => "X",
        (Arm::Left, 5) => "Y",
        (_, 7) => "menu",
        _ => return format!("{side} button {}", b.index),
    };
    format!("{side} {name}")
}

impl Controls {
    /// A one-line summary for the operator.
    pub fn describe(&self) -> String {
        format!(
            "hold squeeze = engage, trigger = gripper, {} = record start/stop, {} = discard, {} + {} = STOP",
            button_name(self.record),
            button_name(self.discard),
            button_name(self.estop[0]),
            button_name(self.estop[1]),
        )
    }

    fn held(&self, f: &PoseFrame, b: ButtonRef) -> bool {
        f.hands.get(b.hand).pressed(b.index)
    }
}

/// Turns successive pose frames into samples. Allocation-free.
#[derive(Debug, Clone)]
pub struct Mapper {
    controls: Controls,
    engaged: [bool; 2],
    prev_record: bool,
    prev_discard: bool,
    prev_estop: bool,
}

impl Mapper {
    /// A mapper with the given controls, nothing engaged.
    pub fn new(controls: Controls) -> Self {
        Self {
            controls,
            engaged: [false; 2],
            prev_record: false,
            prev_discard: false,
            prev_estop: false,
        }
    }

    /// Updates `out` (the previous sample of this connection) from `frame`; returns the buttons
    /// that were pressed in this frame (rising edges). Poses of lost controllers are kept, marked
    /// untracked.
    pub fn apply(&mut self, frame: &PoseFrame, out: &mut Sample) -> Buttons {
        let c = &self.controls;
        for arm in Arm::BOTH {
            let h = frame.hands.get(arm);
            let s = out.arms.get_mut(arm);
            let e = &mut self.engaged[arm.index()];
            let usable = !(h.emulated && c.emulated_position_is_lost);
            match (h.present && usable, h.pose) {
                (true, Some(p)) => {
                    s.pose = p;
                    s.tracked = true;
                    *e = if *e {
                        h.squeeze >= c.release_threshold
                    } else {
                        h.squeeze >= c.engage_threshold
                    };
                }
                _ => {
                    s.tracked = false;
                    *e = false;
                }
            }
            s.engaged = *e;
            s.joints = None;
            let dz = c.trigger_deadzone.clamp(0.0, 0.99);
            s.gripper = if h.present && h.trigger > dz {
                f64::from((h.trigger - dz) / (1.0 - dz)).clamp(0.0, 1.0)
            } else {
                0.0
            };
        }
        let record = c.held(frame, c.record);
        let discard = c.held(frame, c.discard);
        let estop = c.estop.iter().all(|b| c.held(frame, *b));
        let edges = Buttons {
            record_toggle: record && !self.prev_record,
            discard: discard && !self.prev_discard,
            estop: estop && !self.prev_estop,
        };
        self.prev_record = record;
        self.prev_discard = discard;
        self.prev_estop = estop;
        out.seq = u64::from(frame.seq);
        out.buttons = edges;
        edges
    }

    /// Forgets the clutch and button state (a new connection starts disengaged).
    pub fn reset(&mut self) {
        self.engaged = [false; 2];
        self.prev_record = false;
        self.prev_discard = false;
        self.prev_estop = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::HandFrame;
    use nalgebra::Translation3;
    use unibidex_core::Pose;

    fn hand(x: f64, squeeze: f32, trigger: f32, buttons: u16) -> HandFrame {
        HandFrame {
            present: true,
            emulated: false,
            pose: Some(Pose::from_parts(
                Translation3::new(x, 1.0, -0.4),
                Default::default(),
            )),
            buttons,
            trigger,
            squeeze,
            stick: [0.0; 2],
        }
    }

    fn frame(seq: u32, l: HandFrame, r: HandFrame) -> PoseFrame {
        PoseFrame {
            seq,
            t_ms: seq as f64 * 11.0,
            desktop: false,
            hands: unibidex_core::Bimanual::new(l, r),
        }
    }

    #[test]
    fn clutch_has_hysteresis_and_trigger_maps_to_gripper() {
        let mut m = Mapper::new(Controls::default());
        let mut s = Sample::default();
        m.apply(
            &frame(1, hand(0.1, 0.5, 0.0, 0), hand(0.2, 0.0, 1.0, 0)),
            &mut s,
        );
        assert!(!s.arms.left.engaged);
        assert_eq!(s.arms.right.gripper, 1.0);
        m.apply(
            &frame(2, hand(0.1, 0.7, 0.0, 0), hand(0.2, 0.0, 0.0, 0)),
            &mut s,
        );
        assert!(s.arms.left.engaged);
        m.apply(
            &frame(3, hand(0.1, 0.5, 0.0, 0), hand(0.2, 0.0, 0.0, 0)),
            &mut s,
        );
        assert!(
            s.arms.left.engaged,
            "above the release threshold stays engaged"
        );
        m.apply(
            &frame(4, hand(0.1, 0.3, 0.0, 0), hand(0.2, 0.0, 0.0, 0)),
            &mut s,
        );
        assert!(!s.arms.left.engaged);
        assert_eq!(s.seq, 4);
    }

    #[test]
    fn tracking_loss_keeps_last_pose_and_disengages() {
        let mut m = Mapper::new(Controls::default());
        let mut s = Sample::default();
        m.apply(
            &frame(1, hand(0.3, 1.0, 0.0, 0), hand(0.2, 1.0, 0.0, 0)),
            &mut s,
        );
        assert!(s.arms.left.engaged && s.arms.left.tracked);
        let lost = HandFrame {
            present: true,
            squeeze: 1.0,
            ..HandFrame::default()
        };
        m.apply(&frame(2, lost, hand(0.2, 1.0, 0.0, 0)), &mut s);
        assert!(!s.arms.left.tracked && !s.arms.left.engaged);
        assert_eq!(s.arms.left.pose.translation.vector.x, 0.3);
        let mut emulated = hand(0.9, 1.0, 0.0, 0);
        emulated.emulated = true;
        m.apply(&frame(3, emulated, hand(0.2, 1.0, 0.0, 0)), &mut s);
        assert!(
            !s.arms.left.tracked,
            "an emulated position is a dropout by default"
        );
        assert_eq!(s.arms.left.pose.translation.vector.x, 0.3);
        let mut lenient = Mapper::new(Controls {
            emulated_position_is_lost: false,
            ..Controls::default()
        });
        lenient.apply(&frame(4, emulated, hand(0.2, 1.0, 0.0, 0)), &mut s);
        assert!(s.arms.left.tracked);
        assert_eq!(s.arms.left.pose.translation.vector.x, 0.9);
    }

    #[test]
    fn buttons_are_edges_and_estop_needs_both() {
        let mut m = Mapper::new(Controls::default());
        let mut s = Sample::default();
        let a = 1 << 4;
        let stick = 1 << 3;
        let e = m.apply(
            &frame(1, hand(0.0, 0.0, 0.0, 0), hand(0.0, 0.0, 0.0, a)),
            &mut s,
        );
        assert!(e.record_toggle && !e.estop);
        let e = m.apply(
            &frame(2, hand(0.0, 0.0, 0.0, 0), hand(0.0, 0.0, 0.0, a)),
            &mut s,
        );
        assert!(!e.record_toggle, "held is not a new press");
        let e = m.apply(
            &frame(3, hand(0.0, 0.0, 0.0, 0), hand(0.0, 0.0, 0.0, stick)),
            &mut s,
        );
        assert!(!e.estop, "one thumbstick is not the gesture");
        let e = m.apply(
            &frame(4, hand(0.0, 0.0, 0.0, stick), hand(0.0, 0.0, 0.0, stick)),
            &mut s,
        );
        assert!(e.estop);
        assert!(Controls::default().describe().contains("right A"));
    }
}
