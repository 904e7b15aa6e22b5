//! One emulated servo: its control table, its access rules and its motion.
//!
//! * The control table of the model, with the e-Manual's access rules: EEPROM locked while the
//!   torque is on, read-only fields, whole fields only, range checks; reads and writes past the
//!   model's last address are refused with Access Error (0x07).
//! * Indirect addressing: each Indirect Data byte reads and writes the byte its Indirect Address
//!   names, with that byte's own access rules.
//! * Position control (modes 3, 4 and 5 with the torque on) follows the e-Manual's profile:
//!   velocity-based (Profile Velocity and Profile Acceleration, trapezoidal or rectangular) or
//!   time-based (Drive Mode bit 2), never faster than the Velocity Limit and the model's no-load
//!   speed. Velocity control (mode 1) ramps to Goal Velocity with Profile Acceleration; PWM
//!   control (mode 16) turns at the duty times the no-load speed (an unloaded servo).
//! * Factory Reset with its three options, Clear Multi-turn, Reg Write / Action.

use crate::control_table::{self as ct, ServoModel};
use crate::packet::StatusError;

/// Size of the emulated control table (the largest model's, XM430: up to Indirect Data 56).
pub const TABLE_SIZE: usize = 662;

/// Result Fail (status error 1).
pub const RESULT_FAIL: StatusError = StatusError(0x01);
/// Instruction Error (status error 2).
pub const INSTRUCTION_ERROR: StatusError = StatusError(0x02);
/// Data Range Error (status error 4).
pub const DATA_RANGE_ERROR: StatusError = StatusError(0x04);
/// Data Length Error (status error 5).
pub const DATA_LENGTH_ERROR: StatusError = StatusError(0x05);
/// Data Limit Error (status error 6).
pub const DATA_LIMIT_ERROR: StatusError = StatusError(0x06);
/// Access Error (status error 7).
pub const ACCESS_ERROR: StatusError = StatusError(0x07);

/// Read/write access of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Access {
    R,
    Rw,
}

/// `(address, size, access)` of every field the emulator knows (the e-manual table).
const FIELDS: &[(u16, u16, Access)] = &[
    (0, 2, Access::R),
    (2, 4, Access::R),
    (6, 1, Access::R),
    (7, 1, Access::Rw),
    (8, 1, Access::Rw),
    (9, 1, Access::Rw),
    (10, 1, Access::Rw),
    (11, 1, Access::Rw),
    (12, 1, Access::Rw),
    (13, 1, Access::Rw),
    (20, 4, Access::Rw),
    (24, 4, Access::Rw),
    (31, 1, Access::Rw),
    (32, 2, Access::Rw),
    (34, 2, Access::Rw),
    (36, 2, Access::Rw),
    (38, 2, Access::Rw),
    (44, 4, Access::Rw),
    (48, 4, Access::Rw),
    (52, 4, Access::Rw),
    (60, 1, Access::Rw),
    (62, 1, Access::Rw),
    (63, 1, Access::Rw),
    (64, 1, Access::Rw),
    (65, 1, Access::Rw),
    (68, 1, Access::Rw),
    (69, 1, Access::R),
    (70, 1, Access::R),
    (76, 2, Access::Rw),
    (78, 2, Access::Rw),
    (80, 2, Access::Rw),
    (82, 2, Access::Rw),
    (84, 2, Access::Rw),
    (88, 2, Access::Rw),
    (90, 2, Access::Rw),
    (98, 1, Access::Rw),
    (100, 2, Access::Rw),
    (102, 2, Access::Rw),
    (104, 4, Access::Rw),
    (108, 4, Access::Rw),
    (112, 4, Access::Rw),
    (116, 4, Access::Rw),
    (120, 2, Access::R),
    (122, 1, Access::R),
    (123, 1, Access::R),
    (124, 2, Access::R),
    (126, 2, Access::R),
    (128, 4, Access::R),
    (132, 4, Access::R),
    (136, 4, Access::R),
    (140, 4, Access::R),
    (144, 2, Access::R),
    (146, 1, Access::R),
];

