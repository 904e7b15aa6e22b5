//! The wire format between the page and the server.
//!
//! # Pose frames (page → server, binary WebSocket message, little-endian, 112 bytes)
//!
//! One message per XR frame:
//!
//! | offset | type | field |
//! |---:|---|---|
//! | 0 | u8 | kind, `0x01` = pose frame |
//! | 1 | u8 | version, `1` |
//! | 2 | u16 | flags: bit 0 = desktop fallback (virtual controllers) |
//! | 4 | u32 | sequence number, +1 per frame of one page connection |
//! | 8 | f64 | XR frame time, ms, on the page's `performance.now()` clock |
//! | 16 | 48 bytes | left hand |
//! | 64 | 48 bytes | right hand |
//!
//! Each hand:
//!
//! | offset | type | field |
//! |---:|---|---|
//! | 0 | u8 | bit 0 = controller present, bit 1 = pose available, bit 2 = position emulated (`XRPose.emulatedPosition`) |
//! | 1 | u8 | reserved (0) |
//! | 2 | u16 | bit *i* = `gamepad.buttons[i].pressed` (xr-standard mapping) |
//! | 4 | 3 × f32 | grip position x, y, z in the `local-floor` space, metres (y up) |
//! | 16 | 4 × f32 | grip orientation quaternion x, y, z, w |
//! | 32 | f32 | trigger value `buttons[0].value`, 0..1 |
//! | 36 | f32 | squeeze value `buttons[1].value`, 0..1 |
//! | 40 | 2 × f32 | thumbstick `axes[2]`, `axes[3]`, −1..1 |
//!
//! A hand that is not present or not tracked carries zeros in its pose fields; the decoder never
//! turns them into a pose.
//!
//! # Control messages (text WebSocket messages, JSON objects with a `"t"` tag)
//!
//! Server → page: `welcome {session, controls}`, `refused {code, reason}`, `ping {s}`,
//! `buzz {hand, intensity, ms, id}`, `status {engaged, recording, quality, rate_hz, age_ms}`.
//! Page → server: `hello {mode, ua}`, `pong {s, c}` (`c` = page clock in ms when the ping
//! arrived), `haptic_ack {hand, id, ok}`.

use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use unibidex_core::{Arm, Bimanual, Pose};

/// Size of a pose frame, bytes.
pub const FRAME_LEN: usize = 112;
/// Kind byte of a pose frame.
pub const KIND_POSE: u8 = 0x01;
/// Current protocol version.
pub const VERSION: u8 = 1;
/// Largest accepted distance of a controller from the floor origin, metres.
pub const MAX_RANGE_M: f32 = 20.0;

/// Why a binary message was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// Longer than a pose frame.
    #[error("oversized message ({0} bytes)")]
    Oversized(usize),
    /// Shorter than a pose frame.
    #[error("truncated message ({0} bytes)")]
    Truncated(usize),
    /// Unknown kind byte.
    #[error("unknown message kind {0:#04x}")]
    UnknownKind(u8),
    /// Unsupported protocol version.
    #[error("unsupported protocol version {0}")]
    Version(u8),
    /// The frame time is not a finite, non-negative number.
    #[error("invalid frame time")]
    BadTime,
    /// A tracked pose is not finite, out of range, or its quaternion is far from unit length.
    #[error("invalid pose")]
    BadPose,
    /// An analog value is not finite.
    #[error("invalid analog value")]
    BadAnalog,
}

/// One controller in a pose frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandFrame {
    /// The controller is connected.
    pub present: bool,
    /// The browser flagged the position as emulated (`XRPose.emulatedPosition`).
    pub emulated: bool,
    /// The grip pose, when the controller is present and tracked.
    pub pose: Option<Pose>,
    /// Pressed state of `gamepad.buttons[0..16]`, bit *i* = button *i*.
    pub buttons: u16,
    /// Trigger value, 0..1.
    pub trigger: f32,
    /// Squeeze (grip) value, 0..1.
    pub squeeze: f32,
    /// Thumbstick x and y, −1..1.
    pub stick: [f32; 2],
}

