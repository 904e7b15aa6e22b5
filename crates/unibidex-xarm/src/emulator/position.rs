//! Mode-0 move requests beyond plain joint moves: linear Cartesian moves in the base and tool
//! frames (`set_position`, `set_tool_position`, `set_position_aa`), relative moves
//! (`set_position(relative=True)`, `set_servo_angle(relative=True)`), circles (`move_circle`)
//! pauses (`set_pause_time`) and the counter (`set_counter_reset`, `set_counter_increase`, run in
//! queue order and reported in the rich report).
//!
//! Register layouts are the SDK's (`uxbus_cmd.py`, firmware ≥ 1.11.100, which the emulator
//! reports):
//!
//! | register | floats | trailing bytes |
//! |---|---|---|
//! | 21 MOVE_LINE | pose ×6, speed, acc, mvtime, radius | coord (0 base, 1 tool), is_axis_angle, only_check_type, \[motion_type\] |
//! | 21 (older firmware), 28 MOVE_LINE_TOOL | pose ×6, speed, acc, mvtime | [only_check_type, \[motion_type\]] |
//! | 22 MOVE_LINEB | pose ×6, speed, acc, mvtime, radius | [only_check_type, \[motion_type\]] |
//! | 92 MOVE_LINE_AA | pose ×6 (axis-angle), speed, acc, mvtime | coord, relative, [only_check_type, \[motion_type\]] |
//! | 83 MOVE_RELATIVE | pose or joints ×7, speed, acc, mvtime, radius | is_joint_motion, is_axis_angle, [only_check_type, \[motion_type\]] |
//! | 27 MOVE_CIRCLE | pose1 ×6, pose2 ×6, speed, acc, mvtime, percent | [coord, is_axis_angle, only_check_type] |
//! | 26 SLEEP_INSTT | seconds | — |
//! | 74 CNTER_RESET, 75 CNTER_PLUS | — | — |
//! | 30 MOVE_SERVO_CART (mode 1) | pose ×6, speed, acc, tool coord (as a float) | — |
//! | 93 MOVE_SERVO_CART_AA (mode 1) | pose ×6 (axis-angle), speed, acc | tool coord (s32 LE), relative |
//!
//! A servo Cartesian target (mode 1) is solved from the current joint angles and handed to
//! the arm as a servo joint target, with the servo checks of `set_servo_angle_j` (joint limit:
//! error 23; a step too large for one period: error 24); a target without a solution raises
//! error 21.
//!
//! A linear move with a blending radius R > 0 (registers 21, 22, 83) followed by another linear
//! move queued before it ends blends the corner ([`cartesian::blend`]): the path leaves the line
//! up to R mm before the corner (less where the lines are shorter, or the arm is already closer)
//! along a parabola tangent to both lines and joins the next line without stopping; the last
//! move, or one whose successor comes too late, stops at its target. A joint move or a circle
//! queued behind a line waiting to be blended is refused (code 10): the emulator does not blend
//! a line into them. So is a radius on a line whose rotation, not its length, sets its pace.
//! Joint moves with a radius (registers 24 and 83) blend in joint space into the joint move
//! that follows them (see [`super::motion`]); a linear move or a circle queued behind a joint
//! move waiting to be blended is refused (code 10), as the controller would blend across
//! spaces. Check-only moves (`only_check_type` > 0), `motion_type` ≠ 0 and a circle in the tool
//! frame are refused (code 10).

use super::cartesian::{self, Blendable, PathError};
use super::controller::{ControllerState, Outcome, Refusal};
use super::kinematics::pose_of;
use super::motion::{JointMove, Queued};
use super::sim_arm::{MODE_CARTESIAN_ONLINE, MODE_POSITION, SimArm};
use crate::codec::codes::{ERR_CIRCLE, ERR_JOINT_LIMIT, ERR_KINEMATIC, ERR_SAFETY_BOUNDARY};
use crate::codec::command::ParamReader;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use unibidex_model::se3;

const REG_MOVE_LINE: u8 = 21;
const REG_MOVE_LINEB: u8 = 22;
const REG_SLEEP: u8 = 26;
const REG_MOVE_CIRCLE: u8 = 27;
const REG_MOVE_LINE_TOOL: u8 = 28;
const REG_MOVE_RELATIVE: u8 = 83;
const REG_MOVE_LINE_AA: u8 = 92;
const REG_MOVE_SERVO_CART: u8 = 30;
const REG_CNTER_RESET: u8 = 74;
const REG_VC_SET_CARTV: u8 = 82;
const REG_CNTER_PLUS: u8 = 75;
const REG_MOVE_SERVO_CART_AA: u8 = 93;