fn field_at(model: &ServoModel, addr: u16) -> Option<(u16, u16, Access)> {
    if addr >= model.table_end {
        return None;
    }
    if let Some(f) = FIELDS
        .iter()
        .copied()
        .find(|&(a, s, _)| addr >= a && addr < a + s)
    {
        return Some(f);
    }
    for b in model.indirect {
        if let Some(i) = b.address_index(addr) {
            return Some((b.address + 2 * i, 2, Access::Rw));
        }
        if b.data_index(addr).is_some() {
            return Some((addr, 1, Access::Rw));
        }
    }
    None
}

/// The Indirect Data block and entry of `addr`, if it is an Indirect Data byte.
fn indirect_data(model: &ServoModel, addr: u16) -> Option<(ct::IndirectBlock, u16)> {
    model
        .indirect
        .iter()
        .find_map(|b| b.data_index(addr).map(|i| (*b, i)))
}

/// How a servo is mounted in the leader arm: `raw = sign · q + offset` (rad), the inverse of
/// GELLO's `q = (raw − offset) · sign`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mounting {
    /// ±1.
    pub sign: f64,
    /// Raw angle at joint angle zero, rad (a multiple of π/2 plus the assembly error).
    pub offset: f64,
}

/// What drives the servo's shaft.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shaft {
    /// An arm joint: the operator's joint angle through a mounting.
    Joint(usize, Mounting),
    /// The gripper trigger: raw angle (deg) for open and for closed.
    Gripper {
        /// Raw angle when open, degrees.
        open_deg: f64,
        /// Raw angle when closed, degrees.
        closed_deg: f64,
    },
}

/// The state of the servo's own motion (torque on, in a control mode that drives the shaft).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Drive {
    /// Profile position, shaft ticks.
    p: f64,
    /// Profile velocity, ticks/s.
    v: f64,
    /// The goal a time-based profile was planned for, with its velocity and acceleration.
    plan: Option<(f64, f64, f64)>,
}

/// One emulated servo.
#[derive(Debug, Clone)]
pub struct EmulatedServo {
    /// The model.
    pub model: ServoModel,
    /// What drives the shaft.
    pub shaft: Shaft,
    table: Vec<u8>,
    /// Whole turns subtracted so that the position after power-up lies in 0..4096.
    turn_base: Option<i64>,
    /// The servo's own motion (torque on in a position or velocity mode).
    driven: Option<Drive>,
    /// A Reg Write waiting for Action: address and data.
    registered: Option<(u16, Vec<u8>)>,
    last_t: f64,
    /// When `true` the servo does not answer (fault injection).
    pub silent: bool,
}

/// One step of the velocity-based profile towards `goal`: the fastest motion that keeps
/// |v| ≤ `vmax` and |a| ≤ `amax` and stops at the goal (trapezoidal, or triangular on short
/// moves). Returns the new position and velocity after `dt` seconds.
fn profile_step(mut p: f64, mut v: f64, goal: f64, vmax: f64, amax: f64, dt: f64) -> (f64, f64) {
    if !(p.is_finite() && v.is_finite() && goal.is_finite()) || vmax <= 0.0 || amax <= 0.0 {
        return (goal, 0.0);
    }
    let mut left = dt.max(0.0);
    // 1 ms steps, coarser for long gaps between refreshes; cruising is integrated exactly.
    let h0 = (left / 4000.0).max(0.001);
    while left > 0.0 {
        let d = goal - p;
        let dir = d.signum();
        if d.abs() <= 0.5 && v.abs() <= amax * h0 * 2.0 {
            return (goal, 0.0);
        }
        let brake = v * v / (2.0 * amax);
        if (v - dir * vmax).abs() <= 1e-6 * vmax && d.abs() - brake > vmax * h0 {
            let tc = ((d.abs() - brake) / vmax).min(left);
            p += v * tc;
            left -= tc;
            continue;
        }
        let h = h0.min(left);
        let vt = dir * vmax.min((2.0 * amax * d.abs()).sqrt());
        let vn = v + (vt - v).clamp(-amax * h, amax * h);
        let pn = p + 0.5 * (v + vn) * h;
        if (goal - pn) * dir < 0.0 {
            return (goal, 0.0);
        }
        p = pn;
        v = vn;
        left -= h;
    }
    (p, v)
}

