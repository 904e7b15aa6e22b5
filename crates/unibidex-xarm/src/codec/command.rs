//! Command-socket frames (TCP 502, the "private Modbus-TCP" of the xArm controller).
//!
//! ```text
//! request : TID:u16be  PROT:u16be  LEN:u16be  REG:u8  PARAMS[LEN-1]
//! response: TID:u16be  PROT:u16be  LEN:u16be  REG:u8  STATUS:u8  DATA[LEN-2]
//! ```
//! Header fields are big-endian; every fp32 in params and data is little-endian. Nothing here does
//! I/O or allocates: frames are written into caller-owned buffers and decoded as borrowed views.

use super::CodecError;

/// Protocol id of standard Modbus-TCP (unit id + function codes).
pub const PROT_STANDARD: u16 = 0x0000;
/// Protocol id of the SDK's first requests (private protocol).
pub const PROT_PRIVATE: u16 = 0x0002;
/// Protocol id the SDK switches to once its report thread runs on firmware ≥ 1.8.6.
pub const PROT_PRIVATE_V3: u16 = 0x0003;

/// Size of the request header including the register byte.
pub const REQUEST_HEADER_LEN: usize = 7;
/// Size of the response header including register and status bytes.
pub const RESPONSE_HEADER_LEN: usize = 8;
/// Largest frame either side sends (`LEN` is a u16, plus the 6-byte prefix).
pub const MAX_FRAME_LEN: usize = 6 + u16::MAX as usize;

/// Register numbers ("function codes") of the private protocol.
pub mod reg {
    /// Version string, 40 B ASCII `"axis,type,armSN,boxSN,vX.Y.Z"`.
    pub const GET_VERSION: u8 = 1;
    /// Robot serial number.
    pub const GET_ROBOT_SN: u8 = 2;
    /// Whether the report carries torque (0) or current (1).
    pub const GET_REPORT_TAU_OR_I: u8 = 5;
    /// Shut the system down.
    pub const SYSTEM_CONTROL: u8 = 10;
    /// Enable/disable servo motors: `u8 servo_id (8 = all), u8 enable`.
    pub const MOTION_ENABLE: u8 = 11;
    /// Set the motion state: 0 start, 3 pause, 4 stop, 6 decelerate and stop.
    pub const SET_STATE: u8 = 12;
    /// Read the motion state.
    pub const GET_STATE: u8 = 13;
    /// Number of commands in the controller's queue (u16 BE).
    pub const GET_CMDNUM: u8 = 14;
    /// Error and warning codes (u8, u8).
    pub const GET_ERR_WARN: u8 = 15;
    /// Clear the controller error.
    pub const CLEAN_ERROR: u8 = 16;
    /// Clear the controller warning.
    pub const CLEAN_WARN: u8 = 17;
    /// Brake control.
    pub const SET_BRAKE: u8 = 18;
    /// Set the motion mode: `u8 mode [, u8 detection_param]`.
    pub const SET_MODE: u8 = 19;
    /// Servo joint target: 10×fp32 (J1..J7 rad, speed, acc, mvtime).
    pub const MOVE_SERVOJ: u8 = 29;
    /// `set_servo_angle` in mode 0 (MOVE_JOINT).
    pub const MOVE_JOINT: u8 = 23;
    /// `move_gohome` (MOVE_HOME).
    pub const MOVE_HOME: u8 = 25;
    /// Servo Cartesian target.
    pub const MOVE_SERVO_CART: u8 = 30;
    /// TCP pose, 6×fp32.
    pub const GET_POSITION: u8 = 41;
    /// Joint positions (optionally + velocities + efforts), 7·n fp32.
    pub const GET_SERVO_ANGLE: u8 = 42;
    /// Joint torques (or currents), 7×fp32.
    pub const GET_JOINTS_TORQUE: u8 = 55;
    /// Report estimated torque (0) or current (1).
    pub const SET_REPORT_TAU_OR_I: u8 = 70;
    /// Joint velocity: 7×fp32 rad/s, u8 is_sync, [fp32 duration s].
    pub const VC_SET_JOINT_VELOCITY: u8 = 81;
    /// Cartesian velocity: 6×fp32, u8 is_tool_coord, [fp32 duration s].
    pub const VC_SET_CART_VELOCITY: u8 = 82;
    /// RS485 RTU proxy: `u8 host_id` + raw Modbus-RTU frame without CRC.
    pub const RS485_RTU: u8 = 124;
    /// Tool GPIO register read: `u8 bid, u16 BE addr`.
    pub const TGPIO_R16B: u8 = 128;
    /// Tool GPIO register write.
    pub const TGPIO_W16B: u8 = 127;
}