impl Default for HandFrame {
    fn default() -> Self {
        Self {
            present: false,
            emulated: false,
            pose: None,
            buttons: 0,
            trigger: 0.0,
            squeeze: 0.0,
            stick: [0.0; 2],
        }
    }
}

impl HandFrame {
    /// `true` when button `index` is pressed.
    pub fn pressed(&self, index: u8) -> bool {
        index < 16 && self.buttons & (1 << index) != 0
    }
}

/// One decoded pose frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PoseFrame {
    /// Sequence number.
    pub seq: u32,
    /// XR frame time on the page clock, ms.
    pub t_ms: f64,
    /// Sent by the desktop fallback rather than a headset.
    pub desktop: bool,
    /// Both controllers.
    pub hands: Bimanual<HandFrame>,
}

fn f32_at(b: &[u8], o: usize) -> f32 {
    let mut a = [0u8; 4];
    a.copy_from_slice(&b[o..o + 4]);
    f32::from_le_bytes(a)
}

fn analog(v: f32, lo: f32) -> Result<f32, DecodeError> {
    if v.is_finite() {
        Ok(v.clamp(lo, 1.0))
    } else {
        Err(DecodeError::BadAnalog)
    }
}

fn decode_hand(b: &[u8]) -> Result<HandFrame, DecodeError> {
    let flags = b[0];
    let present = flags & 1 != 0;
    let tracked = present && flags & 2 != 0;
    let buttons = u16::from_le_bytes([b[2], b[3]]);
    let pose = if tracked {
        let p = [f32_at(b, 4), f32_at(b, 8), f32_at(b, 12)];
        let q = [f32_at(b, 16), f32_at(b, 20), f32_at(b, 24), f32_at(b, 28)];
        if !p.iter().chain(q.iter()).all(|v| v.is_finite()) {
            return Err(DecodeError::BadPose);
        }
        if p.iter().any(|v| v.abs() > MAX_RANGE_M) {
            return Err(DecodeError::BadPose);
        }
        let quat = Quaternion::new(q[3] as f64, q[0] as f64, q[1] as f64, q[2] as f64);
        let n = quat.norm();
        if !(0.9..=1.1).contains(&n) {
            return Err(DecodeError::BadPose);
        }
        Some(Pose::from_parts(
            Translation3::new(p[0] as f64, p[1] as f64, p[2] as f64),
            UnitQuaternion::from_quaternion(quat),
        ))
    } else {
        None
    };
    Ok(HandFrame {
        present,
        emulated: tracked && flags & 4 != 0,
        pose,
        buttons,
        trigger: analog(f32_at(b, 32), 0.0)?,
        squeeze: analog(f32_at(b, 36), 0.0)?,
        stick: [analog(f32_at(b, 40), -1.0)?, analog(f32_at(b, 44), -1.0)?],
    })
}

/// Decodes one binary message. Never panics, whatever the bytes.
pub fn decode_frame(b: &[u8]) -> Result<PoseFrame, DecodeError> {
    if b.len() > FRAME_LEN {
        return Err(DecodeError::Oversized(b.len()));
    }
    if b.len() < FRAME_LEN {
        return Err(DecodeError::Truncated(b.len()));
    }
    if b[0] != KIND_POSE {
        return Err(DecodeError::UnknownKind(b[0]));
    }
    if b[1] != VERSION {
        return Err(DecodeError::Version(b[1]));
    }
    let flags = u16::from_le_bytes([b[2], b[3]]);
    let seq = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
    let mut t = [0u8; 8];
    t.copy_from_slice(&b[8..16]);
    let t_ms = f64::from_le_bytes(t);
    if !t_ms.is_finite() || t_ms < 0.0 {
        return Err(DecodeError::BadTime);
    }
    Ok(PoseFrame {
        seq,
        t_ms,
        desktop: flags & 1 != 0,
        hands: Bimanual::new(decode_hand(&b[16..64])?, decode_hand(&b[64..112])?),
    })
}