impl EmulatedServo {
    /// A servo with factory defaults, the given ID and baud index.
    pub fn new(model: ServoModel, id: u8, baud_index: u8, shaft: Shaft) -> Self {
        let mut s = Self {
            model,
            shaft,
            table: vec![0; TABLE_SIZE],
            turn_base: None,
            driven: None,
            registered: None,
            last_t: 0.0,
            silent: false,
        };
        s.load_defaults(id, baud_index);
        s
    }

    fn load_defaults(&mut self, id: u8, baud_index: u8) {
        self.table.iter_mut().for_each(|b| *b = 0);
        let m = self.model;
        self.put(ct::MODEL_NUMBER, &m.number.to_le_bytes());
        self.put(ct::FIRMWARE, &[m.firmware]);
        self.put(ct::ID, &[id]);
        self.put(ct::BAUD, &[baud_index]);
        self.put(ct::RETURN_DELAY, &[250]);
        self.put(ct::OPERATING_MODE, &[3]);
        self.put(12, &[255]);
        self.put(13, &[2]);
        self.put(ct::MOVING_THRESHOLD, &10i32.to_le_bytes());
        self.put(ct::TEMPERATURE_LIMIT, &[70]);
        self.put(ct::PWM_LIMIT, &885u16.to_le_bytes());
        self.put(ct::CURRENT_LIMIT, &m.current_limit.to_le_bytes());
        self.put(ct::VELOCITY_LIMIT, &m.velocity_limit.to_le_bytes());
        self.put(ct::MAX_POSITION_LIMIT, &4095i32.to_le_bytes());
        self.put(ct::MIN_POSITION_LIMIT, &0i32.to_le_bytes());
        self.put(ct::SHUTDOWN, &[0x34]);
        self.put(ct::STATUS_RETURN_LEVEL, &[2]);
        self.put(ct::GOAL_CURRENT, &m.current_limit.to_le_bytes());
        self.put(ct::PRESENT_INPUT_VOLTAGE, &m.voltage_dv.to_le_bytes());
        self.put(ct::PRESENT_TEMPERATURE, &[31]);
        self.put(84, &400u16.to_le_bytes());
        // Each Indirect Address starts out naming its own Indirect Data byte.
        for b in m.indirect {
            for i in 0..b.count {
                self.put(b.address + 2 * i, &(b.data + i).to_le_bytes());
            }
        }
        self.registered = None;
    }

    fn put(&mut self, addr: u16, data: &[u8]) {
        let a = addr as usize;
        if let Some(dst) = self.table.get_mut(a..a + data.len()) {
            dst.copy_from_slice(data);
        }
    }

    fn get_u8(&self, addr: u16) -> u8 {
        self.table.get(addr as usize).copied().unwrap_or(0)
    }

    fn get_u16(&self, addr: u16) -> u16 {
        u16::from_le_bytes([self.get_u8(addr), self.get_u8(addr + 1)])
    }

    fn get_i16(&self, addr: u16) -> i16 {
        self.get_u16(addr) as i16
    }

    fn get_i32(&self, addr: u16) -> i32 {
        i32::from_le_bytes([
            self.get_u8(addr),
            self.get_u8(addr + 1),
            self.get_u8(addr + 2),
            self.get_u8(addr + 3),
        ])
    }

    /// Current ID.
    pub fn id(&self) -> u8 {
        self.get_u8(ct::ID)
    }

    /// Baud register index.
    pub fn baud_index(&self) -> u8 {
        self.get_u8(ct::BAUD)
    }

    /// Return Delay Time, µs.
    pub fn return_delay_us(&self) -> u32 {
        2 * u32::from(self.get_u8(ct::RETURN_DELAY))
    }

    /// Status Return Level (0: ping only, 1: ping and reads, 2: all).
    pub fn status_return_level(&self) -> u8 {
        self.get_u8(ct::STATUS_RETURN_LEVEL)
    }

    /// Torque Enable.
    pub fn torque_on(&self) -> bool {
        self.get_u8(ct::TORQUE_ENABLE) != 0
    }

