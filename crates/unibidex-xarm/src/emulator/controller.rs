//! Register semantics of the emulated controller: one request in, one reply out.

use super::feedback::{CODE_SUCCESS, Feedback, Tag};
use super::gpio::{self, Action, Gpio};
use super::kinematics::Kinematics;
use super::motion::{self, JointBlendable, JointMove, Planner, Queued};
use super::registers;
use super::services::{MotionLimits, Reduced};
use super::sim_arm::{
    MODE_CARTESIAN_ONLINE, MODE_JOINT_ONLINE, MODE_PLAYBACK, MODE_POSITION, MODE_TEACH, SimArm,
};
use super::traj::{self, Trajectories};
use super::{position, services};
use crate::codec::codes::{ERR_JOINT_LIMIT, WARN_CACHE_FULL, WARN_NO_COMMAND, WARN_PARAM};
use crate::codec::command::{ParamReader, ParamWriter};
use crate::codec::{Command, PROT_STANDARD, RequestFrame, StatusByte, encode_response, reg};

/// Register 23: `set_servo_angle` (MOVE_JOINT).
const REG_MOVE_JOINT: u8 = 23;
/// Register 25: `move_gohome` (MOVE_HOME).
const REG_MOVE_HOME: u8 = 25;
/// Register 24: `set_servo_angle` with a blending radius (MOVE_JOINTB).
const REG_MOVE_JOINTB: u8 = 24;
/// Register 45: `is_joint_limit` (IS_JOINT_LIMIT).
const REG_IS_JOINT_LIMIT: u8 = 45;
/// Register 253: `check_feedback` (FEEDBACK_CHECK), a task that ends when the queue before it
/// has run.
const REG_FEEDBACK_CHECK: u8 = 253;
/// Register 254: `set_feedback_type` (SET_FEEDBACK_TYPE).
const REG_SET_FEEDBACK_TYPE: u8 = 254;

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

/// Zero bytes a refusal carries after its status byte. The SDK parses a reply's data before it
/// looks at the code, so a refusal is padded to the longest reply it parses
/// (`FTSENSOR_GET_CONFIG`, 280 bytes): whatever was asked, the SDK returns the code instead of
/// raising on a short reply.
pub const REFUSAL_DATA_LEN: usize = 280;

/// Standard Modbus-TCP exception code: illegal function ([`super::modbus::ILLEGAL_FUNCTION`]).
pub const MODBUS_ILLEGAL_FUNCTION: u8 = 0x01;

/// Protocol id of the heartbeat frame (`00 00 00 01 00 02 00 00`).
const PROT_HEARTBEAT: u16 = 0x0001;

/// Tool RS485 baud-rate register of the tool GPIO board (the SDK reads 0x0A0B, writes 0x1A0B).
const TGPIO_BAUD_ADDR: u16 = 0x0A0B;

/// The baud index the tool bus starts with: 2 000 000 bps (the xArm Gripper's rate).
const TGPIO_BAUD_DEFAULT: u8 = 11;

/// Controller state beyond the arm itself.
#[derive(Debug)]
pub struct ControllerState {
    /// The mode-0 motion queue.
    pub planner: Planner,
    /// Baud index of the tool RS485 bus.
    tool_baud: u8,
    /// Kinematics of the TCP (with the TCP offset) for Cartesian moves and the FK/IK services.
    pub kin: Kinematics,
    /// Reduced mode and its limits.
    pub reduced: Reduced,
    /// TCP and joint jerk, acceleration and speed limits (the rich report's).
    pub limits: MotionLimits,
    /// The Cartesian velocity of mode 5 (`vc_set_cartesian_velocity`).
    pub cart_vel: Option<position::CartVel>,
    /// Controller and tool GPIO.
    pub gpio: Gpio,
    /// Trajectory recording and playback.
    pub traj: Trajectories,
    /// The task-feedback channel.
    pub feedback: Feedback,
    /// The command connection whose request is being handled (set before
    /// [`handle_request`]).
    pub conn: u64,
    /// The feedback tag of the request being handled.
    current: Tag,
    /// What standard Modbus-TCP clients wrote to the general-purpose coils and registers.
    pub modbus: super::modbus::ModbusStore,
}

impl ControllerState {
    /// Everything the controller does each physics step before the arm moves: the motion
    /// queue, the GPIO it reaches, delayed and position-triggered outputs, trajectory
    /// recording and endless playback, task feedback, and the Cartesian velocity of mode 5.
    /// Call once per physics step, before [`SimArm::step`].
    pub fn step(&mut self, arm: &mut SimArm, dt: f64) {
        self.planner.drive(arm, dt);
        let s = arm.snapshot();
        for (a, tag) in self.planner.take_actions() {
            match a {
                Action::Set(o) => self.gpio.apply(o),
                Action::Arm(t) => self.gpio.arm(t, tag),
            }
            if let Some(t) = tag {
                self.feedback.emit(t, t.finish_bit(), CODE_SUCCESS, s.time);
            }
        }
        for (tag, kind, code) in self.planner.take_events() {
            self.feedback.emit(tag, kind, code, s.time);
        }
        if s.mode != MODE_PLAYBACK || !arm.ready() {
            self.traj.stop_playback();
        } else if !self.planner.busy()
            && let Some(again) = self.traj.repeat()
        {
            self.planner.push_queued(Queued::Samples(again), Some(s.q));
        }
        // A stop, an error or a mode change drops the armed position triggers with the queue;
        // a pause keeps them.
        let paused = s.state == super::sim_arm::STATE_PAUSED && s.error_code == 0;
        if (!arm.ready() && !paused) || !super::sim_arm::is_position_mode(s.mode) {
            self.gpio.disarm();
        }
        let tcp = [s.tcp[0], s.tcp[1], s.tcp[2]];
        let fired = self.gpio.step(s.time, tcp);
        gpio::trigger_events(self, fired, s.time);
        self.traj.step(s.time, &s.q);
        self.drive_cartesian_velocity(arm);
    }

