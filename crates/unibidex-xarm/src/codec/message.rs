//! Typed requests of the command socket: what each register's parameters mean.
//!
//! [`Command::encode_params`] produces the exact parameter bytes the official SDK sends;
//! [`Command::decode`] is its inverse (used by the emulator). Both work on fixed buffers.

use super::CodecError;
use super::command::{ParamReader, ParamWriter, reg};

/// Largest Modbus-RTU frame relayed through the RS485 proxy (without CRC).
pub const MAX_RTU_LEN: usize = 64;

/// SDK default `speed` of `set_servo_angle_j` (20°, reserved by the firmware), rad/s.
pub const SERVOJ_DEFAULT_SPEED: f32 = 0.349_065_850_398_865_9_f64 as f32;
/// SDK default `mvacc` of `set_servo_angle_j` (500°, reserved by the firmware), rad/s².
pub const SERVOJ_DEFAULT_ACC: f32 = 8.726_646_259_971_648_f64 as f32;

/// A raw Modbus-RTU frame (without CRC) relayed through register 124.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtuFrame {
    /// RS485 host id (9 = tool RS485).
    pub host_id: u8,
    len: u8,
    bytes: [u8; MAX_RTU_LEN],
}

impl RtuFrame {
    /// Copies `bytes` (at most [`MAX_RTU_LEN`]).
    pub fn new(host_id: u8, bytes: &[u8]) -> Result<Self, CodecError> {
        if bytes.len() > MAX_RTU_LEN {
            return Err(CodecError::TooLong { len: bytes.len() });
        }
        let mut b = [0u8; MAX_RTU_LEN];
        b[..bytes.len()].copy_from_slice(bytes);
        Ok(Self {
            host_id,
            len: bytes.len() as u8,
            bytes: b,
        })
    }

    /// The RTU bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len)]
    }
}

/// One request of the private protocol, typed.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Command {
    /// Register 1.
    GetVersion,
    /// Register 2.
    GetRobotSn,
    /// Register 5.
    GetReportTauOrI,
    /// Register 11: `servo_id` 8 = all joints.
    MotionEnable {
        /// 1..7, or 8 for all.
        servo_id: u8,
        /// Enable (true) or disable.
        enable: bool,
    },
    /// Register 12.
    SetState(u8),
    /// Register 13.
    GetState,
    /// Register 14.
    GetCmdnum,
    /// Register 15.
    GetErrWarn,
    /// Register 16.
    CleanError,
    /// Register 17.
    CleanWarn,
    /// Register 19; `detection` is sent by firmware ≥ 1.10.0 clients.
    SetMode {
        /// The motion mode.
        mode: u8,
        /// Detection parameter (second byte), when present.
        detection: Option<u8>,
    },
    /// Register 29.
    ServoJ {
        /// Joint targets, rad.
        q: [f32; 7],
        /// Reserved speed.
        speed: f32,
        /// Reserved acceleration.
        acc: f32,
        /// Reserved move time.
        mvtime: f32,
    },
    /// Register 23: a joint move of mode 0 (`set_servo_angle`), queued by the controller.
    MoveJoint {
        /// Joint targets, rad.
        q: [f32; 7],
        /// Speed of the farthest-moving joint, rad/s.
        speed: f32,
        /// Joint acceleration, rad/s².
        acc: f32,
        /// Move time (reserved, 0).
        mvtime: f32,
    },
    /// Register 25: `move_gohome`, a joint move of mode 0 to all zeros.
    MoveHome {
        /// Joint speed, rad/s.
        speed: f32,
        /// Joint acceleration, rad/s².
        acc: f32,
        /// Move time (reserved, 0).
        mvtime: f32,
    },
    /// Register 41.
    GetPosition,
    /// Register 42; `num` 1 = positions, 2 = + velocities, 3 = + efforts.
    GetServoAngle {
        /// How many 7-vectors to return, when sent.
        num: Option<u8>,
    },
    /// Register 55.
    GetJointsTorque,
    /// Register 70: 0 = estimated torque, 1 = current.
    SetReportTauOrI(u8),
    /// Register 81.
    VcSetJointVelocity {
        /// Joint velocities, rad/s.
        dq: [f32; 7],
        /// Synchronise joints.
        is_sync: bool,
        /// Deadman: stop after this many seconds (0 = never), when sent.
        duration: Option<f32>,
    },
    /// Register 124.
    Rs485(RtuFrame),
}

fn b(v: bool) -> u8 {
    u8::from(v)
}