    /// Operating Mode register.
    pub fn operating_mode(&self) -> u8 {
        self.get_u8(ct::OPERATING_MODE)
    }

    /// Goal Current register.
    pub fn goal_current(&self) -> i16 {
        self.get_i16(ct::GOAL_CURRENT)
    }

    /// Moving (122): 1 while a profile runs or the speed is above the Moving Threshold.
    pub fn moving(&self) -> bool {
        self.get_u8(ct::MOVING) != 0
    }

    /// Sets the return delay, in the register's 2 µs units.
    pub fn set_return_delay_units(&mut self, units: u8) {
        self.put(ct::RETURN_DELAY, &[units]);
    }

    /// Simulates a power cycle: RAM cleared to defaults, the position restarts within one turn.
    pub fn power_cycle(&mut self) {
        let keep: Vec<u8> = self.table[..64].to_vec();
        let id = self.id();
        let baud = self.baud_index();
        self.load_defaults(id, baud);
        self.table[..64].copy_from_slice(&keep);
        self.put(
            ct::GOAL_CURRENT,
            &self.get_i16(ct::CURRENT_LIMIT).to_le_bytes(),
        );
        self.turn_base = None;
        self.driven = None;
    }

    /// Factory Reset (instruction 0x06) with its option byte: `0xFF` resets everything, `0x01`
    /// everything but the ID, `0x02` everything but the ID and the baud rate. The reset ID is
    /// 1 and the reset baud rate 57 600 (index 1). Another option is a Data Range Error.
    pub fn factory_reset(&mut self, option: u8) -> Result<(), StatusError> {
        let (id, baud) = match option {
            0xFF => (1, 1),
            0x01 => (self.id(), 1),
            0x02 => (self.id(), self.baud_index()),
            _ => return Err(DATA_RANGE_ERROR),
        };
        tracing::debug!(id = self.id(), option, "emulated servo: factory reset");
        self.load_defaults(id, baud);
        self.turn_base = None;
        self.driven = None;
        Ok(())
    }

    /// Clear Multi-turn (instruction 0x10, parameter 0x01): the Present Position becomes the
    /// position within one turn (0..4095). Only while the servo stands still: otherwise Result
    /// Fail. Goal Position moves by the same whole turns, so the shaft stays where it is.
    pub fn clear_multi_turn(&mut self) -> Result<(), StatusError> {
        if self.moving() {
            return Err(RESULT_FAIL);
        }
        let pos = i64::from(self.get_i32(ct::PRESENT_POSITION));
        let turns = pos.div_euclid(4096);
        if turns != 0 {
            let reverse = self.get_u8(ct::DRIVE_MODE) & 1 != 0;
            // Present = ±(shaft − base·4096) + homing; shift base so Present drops `turns`.
            let shift = if reverse { -turns } else { turns };
            if let Some(b) = self.turn_base.as_mut() {
                *b += shift;
            }
            let clamp = |v: i64| v.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
            let np = clamp(pos - turns * 4096);
            self.put(ct::PRESENT_POSITION, &np.to_le_bytes());
            let goal = i64::from(self.get_i32(ct::GOAL_POSITION));
            self.put(ct::GOAL_POSITION, &clamp(goal - turns * 4096).to_le_bytes());
            let pt = i64::from(self.get_i32(ct::POSITION_TRAJECTORY));
            self.put(
                ct::POSITION_TRAJECTORY,
                &clamp(pt - turns * 4096).to_le_bytes(),
            );
        }
        tracing::debug!(id = self.id(), turns, "emulated servo: multi-turn cleared");
        Ok(())
    }

    /// Reg Write (0x04): checks the write now, applies it at Action. Returns the status error.
    pub fn reg_write(&mut self, addr: u16, data: &[u8]) -> StatusError {
        let e = self.check_write(addr, data);
        if e.0 != 0 {
            return e;
        }
        self.registered = Some((addr, data.to_vec()));
        self.put(ct::REGISTERED_INSTRUCTION, &[1]);
        StatusError(0)
    }