    /// Mode 5: turns the Cartesian velocity into joint rates for this step. Call once per
    /// physics step, before [`SimArm::step`].
    pub fn drive_cartesian_velocity(&mut self, arm: &mut SimArm) {
        let Some(cv) = self.cart_vel else {
            return;
        };
        let s = arm.snapshot();
        if s.mode != super::sim_arm::MODE_CARTESIAN_VELOCITY || !arm.ready() {
            self.cart_vel = None;
            return;
        }
        if cv.until.is_some_and(|t| s.time >= t) {
            self.cart_vel = None;
            let _ = arm.joint_velocity([0.0; 7], None);
            return;
        }
        let mut lin = nalgebra::Vector3::new(cv.twist[0], cv.twist[1], cv.twist[2]) / 1000.0;
        let mut ang = nalgebra::Vector3::new(cv.twist[3], cv.twist[4], cv.twist[5]);
        if cv.tool {
            let r = self.kin.fk(&s.q).rotation;
            lin = r * lin;
            ang = r * ang;
        }
        let twist = nalgebra::Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z);
        let dq = self.kin.joint_rates(&s.q, &twist);
        let _ = arm.joint_velocity(dq, None);
    }
}

impl Default for ControllerState {
    fn default() -> Self {
        Self {
            planner: Planner::default(),
            tool_baud: TGPIO_BAUD_DEFAULT,
            kin: Kinematics::new(),
            reduced: Reduced::default(),
            limits: MotionLimits::default(),
            cart_vel: None,
            gpio: Gpio::default(),
            traj: Trajectories::default(),
            feedback: Feedback::default(),
            conn: 0,
            current: Tag::default(),
            modbus: Default::default(),
        }
    }
}

/// Why a request was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// A register the real controller has, whose effect the emulator does not reproduce.
    NotEmulated,
    /// A register the controller does not define (also raises warning 13).
    UnknownRegister,
    /// A value the emulator does not reproduce (a mode, a per-joint enable, a check-only move,
    /// a tool register other than the baud rate).
    UnsupportedValue(&'static str),
    /// Malformed or out-of-range parameters (also raises warning 12).
    BadParameters,
    /// The motion queue is full (also raises warning 11).
    QueueFull,
    /// A service request without a solution (the inverse kinematics of a pose out of reach;
    /// warning 14 is raised where it is detected).
    NoSolution,
}

/// What became of a request.
pub(super) enum Outcome {
    Done,
    Refused(Refusal),
}

/// Handles one request; writes the reply into `out` and returns its length, or `None` when the
/// request gets no reply (the heartbeat frame, which the SDK does not wait for).
///
/// A request the emulator does not emulate is never answered with success: its reply carries
/// the status bit 0x08 (the SDK's code 10, "result invalid") and [`REFUSAL_DATA_LEN`] zero
/// bytes, and a warning line names it in the log. Standard Modbus-TCP requests (protocol 0) get
/// the Modbus exception "illegal function".
pub fn handle_request(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    id: &Identity,
    req: &RequestFrame<'_>,
    out: &mut [u8],
) -> Option<usize> {
    if req.prot == PROT_HEARTBEAT {
        return None;
    }
    if req.prot == PROT_STANDARD {
        // MBAP header with the unit id in REG; the PDU (function code first) in the params.
        return super::modbus::request(arm, ctl, req.tid, req.reg, req.params, out);
    }
    let tag = ctl
        .feedback
        .tag(ctl.conn, req.tid, req.prot, req.reg, false);
    ctl.current = tag;
    ctl.planner.set_request_tag(Some(tag));
    let mut data = [0u8; REFUSAL_DATA_LEN];
    let (outcome, n) = {
        let mut w = ParamWriter::new(&mut data);
        // Joint moves carry optional trailing bytes (a check-only flag) the typed command does
        // not keep: they are handled from their raw parameters.
        let outcome = match Command::decode(req.reg, req.params) {
            _ if matches!(req.reg, REG_MOVE_JOINT | REG_MOVE_HOME) => {
                extra_register(arm, ctl, req.reg, req.params, &mut w)
            }
            Ok(cmd) => {
                tracing::trace!(tid = req.tid, prot = req.prot, ?cmd, "emulator: request");
                apply(arm, ctl, id, &cmd, &mut w)
            }
            Err(crate::CodecError::UnknownRegister(r)) => {
                extra_register(arm, ctl, r, req.params, &mut w)
            }
            Err(other) => {
                tracing::debug!(reg = req.reg, error = %other, "emulator: bad parameters");
                Outcome::Refused(Refusal::BadParameters)
            }
        };
        (outcome, w.finish().unwrap_or(0))
    };
    ctl.planner.set_request_tag(None);
    let (status, n) = match outcome {
        Outcome::Done => (arm.status(), n),
        Outcome::Refused(why) => {
            match why {
                Refusal::UnknownRegister => arm.raise_warning(WARN_NO_COMMAND),
                Refusal::BadParameters => arm.raise_warning(WARN_PARAM),
                Refusal::QueueFull => arm.raise_warning(WARN_CACHE_FULL),
                Refusal::NotEmulated | Refusal::UnsupportedValue(_) | Refusal::NoSolution => {}
            }
            tracing::warn!(
                reg = req.reg,
                name = registers::name(req.reg).unwrap_or("(no such register)"),
                reason = ?why,
                "emulator: request not emulated, refused (status 0x08, SDK code 10)"
            );
            data.fill(0);
            (
                StatusByte(arm.status().0 | StatusByte::INVALID),
                REFUSAL_DATA_LEN,
            )
        }
    };
    // The status byte reflects the arm after the command.
    encode_response(req.tid, req.prot, req.reg, status, &data[..n], out).ok()
}