/// Transaction-id generator with the SDK's wrap-around: 1…65535, then 1 again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TidCounter(u16);

impl Default for TidCounter {
    fn default() -> Self {
        Self(1)
    }
}

impl TidCounter {
    /// Starts at `first` (0 is mapped to 1).
    pub fn starting_at(first: u16) -> Self {
        Self(first.max(1))
    }

    /// The id the next request will carry.
    pub fn peek(&self) -> u16 {
        self.0
    }

    /// Returns the current id and advances with `tid % 65535 + 1`.
    pub fn next_tid(&mut self) -> u16 {
        let t = self.0;
        self.0 = ((u32::from(t) % 65535) + 1) as u16;
        t
    }
}

/// The status byte of a private-protocol response.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StatusByte(pub u8);

impl StatusByte {
    /// Bit 0x40: the controller has an uncleared error (SDK code 1).
    pub const ERROR: u8 = 0x40;
    /// Bit 0x20: the controller has a warning (SDK code 2).
    pub const WARNING: u8 = 0x20;
    /// Bit 0x10: the arm is not ready to move (SDK code stays 0; move commands give 9).
    pub const NOT_READY: u8 = 0x10;
    /// Bit 0x08: the request was invalid (SDK code 10).
    pub const INVALID: u8 = 0x08;

    /// `true` when the error bit is set.
    pub fn has_error(self) -> bool {
        self.0 & Self::ERROR != 0
    }
    /// `true` when the warning bit is set.
    pub fn has_warning(self) -> bool {
        self.0 & Self::WARNING != 0
    }
    /// `true` when the arm reports it is not ready to move.
    pub fn not_ready(self) -> bool {
        self.0 & Self::NOT_READY != 0
    }
    /// `true` when the request was rejected as invalid.
    pub fn invalid(self) -> bool {
        self.0 & Self::INVALID != 0
    }

    /// The code the official SDK's `check_private_protocol` derives from this byte:
    /// 10 invalid, 1 error, 2 warning, else 0 (data is still valid for 1 and 2).
    pub fn sdk_code(self) -> i32 {
        if self.invalid() {
            10
        } else if self.has_error() {
            1
        } else if self.has_warning() {
            2
        } else {
            0
        }
    }
}

/// A decoded request frame (a view into the receive buffer).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RequestFrame<'a> {
    /// Transaction id.
    pub tid: u16,
    /// Protocol id.
    pub prot: u16,
    /// Register.
    pub reg: u8,
    /// Parameters after the register byte.
    pub params: &'a [u8],
}

/// A decoded response frame (a view into the receive buffer).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ResponseFrame<'a> {
    /// Transaction id.
    pub tid: u16,
    /// Protocol id.
    pub prot: u16,
    /// Register.
    pub reg: u8,
    /// Status byte.
    pub status: StatusByte,
    /// Data after the status byte.
    pub data: &'a [u8],
}

fn be16(b: &[u8], at: usize) -> u16 {
    u16::from_be_bytes([b[at], b[at + 1]])
}