    /// Action (0x05): applies the registered write. Without one, Instruction Error.
    pub fn action(&mut self) -> StatusError {
        let Some((addr, data)) = self.registered.take() else {
            return INSTRUCTION_ERROR;
        };
        self.put(ct::REGISTERED_INSTRUCTION, &[0]);
        self.write(addr, &data)
    }

    /// Raw shaft angle in ticks (multi-turn, continuous) for the operator's arm state.
    fn shaft_ticks(&self, frame: &super::motion::ArmFrame) -> (f64, f64) {
        let k = 2048.0 / std::f64::consts::PI;
        match self.shaft {
            Shaft::Joint(j, m) => {
                let q = frame.q.get(j).copied().unwrap_or(0.0);
                let dq = frame.dq.get(j).copied().unwrap_or(0.0);
                ((m.sign * q + m.offset) * k, m.sign * dq * k)
            }
            Shaft::Gripper {
                open_deg,
                closed_deg,
            } => {
                let g = frame.gripper.clamp(0.0, 1.0);
                let deg = open_deg + g * (closed_deg - open_deg);
                (deg / 180.0 * 2048.0, 0.0)
            }
        }
    }

    /// Top speed in ticks/s: the Velocity Limit or the model's no-load speed, the lower.
    fn top_speed(&self) -> f64 {
        let limit =
            ct::velocity_units_to_ticks_s(f64::from(self.get_i32(ct::VELOCITY_LIMIT).max(0)));
        let physical = self.model.top_speed_rpm / 60.0 * ct::TICKS_PER_TURN;
        if limit > 0.0 {
            limit.min(physical)
        } else {
            physical
        }
    }

    fn max_accel(&self) -> f64 {
        self.model.max_accel_rpm_s / 60.0 * ct::TICKS_PER_TURN
    }

    /// Velocity and acceleration limits of the velocity-based profile, ticks/s and ticks/s².
    fn velocity_profile(&self) -> (f64, f64) {
        let top = self.top_speed();
        let pv =
            ct::velocity_units_to_ticks_s(f64::from(self.get_i32(ct::PROFILE_VELOCITY).max(0)));
        let pa =
            ct::accel_units_to_ticks_s2(f64::from(self.get_i32(ct::PROFILE_ACCELERATION).max(0)));
        let vmax = if pv > 0.0 { pv.min(top) } else { top };
        let amax = if pa > 0.0 {
            pa.min(self.max_accel())
        } else {
            self.max_accel()
        };
        (vmax, amax)
    }

    /// The time-based profile for a move of `dist` ticks: Profile Velocity is the move's time
    /// and Profile Acceleration its acceleration time, both in ms (acceleration time at most
    /// half the move); the speed stays within the top speed.
    fn time_profile(&self, dist: f64) -> (f64, f64) {
        let total = f64::from(self.get_i32(ct::PROFILE_VELOCITY).max(0)) / 1000.0;
        let acc =
            (f64::from(self.get_i32(ct::PROFILE_ACCELERATION).max(0)) / 1000.0).min(total / 2.0);
        if total <= 0.0 || dist <= 0.0 {
            return (self.top_speed(), self.max_accel());
        }
        let vmax = if total - acc > 0.0 {
            dist / (total - acc)
        } else {
            self.top_speed()
        };
        let vmax = vmax.min(self.top_speed());
        let amax = if acc > 0.0 {
            vmax / acc
        } else {
            self.max_accel()
        };
        (vmax, amax.min(self.max_accel()))
    }