pub(super) fn parse_move(
    params: &[u8],
    joints: bool,
) -> Result<([f64; 7], f64, f64, Option<u8>), Refusal> {
    let mut r = ParamReader::new(params);
    let target = if joints {
        r.f32s::<7>()
            .map_err(|_| Refusal::BadParameters)?
            .map(f64::from)
    } else {
        [0.0; 7]
    };
    let [speed, acc, _mvtime] = r.f32s::<3>().map_err(|_| Refusal::BadParameters)?;
    let check = if r.remaining() > 0 {
        Some(r.u8().map_err(|_| Refusal::BadParameters)?)
    } else {
        None
    };
    Ok((target, f64::from(speed), f64::from(acc), check))
}

/// `set_servo_angle` (register 23, or 24 with a blending `radius` in mm) and `move_gohome` (25)
/// in mode 0.
fn joint_move(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    params: &[u8],
    home: bool,
    radius: f64,
) -> Outcome {
    let (target, speed, acc, check) = match parse_move(params, !home) {
        Ok(m) => m,
        Err(r) => return Outcome::Refused(r),
    };
    if check.is_some_and(|c| c != 0) {
        return Outcome::Refused(Refusal::UnsupportedValue(
            "check-only move (only_check_type)",
        ));
    }
    if !(speed.is_finite() && speed > 0.0 && acc.is_finite() && acc > 0.0)
        || target.iter().any(|v| v.is_nan())
    {
        return Outcome::Refused(Refusal::BadParameters);
    }
    if !arm.ready() {
        // The status byte says "not ready to move"; the SDK returns 9.
        return Outcome::Done;
    }
    let mode = arm.snapshot().mode;
    if mode == MODE_JOINT_ONLINE {
        // Online planning: the new target replaces what is in progress.
        ctl.planner.clear();
    } else if mode != MODE_POSITION {
        return Outcome::Refused(Refusal::UnsupportedValue(
            "joint move outside modes 0 and 6",
        ));
    }
    if let Some(o) =
        position::refuse_after_line_blend(ctl, if home { "move_gohome" } else { "joint move" })
    {
        return o;
    }
    let cfg = *arm.config();
    for (i, &t) in target.iter().enumerate() {
        // An infinite entry keeps that joint where it is (the SDK's single-joint move).
        if t.is_finite() && (t < cfg.lower[i] || t > cfg.upper[i]) {
            arm.raise_error(ERR_JOINT_LIMIT);
            ctl.planner.clear();
            return Outcome::Done;
        }
    }
    if let Some(code) = ctl.reduced.joint_range_violation(&target) {
        arm.raise_error(code);
        ctl.planner.clear();
        return Outcome::Done;
    }
    let (speed, acc) = ctl.reduced.joint_speed_acc(speed, acc);
    queue_joint_move(arm, ctl, JointMove { target, speed, acc }, radius)
}

/// Queues a joint move of mode 0 with a blending radius (mm; ≤ 0: none). Behind a joint move
/// with a radius that has not ended, the corner is blended ([`motion::blend_joint`]) and the
/// move joins that move's path; otherwise (or when the corner cannot be blended) it is queued
/// on its own and starts from where the moves before it end.
pub(super) fn queue_joint_move(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    mv: JointMove,
    radius: f64,
) -> Outcome {
    let radius = if radius.is_finite() { radius } else { -1.0 };
    if let Some(bp) = ctl.planner.joint_blend_point()
        && let Some(corner) = bp.blend.corner()
    {
        // An infinite entry keeps that joint where the move starts: at the corner.
        let mut target = corner;
        for (t, &m) in target.iter_mut().zip(&mv.target) {
            if m.is_finite() {
                *t = m;
            }
        }
        let cfg = *arm.config();
        match motion::blend_joint(
            &mut ctl.kin,
            &cfg,
            &bp.blend,
            bp.s_now,
            &bp.q_now,
            bp.v_now,
            &target,
            mv.speed,
            mv.acc,
        ) {
            Some((path, chain)) => {
                let next = (radius > 0.0).then_some(JointBlendable {
                    chain,
                    s0: bp.s_now,
                    segment_start: corner,
                    radius,
                    speed: mv.speed,
                    acc: mv.acc,
                });
                if ctl
                    .planner
                    .replace_joint_blended(path.with_joint_blend(next))
                {
                    tracing::debug!(
                        radius = bp.blend.radius,
                        at_rad = bp.s_now,
                        "emulator: joint corner blended into the next joint move"
                    );
                    return Outcome::Done;
                }
            }
            None => tracing::debug!(
                radius = bp.blend.radius,
                "emulator: joint corner too sharp, or reached, to blend: the arm stops there"
            ),
        }
    }
    let start = ctl.planner.tail(&arm.snapshot().q);
    let was_idle = !ctl.planner.busy();
    if !ctl.planner.push_joint(mv, radius, start) {
        return Outcome::Refused(Refusal::QueueFull);
    }
    if was_idle {
        // State 1 from the moment the move is accepted: `wait=True` polls for it.
        let _ = arm.track_planned(arm.snapshot().q);
    }
    Outcome::Done
}