impl Command {
    /// The register this command is sent to.
    pub fn reg(&self) -> u8 {
        match self {
            Command::GetVersion => reg::GET_VERSION,
            Command::GetRobotSn => reg::GET_ROBOT_SN,
            Command::GetReportTauOrI => reg::GET_REPORT_TAU_OR_I,
            Command::MotionEnable { .. } => reg::MOTION_ENABLE,
            Command::SetState(_) => reg::SET_STATE,
            Command::GetState => reg::GET_STATE,
            Command::GetCmdnum => reg::GET_CMDNUM,
            Command::GetErrWarn => reg::GET_ERR_WARN,
            Command::CleanError => reg::CLEAN_ERROR,
            Command::CleanWarn => reg::CLEAN_WARN,
            Command::SetMode { .. } => reg::SET_MODE,
            Command::ServoJ { .. } => reg::MOVE_SERVOJ,
            Command::MoveJoint { .. } => reg::MOVE_JOINT,
            Command::MoveHome { .. } => reg::MOVE_HOME,
            Command::GetPosition => reg::GET_POSITION,
            Command::GetServoAngle { .. } => reg::GET_SERVO_ANGLE,
            Command::GetJointsTorque => reg::GET_JOINTS_TORQUE,
            Command::SetReportTauOrI(_) => reg::SET_REPORT_TAU_OR_I,
            Command::VcSetJointVelocity { .. } => reg::VC_SET_JOINT_VELOCITY,
            Command::Rs485(_) => reg::RS485_RTU,
        }
    }

    /// Writes the parameter bytes into `out`; returns their count.
    pub fn encode_params(&self, out: &mut [u8]) -> Result<usize, CodecError> {
        let mut w = ParamWriter::new(out);
        match *self {
            Command::GetVersion
            | Command::GetRobotSn
            | Command::GetReportTauOrI
            | Command::GetState
            | Command::GetCmdnum
            | Command::GetErrWarn
            | Command::CleanError
            | Command::CleanWarn
            | Command::GetPosition
            | Command::GetJointsTorque => {}
            Command::MotionEnable { servo_id, enable } => {
                w.u8(servo_id).u8(b(enable));
            }
            Command::SetState(s) => {
                w.u8(s);
            }
            Command::SetMode { mode, detection } => {
                w.u8(mode);
                if let Some(d) = detection {
                    w.u8(d);
                }
            }
            Command::ServoJ {
                q,
                speed,
                acc,
                mvtime,
            }
            | Command::MoveJoint {
                q,
                speed,
                acc,
                mvtime,
            } => {
                for v in q {
                    w.f32(v);
                }
                w.f32(speed).f32(acc).f32(mvtime);
            }
            Command::MoveHome { speed, acc, mvtime } => {
                w.f32(speed).f32(acc).f32(mvtime);
            }
            Command::GetServoAngle { num } => {
                if let Some(n) = num {
                    w.u8(n);
                }
            }
            Command::SetReportTauOrI(v) => {
                w.u8(v);
            }
            Command::VcSetJointVelocity {
                dq,
                is_sync,
                duration,
            } => {
                for v in dq {
                    w.f32(v);
                }
                w.u8(b(is_sync));
                if let Some(d) = duration {
                    w.f32(d);
                }
            }
            Command::Rs485(f) => {
                w.u8(f.host_id).bytes(f.bytes());
            }
        }
        w.finish()
    }