    /// Updates the present-value fields for time `t` (s) and the operator's arm state.
    pub fn refresh(&mut self, t: f64, frame: &super::motion::ArmFrame) {
        let (human, human_rate) = self.shaft_ticks(frame);
        let dt = (t - self.last_t).max(0.0);
        self.last_t = t;
        let mode = self.operating_mode();
        let reverse = self.get_u8(ct::DRIVE_MODE) & 1 != 0;
        let sign = if reverse { -1.0 } else { 1.0 };
        let base = self
            .turn_base
            .unwrap_or_else(|| (human / 4096.0).floor() as i64);
        // Register position ↔ shaft ticks: present = ±(shaft − base·4096) + homing offset.
        let homing = f64::from(self.get_i32(ct::HOMING_OFFSET));
        let to_shaft = |reg: f64| sign * (reg - homing) + base as f64 * 4096.0;
        let mut profiled = false;
        let (ticks, rate) = if self.torque_on() && matches!(mode, 1 | 3..=5 | 16) {
            let mut d = self.driven.unwrap_or(Drive {
                p: human,
                v: 0.0,
                plan: None,
            });
            if mode == 1 || mode == 16 {
                let target = if mode == 1 {
                    let gv =
                        ct::velocity_units_to_ticks_s(f64::from(self.get_i32(ct::GOAL_VELOCITY)));
                    let top = self.top_speed();
                    sign * gv.clamp(-top, top)
                } else {
                    // PWM: without load the speed is the duty times the no-load speed.
                    let lim = f64::from(self.get_u16(ct::PWM_LIMIT).min(885));
                    let duty = f64::from(self.get_i16(ct::GOAL_PWM)).clamp(-lim, lim) / 885.0;
                    sign * duty * self.model.top_speed_rpm / 60.0 * ct::TICKS_PER_TURN
                };
                let (_, amax) = self.velocity_profile();
                let v1 = d.v + (target - d.v).clamp(-amax * dt, amax * dt);
                d.p += 0.5 * (d.v + v1) * dt;
                d.v = v1;
                profiled = (d.v - target).abs() > 1e-9;
            } else {
                let goal = to_shaft(f64::from(self.get_i32(ct::GOAL_POSITION)));
                let (vmax, amax) = if self.get_u8(ct::DRIVE_MODE) & ct::DRIVE_MODE_TIME_BASED != 0 {
                    match d.plan {
                        Some((g, v, a)) if g == goal => (v, a),
                        _ => {
                            let (v, a) = self.time_profile((goal - d.p).abs());
                            d.plan = Some((goal, v, a));
                            (v, a)
                        }
                    }
                } else {
                    d.plan = None;
                    self.velocity_profile()
                };
                let (p, v) = profile_step(d.p, d.v, goal, vmax, amax, dt);
                d.p = p;
                d.v = v;
                profiled = p != goal || v != 0.0;
            }
            self.driven = Some(d);
            (d.p, d.v)
        } else {
            self.driven = None;
            (human, human_rate)
        };
        let base = *self.turn_base.get_or_insert(base);
        let pos = sign * (ticks - base as f64 * 4096.0);
        let clamp = |v: f64| v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32;
        let pos = clamp(pos + homing);
        self.put(ct::PRESENT_POSITION, &pos.to_le_bytes());
        self.put(ct::POSITION_TRAJECTORY, &pos.to_le_bytes());
        let vel_units = sign * rate / ct::velocity_units_to_ticks_s(1.0);
        let vel = vel_units.round().clamp(-1e6, 1e6) as i32;
        self.put(ct::PRESENT_VELOCITY, &vel.to_le_bytes());
        self.put(ct::VELOCITY_TRAJECTORY, &vel.to_le_bytes());
        let current: i16 = if self.torque_on() && mode == 0 {
            self.goal_current()
        } else {
            0
        };
        self.put(ct::PRESENT_CURRENT, &current.to_le_bytes());
        let threshold = self.get_i32(ct::MOVING_THRESHOLD).max(0);
        let moving = profiled || vel.abs() > threshold;
        self.put(ct::MOVING, &[u8::from(moving)]);
        // Moving Status: bit 0 in position, bit 1 profile ongoing, bits 4–5 the profile type
        // (0 step, 1 rectangular, 3 trapezoidal).
        let in_position = matches!(mode, 3..=5)
            && self.torque_on()
            && (i64::from(self.get_i32(ct::GOAL_POSITION)) - i64::from(pos)).abs()
                <= i64::from(threshold.max(1));
        let pv = self.get_i32(ct::PROFILE_VELOCITY);
        let pa = self.get_i32(ct::PROFILE_ACCELERATION);
        let kind: u8 = match (pv > 0, pa > 0) {
            (false, _) => 0,
            (true, false) => 1,
            (true, true) => 3,
        };
        let status = u8::from(in_position) | (u8::from(profiled) << 1) | (kind << 4);
        self.put(ct::MOVING_STATUS, &[status]);
        let tick = ((t * 1000.0) as u64 % 32768) as u16;
        self.put(ct::REALTIME_TICK, &tick.to_le_bytes());
    }

