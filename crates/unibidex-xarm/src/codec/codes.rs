//! Codes of the controller's protocol: motion states and modes (`get_state`, `set_mode`), and
//! the meanings of controller error and warning codes (the SDK's `ControllerErrorCodeMap`).

/// Motion state: moving.
pub const STATE_MOVING: u8 = 1;
/// Motion state: sleeping (ready, idle).
pub const STATE_SLEEPING: u8 = 2;
/// Motion state: paused.
pub const STATE_PAUSED: u8 = 3;
/// Motion state: stopping / stopped (also the e-stop state).
pub const STATE_STOPPED: u8 = 4;
/// Motion state: not ready (motors disabled).
pub const STATE_NOT_READY: u8 = 5;

/// Mode: position (planned moves).
pub const MODE_POSITION: u8 = 0;
/// Mode: servo joint (`set_servo_angle_j`).
pub const MODE_SERVO: u8 = 1;
/// Mode: joint velocity (`vc_set_joint_velocity`).
pub const MODE_JOINT_VELOCITY: u8 = 4;

/// Human-readable meaning of a controller error code.
pub fn error_meaning(code: u8) -> &'static str {
    match code {
        0 => "no error",
        1 => "emergency stop (control box button)",
        2 => "emergency stop (IO)",
        3 => "emergency stop (three-state switch)",
        10 => "servo motor error",
        11..=17 => servo_joint_error(code),
        18 => "force-torque sensor communication error",
        19 => "end-effector communication error",
        21 => "kinematic error",
        22 => "self-collision error",
        23 => "joint angle exceeds limit",
        24 => "speed exceeds limit",
        25 => "planning error",
        26 => "Linux RT error",
        27 => "command reply error",
        28 => "end module communication error",
        30 => "feedback speed exceeds limit",
        31 => "collision caused abnormal current",
        33 => "GPIO error",
        35 => "safety boundary limit",
        38 => "abnormal joint angle",
        60 => "linear speed exceeds limit in servo_j",
        110 => "robot arm base board communication error",
        111 => "control box external 485 communication error",
        _ => "unknown controller error",
    }
}

fn servo_joint_error(code: u8) -> &'static str {
    match code {
        11 => "servo joint 1 error",
        12 => "servo joint 2 error",
        13 => "servo joint 3 error",
        14 => "servo joint 4 error",
        15 => "servo joint 5 error",
        16 => "servo joint 6 error",
        _ => "servo joint 7 error",
    }
}

/// Human-readable meaning of a controller warning code.
pub fn warn_meaning(code: u8) -> &'static str {
    match code {
        0 => "no warning",
        11 => "command cache full",
        12 => "parameter error",
        13 => "command does not exist",
        14 => "no inverse-kinematics solution",
        15 => "modbus command cache full",
        _ => "unknown controller warning",
    }
}

/// Error code: joint angle exceeds limit.
pub const ERR_JOINT_LIMIT: u8 = 23;
/// Error code: speed exceeds limit.
pub const ERR_SPEED_LIMIT: u8 = 24;
/// Warning code: parameter error.
pub const WARN_PARAM: u8 = 12;
/// Warning code: command does not exist.
pub const WARN_NO_COMMAND: u8 = 13;
/// Error code: kinematic error (a Cartesian target or path without a solution).
pub const ERR_KINEMATIC: u8 = 21;
/// Error code: three-point circle calculation error.
pub const ERR_CIRCLE: u8 = 32;
/// Error code: safety boundary limit (the reduced-mode TCP boundary).
pub const ERR_SAFETY_BOUNDARY: u8 = 35;
/// Warning code: command cache full.
pub const WARN_CACHE_FULL: u8 = 11;
/// Warning code: the command and its parameters have no solution.
pub const WARN_NO_SOLUTION: u8 = 14;
