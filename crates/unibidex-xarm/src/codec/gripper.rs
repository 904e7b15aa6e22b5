//! xArm Gripper (G1) Modbus-RTU frames relayed through register 124 (tool RS485, host 9,
//! slave 8). The controller adds and strips the CRC, so the frames here carry none.

use super::CodecError;
use super::message::RtuFrame;

/// Tool RS485 host id.
pub const HOST_TOOL_485: u8 = 9;
/// The gripper's Modbus slave id.
pub const GRIPPER_SLAVE: u8 = 8;
/// Register: enable.
pub const REG_ENABLE: u16 = 0x0100;
/// Register: mode (0 = position).
pub const REG_MODE: u16 = 0x0101;
/// Register: reset error.
pub const REG_RESET_ERROR: u16 = 0x0109;
/// Register: speed, r/min.
pub const REG_SPEED: u16 = 0x0303;
/// Register: target position (int32 BE pulses, 2 registers).
pub const REG_TARGET_POS: u16 = 0x0700;
/// Register: current position (int32 BE pulses, 2 registers).
pub const REG_CURRENT_POS: u16 = 0x0702;
/// Register: error code.
pub const REG_ERROR: u16 = 0x000F;
/// Fully open, pulses (GELLO's convention).
pub const OPEN_PULSES: i32 = 800;
/// Fully closed, pulses.
pub const CLOSED_PULSES: i32 = 0;

/// Modbus function: read holding registers.
pub const FN_READ: u8 = 0x03;
/// Modbus function: write multiple registers.
pub const FN_WRITE_MULTI: u8 = 0x10;

/// `write multiple registers` with one u16 value (`set_gripper_enable`, mode, speed).
pub fn write_u16(addr: u16, value: u16) -> Result<RtuFrame, CodecError> {
    let a = addr.to_be_bytes();
    let v = value.to_be_bytes();
    RtuFrame::new(
        HOST_TOOL_485,
        &[
            GRIPPER_SLAVE,
            FN_WRITE_MULTI,
            a[0],
            a[1],
            0,
            1,
            2,
            v[0],
            v[1],
        ],
    )
}

/// `write multiple registers` with one i32 BE value over two registers (`set_gripper_position`).
pub fn write_i32(addr: u16, value: i32) -> Result<RtuFrame, CodecError> {
    let a = addr.to_be_bytes();
    let v = value.to_be_bytes();
    RtuFrame::new(
        HOST_TOOL_485,
        &[
            GRIPPER_SLAVE,
            FN_WRITE_MULTI,
            a[0],
            a[1],
            0,
            2,
            4,
            v[0],
            v[1],
            v[2],
            v[3],
        ],
    )
}

/// `read holding registers` of `count` registers.
pub fn read(addr: u16, count: u16) -> Result<RtuFrame, CodecError> {
    let a = addr.to_be_bytes();
    let c = count.to_be_bytes();
    RtuFrame::new(
        HOST_TOOL_485,
        &[GRIPPER_SLAVE, FN_READ, a[0], a[1], c[0], c[1]],
    )
}

/// Decodes the reply data of a register-124 read of two registers as an i32 (reply layout
/// `host_id, slave, 0x03, byte_count, data…`).
pub fn decode_read_i32(data: &[u8]) -> Result<i32, CodecError> {
    if data.len() < 8 {
        return Err(CodecError::Truncated {
            need: 8,
            have: data.len(),
        });
    }
    if data[2] & 0x80 != 0 {
        return Err(CodecError::Malformed("gripper: Modbus exception reply"));
    }
    if data[2] != FN_READ || data[3] < 4 {
        return Err(CodecError::Malformed("gripper: not a 4-byte read reply"));
    }
    Ok(i32::from_be_bytes([data[4], data[5], data[6], data[7]]))
}

/// Gripper command 0 (open) … 1 (closed) to pulses.
pub fn pulses_from_closure(closure: f64) -> i32 {
    let c = if closure.is_finite() {
        closure.clamp(0.0, 1.0)
    } else {
        0.0
    };
    (f64::from(OPEN_PULSES) + c * f64::from(CLOSED_PULSES - OPEN_PULSES)).round() as i32
}

/// Pulses to the closure 0 (open) … 1 (closed).
pub fn closure_from_pulses(pulses: i32) -> f64 {
    let c = (f64::from(pulses) - f64::from(OPEN_PULSES)) / f64::from(CLOSED_PULSES - OPEN_PULSES);
    c.clamp(0.0, 1.0)
}