    /// The table byte an access to `addr` reaches: itself, or for an Indirect Data byte the
    /// byte its Indirect Address names (unless that is an Indirect Data byte too).
    fn target_of(&self, addr: u16) -> u16 {
        match indirect_data(&self.model, addr) {
            Some((b, i)) => {
                let t = self.get_u16(b.address + 2 * i);
                if t < self.model.table_end && indirect_data(&self.model, t).is_none() {
                    t
                } else {
                    addr
                }
            }
            None => addr,
        }
    }

    /// Reads `len` bytes at `addr` into `out` (cleared first). Past the model's table: Access
    /// Error; a zero length: Data Length Error.
    pub fn read_into(&self, addr: u16, len: u16, out: &mut Vec<u8>) -> Result<(), StatusError> {
        out.clear();
        if len == 0 {
            return Err(DATA_LENGTH_ERROR);
        }
        let end = u32::from(addr) + u32::from(len);
        if end > u32::from(self.model.table_end) {
            return Err(ACCESS_ERROR);
        }
        for a in addr..end as u16 {
            out.push(self.get_u8(self.target_of(a)));
        }
        Ok(())
    }

    /// Reads `len` bytes at `addr` (see [`EmulatedServo::read_into`]).
    pub fn read(&self, addr: u16, len: u16) -> Result<Vec<u8>, StatusError> {
        let mut v = Vec::with_capacity(len as usize);
        self.read_into(addr, len, &mut v)?;
        Ok(v)
    }

    /// The direct writes a write of `data` at `addr` amounts to: Indirect Data bytes become
    /// writes of the bytes they name, merged into runs of consecutive addresses.
    fn resolve(&self, addr: u16, data: &[u8]) -> Vec<(u16, Vec<u8>)> {
        let mut bytes: Vec<(u16, u8)> = data
            .iter()
            .enumerate()
            .map(|(k, &b)| (self.target_of(addr + k as u16), b))
            .collect();
        if bytes
            .iter()
            .enumerate()
            .all(|(k, &(a, _))| a == addr + k as u16)
        {
            return vec![(addr, data.to_vec())];
        }
        bytes.sort_by_key(|&(a, _)| a);
        let mut runs: Vec<(u16, Vec<u8>)> = Vec::new();
        for (a, b) in bytes {
            match runs.last_mut() {
                Some((ra, rd)) if *ra + rd.len() as u16 == a => rd.push(b),
                _ => runs.push((a, vec![b])),
            }
        }
        runs
    }

    /// Checks a write against the access and range rules without applying it.
    fn check_write(&self, addr: u16, data: &[u8]) -> StatusError {
        if data.is_empty() {
            return DATA_LENGTH_ERROR;
        }
        let end = addr as usize + data.len();
        if end > self.model.table_end as usize {
            return ACCESS_ERROR;
        }
        for (a, d) in self.resolve(addr, data) {
            let e = self.check_direct(a, &d);
            if e.0 != 0 {
                return e;
            }
        }
        StatusError(0)
    }