fn extra_register(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    r: u8,
    params: &[u8],
    w: &mut ParamWriter<'_>,
) -> Outcome {
    match r {
        REG_MOVE_JOINT => joint_move(arm, ctl, params, false, -1.0),
        REG_MOVE_HOME => joint_move(arm, ctl, params, true, -1.0),
        REG_MOVE_JOINTB => {
            // MOVE_JOINTB carries the radius where MOVE_JOINT has the move time. A joint move
            // queued behind one with a radius > 0 before it ends is blended into it; with
            // nothing behind it, the move stops at its target.
            let radius = ParamReader::new(params)
                .f32s::<10>()
                .map_or(-1.0, |f| f64::from(f[9]));
            joint_move(arm, ctl, params, false, radius)
        }
        r if position::handles(r) => position::request(arm, ctl, r, params),
        r if services::handles(r) => services::request(arm, ctl, r, params, w),
        r if gpio::handles(r) => gpio::request(arm, ctl, r, params, w),
        r if traj::handles(r) => {
            let tag = ctl.current;
            traj::request(arm, ctl, r, params, tag, w)
        }
        reg::SET_BRAKE => {
            let (Some(&id), Some(&release)) = (params.first(), params.get(1)) else {
                return Outcome::Refused(Refusal::BadParameters);
            };
            if !(1..=8).contains(&id) || release > 1 {
                return Outcome::Refused(Refusal::BadParameters);
            }
            ctl.planner.clear();
            arm.set_brake(id, release == 1);
            Outcome::Done
        }
        REG_SET_FEEDBACK_TYPE => {
            let Some(&mask) = params.first() else {
                return Outcome::Refused(Refusal::BadParameters);
            };
            ctl.feedback.mask = mask;
            Outcome::Done
        }
        REG_FEEDBACK_CHECK => {
            if ctl.planner.busy() {
                let start = arm.snapshot().q;
                if !ctl.planner.push_queued(Queued::Dwell(0.0), Some(start)) {
                    return Outcome::Refused(Refusal::QueueFull);
                }
            } else {
                let t = ctl.current;
                let time = arm.snapshot().time;
                ctl.feedback.emit(t, t.start_bit(), CODE_SUCCESS, time);
                ctl.feedback.emit(t, t.finish_bit(), CODE_SUCCESS, time);
            }
            Outcome::Done
        }
        REG_IS_JOINT_LIMIT => {
            let Ok(q) = ParamReader::new(params).f32s::<7>() else {
                return Outcome::Refused(Refusal::BadParameters);
            };
            let cfg = arm.config();
            let outside = (0..7).any(|i| {
                let v = f64::from(q[i]);
                !(v >= cfg.lower[i] && v <= cfg.upper[i])
            });
            w.u8(u8::from(outside));
            Outcome::Done
        }
        // Tool board registers: the baud rate of the tool RS485 bus (which the SDK checks before
        // it talks to a gripper) and the tool GPIO ([`gpio`]); no other tool register is
        // emulated.
        reg::TGPIO_R16B | reg::TGPIO_W16B => {
            let mut p = ParamReader::new(params);
            let (Ok(_bid), Ok(addr)) = (p.u8(), p.u16_be()) else {
                return Outcome::Refused(Refusal::BadParameters);
            };
            let write = r == reg::TGPIO_W16B;
            if gpio::handles_tool(addr, write) {
                if !write {
                    gpio::tool_read(ctl, addr, w);
                    return Outcome::Done;
                }
                let Ok(v) = p.f32() else {
                    return Outcome::Refused(Refusal::BadParameters);
                };
                return gpio::tool_write(ctl, v, p.rest());
            }
            if addr & 0x0FFF != TGPIO_BAUD_ADDR {
                return Outcome::Refused(Refusal::UnsupportedValue("tool board register"));
            }
            if !write {
                w.bytes(&i32::from(ctl.tool_baud).to_be_bytes());
                return Outcome::Done;
            }
            let Ok(v) = p.f32() else {
                return Outcome::Refused(Refusal::BadParameters);
            };
            if !(v.is_finite() && v.fract() == 0.0 && (0.0..=15.0).contains(&v)) {
                return Outcome::Refused(Refusal::BadParameters);
            }
            ctl.tool_baud = v as u8;
            Outcome::Done
        }
        _ if registers::name(r).is_some() => Outcome::Refused(Refusal::NotEmulated),
        _ => Outcome::Refused(Refusal::UnknownRegister),
    }
}

