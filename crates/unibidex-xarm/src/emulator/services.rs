//! Controller services and settings: forward and inverse kinematics (`get_forward_kinematics`,
//! `get_inverse_kinematics`), TCP offset and load (`set_tcp_offset`, `set_tcp_load`), the TCP and
//! joint jerk and acceleration limits (`set_tcp_jerk`, `set_tcp_maxacc`, `set_joint_jerk`,
//! `set_joint_maxacc`), and reduced mode with its TCP speed, joint speed, joint ranges and TCP
//! boundary (`set_reduced_mode`, `set_reduced_max_tcp_speed`, `set_reduced_max_joint_speed`,
//! `set_reduced_joint_range`, `set_reduced_tcp_boundary`, `set_fence_mode`,
//! `set_collision_rebound`, `get_reduced_mode`, `get_reduced_states`).

use super::controller::{ControllerState, Outcome, Refusal};
use super::kinematics::{iso_of, pose_of};
use super::sim_arm::{SimArm, SimArmConfig};
use crate::codec::codes::{ERR_JOINT_LIMIT, WARN_NO_SOLUTION};
use crate::codec::command::{ParamReader, ParamWriter};
use nalgebra::Vector3;
use std::f64::consts::PI;

const REG_SET_TCP_JERK: u8 = 31;
const REG_SET_TCP_MAXACC: u8 = 32;
const REG_SET_JOINT_JERK: u8 = 33;
const REG_SET_JOINT_MAXACC: u8 = 34;
const REG_SET_TCP_OFFSET: u8 = 35;
const REG_SET_LOAD_PARAM: u8 = 36;
const REG_GET_IK: u8 = 43;
const REG_GET_FK: u8 = 44;
const REG_SET_REDUCED_TRSV: u8 = 47;
const REG_SET_REDUCED_P2PV: u8 = 48;
const REG_GET_REDUCED_MODE: u8 = 49;
const REG_SET_REDUCED_MODE: u8 = 50;
const REG_SET_LIMIT_XYZ: u8 = 52;
const REG_GET_REDUCED_STATE: u8 = 53;
const REG_SET_REDUCED_JRANGE: u8 = 58;
const REG_SET_FENSE_ON: u8 = 59;
const REG_SET_COLLIS_REB: u8 = 60;

/// The TCP and joint motion limits the rich report (30002) carries, with the SDK's defaults
/// (`XArmAPI.__init__`: TCP speed 0.1–1000 mm/s, acceleration 1–50000 mm/s², jerk 1000 mm/s³;
/// joint speed 0.0001–4 rad/s shown as the arm's limit, acceleration 0.01–20 rad/s², jerk
/// 20 rad/s³; rotation jerk 2.3, rotation acceleration 2.7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLimits {
    /// TCP jerk, min acc, max acc, min speed, max speed (mm, s).
    pub tcp: [f32; 5],
    /// Joint jerk, min acc, max acc, min speed, max speed (rad, s).
    pub joint: [f32; 5],
    /// Rotation jerk and the largest rotation acceleration.
    pub rot: [f32; 2],
}

impl Default for MotionLimits {
    fn default() -> Self {
        Self {
            tcp: [1000.0, 1.0, 50000.0, 0.1, 1000.0],
            joint: [20.0, 0.01, 20.0, 0.0001, PI as f32],
            rot: [2.3, 2.7],
        }
    }
}

/// Reduced mode: on/off and its limits. The defaults are emulator policies (no vendor figure):
/// TCP speed 250 mm/s, joint speed 60°/s, the joint ranges of the arm, no TCP boundary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reduced {
    /// Reduced mode on.
    pub on: bool,
    /// Largest TCP speed in reduced mode, mm/s.
    pub tcp_speed: f64,
    /// Largest joint speed in reduced mode, rad/s.
    pub joint_speed: f64,
    /// Joint ranges in reduced mode (lower, upper per joint), rad; `None`: the arm's own.
    pub joint_range: Option<[[f64; 2]; 7]>,
    /// TCP boundary x max, x min, y max, y min, z max, z min, mm.
    pub boundary: [i32; 6],
    /// The TCP boundary is enforced (`set_fence_mode`).
    pub fence_on: bool,
    /// Collision rebound flag (kept and reported only).
    pub collision_rebound: bool,
}

impl Default for Reduced {
    fn default() -> Self {
        Self {
            on: false,
            tcp_speed: 250.0,
            joint_speed: PI / 3.0,
            joint_range: None,
            boundary: [0; 6],
            fence_on: false,
            collision_rebound: false,
        }
    }
}

