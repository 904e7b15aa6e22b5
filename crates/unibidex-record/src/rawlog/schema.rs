//! JSON Schemas of the raw-log channels (so Foxglove and `mcap` tools can decode and plot them).

use serde_json::{Value, json};

fn num() -> Value {
    json!({"type": ["number", "null"]})
}

fn int() -> Value {
    json!({"type": "integer", "minimum": 0})
}

fn joints() -> Value {
    json!({"type": "array", "items": num(), "minItems": 7, "maxItems": 7})
}

fn object(props: Value) -> Value {
    let required: Vec<String> = props
        .as_object()
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default();
    json!({"type": "object", "properties": props, "required": required})
}

fn pose() -> Value {
    object(json!({
        "position": object(json!({"x": num(), "y": num(), "z": num()})),
        "orientation": object(json!({"x": num(), "y": num(), "z": num(), "w": num()})),
    }))
}

fn pair(title: &str, arm: Value) -> Value {
    let mut v = object(json!({"tick": int(), "left": arm.clone(), "right": arm}));
    v["title"] = json!(title);
    v
}

fn titled(title: &str, mut v: Value) -> Value {
    v["title"] = json!(title);
    v
}

/// `/input/sample`.
pub fn sample() -> Value {
    let arm = object(json!({
        "pose": pose(),
        "joints": {"oneOf": [joints(), {"type": "null"}]},
        "gripper": num(), "engaged": {"type": "boolean"}, "tracked": {"type": "boolean"},
    }));
    titled(
        "unibidex.Sample",
        object(json!({
            "tick": int(), "stamp_ns": int(), "seq": int(), "left": arm.clone(), "right": arm,
            "buttons": object(json!({"record_toggle": {"type": "boolean"},
                "discard": {"type": "boolean"}, "estop": {"type": "boolean"}})),
        })),
    )
}

/// `/follower/state`.
pub fn follower() -> Value {
    pair(
        "unibidex.FollowerStates",
        object(json!({
            "stamp_ns": int(), "q": joints(), "dq": joints(), "tau": joints(), "gripper": num(),
            "error_code": int(), "warn_code": int(), "online": {"type": "boolean"},
        })),
    )
}

/// `/follower/command`.
pub fn command() -> Value {
    pair(
        "unibidex.JointCommands",
        object(json!({
            "mode": {"type": "string", "enum": ["joint-velocity", "servo-joint", "hold"]},
            "velocity": joints(), "position": joints(), "gripper": num(),
        })),
    )
}

/// `/haptic`.
pub fn haptic() -> Value {
    pair(
        "unibidex.HapticCues",
        object(json!({
            "tau_ext": joints(), "leader_torque": joints(), "vibration": num(),
            "vibration_s": num(),
        })),
    )
}

/// `/control/cycle`.
pub fn cycle() -> Value {
    let arm = object(json!({
        "engaged": {"type": "boolean"}, "ik_residual": num(), "tracking_error_m": num(),
        "tracking_error_rad": num(), "manipulability": num(), "joint_limit_hits": int(),
        "velocity_limit_hits": int(), "tool": pose(), "target": pose(),
    }));
    titled(
        "unibidex.ControlCycle",
        object(json!({
            "tick": int(), "stamp_ns": int(), "input_fresh": {"type": "boolean"},
            "qref_index": {"type": ["integer", "null"]}, "watchdog": {"type": "boolean"},
            "watchdog_trips": int(), "inter_arm_distance_m": num(), "step_ns": int(),
            "stages": object(json!({
                "device_to_server_ns": int(), "sample_age_ns": int(), "preprocess_ns": int(),
                "kinematics_ns": int(), "retarget_ns": int(), "control_ns": int(), "safety_ns": int(),
                "step_timed": {"type": "boolean"}, "glass_to_wire_ns": int(),
            })),
            "left": arm.clone(), "right": arm,
        })),
    )
}

/// `/follower/limiter`.
pub fn limiter() -> Value {
    let arm = object(json!({
        "non_finite": int(), "position": int(), "velocity": int(), "acceleration": int(),
        "step": int(), "held": int(),
    }));
    titled(
        "unibidex.LimiterCounts",
        object(json!({
            "tick": int(), "stamp_ns": int(), "checked": int(), "left": arm.clone(), "right": arm,
        })),
    )
}

/// `/recorder/episode`.
pub fn episode() -> Value {
    let mut o = object(json!({
        "tick": int(), "stamp_ns": int(),
        "event": {"type": "string", "enum": ["start", "stop", "discard"]},
        "task": {"type": ["string", "null"]},
    }));
    // Optional: present (true) only on a stop that cut the episode off.
    o["properties"]["cut_off"] = json!({"type": "boolean"});
    titled("unibidex.EpisodeEvent", o)
}

/// `/scene/model`.
pub fn scene_model() -> Value {
    let mesh = object(json!({
        "positions": {"type": "array", "items": {"type": "number"}},
        "indices": {"type": "array", "items": int()},
        "color": {"type": "array", "items": int(), "minItems": 3, "maxItems": 3},
        "closed": {"type": "boolean"},
    }));
    titled(
        "unibidex.SceneModel",
        object(json!({
            "labels": {"type": "array", "items": {"type": "string"}},
            "bodies": {"type": "array", "items": mesh.clone()},
            "statics": {"type": "array", "items": mesh},
            "background": {"type": "array", "items": int(), "minItems": 3, "maxItems": 3},
        })),
    )
}

/// `/scene/poses`.
pub fn scene_poses() -> Value {
    titled(
        "unibidex.ScenePoses",
        object(json!({
            "tick": int(), "stamp_ns": int(),
            "poses": {"type": "array", "items": num()},
        })),
    )
}
