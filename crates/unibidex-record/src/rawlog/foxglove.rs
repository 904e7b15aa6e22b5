//! The `/tf` channel: the arms' tool and target poses as Foxglove's well-known
//! `foxglove.FrameTransforms` (JSON encoding, JSON Schema), so Foxglove's 3D panel draws them as
//! frames without any configuration.
//!
//! Frames: `left_base` → `left_tool` (FK of the measured joints) and `left_base` →
//! `left_target` (the desired pose), the same for the right arm. The poses are in each robot's
//! base frame, as the recorder receives them; the bases' place in the cell is not in the log, so
//! pick `left_base` or `right_base` as the 3D panel's display frame. The channel is a view of
//! data `/control/cycle` already carries at full rate, so it is written at most every
//! [`TF_PERIOD_NS`].

use super::wire::{Num, Quat, Vec3};
use serde::Serialize;
use serde_json::{Value, json};
use unibidex_core::{Arm, CycleRecord, Pose};

/// Shortest log-time interval between two `/tf` messages (50 Hz).
pub const TF_PERIOD_NS: u64 = 20_000_000;

/// Foxglove's `time`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FoxgloveTime {
    /// Seconds.
    pub sec: u64,
    /// Nanoseconds within the second.
    pub nsec: u32,
}

impl FoxgloveTime {
    /// From nanoseconds.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `foxglove.FrameTransform`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FrameTransform {
    /// When.
    pub timestamp: FoxgloveTime,
    /// The frame the pose is expressed in.
    pub parent_frame_id: &'static str,
    /// The frame the pose places.
    pub child_frame_id: &'static str,
    /// Position of the child frame in the parent frame, m.
    pub translation: Vec3,
    /// Orientation of the child frame in the parent frame.
    pub rotation: Quat,
}

/// `foxglove.FrameTransforms`.
#[derive(Debug, Clone, Serialize)]
pub struct FrameTransforms {
    /// The transforms.
    pub transforms: [FrameTransform; 4],
}

fn transform(ns: u64, parent: &'static str, child: &'static str, p: &Pose) -> FrameTransform {
    let t = &p.translation.vector;
    let q = p.rotation.quaternion();
    FrameTransform {
        timestamp: FoxgloveTime::from_ns(ns),
        parent_frame_id: parent,
        child_frame_id: child,
        translation: Vec3 {
            x: Num(t.x),
            y: Num(t.y),
            z: Num(t.z),
        },
        rotation: Quat {
            x: Num(q.i),
            y: Num(q.j),
            z: Num(q.k),
            w: Num(q.w),
        },
    }
}

impl FrameTransforms {
    /// The tool and target frames of both arms at one cycle.
    pub fn of(r: &CycleRecord) -> Self {
        let t = r.stamp.0;
        let (l, rt) = (&r.arms[Arm::Left], &r.arms[Arm::Right]);
        Self {
            transforms: [
                transform(t, "left_base", "left_tool", &l.tool),
                transform(t, "left_base", "left_target", &l.target),
                transform(t, "right_base", "right_tool", &rt.tool),
                transform(t, "right_base", "right_target", &rt.target),
            ],
        }
    }
}

/// The JSON Schema of `foxglove.FrameTransforms` (the schema name Foxglove recognises).
pub fn schema() -> Value {
    let num = json!({"type": "number"});
    let xyz = |title: &str, keys: &[&str]| {
        let props: serde_json::Map<String, Value> = keys
            .iter()
            .map(|k| ((*k).to_string(), num.clone()))
            .collect();
        json!({"title": title, "type": "object", "properties": props})
    };
    json!({
        "title": "foxglove.FrameTransforms",
        "description": "An array of FrameTransform messages",
        "type": "object",
        "properties": {
            "transforms": {
                "type": "array",
                "items": {
                    "title": "foxglove.FrameTransform",
                    "description": "A transform between two reference frames in 3D space",
                    "type": "object",
                    "properties": {
                        "timestamp": {
                            "title": "time",
                            "type": "object",
                            "properties": {
                                "sec": {"type": "integer", "minimum": 0},
                                "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
                            },
                        },
                        "parent_frame_id": {"type": "string"},
                        "child_frame_id": {"type": "string"},
                        "translation": xyz("foxglove.Vector3", &["x", "y", "z"]),
                        "rotation": xyz("foxglove.Quaternion", &["x", "y", "z", "w"]),
                    },
                },
            },
        },
    })
}

/// What the raw log records of a camera frame besides its bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageMeta {
    /// Capture instant on the control loop's clock, ns.
    pub stamp_ns: u64,
    /// When the recorder received the frame, same clock, ns.
    pub received_ns: u64,
    /// The camera's sequence number of the frame.
    pub seq: u64,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Where the stamp comes from: `driver`, `arrival` or `sim`.
    pub stamp_source: &'static str,
}

/// `foxglove.CompressedImage` (JSON encoding: `data` is base64), with unibidex's frame fields
/// (`seq`, `age_ms`, `width`, `height`, `stamp_source`) beside Foxglove's.
#[derive(Debug, Clone, Serialize)]
pub struct CompressedImage {
    /// Capture stamp.
    pub timestamp: FoxgloveTime,
    /// The camera's frame id (its name).
    pub frame_id: String,
    /// The JPEG bytes, base64.
    pub data: String,
    /// `jpeg`.
    pub format: &'static str,
    /// The camera's sequence number.
    pub seq: u64,
    /// Age of the frame when the recorder received it, ms.
    pub age_ms: f64,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// Where the stamp comes from.
    pub stamp_source: &'static str,
}

impl CompressedImage {
    /// The message of one frame.
    pub fn new(camera: &str, m: &ImageMeta, jpeg: &[u8]) -> Self {
        use base64::Engine;
        Self {
            timestamp: FoxgloveTime::from_ns(m.stamp_ns),
            frame_id: camera.to_string(),
            data: base64::engine::general_purpose::STANDARD.encode(jpeg),
            format: "jpeg",
            seq: m.seq,
            age_ms: m.received_ns.saturating_sub(m.stamp_ns) as f64 * 1e-6,
            width: m.width,
            height: m.height,
            stamp_source: m.stamp_source,
        }
    }
}

/// JSON Schema of [`CompressedImage`].
pub fn compressed_image_schema() -> Value {
    json!({
        "title": "foxglove.CompressedImage",
        "description": "A compressed image (unibidex: with the camera's sequence number and the frame's age)",
        "type": "object",
        "properties": {
            "timestamp": {"type": "object", "properties": {
                "sec": {"type": "integer", "minimum": 0},
                "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}},
            "frame_id": {"type": "string"},
            "data": {"type": "string", "contentEncoding": "base64"},
            "format": {"type": "string"},
            "seq": {"type": "integer"},
            "age_ms": {"type": "number"},
            "width": {"type": "integer"},
            "height": {"type": "integer"},
            "stamp_source": {"type": "string"}
        }
    })
}