/// The SDK's TCP speed range, mm/s (`XArmAPI._min_tcp_speed`, `_max_tcp_speed`).
pub const TCP_SPEED_MAX: f64 = 1000.0;
/// The SDK's TCP acceleration limit, mm/s².
pub const TCP_ACC_MAX: f64 = 50000.0;

/// `true` for the registers this module answers.
pub(super) fn handles(reg: u8) -> bool {
    matches!(
        reg,
        REG_MOVE_LINE
            | REG_MOVE_LINEB
            | REG_SLEEP
            | REG_MOVE_CIRCLE
            | REG_MOVE_LINE_TOOL
            | REG_MOVE_RELATIVE
            | REG_MOVE_LINE_AA
            | REG_MOVE_SERVO_CART
            | REG_MOVE_SERVO_CART_AA
            | REG_CNTER_RESET
            | REG_CNTER_PLUS
            | REG_VC_SET_CARTV
    )
}

/// The Cartesian velocity of mode 5.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartVel {
    /// Linear mm/s and angular rad/s.
    pub twist: [f64; 6],
    /// In the tool frame (otherwise the base frame).
    pub tool: bool,
    /// Simulated time at which it stops (`None`: until the next command).
    pub until: Option<f64>,
}

/// Floats and trailing bytes of a request.
struct Parsed {
    f: Vec<f64>,
    bytes: Vec<u8>,
}

fn parse(params: &[u8], n: usize) -> Result<Parsed, Refusal> {
    let mut r = ParamReader::new(params);
    let mut f = Vec::with_capacity(n);
    for _ in 0..n {
        f.push(f64::from(r.f32().map_err(|_| Refusal::BadParameters)?));
    }
    let bytes = r.rest().to_vec();
    if f.iter().any(|v| v.is_nan()) || bytes.len() > 5 {
        return Err(Refusal::BadParameters);
    }
    Ok(Parsed { f, bytes })
}

/// How the pose of a move is meant.
#[derive(Debug, Clone, Copy)]
enum Frame {
    /// Absolute, base frame.
    Base,
    /// Relative to the TCP, in the tool frame.
    Tool,
    /// Relative to the current pose, base axes.
    Relative,
}

fn rotation(p: &[f64], axis_angle: bool) -> UnitQuaternion<f64> {
    if axis_angle {
        se3::so3_exp(&Vector3::new(p[3], p[4], p[5]))
    } else {
        UnitQuaternion::from_euler_angles(p[3], p[4], p[5])
    }
}

fn target_of(start: &Isometry3<f64>, p: &[f64], frame: Frame, axis_angle: bool) -> Isometry3<f64> {
    let t = Translation3::new(p[0] / 1000.0, p[1] / 1000.0, p[2] / 1000.0);
    match frame {
        Frame::Base => Isometry3::from_parts(t, rotation(p, axis_angle)),
        Frame::Tool => start * Isometry3::from_parts(t, rotation(p, axis_angle)),
        Frame::Relative => {
            let pos = start.translation.vector + t.vector;
            let rot = if axis_angle {
                rotation(p, true) * start.rotation
            } else {
                // The SDK's own fallback adds roll, pitch and yaw one by one.
                let s = pose_of(start);
                UnitQuaternion::from_euler_angles(s[3] + p[3], s[4] + p[4], s[5] + p[5])
            };
            Isometry3::from_parts(Translation3::from(pos), rot)
        }
    }
}

/// The checks every Cartesian move shares; `Err` is the outcome to return. In mode 7 (online
/// planning) the new target replaces what is in progress.
fn admit(
    arm: &SimArm,
    ctl: &mut ControllerState,
    check: u8,
    motion_type: u8,
) -> Result<(), Outcome> {
    if check != 0 {
        return Err(Outcome::Refused(Refusal::UnsupportedValue(
            "check-only move (only_check_type)",
        )));
    }
    if motion_type != 0 {
        return Err(Outcome::Refused(Refusal::UnsupportedValue(
            "motion_type other than 0 (linear)",
        )));
    }
    if !arm.ready() {
        // The status byte says "not ready to move"; the SDK returns 9.
        return Err(Outcome::Done);
    }
    match arm.snapshot().mode {
        MODE_POSITION => Ok(()),
        MODE_CARTESIAN_ONLINE => {
            ctl.planner.clear();
            Ok(())
        }
        _ => Err(Outcome::Refused(Refusal::UnsupportedValue(
            "Cartesian move outside modes 0 and 7",
        ))),
    }
}