/// Given the start of a byte stream, returns the length of the first complete frame
/// (`LEN + 6`), or `Ok(None)` when more bytes are needed.
pub fn frame_len(buf: &[u8]) -> Result<Option<usize>, CodecError> {
    if buf.len() < 6 {
        return Ok(None);
    }
    let len = usize::from(be16(buf, 4));
    let total = len + 6;
    if buf.len() < total {
        Ok(None)
    } else {
        Ok(Some(total))
    }
}

/// Writes a request frame into `out`; returns the number of bytes written.
pub fn encode_request(
    tid: u16,
    prot: u16,
    reg: u8,
    params: &[u8],
    out: &mut [u8],
) -> Result<usize, CodecError> {
    let total = REQUEST_HEADER_LEN + params.len();
    if params.len() + 1 > usize::from(u16::MAX) {
        return Err(CodecError::TooLong { len: params.len() });
    }
    if out.len() < total {
        return Err(CodecError::BufferTooSmall {
            need: total,
            have: out.len(),
        });
    }
    out[0..2].copy_from_slice(&tid.to_be_bytes());
    out[2..4].copy_from_slice(&prot.to_be_bytes());
    out[4..6].copy_from_slice(&((params.len() + 1) as u16).to_be_bytes());
    out[6] = reg;
    out[7..total].copy_from_slice(params);
    Ok(total)
}

/// Writes a response frame into `out`; returns the number of bytes written.
pub fn encode_response(
    tid: u16,
    prot: u16,
    reg: u8,
    status: StatusByte,
    data: &[u8],
    out: &mut [u8],
) -> Result<usize, CodecError> {
    let total = RESPONSE_HEADER_LEN + data.len();
    if data.len() + 2 > usize::from(u16::MAX) {
        return Err(CodecError::TooLong { len: data.len() });
    }
    if out.len() < total {
        return Err(CodecError::BufferTooSmall {
            need: total,
            have: out.len(),
        });
    }
    out[0..2].copy_from_slice(&tid.to_be_bytes());
    out[2..4].copy_from_slice(&prot.to_be_bytes());
    out[4..6].copy_from_slice(&((data.len() + 2) as u16).to_be_bytes());
    out[6] = reg;
    out[7] = status.0;
    out[8..total].copy_from_slice(data);
    Ok(total)
}

/// Decodes exactly one request frame (`buf` must be the frame, as framed by [`frame_len`]).
pub fn decode_request(buf: &[u8]) -> Result<RequestFrame<'_>, CodecError> {
    if buf.len() < 6 {
        return Err(CodecError::Truncated {
            need: 6,
            have: buf.len(),
        });
    }
    let len = usize::from(be16(buf, 4));
    if len < 1 {
        return Err(CodecError::BadLength { len, min: 1 });
    }
    if buf.len() < len + 6 {
        return Err(CodecError::Truncated {
            need: len + 6,
            have: buf.len(),
        });
    }
    Ok(RequestFrame {
        tid: be16(buf, 0),
        prot: be16(buf, 2),
        reg: buf[6],
        params: &buf[7..len + 6],
    })
}

/// Decodes exactly one response frame.
pub fn decode_response(buf: &[u8]) -> Result<ResponseFrame<'_>, CodecError> {
    if buf.len() < 6 {
        return Err(CodecError::Truncated {
            need: 6,
            have: buf.len(),
        });
    }
    let len = usize::from(be16(buf, 4));
    if len < 2 {
        return Err(CodecError::BadLength { len, min: 2 });
    }
    if buf.len() < len + 6 {
        return Err(CodecError::Truncated {
            need: len + 6,
            have: buf.len(),
        });
    }
    Ok(ResponseFrame {
        tid: be16(buf, 0),
        prot: be16(buf, 2),
        reg: buf[6],
        status: StatusByte(buf[7]),
        data: &buf[8..len + 6],
    })
}