impl Reduced {
    /// The TCP speed cap while reduced mode is on.
    pub fn tcp_speed_cap(&self) -> Option<f64> {
        self.on.then_some(self.tcp_speed)
    }

    /// Joint speed and acceleration of a joint move, capped in reduced mode.
    pub fn joint_speed_acc(&self, speed: f64, acc: f64) -> (f64, f64) {
        if self.on {
            (speed.min(self.joint_speed), acc)
        } else {
            (speed, acc)
        }
    }

    /// The arm's limits with reduced mode applied (joint ranges and speeds).
    pub fn arm_config(&self, cfg: &SimArmConfig) -> SimArmConfig {
        let mut c = *cfg;
        if self.on {
            for i in 0..7 {
                c.max_speed[i] = c.max_speed[i].min(self.joint_speed);
                if let Some(r) = self.joint_range {
                    c.lower[i] = c.lower[i].max(r[i][0]);
                    c.upper[i] = c.upper[i].min(r[i][1]);
                }
            }
        }
        c
    }

    /// The error a joint target raises in reduced mode (23, joint limit), if any.
    pub fn joint_range_violation(&self, target: &[f64; 7]) -> Option<u8> {
        let r = self.joint_range.filter(|_| self.on)?;
        (0..7)
            .any(|i| target[i].is_finite() && (target[i] < r[i][0] || target[i] > r[i][1]))
            .then_some(ERR_JOINT_LIMIT)
    }

    /// `false` when the fence is on and `p` (m) is outside the TCP boundary.
    pub fn inside_boundary(&self, p: &Vector3<f64>) -> bool {
        if !self.fence_on {
            return true;
        }
        let b = self.boundary.map(f64::from);
        let mm = p * 1000.0;
        mm.x <= b[0] && mm.x >= b[1] && mm.y <= b[2] && mm.y >= b[3] && mm.z <= b[4] && mm.z >= b[5]
    }
}

/// `true` for the registers this module answers.
pub(super) fn handles(reg: u8) -> bool {
    matches!(
        reg,
        REG_SET_TCP_JERK
            | REG_SET_TCP_MAXACC
            | REG_SET_JOINT_JERK
            | REG_SET_JOINT_MAXACC
            | REG_SET_TCP_OFFSET
            | REG_SET_LOAD_PARAM
            | REG_GET_IK
            | REG_GET_FK
            | REG_SET_REDUCED_TRSV
            | REG_SET_REDUCED_P2PV
            | REG_GET_REDUCED_MODE
            | REG_SET_REDUCED_MODE
            | REG_SET_LIMIT_XYZ
            | REG_GET_REDUCED_STATE
            | REG_SET_REDUCED_JRANGE
            | REG_SET_FENSE_ON
            | REG_SET_COLLIS_REB
    )
}

fn floats<const N: usize>(params: &[u8]) -> Result<[f64; N], Refusal> {
    let v = ParamReader::new(params)
        .f32s::<N>()
        .map_err(|_| Refusal::BadParameters)?
        .map(f64::from);
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(Refusal::BadParameters)
    }
}

fn flag(params: &[u8]) -> Result<bool, Refusal> {
    match params.first() {
        Some(0) => Ok(false),
        Some(1) => Ok(true),
        _ => Err(Refusal::BadParameters),
    }
}

/// Handles one of the registers of [`handles`].
pub(super) fn request(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    reg: u8,
    params: &[u8],
    w: &mut ParamWriter<'_>,
) -> Outcome {
    match answer(arm, ctl, reg, params, w) {
        Ok(o) => o,
        Err(r) => Outcome::Refused(r),
    }
}

fn positive(v: f64) -> Result<f64, Refusal> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Refusal::BadParameters)
    }
}