fn speed_acc(ctl: &ControllerState, speed: f64, acc: f64) -> Result<(f64, f64), Outcome> {
    if !(speed.is_finite() && speed > 0.0 && acc.is_finite() && acc > 0.0) {
        return Err(Outcome::Refused(Refusal::BadParameters));
    }
    let vmax = ctl.reduced.tcp_speed_cap().unwrap_or(TCP_SPEED_MAX);
    // `set_tcp_maxacc` lowers the TCP acceleration limit below the controller's.
    let amax = TCP_ACC_MAX.min(f64::from(ctl.limits.tcp[2]));
    Ok((speed.min(vmax), acc.min(amax)))
}

fn enqueue(arm: &mut SimArm, ctl: &mut ControllerState, item: Queued, start: [f64; 7]) -> Outcome {
    let was_idle = !ctl.planner.busy();
    if !ctl.planner.push_queued(item, Some(start)) {
        return Outcome::Refused(Refusal::QueueFull);
    }
    if was_idle {
        // State 1 from the moment the move is accepted: `wait=True` polls for it.
        let _ = arm.track_planned(arm.snapshot().q);
    }
    Outcome::Done
}

fn fail(arm: &mut SimArm, ctl: &mut ControllerState, code: u8, why: &str) -> Outcome {
    tracing::warn!(code, why, "emulator: move refused by the controller");
    arm.raise_error(code);
    ctl.planner.clear();
    Outcome::Done
}

/// Refuses a move that cannot follow the last queued one (code 10): behind a joint move with a
/// blending radius see [`refuse_after_joint_blend`], behind a line with one
/// [`refuse_after_line_blend`].
pub(super) fn refuse_after_blend(ctl: &ControllerState, what: &'static str) -> Option<Outcome> {
    refuse_after_joint_blend(ctl, what).or_else(|| refuse_after_line_blend(ctl, what))
}

/// Refuses a move that is not a linear move behind a linear move with a blending radius still
/// waiting for its successor: the controller blends a line into a joint move or an arc, which
/// the emulator does not reproduce (code 10).
pub(super) fn refuse_after_line_blend(
    ctl: &ControllerState,
    what: &'static str,
) -> Option<Outcome> {
    ctl.planner.blend_point()?;
    tracing::warn!(
        next = what,
        "emulator: blending a linear move with a radius into this move is not emulated; refused"
    );
    Some(Outcome::Refused(Refusal::UnsupportedValue(
        "blend of a linear move with a radius into a joint move or an arc",
    )))
}

/// Refuses a move other than a joint move (a linear move, a circle) behind a joint move with a
/// blending radius that has not ended: the controller would blend the joint move into a
/// Cartesian path, across spaces, which the emulator does not reproduce (code 10). A joint move
/// behind it is blended ([`super::controller::queue_joint_move`]); the joint move itself, when
/// nothing follows it, stops at its target as the controller's does.
pub(super) fn refuse_after_joint_blend(
    ctl: &ControllerState,
    what: &'static str,
) -> Option<Outcome> {
    if !ctl.planner.joint_blend_pending() {
        return None;
    }
    tracing::warn!(
        next = what,
        "emulator: blending a joint move with a radius into a linear move or an arc is not \
         emulated; refused"
    );
    Some(Outcome::Refused(Refusal::UnsupportedValue(
        "blend of a joint move with a radius into a linear move or an arc",
    )))
}

