//! One emulated servo: its control table, its access rules and its motion.

use crate::control_table::{self as ct, ServoModel};
use crate::packet::StatusError;

/// Size of the emulated control table.
pub const TABLE_SIZE: usize = 256;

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

fn field_at(addr: u16) -> Option<(u16, u16, Access)> {
    FIELDS
        .iter()
        .copied()
        .find(|&(a, s, _)| addr >= a && addr < a + s)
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

/// One emulated servo.
#[derive(Debug, Clone)]
pub struct EmulatedServo {
    /// The model.
    pub model: ServoModel,
    /// What drives the shaft.
    pub shaft: Shaft,
    table: [u8; TABLE_SIZE],
    /// Whole turns subtracted so that the position after power-up lies in 0..4096.
    turn_base: Option<i64>,
    /// Position the servo holds itself (torque on in a position mode), ticks.
    driven: Option<f64>,
    last_t: f64,
    /// When `true` the servo does not answer (fault injection).
    pub silent: bool,
}

impl EmulatedServo {
    /// A servo with factory defaults, the given ID and baud index.
    pub fn new(model: ServoModel, id: u8, baud_index: u8, shaft: Shaft) -> Self {
        let mut s = Self {
            model,
            shaft,
            table: [0; TABLE_SIZE],
            turn_base: None,
            driven: None,
            last_t: 0.0,
            silent: false,
        };
        s.factory_reset(id, baud_index);
        s
    }

    fn factory_reset(&mut self, id: u8, baud_index: u8) {
        self.table = [0; TABLE_SIZE];
        let m = self.model;
        self.put(ct::MODEL_NUMBER, &m.number.to_le_bytes());
        self.put(ct::FIRMWARE, &[m.firmware]);
        self.put(ct::ID, &[id]);
        self.put(ct::BAUD, &[baud_index]);
        self.put(ct::RETURN_DELAY, &[250]);
        self.put(ct::OPERATING_MODE, &[3]);
        self.put(ct::TEMPERATURE_LIMIT, &[70]);
        self.put(ct::PWM_LIMIT, &885u16.to_le_bytes());
        self.put(ct::CURRENT_LIMIT, &m.current_limit.to_le_bytes());
        self.put(ct::VELOCITY_LIMIT, &445i32.to_le_bytes());
        self.put(ct::MAX_POSITION_LIMIT, &4095i32.to_le_bytes());
        self.put(ct::MIN_POSITION_LIMIT, &0i32.to_le_bytes());
        self.put(ct::SHUTDOWN, &[0x34]);
        self.put(ct::STATUS_RETURN_LEVEL, &[2]);
        self.put(ct::GOAL_CURRENT, &m.current_limit.to_le_bytes());
        self.put(ct::PRESENT_INPUT_VOLTAGE, &m.voltage_dv.to_le_bytes());
        self.put(ct::PRESENT_TEMPERATURE, &[31]);
        self.put(84, &400u16.to_le_bytes());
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

    fn get_i16(&self, addr: u16) -> i16 {
        let a = addr as usize;
        i16::from_le_bytes([self.table[a], self.table[a + 1]])
    }

    fn get_i32(&self, addr: u16) -> i32 {
        let a = addr as usize;
        i32::from_le_bytes([
            self.table[a],
            self.table[a + 1],
            self.table[a + 2],
            self.table[a + 3],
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

    /// Sets the return delay, in the register's 2 µs units.
    pub fn set_return_delay_units(&mut self, units: u8) {
        self.put(ct::RETURN_DELAY, &[units]);
    }

    /// Simulates a power cycle: RAM cleared to defaults, the position restarts within one turn.
    pub fn power_cycle(&mut self) {
        let keep: Vec<u8> = self.table[..64].to_vec();
        let id = self.id();
        let baud = self.baud_index();
        self.factory_reset(id, baud);
        self.table[..64].copy_from_slice(&keep);
        self.put(
            ct::GOAL_CURRENT,
            &self.get_i16(ct::CURRENT_LIMIT).to_le_bytes(),
        );
        self.turn_base = None;
        self.driven = None;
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

    /// Updates the present-value fields for time `t` (s) and the operator's arm state.
    pub fn refresh(&mut self, t: f64, frame: &super::motion::ArmFrame) {
        let (human, human_rate) = self.shaft_ticks(frame);
        let dt = (t - self.last_t).max(0.0);
        self.last_t = t;
        let mode = self.operating_mode();
        let position_mode = matches!(mode, 3..=5);
        let (ticks, rate) = if self.torque_on() && position_mode {
            // The servo holds/moves its own shaft towards Goal Position (first order, 30 ms).
            let goal = f64::from(self.get_i32(ct::GOAL_POSITION))
                + self.turn_base.unwrap_or(0) as f64 * 4096.0
                - f64::from(self.get_i32(ct::HOMING_OFFSET));
            let now = self.driven.unwrap_or(human);
            let a = 1.0 - (-dt / 0.03).exp();
            let next = now + a * (goal - now);
            self.driven = Some(next);
            (next, if dt > 0.0 { (next - now) / dt } else { 0.0 })
        } else {
            self.driven = None;
            (human, human_rate)
        };
        let base = *self
            .turn_base
            .get_or_insert_with(|| (ticks / 4096.0).floor() as i64);
        let mut pos = ticks - base as f64 * 4096.0;
        if self.get_u8(ct::DRIVE_MODE) & 1 != 0 {
            pos = -pos;
        }
        let pos = (pos.round() as i64 + i64::from(self.get_i32(ct::HOMING_OFFSET)))
            .clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32;
        self.put(ct::PRESENT_POSITION, &pos.to_le_bytes());
        let vel_units =
            rate * (std::f64::consts::PI / 2048.0) * 60.0 / (0.229 * 2.0 * std::f64::consts::PI);
        let vel = vel_units.round().clamp(-1e6, 1e6) as i32;
        self.put(ct::PRESENT_VELOCITY, &vel.to_le_bytes());
        let current: i16 = if self.torque_on() && mode == 0 {
            self.goal_current()
        } else {
            0
        };
        self.put(ct::PRESENT_CURRENT, &current.to_le_bytes());
        self.put(ct::MOVING, &[u8::from(vel.abs() > 1)]);
        let tick = ((t * 1000.0) as u64 % 32768) as u16;
        self.put(ct::REALTIME_TICK, &tick.to_le_bytes());
    }

    /// Reads `len` bytes at `addr`.
    pub fn read(&self, addr: u16, len: u16) -> Result<&[u8], StatusError> {
        let a = addr as usize;
        self.table.get(a..a + len as usize).ok_or(StatusError(0x07))
    }

    /// Applies a Write of `data` at `addr` with the servo's access and range rules.
    /// Returns the status error (0 = accepted).
    pub fn write(&mut self, addr: u16, data: &[u8]) -> StatusError {
        if data.is_empty() {
            return StatusError(0x05);
        }
        let end = addr as usize + data.len();
        if end > TABLE_SIZE {
            return StatusError(0x07);
        }
        // Every byte must belong to a writable field, and fields must be written whole.
        let mut a = addr;
        while (a as usize) < end {
            let Some((fa, fs, acc)) = field_at(a) else {
                return StatusError(0x07);
            };
            if acc == Access::R {
                return StatusError(0x07);
            }
            if fa < addr || (fa + fs) as usize > end {
                return StatusError(0x05);
            }
            if fa < ct::TORQUE_ENABLE && self.torque_on() {
                return StatusError(0x07);
            }
            a = fa + fs;
        }
        // Range checks of the fields that have them.
        let mut a = addr;
        while (a as usize) < end {
            let Some((fa, fs, _)) = field_at(a) else {
                break;
            };
            let off = (fa - addr) as usize;
            let v = &data[off..off + fs as usize];
            let ok = match fa {
                ct::ID => v[0] <= crate::packet::MAX_ID,
                ct::BAUD => v[0] <= self.model.max_baud_index,
                ct::OPERATING_MODE => ct::OperatingMode::from_u8(v[0]).is_some(),
                ct::TORQUE_ENABLE => v[0] <= 1,
                ct::STATUS_RETURN_LEVEL => v[0] <= 2,
                ct::CURRENT_LIMIT => u16::from_le_bytes([v[0], v[1]]) <= self.model.current_limit,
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
                return StatusError(if fa == ct::GOAL_CURRENT || fa == ct::GOAL_POSITION {
                    0x06
                } else {
                    0x04
                });
            }
            a = fa + fs;
        }
        let mode_before = self.operating_mode();
        self.put(addr, data);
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
