//! Register semantics of the emulated controller: one request in, one reply out.

use crate::codec::codes::WARN_NO_COMMAND;
use crate::codec::command::ParamWriter;
use crate::codec::{Command, PROT_STANDARD, RequestFrame, encode_response, reg};
use crate::sim_arm::{Refusal, SimArm};

/// Identity strings the emulated controller reports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// The `get_version` string, `"axis,type,armSN,boxSN,vX.Y.Z"`.
    pub version: String,
    /// The robot serial number (`get_robot_sn`).
    pub robot_sn: String,
}

impl Default for Identity {
    /// An xArm-7 of type 7 (the humble J4 range) with an SN below 1305 (the default joint-limit
    /// table of the SDK), firmware 2.6.0.
    fn default() -> Self {
        Self {
            version: "7,7,XI1200000001,AC1200000001,v2.6.0".to_string(),
            robot_sn: "XI1200000001".to_string(),
        }
    }
}

fn put_fixed_ascii(w: &mut ParamWriter<'_>, s: &str, len: usize) {
    let b = s.as_bytes();
    let n = b.len().min(len);
    w.bytes(&b[..n]);
    for _ in n..len {
        w.u8(0);
    }
}

/// Handles one request; writes the reply into `out` and returns its length, or `None` when the
/// request gets no reply (the heartbeat frame, or standard Modbus-TCP that is not emulated).
pub fn handle_request(
    arm: &mut SimArm,
    id: &Identity,
    req: &RequestFrame<'_>,
    out: &mut [u8],
) -> Option<usize> {
    if req.prot == PROT_STANDARD || req.prot == 0x0001 {
        // Heartbeat (`00 00 00 01 00 02 00 00`) and standard Modbus-TCP: no reply.
        return None;
    }
    let mut data = [0u8; 128];
    let mut w = ParamWriter::new(&mut data);
    match Command::decode(req.reg, req.params) {
        Ok(cmd) => {
            tracing::trace!(tid = req.tid, prot = req.prot, ?cmd, "emulator: request");
            apply(arm, id, &cmd, &mut w)
        }
        Err(e) => {
            match e {
                crate::CodecError::UnknownRegister(r) => {
                    tracing::debug!(reg = r, "emulator: register not emulated");
                    extra_register(arm, r, req.params, &mut w);
                }
                other => {
                    tracing::debug!(reg = req.reg, error = %other, "emulator: bad parameters");
                    arm.raise_warning(crate::codec::codes::WARN_PARAM);
                }
            };
        }
    }
    let n = w.finish().unwrap_or(0);
    // The status byte reflects the arm after the command.
    let status = arm.status();
    encode_response(req.tid, req.prot, req.reg, status, &data[..n], out).ok()
}

fn extra_register(arm: &mut SimArm, r: u8, params: &[u8], w: &mut ParamWriter<'_>) {
    match r {
        // Tool GPIO register read: the SDK's tool-485 baud check reads 0x0A0B and expects the
        // index of 2 000 000 bps (11).
        reg::TGPIO_R16B => {
            let addr = if params.len() >= 3 {
                u16::from_be_bytes([params[1], params[2]])
            } else {
                0
            };
            let v: i32 = if addr == 0x0A0B { 11 } else { 0 };
            w.bytes(&v.to_be_bytes());
        }
        // Tool GPIO register write: accepted.
        reg::TGPIO_W16B => {}
        // Registers that exist on the real controller but have no emulated effect reply with
        // their usual zero data; anything else raises warning 13 (command does not exist).
        3
        | 4
        | 6..=9
        | 18
        | 20..=28
        | 31..=40
        | 43..=54
        | 56..=69
        | 71..=80
        | 83..=123
        | 125
        | 126
        | 129..=255 => {
            tracing::debug!(reg = r, "emulator: accepted without effect");
        }
        _ => arm.raise_warning(WARN_NO_COMMAND),
    }
}

fn apply(arm: &mut SimArm, id: &Identity, cmd: &Command, w: &mut ParamWriter<'_>) {
    match *cmd {
        Command::GetVersion => put_fixed_ascii(w, &id.version, 40),
        Command::GetRobotSn => put_fixed_ascii(w, &id.robot_sn, 40),
        Command::GetReportTauOrI => {
            w.u8(u8::from(arm.snapshot().report_current));
        }
        Command::MotionEnable { servo_id, enable } => arm.motion_enable(servo_id, enable),
        Command::SetState(s) => arm.set_state(s),
        Command::GetState => {
            w.u8(arm.state());
        }
        Command::GetCmdnum => {
            w.u16_be(arm.snapshot().cmdnum);
        }
        Command::GetErrWarn => {
            let s = arm.snapshot();
            w.u8(s.error_code).u8(s.warn_code);
        }
        Command::CleanError => arm.clean_error(),
        Command::CleanWarn => arm.clean_warn(),
        Command::SetMode { mode, .. } => arm.set_mode(mode),
        Command::ServoJ { q, .. } => {
            let target = q.map(f64::from);
            match arm.servo_j(target) {
                Ok(()) | Err(Refusal::NotReady) | Err(Refusal::Fault(_)) => {}
            }
        }
        Command::GetPosition => {
            for v in crate::emulator::tcp_pose_of(&arm.snapshot()) {
                w.f32(v);
            }
        }
        Command::GetServoAngle { num } => {
            let s = arm.snapshot();
            let n = num.unwrap_or(1).clamp(1, 3);
            for v in s.q {
                w.f32(v as f32);
            }
            if n >= 2 {
                for v in s.dq {
                    w.f32(v as f32);
                }
            }
            if n >= 3 {
                for v in arm.reported_effort() {
                    w.f32(v as f32);
                }
            }
        }
        Command::GetJointsTorque => {
            for v in arm.reported_effort() {
                w.f32(v as f32);
            }
        }
        Command::SetReportTauOrI(v) => arm.set_report_current(v != 0),
        Command::VcSetJointVelocity { dq, duration, .. } => {
            let _ = arm.joint_velocity(dq.map(f64::from), duration.map(f64::from));
        }
        Command::Rs485(frame) => {
            let mut reply = [0u8; 80];
            let n = arm.tool_rtu(&frame, &mut reply);
            w.bytes(&reply[..n]);
        }
    }
}