#[allow(clippy::too_many_arguments)]
fn line_move(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    pose: &[f64],
    frame: Frame,
    axis_angle: bool,
    speed: f64,
    acc: f64,
    radius: f64,
) -> Outcome {
    let (speed, acc) = match speed_acc(ctl, speed, acc) {
        Ok(v) => v,
        Err(o) => return o,
    };
    let radius = if radius.is_finite() { radius } else { 0.0 };
    if let Some(o) = refuse_after_joint_blend(ctl, "linear move") {
        return o;
    }
    let start_q = ctl.planner.tail(&arm.snapshot().q);
    let start = ctl.kin.fk(&start_q);
    let to = target_of(&start, pose, frame, axis_angle);
    if !ctl.reduced.inside_boundary(&to.translation.vector) {
        return fail(
            arm,
            ctl,
            ERR_SAFETY_BOUNDARY,
            "target outside the TCP boundary",
        );
    }
    let cfg = ctl.reduced.arm_config(arm.config());
    if let Some(bp) = ctl.planner.blend_point() {
        let b = &bp.blend;
        match cartesian::blend(
            &mut ctl.kin,
            &cfg,
            b,
            bp.s_now,
            &bp.q_now,
            bp.v_now,
            &to,
            speed,
            acc,
        ) {
            Ok(Some((mv, chain))) => {
                let next = (radius > 0.0).then_some(Blendable {
                    chain,
                    s0: bp.s_now,
                    radius,
                    speed,
                    acc,
                });
                tracing::debug!(
                    radius = b.radius,
                    at_mm = bp.s_now,
                    "emulator: corner blended into the next line"
                );
                if ctl.planner.replace_blended(mv.with_blend(next)) {
                    return Outcome::Done;
                }
            }
            Ok(None) => tracing::debug!(
                radius = b.radius,
                "emulator: corner too sharp, or reached, to blend: the arm stops there"
            ),
            Err(PathError::Unreachable) => {
                return fail(arm, ctl, ERR_KINEMATIC, "target out of reach");
            }
            Err(PathError::Singular) => {
                return fail(arm, ctl, ERR_KINEMATIC, "the blend passes a singularity");
            }
        }
    }
    match cartesian::line(&mut ctl.kin, &cfg, &start_q, &to, speed, acc) {
        Ok(mv) => {
            let next = if radius > 0.0 {
                match cartesian::blendable_line(&mut ctl.kin, &start_q, &to, speed, acc, radius) {
                    Some(b) => Some(b),
                    None => {
                        tracing::warn!(
                            radius,
                            "emulator: blending radius on a line whose rotation sets its pace \
                             is not emulated; refused"
                        );
                        return Outcome::Refused(Refusal::UnsupportedValue(
                            "blending radius on a rotation-paced line",
                        ));
                    }
                }
            } else {
                None
            };
            enqueue(arm, ctl, Queued::Path(mv.with_blend(next)), start_q)
        }
        Err(PathError::Unreachable) => fail(arm, ctl, ERR_KINEMATIC, "target out of reach"),
        Err(PathError::Singular) => fail(arm, ctl, ERR_KINEMATIC, "the line passes a singularity"),
    }
}