/// Encodes a pose frame (the page does the same in JavaScript; used by tests and tools).
pub fn encode_frame(f: &PoseFrame) -> [u8; FRAME_LEN] {
    let mut b = [0u8; FRAME_LEN];
    b[0] = KIND_POSE;
    b[1] = VERSION;
    b[2..4].copy_from_slice(&(f.desktop as u16).to_le_bytes());
    b[4..8].copy_from_slice(&f.seq.to_le_bytes());
    b[8..16].copy_from_slice(&f.t_ms.to_le_bytes());
    for (arm, h) in f.hands.iter() {
        let o = 16 + 48 * arm.index();
        let hb = &mut b[o..o + 48];
        hb[0] = (h.present as u8)
            | (((h.present && h.pose.is_some()) as u8) << 1)
            | (((h.present && h.pose.is_some() && h.emulated) as u8) << 2);
        hb[2..4].copy_from_slice(&h.buttons.to_le_bytes());
        if let Some(p) = &h.pose {
            let t = p.translation.vector;
            let q = p.rotation.quaternion().coords; // i, j, k, w
            let vals = [t.x, t.y, t.z, q[0], q[1], q[2], q[3]];
            for (k, v) in vals.iter().enumerate() {
                hb[4 + 4 * k..8 + 4 * k].copy_from_slice(&(*v as f32).to_le_bytes());
            }
        }
        let rest = [h.trigger, h.squeeze, h.stick[0], h.stick[1]];
        for (k, v) in rest.iter().enumerate() {
            hb[32 + 4 * k..36 + 4 * k].copy_from_slice(&v.to_le_bytes());
        }
    }
    b
}

/// A text message from the page.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "t", rename_all = "snake_case")]
pub enum PageMsg {
    /// First message after connecting.
    Hello {
        /// `immersive-ar`, `immersive-vr` or `desktop`.
        #[serde(default)]
        mode: String,
        /// The browser's user agent.
        #[serde(default)]
        ua: String,
    },
    /// Answer to a [`ServerMsg::Ping`].
    Pong {
        /// The ping's server time, ns.
        s: u64,
        /// The page clock when the ping arrived, ms.
        c: f64,
    },
    /// The page played (or could not play) a vibration.
    HapticAck {
        /// Which controller.
        hand: Arm,
        /// The buzz id.
        id: u64,
        /// `true` when the controller had a haptic actuator.
        ok: bool,
    },
    /// The session's mode changed (e.g. the immersive session started or ended).
    Mode {
        /// `immersive-ar`, `immersive-vr`, `desktop` or `none`.
        mode: String,
    },
}

/// Largest accepted text message from the page, bytes.
pub const MAX_TEXT_BYTES: usize = 1024;

/// Why a text message was dropped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum TextError {
    /// Longer than [`MAX_TEXT_BYTES`].
    #[error("oversized text message ({0} bytes)")]
    Oversized(usize),
    /// Not one of the page's messages.
    #[error("malformed text message: {0}")]
    Malformed(String),
}

/// Decodes one text message from the page. Never panics, whatever the text.
pub fn decode_text(t: &str) -> Result<PageMsg, TextError> {
    if t.len() > MAX_TEXT_BYTES {
        return Err(TextError::Oversized(t.len()));
    }
    serde_json::from_str(t).map_err(|e| TextError::Malformed(e.to_string()))
}