fn answer(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    reg: u8,
    params: &[u8],
    w: &mut ParamWriter<'_>,
) -> Result<Outcome, Refusal> {
    match reg {
        REG_GET_FK => {
            let q = floats::<7>(params)?;
            for v in pose_of(&ctl.kin.fk(&q)) {
                w.f32(v as f32);
            }
        }
        REG_GET_IK => {
            let pose = floats::<6>(params)?;
            let rest = params.get(24..).unwrap_or(&[]);
            let limited = rest.first().is_none_or(|&b| b != 0);
            let seed = match rest.get(1..) {
                Some(r) if r.len() >= 28 => floats::<7>(r)?,
                _ => ctl.planner.tail(&arm.snapshot().q),
            };
            let cfg = if limited {
                ctl.reduced.arm_config(arm.config())
            } else {
                SimArmConfig {
                    lower: [-2.0 * PI; 7],
                    upper: [2.0 * PI; 7],
                    ..*arm.config()
                }
            };
            let target = iso_of(&pose);
            match ctl.kin.ik_robust(&target, &seed, &cfg.lower, &cfg.upper) {
                Some(q) => {
                    for v in q {
                        w.f32(v as f32);
                    }
                }
                None => {
                    // "Command has no solution": the warning, and a reply the SDK cannot take
                    // for a solution.
                    arm.raise_warning(WARN_NO_SOLUTION);
                    tracing::warn!(?pose, "emulator: get_inverse_kinematics has no solution");
                    return Err(Refusal::NoSolution);
                }
            }
        }
        REG_SET_TCP_OFFSET => {
            let offset = floats::<6>(params)?;
            let (_, load) = arm.tool();
            arm.set_tool(offset, load);
            ctl.kin.set_tool(iso_of(&offset));
        }
        REG_SET_LOAD_PARAM => {
            let load = floats::<4>(params)?;
            if !(0.0..=10.0).contains(&load[0]) {
                return Err(Refusal::BadParameters);
            }
            let (offset, _) = arm.tool();
            arm.set_tool(offset, load);
        }
        REG_SET_TCP_JERK => ctl.limits.tcp[0] = positive(floats::<1>(params)?[0])? as f32,
        REG_SET_TCP_MAXACC => ctl.limits.tcp[2] = positive(floats::<1>(params)?[0])? as f32,
        REG_SET_JOINT_JERK => ctl.limits.joint[0] = positive(floats::<1>(params)?[0])? as f32,
        REG_SET_JOINT_MAXACC => ctl.limits.joint[2] = positive(floats::<1>(params)?[0])? as f32,
        REG_SET_REDUCED_MODE => ctl.reduced.on = flag(params)?,
        REG_SET_FENSE_ON => ctl.reduced.fence_on = flag(params)?,
        REG_SET_COLLIS_REB => ctl.reduced.collision_rebound = flag(params)?,
        REG_SET_REDUCED_TRSV => ctl.reduced.tcp_speed = positive(floats::<1>(params)?[0])?,
        REG_SET_REDUCED_P2PV => ctl.reduced.joint_speed = positive(floats::<1>(params)?[0])?,
        REG_SET_REDUCED_JRANGE => {
            let r = floats::<14>(params)?;
            let mut range = [[0.0; 2]; 7];
            for i in 0..7 {
                if r[2 * i] > r[2 * i + 1] {
                    return Err(Refusal::BadParameters);
                }
                range[i] = [r[2 * i], r[2 * i + 1]];
            }
            ctl.reduced.joint_range = Some(range);
        }
        REG_SET_LIMIT_XYZ => {
            let mut r = ParamReader::new(params);
            let mut b = [0i32; 6];
            for v in &mut b {
                let bytes = r.bytes(4).map_err(|_| Refusal::BadParameters)?;
                let mut a = [0u8; 4];
                a.copy_from_slice(bytes);
                *v = i32::from_le_bytes(a);
            }
            if b[0] < b[1] || b[2] < b[3] || b[4] < b[5] {
                return Err(Refusal::BadParameters);
            }
            ctl.reduced.boundary = b;
        }
        REG_GET_REDUCED_MODE => {
            w.u8(u8::from(ctl.reduced.on));
        }
        REG_GET_REDUCED_STATE => {
            let red = &ctl.reduced;
            w.u8(u8::from(red.on));
            for v in red.boundary {
                w.bytes(&(v.clamp(i32::from(i16::MIN), i32::from(i16::MAX)) as i16).to_be_bytes());
            }
            w.f32(red.tcp_speed as f32).f32(red.joint_speed as f32);
            let cfg = arm.config();
            for i in 0..7 {
                let [lo, hi] = red
                    .joint_range
                    .map_or([cfg.lower[i], cfg.upper[i]], |r| r[i]);
                w.f32(lo as f32).f32(hi as f32);
            }
            w.u8(u8::from(red.fence_on))
                .u8(u8::from(red.collision_rebound));
        }
        _ => return Err(Refusal::NotEmulated),
    }
    Ok(Outcome::Done)
}