/// Handles one of the registers of [`handles`].
pub(super) fn request(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    reg: u8,
    params: &[u8],
) -> Outcome {
    let byte = |p: &Parsed, i: usize| p.bytes.get(i).copied().unwrap_or(0);
    match reg {
        REG_MOVE_LINE | REG_MOVE_LINEB | REG_MOVE_LINE_TOOL => {
            // MOVE_LINE of firmware ≥ 1.11.100 carries 10 floats and at least 3 bytes; the
            // older one, MOVE_LINE_TOOL and MOVE_LINEB at most 2 bytes.
            let common = reg == REG_MOVE_LINE && params.len() >= 43;
            let n = if common || reg == REG_MOVE_LINEB {
                10
            } else {
                9
            };
            let p = match parse(params, n) {
                Ok(p) => p,
                Err(r) => return Outcome::Refused(r),
            };
            let (coord, aa, check, mt) = if common {
                (byte(&p, 0), byte(&p, 1), byte(&p, 2), byte(&p, 3))
            } else {
                (
                    u8::from(reg == REG_MOVE_LINE_TOOL),
                    0,
                    byte(&p, 0),
                    byte(&p, 1),
                )
            };
            if let Err(o) = admit(arm, ctl, check, mt) {
                return o;
            }
            // A negative radius (the SDK's "none") is a line that stops at its target.
            let radius = if n == 10 { p.f[9] } else { -1.0 };
            let frame = if coord == 1 { Frame::Tool } else { Frame::Base };
            line_move(arm, ctl, &p.f[..6], frame, aa != 0, p.f[6], p.f[7], radius)
        }
        REG_MOVE_LINE_AA => {
            let p = match parse(params, 9) {
                Ok(p) => p,
                Err(r) => return Outcome::Refused(r),
            };
            if let Err(o) = admit(arm, ctl, byte(&p, 2), byte(&p, 3)) {
                return o;
            }
            let frame = match (byte(&p, 0), byte(&p, 1)) {
                (1, _) => Frame::Tool,
                (_, 1) => Frame::Relative,
                _ => Frame::Base,
            };
            line_move(arm, ctl, &p.f[..6], frame, true, p.f[6], p.f[7], -1.0)
        }
        REG_MOVE_RELATIVE => {
            let p = match parse(params, 11) {
                Ok(p) => p,
                Err(r) => return Outcome::Refused(r),
            };
            if let Err(o) = admit(arm, ctl, byte(&p, 2), byte(&p, 3)) {
                return o;
            }
            if byte(&p, 0) != 0 {
                relative_joint_move(arm, ctl, &p.f)
            } else {
                line_move(
                    arm,
                    ctl,
                    &p.f[..6],
                    Frame::Relative,
                    byte(&p, 1) != 0,
                    p.f[7],
                    p.f[8],
                    p.f[10],
                )
            }
        }
        REG_MOVE_CIRCLE => {
            let p = match parse(params, 16) {
                Ok(p) => p,
                Err(r) => return Outcome::Refused(r),
            };
            if let Err(o) = admit(arm, ctl, byte(&p, 2), 0) {
                return o;
            }
            if byte(&p, 0) != 0 {
                return Outcome::Refused(Refusal::UnsupportedValue("circle in the tool frame"));
            }
            if let Some(o) = refuse_after_blend(ctl, "move_circle") {
                return o;
            }
            let (speed, acc) = match speed_acc(ctl, p.f[12], p.f[13]) {
                Ok(v) => v,
                Err(o) => return o,
            };
            let aa = byte(&p, 1) != 0;
            let p1 = Isometry3::from_parts(
                Translation3::new(p.f[0] / 1000.0, p.f[1] / 1000.0, p.f[2] / 1000.0),
                rotation(&p.f[0..6], aa),
            );
            let p2 = Isometry3::from_parts(
                Translation3::new(p.f[6] / 1000.0, p.f[7] / 1000.0, p.f[8] / 1000.0),
                rotation(&p.f[6..12], aa),
            );
            let start_q = ctl.planner.tail(&arm.snapshot().q);
            let cfg = ctl.reduced.arm_config(arm.config());
            match cartesian::circle(&mut ctl.kin, &cfg, &start_q, &p1, &p2, p.f[15], speed, acc) {
                None => fail(arm, ctl, ERR_CIRCLE, "the three points define no circle"),
                Some(Ok(mv)) => enqueue(arm, ctl, Queued::Path(mv), start_q),
                Some(Err(_)) => fail(arm, ctl, ERR_KINEMATIC, "the circle leaves the workspace"),
            }
        }
        REG_SLEEP => {
            let p = match parse(params, 1) {
                Ok(p) => p,
                Err(r) => return Outcome::Refused(r),
            };
            let t = p.f[0];
            if !(t.is_finite() && t >= 0.0) {
                return Outcome::Refused(Refusal::BadParameters);
            }
            if let Err(o) = admit(arm, ctl, 0, 0) {
                return o;
            }
            let start = ctl.planner.tail(&arm.snapshot().q);
            enqueue(arm, ctl, Queued::Dwell(t), start)
        }
        REG_VC_SET_CARTV => {
            let p = match parse(params, 6) {
                Ok(p) => p,
                Err(r) => return Outcome::Refused(r),
            };
            let s = arm.snapshot();
            if !arm.ready() {
                return Outcome::Done;
            }
            if s.mode != super::sim_arm::MODE_CARTESIAN_VELOCITY {
                return Outcome::Refused(Refusal::UnsupportedValue(
                    "Cartesian velocity outside mode 5",
                ));
            }
            let duration = match p.bytes.get(1..5) {
                Some(b) => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                None => 0.0,
            };
            let mut twist = [0.0; 6];
            twist.copy_from_slice(&p.f[..6]);
            ctl.cart_vel = Some(CartVel {
                twist,
                tool: byte(&p, 0) != 0,
                until: (duration.is_finite() && duration > 0.0).then_some(s.time + duration),
            });
            Outcome::Done
        }
        REG_CNTER_RESET | REG_CNTER_PLUS => {
            if !params.is_empty() {
                return Outcome::Refused(Refusal::BadParameters);
            }
            let start = ctl.planner.tail(&arm.snapshot().q);
            if !ctl
                .planner
                .push_queued(Queued::Counter(reg == REG_CNTER_RESET), Some(start))
            {
                return Outcome::Refused(Refusal::QueueFull);
            }
            Outcome::Done
        }
        REG_MOVE_SERVO_CART | REG_MOVE_SERVO_CART_AA => {
            let aa = reg == REG_MOVE_SERVO_CART_AA;
            let p = match parse(params, if aa { 8 } else { 9 }) {
                Ok(p) => p,
                Err(r) => return Outcome::Refused(r),
            };
            let (tool, relative) = if aa {
                (byte(&p, 0) != 0, byte(&p, 4) != 0)
            } else {
                (p.f[8] == 1.0, false)
            };
            let frame = match (tool, relative) {
                (true, _) => Frame::Tool,
                (false, true) => Frame::Relative,
                (false, false) => Frame::Base,
            };
            servo_cartesian(arm, ctl, &p.f[..6], frame, aa)
        }
        _ => Outcome::Refused(Refusal::NotEmulated),
    }
}