/// A text message to the page.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "t", rename_all = "snake_case")]
pub enum ServerMsg {
    /// Pairing accepted; `session` lets the page reconnect without the one-time token.
    Welcome {
        /// Session key for reconnection.
        session: String,
        /// Human-readable summary of the controls.
        controls: String,
    },
    /// The connection is refused (or ended); the page shows `reason`.
    Refused {
        /// `token`, `busy` or `taken_over`.
        code: String,
        /// Message for the operator.
        reason: String,
    },
    /// Clock probe.
    Ping {
        /// Server time, ns.
        s: u64,
    },
    /// Play a vibration.
    Buzz {
        /// Which controller.
        hand: Arm,
        /// Intensity, 0..1.
        intensity: f32,
        /// Duration, ms.
        ms: u32,
        /// Id echoed in the page's `haptic_ack`.
        id: u64,
    },
    /// Status for the headset display.
    Status {
        /// Engaged state per controller (left, right).
        engaged: [bool; 2],
        /// An episode is being recorded.
        recording: bool,
        /// `good`, `fair` or `poor`.
        quality: String,
        /// Pose rate received by the server, Hz.
        rate_hz: f64,
        /// Mean pose age, ms (`null` before the clocks are synchronised).
        age_ms: Option<f64>,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> PoseFrame {
        let pose = Pose::from_parts(
            Translation3::new(0.1, 1.2, -0.3),
            UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
        );
        PoseFrame {
            seq: 7,
            t_ms: 1234.5,
            desktop: false,
            hands: Bimanual::new(
                HandFrame {
                    present: true,
                    emulated: false,
                    pose: Some(pose),
                    buttons: 0b10011,
                    trigger: 0.25,
                    squeeze: 1.0,
                    stick: [-0.5, 0.5],
                },
                HandFrame {
                    present: true,
                    ..HandFrame::default()
                },
            ),
        }
    }

    #[test]
    fn round_trip() {
        let f = frame();
        let d = decode_frame(&encode_frame(&f)).expect("decodes");
        assert_eq!(d.seq, 7);
        assert_eq!(d.t_ms, 1234.5);
        let (a, b) = (
            d.hands.left.pose.expect("tracked"),
            f.hands.left.pose.expect("t"),
        );
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-6);
        assert!(a.rotation.angle_to(&b.rotation) < 1e-6);
        assert_eq!(d.hands.left.buttons, 0b10011);
        assert!(d.hands.left.pressed(4) && !d.hands.left.pressed(3));
        assert!(d.hands.right.present && d.hands.right.pose.is_none());
    }

    #[test]
    fn rejects_bad_frames() {
        let good = encode_frame(&frame());
        assert_eq!(decode_frame(&good[..50]), Err(DecodeError::Truncated(50)));
        let mut long = good.to_vec();
        long.push(0);
        assert_eq!(decode_frame(&long), Err(DecodeError::Oversized(113)));
        let mut b = good;
        b[0] = 9;
        assert_eq!(decode_frame(&b), Err(DecodeError::UnknownKind(9)));
        let mut b = good;
        b[16 + 4..16 + 8].copy_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(decode_frame(&b), Err(DecodeError::BadPose));
        // All-zero quaternion on a tracked hand: never a pose.
        let mut b = good;
        b[16 + 16..16 + 32].fill(0);
        assert_eq!(decode_frame(&b), Err(DecodeError::BadPose));
        let mut b = good;
        b[8..16].copy_from_slice(&f64::INFINITY.to_le_bytes());
        assert_eq!(decode_frame(&b), Err(DecodeError::BadTime));
    }

    #[test]
    fn text_messages_parse() {
        let m: PageMsg = serde_json::from_str(r#"{"t":"pong","s":5,"c":12.5}"#).expect("pong");
        assert_eq!(m, PageMsg::Pong { s: 5, c: 12.5 });
        let m: PageMsg =
            serde_json::from_str(r#"{"t":"haptic_ack","hand":"right","id":3,"ok":true}"#)
                .expect("ack");
        assert_eq!(
            m,
            PageMsg::HapticAck {
                hand: Arm::Right,
                id: 3,
                ok: true
            }
        );
        assert!(serde_json::from_str::<PageMsg>(r#"{"t":"nope"}"#).is_err());
    }
}