    /// Decodes the parameters of a request to `reg`. Unknown registers give
    /// [`CodecError::UnknownRegister`]; short parameters give [`CodecError::Truncated`].
    pub fn decode(reg_: u8, params: &[u8]) -> Result<Command, CodecError> {
        let mut r = ParamReader::new(params);
        let cmd = match reg_ {
            reg::GET_VERSION => Command::GetVersion,
            reg::GET_ROBOT_SN => Command::GetRobotSn,
            reg::GET_REPORT_TAU_OR_I => Command::GetReportTauOrI,
            reg::MOTION_ENABLE => Command::MotionEnable {
                servo_id: r.u8()?,
                enable: r.u8()? != 0,
            },
            reg::SET_STATE => Command::SetState(r.u8()?),
            reg::GET_STATE => Command::GetState,
            reg::GET_CMDNUM => Command::GetCmdnum,
            reg::GET_ERR_WARN => Command::GetErrWarn,
            reg::CLEAN_ERROR => Command::CleanError,
            reg::CLEAN_WARN => Command::CleanWarn,
            reg::SET_MODE => {
                let mode = r.u8()?;
                let detection = if r.remaining() > 0 {
                    Some(r.u8()?)
                } else {
                    None
                };
                Command::SetMode { mode, detection }
            }
            reg::MOVE_SERVOJ => {
                let q = r.f32s::<7>()?;
                Command::ServoJ {
                    q,
                    speed: r.f32()?,
                    acc: r.f32()?,
                    mvtime: r.f32()?,
                }
            }
            reg::MOVE_JOINT => {
                let q = r.f32s::<7>()?;
                Command::MoveJoint {
                    q,
                    speed: r.f32()?,
                    acc: r.f32()?,
                    mvtime: r.f32()?,
                }
            }
            reg::MOVE_HOME => Command::MoveHome {
                speed: r.f32()?,
                acc: r.f32()?,
                mvtime: r.f32()?,
            },
            reg::GET_POSITION => Command::GetPosition,
            reg::GET_SERVO_ANGLE => Command::GetServoAngle {
                num: if r.remaining() > 0 {
                    Some(r.u8()?)
                } else {
                    None
                },
            },
            reg::GET_JOINTS_TORQUE => Command::GetJointsTorque,
            reg::SET_REPORT_TAU_OR_I => Command::SetReportTauOrI(r.u8()?),
            reg::VC_SET_JOINT_VELOCITY => {
                let dq = r.f32s::<7>()?;
                let is_sync = r.u8()? != 0;
                let duration = if r.remaining() >= 4 {
                    Some(r.f32()?)
                } else {
                    None
                };
                Command::VcSetJointVelocity {
                    dq,
                    is_sync,
                    duration,
                }
            }
            reg::RS485_RTU => {
                let host = r.u8()?;
                Command::Rs485(RtuFrame::new(host, r.rest())?)
            }
            other => return Err(CodecError::UnknownRegister(other)),
        };
        Ok(cmd)
    }
}

/// Decodes the `N`-float data of a reply (positions, torques, TCP pose).
pub fn decode_f32s<const N: usize>(data: &[u8]) -> Result<[f32; N], CodecError> {
    ParamReader::new(data).f32s::<N>()
}

/// Decodes the reply of `get_err_warn_code`: `(error, warn)`.
pub fn decode_err_warn(data: &[u8]) -> Result<(u8, u8), CodecError> {
    let mut r = ParamReader::new(data);
    Ok((r.u8()?, r.u8()?))
}

/// Decodes a one-byte reply (`get_state`, `get_report_tau_or_i`).
pub fn decode_u8(data: &[u8]) -> Result<u8, CodecError> {
    ParamReader::new(data).u8()
}

/// The version string of a `get_version` reply (NUL padding and non-ASCII bytes removed).
pub fn decode_version(data: &[u8]) -> Result<&str, CodecError> {
    let end = data.iter().position(|&c| c == 0).unwrap_or(data.len());
    std::str::from_utf8(&data[..end]).map_err(|_| CodecError::Malformed("version is not UTF-8"))
}

/// Parsed `"axis,type,armSN,boxSN,vX.Y.Z"` version string.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VersionInfo {
    /// Number of joints.
    pub axis: u8,
    /// Device type (7 = xArm7 "X4" with the humble J4 range).
    pub device_type: u8,
    /// Arm serial number.
    pub arm_sn: String,
    /// Control box serial number.
    pub box_sn: String,
    /// Firmware version (major, minor, revision).
    pub firmware: (u32, u32, u32),
}

impl VersionInfo {
    /// Parses the version string; fields that do not parse give [`CodecError::Malformed`].
    pub fn parse(s: &str) -> Result<Self, CodecError> {
        let mut parts = s.split(',');
        let mut next = || {
            parts
                .next()
                .ok_or(CodecError::Malformed("version: too few fields"))
        };
        let axis = next()?
            .trim()
            .parse()
            .map_err(|_| CodecError::Malformed("version: axis"))?;
        let device_type = next()?
            .trim()
            .parse()
            .map_err(|_| CodecError::Malformed("version: type"))?;
        let arm_sn = next()?.trim().to_string();
        let box_sn = next()?.trim().to_string();
        let v = next()?.trim().trim_start_matches(['v', 'V']);
        let mut nums = v.split('.').map(|n| {
            n.chars()
                .take_while(char::is_ascii_digit)
                .collect::<String>()
                .parse::<u32>()
        });
        let mut num = || {
            nums.next()
                .and_then(Result::ok)
                .ok_or(CodecError::Malformed("version: firmware"))
        };
        let firmware = (num()?, num()?, num()?);
        Ok(Self {
            axis,
            device_type,
            arm_sn,
            box_sn,
            firmware,
        })
    }
}