impl ResponseFrame<'_> {
    /// Checks this reply against the request it should answer, as the SDK does
    /// (`check_protocol_header`): TID, then PROT, then REG.
    pub fn check(&self, tid: u16, prot: u16, reg: u8) -> Result<(), CodecError> {
        if self.tid != tid {
            return Err(CodecError::TidMismatch {
                expected: tid,
                got: self.tid,
            });
        }
        if self.prot != prot {
            return Err(CodecError::ProtMismatch {
                expected: prot,
                got: self.prot,
            });
        }
        if self.reg != reg {
            return Err(CodecError::RegMismatch {
                expected: reg,
                got: self.reg,
            });
        }
        Ok(())
    }
}

/// Writes little-endian fp32s and other parameter fields into a fixed buffer.
#[derive(Debug)]
pub struct ParamWriter<'a> {
    buf: &'a mut [u8],
    pos: usize,
    overflow: bool,
}

impl<'a> ParamWriter<'a> {
    /// Writes into `buf` from its start.
    pub fn new(buf: &'a mut [u8]) -> Self {
        Self {
            buf,
            pos: 0,
            overflow: false,
        }
    }

    fn put(&mut self, bytes: &[u8]) -> &mut Self {
        let end = self.pos + bytes.len();
        if end > self.buf.len() {
            self.overflow = true;
        } else {
            self.buf[self.pos..end].copy_from_slice(bytes);
            self.pos = end;
        }
        self
    }

    /// Appends a little-endian fp32.
    pub fn f32(&mut self, v: f32) -> &mut Self {
        self.put(&v.to_le_bytes())
    }
    /// Appends a byte.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.put(&[v])
    }
    /// Appends a big-endian u16.
    pub fn u16_be(&mut self, v: u16) -> &mut Self {
        self.put(&v.to_be_bytes())
    }
    /// Appends a big-endian u32.
    pub fn u32_be(&mut self, v: u32) -> &mut Self {
        self.put(&v.to_be_bytes())
    }
    /// Appends raw bytes.
    pub fn bytes(&mut self, v: &[u8]) -> &mut Self {
        self.put(v)
    }

    /// The number of bytes written, or an error if the buffer overflowed.
    pub fn finish(&self) -> Result<usize, CodecError> {
        if self.overflow {
            Err(CodecError::BufferTooSmall {
                need: self.pos + 1,
                have: self.buf.len(),
            })
        } else {
            Ok(self.pos)
        }
    }
}

/// Reads fields from a parameter or data slice; every read is bounds-checked.
#[derive(Debug, Clone, Copy)]
pub struct ParamReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> ParamReader<'a> {
    /// Reads `buf` from its start.
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], CodecError> {
        if self.remaining() < n {
            return Err(CodecError::Truncated {
                need: self.pos + n,
                have: self.buf.len(),
            });
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    /// Reads a little-endian fp32.
    pub fn f32(&mut self) -> Result<f32, CodecError> {
        let b = self.take(4)?;
        Ok(f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    /// Reads a byte.
    pub fn u8(&mut self) -> Result<u8, CodecError> {
        Ok(self.take(1)?[0])
    }
    /// Reads a big-endian u16.
    pub fn u16_be(&mut self) -> Result<u16, CodecError> {
        let b = self.take(2)?;
        Ok(u16::from_be_bytes([b[0], b[1]]))
    }
    /// Reads a big-endian u32.
    pub fn u32_be(&mut self) -> Result<u32, CodecError> {
        let b = self.take(4)?;
        Ok(u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
    }
    /// Reads `N` little-endian fp32s.
    pub fn f32s<const N: usize>(&mut self) -> Result<[f32; N], CodecError> {
        let mut out = [0.0f32; N];
        for v in &mut out {
            *v = self.f32()?;
        }
        Ok(out)
    }
    /// Reads `n` raw bytes.
    pub fn bytes(&mut self, n: usize) -> Result<&'a [u8], CodecError> {
        self.take(n)
    }
    /// The rest of the slice.
    pub fn rest(&mut self) -> &'a [u8] {
        let s = &self.buf[self.pos..];
        self.pos = self.buf.len();
        s
    }
}