/// A servo Cartesian target of mode 1, solved from the current joint angles.
fn servo_cartesian(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    pose: &[f64],
    frame: Frame,
    axis_angle: bool,
) -> Outcome {
    let s = arm.snapshot();
    if !arm.ready() {
        return Outcome::Done;
    }
    if s.mode != super::sim_arm::MODE_SERVO {
        return Outcome::Refused(Refusal::UnsupportedValue(
            "servo Cartesian move outside mode 1",
        ));
    }
    let start = ctl.kin.fk(&s.q);
    let to = target_of(&start, pose, frame, axis_angle);
    let cfg = ctl.reduced.arm_config(arm.config());
    match ctl.kin.ik(&to, &s.q, &cfg.lower, &cfg.upper, 100) {
        // A refusal shows in the status byte (the error it raised).
        Some(q) => {
            let _ = arm.servo_j(q);
            Outcome::Done
        }
        None => fail(
            arm,
            ctl,
            ERR_KINEMATIC,
            "servo Cartesian target out of reach",
        ),
    }
}

/// `set_servo_angle(relative=True)`: register 83 with `is_joint_motion` = 1; the offsets are
/// added to where the queued moves end, and a blending radius (the tenth float) blends it like
/// register 24.
fn relative_joint_move(arm: &mut SimArm, ctl: &mut ControllerState, f: &[f64]) -> Outcome {
    let (speed, acc) = (f[7], f[8]);
    if !(speed.is_finite() && speed > 0.0 && acc.is_finite() && acc > 0.0) {
        return Outcome::Refused(Refusal::BadParameters);
    }
    if let Some(o) = refuse_after_line_blend(ctl, "relative joint move") {
        return o;
    }
    let start = ctl.planner.tail(&arm.snapshot().q);
    let mut target = start;
    for i in 0..7 {
        target[i] += f[i];
    }
    let cfg = *arm.config();
    if (0..7).any(|i| target[i] < cfg.lower[i] || target[i] > cfg.upper[i]) {
        return fail(
            arm,
            ctl,
            ERR_JOINT_LIMIT,
            "relative joint target past a joint limit",
        );
    }
    if let Some(code) = ctl.reduced.joint_range_violation(&target) {
        return fail(
            arm,
            ctl,
            code,
            "relative joint target outside the reduced joint range",
        );
    }
    let (speed, acc) = ctl.reduced.joint_speed_acc(speed, acc);
    // Blended into the joint move before it when that one has a radius, and blends into the
    // next with its own.
    super::controller::queue_joint_move(arm, ctl, JointMove { target, speed, acc }, f[10])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emulator::kinematics::iso_of;

    #[test]
    fn tool_and_relative_targets() {
        let start = iso_of(&[300.0, 0.0, 200.0, std::f64::consts::PI, 0.0, 0.0]);
        // Tool z points down: +z in the tool frame is −z in the base frame.
        let t = pose_of(&target_of(
            &start,
            &[0.0, 0.0, 50.0, 0.0, 0.0, 0.0],
            Frame::Tool,
            false,
        ));
        assert!(
            (t[2] - 150.0).abs() < 1e-9 && (t[0] - 300.0).abs() < 1e-9,
            "{t:?}"
        );
        let r = pose_of(&target_of(
            &start,
            &[10.0, 20.0, -30.0, 0.0, 0.0, 0.1],
            Frame::Relative,
            false,
        ));
        assert!(
            (r[0] - 310.0).abs() < 1e-9
                && (r[1] - 20.0).abs() < 1e-9
                && (r[2] - 170.0).abs() < 1e-9
        );
        assert!((r[5] - 0.1).abs() < 1e-9, "{r:?}");
    }
}