fn apply(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    id: &Identity,
    cmd: &Command,
    w: &mut ParamWriter<'_>,
) -> Outcome {
    match *cmd {
        Command::GetVersion => put_fixed_ascii(w, &id.version, 40),
        Command::GetRobotSn => put_fixed_ascii(w, &id.robot_sn, 40),
        Command::GetReportTauOrI => {
            w.u8(u8::from(arm.snapshot().report_current));
        }
        Command::MotionEnable { servo_id, enable } => match servo_id {
            1..=8 => {
                ctl.planner.clear();
                arm.motion_enable(servo_id, enable);
            }
            _ => return Outcome::Refused(Refusal::BadParameters),
        },
        Command::SetState(s) => match s {
            0 | 3 | 4 | 6 => arm.set_state(s),
            _ => return Outcome::Refused(Refusal::BadParameters),
        },
        Command::GetState => {
            w.u8(arm.state());
        }
        Command::GetCmdnum => {
            w.u16_be(ctl.planner.cmdnum());
        }
        Command::GetErrWarn => {
            let s = arm.snapshot();
            w.u8(s.error_code).u8(s.warn_code);
        }
        Command::CleanError => arm.clean_error(),
        Command::CleanWarn => arm.clean_warn(),
        Command::SetMode { mode, .. } => match mode {
            0 | 1 | MODE_TEACH | 4 | 5 | MODE_JOINT_ONLINE | MODE_CARTESIAN_ONLINE => {
                ctl.planner.clear();
                ctl.cart_vel = None;
                arm.set_mode(mode);
            }
            _ => return Outcome::Refused(Refusal::BadParameters),
        },
        Command::ServoJ { q, .. } => {
            let target = q.map(f64::from);
            // A refusal shows in the status byte (not ready, or the error it raised).
            let _ = arm.servo_j(target);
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
        // Handled from the raw parameters in `handle_request`.
        Command::MoveJoint { .. } | Command::MoveHome { .. } => {
            return Outcome::Refused(Refusal::BadParameters);
        }
        Command::Rs485(frame) => {
            let mut reply = [0u8; 80];
            let n = arm.tool_rtu(&frame, &mut reply);
            w.bytes(&reply[..n]);
        }
    }
    Outcome::Done
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::{PROT_PRIVATE_V3, decode_response};
    use crate::emulator::sim_arm::{NoGravity, STATE_MOVING, STATE_SLEEPING, SimArmConfig};

    struct Rig {
        arm: SimArm,
        ctl: ControllerState,
        id: Identity,
    }

    impl Rig {
        fn new() -> Self {
            Self {
                arm: SimArm::new(SimArmConfig::default(), Box::new(NoGravity)),
                ctl: ControllerState::default(),
                id: Identity::default(),
            }
        }

        /// Sends one request; returns (status byte, data) of the reply.
        fn call_prot(&mut self, prot: u16, reg: u8, params: &[u8]) -> Option<(u8, Vec<u8>)> {
            let req = RequestFrame {
                tid: 7,
                prot,
                reg,
                params,
            };
            let mut out = [0u8; 512];
            let n = handle_request(&mut self.arm, &mut self.ctl, &self.id, &req, &mut out)?;
            let r = decode_response(&out[..n]).expect("reply decodes");
            assert_eq!((r.tid, r.prot, r.reg), (7, prot, reg));
            Some((r.status.0, r.data.to_vec()))
        }

        fn call(&mut self, reg: u8, params: &[u8]) -> (u8, Vec<u8>) {
            self.call_prot(PROT_PRIVATE_V3, reg, params)
                .expect("a private request is answered")
        }

        fn ready_in_mode(&mut self, mode: u8) {
            assert_eq!(
                self.call(reg::MOTION_ENABLE, &[8, 1]).0 & StatusByte::INVALID,
                0
            );
            assert_eq!(
                self.call(reg::SET_MODE, &[mode, 0]).0 & StatusByte::INVALID,
                0
            );
            self.call(reg::SET_STATE, &[0]);
            assert!(self.arm.ready());
        }
    }

    fn fp32s(v: &[f32]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    fn sdk_code(status: u8) -> i32 {
        StatusByte(status).sdk_code()
    }

    #[test]
    fn a_real_register_that_is_not_emulated_is_refused_with_code_10() {
        let mut r = Rig::new();
        // F/T sensor, world offset, collision sensitivity, IO stop reset, trajectory
        // recording outside teach mode.
        for (reg, params) in [
            (201u8, vec![1]),
            (73, fp32s(&[10.0, 0.0, 0.0, 0.0, 0.0, 0.0])),
            (37, vec![3]),
            (146, vec![0, 1]),
            (61, vec![1]),
        ] {
            let (status, data) = r.call(reg, &params);
            assert_ne!(status & StatusByte::INVALID, 0, "reg {reg}");
            assert_eq!(sdk_code(status), 10);
            assert_eq!(data.len(), REFUSAL_DATA_LEN);
            assert!(data.iter().all(|&b| b == 0));
        }
        // A register the controller has raises no warning...
        assert_eq!(r.arm.snapshot().warn_code, 0);
        // ...one it does not define raises warning 13 (command does not exist).
        let (status, _) = r.call(20, &[]);
        assert_eq!(sdk_code(status), 10);
        assert_eq!(r.arm.snapshot().warn_code, WARN_NO_COMMAND);
    }

    #[test]
    fn no_register_is_answered_with_plain_success_unless_emulated() {
        let emulated = [
            1u8, 2, 5, 11, 12, 13, 14, 15, 16, 17, 18, 19, 23, 25, 29, 41, 42, 45, 55, 70, 81, 124,
            127, 128, 253, 254,
        ];
        for reg in 0..=255u8 {
            if emulated.contains(&reg)
                || position::handles(reg)
                || services::handles(reg)
                || gpio::handles(reg)
                || traj::handles(reg)
            {
                continue;
            }
            let mut r = Rig::new();
            let (status, _) = r.call(reg, &[0; 64]);
            assert_eq!(sdk_code(status), 10, "register {reg} was not refused");
        }
    }

    #[test]
    fn unsupported_values_are_refused_and_change_nothing() {
        let mut r = Rig::new();
        r.ready_in_mode(1);
        for mode in [3u8, 11] {
            let (status, _) = r.call(reg::SET_MODE, &[mode, 0]);
            assert_eq!(sdk_code(status), 10, "mode {mode}");
            assert_eq!(r.arm.snapshot().mode, 1);
        }
        let (status, _) = r.call(reg::MOTION_ENABLE, &[9, 0]);
        assert_eq!(sdk_code(status), 10);
        assert!(r.arm.snapshot().enabled);
        let (status, _) = r.call(reg::SET_STATE, &[9]);
        assert_eq!(sdk_code(status), 10);
        assert_eq!(r.arm.snapshot().warn_code, WARN_PARAM);
        // Tool board: the RS485 baud rate and the GPIO registers, nothing else.
        let (status, _) = r.call(reg::TGPIO_R16B, &[9, 0x0A, 0x0C]);
        assert_eq!(sdk_code(status), 10);
    }

    #[test]
    fn an_unknown_modbus_function_gets_exception_1_and_the_heartbeat_no_reply() {
        let mut r = Rig::new();
        // Unit 1, a function the controller does not have (0x2B, encapsulated transport).
        let (status, data) = r
            .call_prot(PROT_STANDARD, 1, &[0x2B, 0, 0, 0, 2])
            .expect("answered");
        assert_eq!(status, 0xAB);
        assert_eq!(data, [MODBUS_ILLEGAL_FUNCTION]);
        assert!(r.call_prot(PROT_HEARTBEAT, 0, &[0]).is_none());
    }

    #[test]
    fn joint_move_is_queued_in_mode_0_and_limits_raise_error_23() {
        let mut r = Rig::new();
        r.ready_in_mode(0);
        let mut p = fp32s(&[0.2, -0.5, 0.0, 0.7, 0.0, 1.2, 0.0]);
        p.extend(fp32s(&[0.5, 5.0, 0.0]));
        let (status, _) = r.call(REG_MOVE_JOINT, &p);
        assert_eq!(sdk_code(status), 0);
        assert_eq!(r.arm.state(), STATE_MOVING);
        assert_eq!(r.call(reg::GET_CMDNUM, &[]).1, [0, 1]);
        assert_eq!(r.call(reg::GET_STATE, &[]).1, [STATE_MOVING]);
        // is_joint_limit: inside, then J4 below its lower limit.
        assert_eq!(r.call(REG_IS_JOINT_LIMIT, &p[..28]).1, [0]);
        let mut bad = fp32s(&[0.0, 0.0, 0.0, -0.5, 0.0, 0.0, 0.0]);
        assert_eq!(r.call(REG_IS_JOINT_LIMIT, &bad).1, [1]);
        bad.extend(fp32s(&[0.5, 5.0, 0.0]));
        let (status, _) = r.call(REG_MOVE_JOINT, &bad);
        assert_ne!(status & StatusByte::ERROR, 0);
        assert_eq!(r.arm.snapshot().error_code, ERR_JOINT_LIMIT);
        assert_eq!(r.call(reg::GET_CMDNUM, &[]).1, [0, 0]);
        // Outside mode 0 a position move is refused, not ignored.
        r.call(reg::CLEAN_ERROR, &[]);
        r.ready_in_mode(1);
        let (status, _) = r.call(REG_MOVE_HOME, &fp32s(&[0.5, 5.0, 0.0]));
        assert_eq!(sdk_code(status), 10);
    }

    #[test]
    fn cartesian_moves_are_queued_and_out_of_reach_raises_error_21() {
        let mut r = Rig::new();
        r.ready_in_mode(0);
        // set_position as the SDK of firmware >= 1.11.100 sends it: 10 floats, 3 bytes.
        let line = |x: f32| {
            let mut p = fp32s(&[
                x,
                0.0,
                250.0,
                std::f32::consts::PI,
                0.0,
                0.0,
                100.0,
                2000.0,
                0.0,
                -1.0,
            ]);
            p.extend([0, 0, 0]);
            p
        };
        let (status, _) = r.call(21, &line(300.0));
        assert_eq!(sdk_code(status), 0);
        assert_eq!(r.arm.state(), STATE_MOVING);
        // A counter increment queued behind it runs when the move is done.
        assert_eq!(sdk_code(r.call(75, &[]).0), 0);
        assert_eq!(r.call(reg::GET_CMDNUM, &[]).1, [0, 2]);
        let dt = 0.002;
        for _ in 0..2000 {
            r.ctl.planner.drive(&mut r.arm, dt);
            r.arm.step(dt);
        }
        assert_eq!(r.ctl.planner.cmdnum(), 0);
        assert_eq!(r.ctl.planner.counter(), 1);
        let q = r.arm.snapshot().q;
        let p = super::super::kinematics::pose_of(&r.ctl.kin.fk(&q));
        assert!(
            (p[0] - 300.0).abs() < 1e-3 && p[1].abs() < 1e-3 && (p[2] - 250.0).abs() < 1e-3,
            "{p:?}"
        );
        // FK service: the same pose.
        let (status, data) = r.call(44, &fp32s(&q.map(|v| v as f32)));
        assert_eq!(sdk_code(status), 0);
        let fk = ParamReader::new(&data).f32s::<6>().expect("6 floats");
        assert!((f64::from(fk[0]) - 300.0).abs() < 1e-2, "{fk:?}");
        // Out of reach: error 21, nothing queued, the arm stays.
        let (status, _) = r.call(21, &line(1500.0));
        assert_ne!(status & StatusByte::ERROR, 0);
        assert_eq!(
            r.arm.snapshot().error_code,
            crate::codec::codes::ERR_KINEMATIC
        );
        assert_eq!(r.ctl.planner.cmdnum(), 0);
        assert_eq!(r.arm.snapshot().q, q);
        // The IK service: warning 14 and a refusal.
        let (status, _) = r.call(
            43,
            &fp32s(&[1500.0, 0.0, 250.0, std::f32::consts::PI, 0.0, 0.0]),
        );
        assert_eq!(sdk_code(status), 10);
        assert_eq!(
            r.arm.snapshot().warn_code,
            crate::codec::codes::WARN_NO_SOLUTION
        );
    }

    #[test]
    fn tool_baud_rate_is_kept() {
        let mut r = Rig::new();
        assert_eq!(r.call(reg::TGPIO_R16B, &[9, 0x0A, 0x0B]).1, [0, 0, 0, 11]);
        let mut w = vec![9, 0x1A, 0x0B];
        w.extend(fp32s(&[7.0]));
        assert_eq!(sdk_code(r.call(reg::TGPIO_W16B, &w).0), 0);
        assert_eq!(r.call(reg::TGPIO_R16B, &[9, 0x0A, 0x0B]).1, [0, 0, 0, 7]);
    }

    fn run(r: &mut Rig, seconds: f64) {
        let dt = 0.002;
        for _ in 0..(seconds / dt) as usize {
            r.ctl.step(&mut r.arm, dt);
            r.arm.step(dt);
        }
    }

    #[test]
    fn one_joint_off_or_its_brake_released_leaves_the_arm_not_ready() {
        let mut r = Rig::new();
        r.ready_in_mode(0);
        assert_eq!(sdk_code(r.call(reg::SET_BRAKE, &[2, 1]).0), 0);
        let s = r.arm.snapshot();
        assert_eq!((s.servo_bits, s.brake_bits), (0x7d, 0x7f));
        assert_eq!(s.state, crate::codec::codes::STATE_NOT_READY);
        assert_eq!(sdk_code(r.call(reg::MOTION_ENABLE, &[3, 0]).0), 0);
        assert_eq!(r.arm.snapshot().brake_bits, 0x7b);
        r.call(reg::MOTION_ENABLE, &[2, 1]);
        r.call(reg::MOTION_ENABLE, &[3, 1]);
        r.call(reg::SET_STATE, &[0]);
        assert!(r.arm.ready());
        assert_eq!(r.arm.snapshot().servo_bits, 0x7f);
    }

    #[test]
    fn a_trajectory_recorded_in_teach_mode_plays_back_in_mode_11() {
        let mut r = Rig::new();
        r.ready_in_mode(MODE_TEACH);
        let here = r.arm.snapshot().q;
        assert_eq!(sdk_code(r.call(61, &[1]).0), 0);
        run(&mut r, 0.2);
        assert_eq!(sdk_code(r.call(61, &[0]).0), 0);
        let mut name = b"t.traj".to_vec();
        name.resize(81, 0);
        assert_eq!(sdk_code(r.call(62, &name).0), 0);
        assert_eq!(r.call(65, &[]).1, [traj::status::SAVE_SUCCESS]);
        assert_eq!(sdk_code(r.call(63, &name).0), 0);
        assert_eq!(r.call(65, &[]).1, [traj::status::LOAD_SUCCESS]);
        // Elsewhere in mode 0, then played back: mode 11 while it runs, back where recorded.
        r.ready_in_mode(0);
        let mut away = here;
        away[0] += 0.3;
        let mut p = fp32s(&away.map(|v| v as f32));
        p.extend(fp32s(&[1.0, 10.0, 0.0]));
        r.call(REG_MOVE_JOINT, &p);
        run(&mut r, 1.0);
        let mut play = 1i32.to_le_bytes().to_vec();
        play.extend(2i32.to_le_bytes());
        assert_eq!(sdk_code(r.call(64, &play).0), 0);
        assert_eq!(r.arm.snapshot().mode, MODE_PLAYBACK);
        run(&mut r, 2.0);
        let s = r.arm.snapshot();
        assert_eq!((s.mode, s.state), (MODE_PLAYBACK, STATE_SLEEPING));
        assert!((s.q[0] - here[0]).abs() < 1e-4, "{:?}", s.q);
        // Outside teach mode recording is refused; a missing file fails to load.
        assert_eq!(sdk_code(r.call(61, &[1]).0), 10);
        let mut missing = b"none.traj".to_vec();
        missing.resize(81, 0);
        r.call(63, &missing);
        assert_eq!(r.call(65, &[]).1, [traj::status::LOAD_FAIL]);
    }

    #[test]
    fn sync_outputs_wait_for_the_move_and_triggers_fire_near_their_point() {
        let mut r = Rig::new();
        r.ready_in_mode(0);
        let mut q = r.arm.snapshot().q;
        q[0] += 0.2;
        let mut p = fp32s(&q.map(|v| v as f32));
        p.extend(fp32s(&[1.0, 10.0, 0.0]));
        r.call(REG_MOVE_JOINT, &p);
        // CO1 on, with the sync byte: queued behind the move.
        r.call(134, &[0x02, 0x02, 0, 0, 1]);
        assert_eq!(r.ctl.gpio.outputs, 0);
        run(&mut r, 1.0);
        assert_eq!(r.ctl.gpio.outputs, 0b10);
        // Without it: at once.
        r.call(134, &[0x02, 0x00, 0, 0, 0]);
        assert_eq!(r.ctl.gpio.outputs, 0);
        // Tool output TO0 through the tool board register, read back.
        let mut w = vec![9, 0x0A, 0x15];
        w.extend(fp32s(&[257.0]));
        assert_eq!(sdk_code(r.call(reg::TGPIO_W16B, &w).0), 0);
        assert_eq!(r.call(reg::TGPIO_R16B, &[9, 0x0A, 0x18]).1, [0, 0, 0, 1]);
    }

    #[test]
    fn joint_moves_with_a_radius_blend_and_a_line_behind_them_is_refused() {
        let mut r = Rig::new();
        r.ready_in_mode(0);
        let jointb = |q: [f32; 7], radius: f32| {
            let mut p = fp32s(&q);
            p.extend(fp32s(&[1.0, 8.7, radius]));
            p
        };
        let q1 = [0.5, -0.5, 0.0, 0.7, 0.0, 1.2, 0.0];
        let q2 = [0.5, -0.1, 0.0, 0.7, 0.0, 1.2, 0.0];
        let q3 = [0.0, -0.1, 0.0, 0.9, 0.0, 1.2, 0.0];
        assert_eq!(sdk_code(r.call(REG_MOVE_JOINTB, &jointb(q1, 20.0)).0), 0);
        assert_eq!(sdk_code(r.call(REG_MOVE_JOINTB, &jointb(q2, 20.0)).0), 0);
        // One blended path for the two.
        assert_eq!(r.ctl.planner.cmdnum(), 1);
        assert!(r.ctl.planner.joint_blend_pending());
        // A line behind a joint move waiting to be blended: refused, nothing queued.
        let mut line = fp32s(&[
            300.0,
            0.0,
            200.0,
            std::f32::consts::PI,
            0.0,
            0.0,
            100.0,
            1000.0,
            0.0,
            -1.0,
        ]);
        line.extend([0, 0, 0]);
        assert_eq!(sdk_code(r.call(21, &line).0), 10);
        assert_eq!(r.ctl.planner.cmdnum(), 1);
        // A joint move without a radius joins the path and ends it at its target.
        let mut p3 = fp32s(&q3);
        p3.extend(fp32s(&[1.0, 8.7, 0.0]));
        assert_eq!(sdk_code(r.call(REG_MOVE_JOINT, &p3).0), 0);
        assert_eq!(r.ctl.planner.cmdnum(), 1);
        assert!(!r.ctl.planner.joint_blend_pending());
        run(&mut r, 15.0);
        assert_eq!(r.ctl.planner.cmdnum(), 0);
        let q = r.arm.snapshot().q;
        for (a, b) in q.iter().zip(q3) {
            assert!((a - f64::from(b)).abs() < 1e-9, "{q:?}");
        }
        // Again, stopped on the way: the queue empties.
        assert_eq!(sdk_code(r.call(REG_MOVE_JOINTB, &jointb(q1, 20.0)).0), 0);
        assert_eq!(sdk_code(r.call(REG_MOVE_JOINTB, &jointb(q2, 20.0)).0), 0);
        run(&mut r, 0.3);
        assert_eq!(r.ctl.planner.cmdnum(), 1);
        r.call(reg::SET_STATE, &[4]);
        run(&mut r, 0.01);
        assert_eq!(r.ctl.planner.cmdnum(), 0);
        assert!(!r.ctl.planner.joint_blend_pending());
    }
}