    fn check_direct(&self, addr: u16, data: &[u8]) -> StatusError {
        let end = addr as usize + data.len();
        // Every byte must belong to a writable field, and fields must be written whole.
        let mut a = addr;
        while (a as usize) < end {
            let Some((fa, fs, acc)) = field_at(&self.model, a) else {
                return ACCESS_ERROR;
            };
            if acc == Access::R {
                return ACCESS_ERROR;
            }
            if fa < addr || (fa + fs) as usize > end {
                return DATA_LENGTH_ERROR;
            }
            if fa < ct::TORQUE_ENABLE && self.torque_on() {
                return ACCESS_ERROR;
            }
            a = fa + fs;
        }
        // Range checks of the fields that have them.
        let mut a = addr;
        while (a as usize) < end {
            let Some((fa, fs, _)) = field_at(&self.model, a) else {
                break;
            };
            let off = (fa - addr) as usize;
            let v = &data[off..off + fs as usize];
            let is_indirect_address = self
                .model
                .indirect
                .iter()
                .any(|b| b.address_index(fa).is_some());
            let ok = match fa {
                _ if is_indirect_address => {
                    let t = u16::from_le_bytes([v[0], v[1]]);
                    (ct::TORQUE_ENABLE..self.model.table_end).contains(&t)
                }
                ct::ID => v[0] <= crate::packet::MAX_ID,
                ct::BAUD => v[0] <= self.model.max_baud_index,
                ct::OPERATING_MODE => ct::OperatingMode::from_u8(v[0]).is_some(),
                ct::TORQUE_ENABLE => v[0] <= 1,
                ct::STATUS_RETURN_LEVEL => v[0] <= 2,
                ct::HOMING_OFFSET => {
                    i32::from_le_bytes([v[0], v[1], v[2], v[3]]).unsigned_abs()
                        <= ct::HOMING_OFFSET_MAX.unsigned_abs()
                }
                ct::CURRENT_LIMIT => u16::from_le_bytes([v[0], v[1]]) <= self.model.current_limit,
                // The e-Manual's ranges of the profile fields (values are u32: a "negative"
                // write is out of range too).
                ct::VELOCITY_LIMIT => {
                    u32::from_le_bytes([v[0], v[1], v[2], v[3]]) <= self.model.velocity_limit_max
                }
                ct::PROFILE_VELOCITY => {
                    u32::from_le_bytes([v[0], v[1], v[2], v[3]]) <= ct::PROFILE_MAX
                }
                ct::PROFILE_ACCELERATION => {
                    let max = if self.get_u8(ct::DRIVE_MODE) & ct::DRIVE_MODE_TIME_BASED != 0 {
                        ct::PROFILE_ACCELERATION_MAX_TIME_BASED
                    } else {
                        ct::PROFILE_MAX
                    };
                    u32::from_le_bytes([v[0], v[1], v[2], v[3]]) <= max
                }
                ct::GOAL_CURRENT => {
                    let lim = self.get_i16(ct::CURRENT_LIMIT).unsigned_abs();
                    i16::from_le_bytes([v[0], v[1]]).unsigned_abs() <= lim
                }
                ct::GOAL_POSITION if self.operating_mode() == 3 => {
                    let p = i32::from_le_bytes([v[0], v[1], v[2], v[3]]);
                    p >= self.get_i32(ct::MIN_POSITION_LIMIT)
                        && p <= self.get_i32(ct::MAX_POSITION_LIMIT)
                }
                _ => true,
            };
            if !ok {
                return if fa == ct::GOAL_CURRENT || fa == ct::GOAL_POSITION {
                    DATA_LIMIT_ERROR
                } else {
                    DATA_RANGE_ERROR
                };
            }
            a = fa + fs;
        }
        StatusError(0)
    }

    /// Applies a Write of `data` at `addr` with the servo's access and range rules (through
    /// indirect addressing where `addr` is Indirect Data). Returns the status error (0 =
    /// accepted); a refused write changes nothing.
    pub fn write(&mut self, addr: u16, data: &[u8]) -> StatusError {
        let e = self.check_write(addr, data);
        if e.0 != 0 {
            return e;
        }
        let mode_before = self.operating_mode();
        for (a, d) in self.resolve(addr, data) {
            self.put(a, &d);
        }
        if self.operating_mode() != mode_before {
            // Changing the mode resets Goal Current to the Current Limit and clears the profiles.
            let lim = self.get_i16(ct::CURRENT_LIMIT);
            self.put(ct::GOAL_CURRENT, &lim.to_le_bytes());
            self.put(ct::PROFILE_ACCELERATION, &[0; 4]);
            self.put(ct::PROFILE_VELOCITY, &[0; 4]);
        }
        StatusError(0)
    }

    /// Ping reply data: model number and firmware.
    pub fn ping_data(&self) -> [u8; 3] {
        let n = self.model.number.to_le_bytes();
        [n[0], n[1], self.model.firmware]
    }
}
