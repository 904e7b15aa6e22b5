//! A compact simulated xArm-7 behind the emulator: joint integrator with the real speed limits,
//! position limits, motion states and modes, error codes on faults, gravity torques, and the
//! xArm Gripper on the tool RS485 bus.
//!
//! Emulator policies that are not vendor figures are named constants here (servo step limit,
//! torque constant, gripper speed scale).

// Joint loops index several per-joint arrays at once; iterators would obscure that.
#![allow(clippy::needless_range_loop)]

use crate::codec::codes::{ERR_JOINT_LIMIT, ERR_SPEED_LIMIT};
use crate::codec::gripper;
use crate::codec::{RtuFrame, StatusByte};
use std::f64::consts::PI;

pub use crate::codec::codes::{
    MODE_JOINT_VELOCITY, MODE_POSITION, MODE_SERVO, STATE_MOVING, STATE_NOT_READY, STATE_PAUSED,
    STATE_SLEEPING, STATE_STOPPED,
};

/// Emulator policy: a servo target farther than this from the current joint angle is a fault
/// (error 24, speed limit), since reaching it within one servo period would exceed the joint
/// speed limit by far.
pub const MAX_SERVO_STEP_RAD: f64 = 0.35;

/// Mode 5: Cartesian velocity control (`vc_set_cartesian_velocity`).
pub const MODE_CARTESIAN_VELOCITY: u8 = 5;
/// Mode 6: joint online planning (a new joint target replaces the one in progress).
pub const MODE_JOINT_ONLINE: u8 = 6;
/// Mode 7: Cartesian online planning (a new Cartesian target replaces the one in progress).
pub const MODE_CARTESIAN_ONLINE: u8 = 7;

/// Mode 2: joint teaching (manual mode): the joints are gravity-compensated and follow the
/// operator's hand; the emulator has no hand, so the arm holds still.
pub const MODE_TEACH: u8 = 2;
/// Mode 11: the controller plays back a trajectory (`playback_trajectory`); the report shows
/// it while the trajectory runs and the SDK waits for it.
pub const MODE_PLAYBACK: u8 = 11;

/// `true` for the modes whose moves the controller plans: 0, the online modes 6 and 7, and
/// trajectory playback (11).
pub fn is_position_mode(mode: u8) -> bool {
    matches!(
        mode,
        MODE_POSITION | MODE_JOINT_ONLINE | MODE_CARTESIAN_ONLINE | MODE_PLAYBACK
    )
}

/// Emulator convention for reported currents: `i = tau / TORQUE_CONSTANT` (N·m per A at the
/// joint). Not a vendor figure.
pub const TORQUE_CONSTANT: f64 = 5.0;

/// Emulator convention: gripper pulses per second per r/min of `speed`.
pub const GRIPPER_PULSES_PER_S_PER_RPM: f64 = 0.3;

/// Kinematics and gravity of the simulated arm.
pub trait ArmModel: Send {
    /// Writes the gravity torque at `q` (N·m) into `tau` and the TCP pose (x, y, z mm; roll,
    /// pitch, yaw rad, as the controller reports it) into `tcp`.
    fn evaluate(&mut self, q: &[f64; 7], tau: &mut [f64; 7], tcp: &mut [f64; 6]);

    /// Sets the controller's TCP offset (x, y, z mm; roll, pitch, yaw rad in the flange frame),
    /// which moves the reported pose, and the TCP load (mass kg; centre of mass x, y, z mm in
    /// the flange frame), which joins the gravity torques. A model without kinematics ignores
    /// both.
    fn set_tool(&mut self, _offset: &[f64; 6], _load: &[f64; 4]) {}
}

/// No gravity and no kinematics (all torques and the pose zero), for unit tests.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoGravity;

impl ArmModel for NoGravity {
    fn evaluate(&mut self, _q: &[f64; 7], tau: &mut [f64; 7], tcp: &mut [f64; 6]) {
        *tau = [0.0; 7];
        *tcp = [0.0; 6];
    }
}

/// The built-in xArm-7 model of `unibidex-model` (flange tip, gravity by RNEA).
#[derive(Debug, Clone)]
pub struct Xarm7Model {
    opts: unibidex_model::Xarm7Options,
    model: unibidex_model::Model,
    data: unibidex_model::Data<7>,
    tool: nalgebra::Isometry3<f64>,
}

impl Xarm7Model {
    /// The model of `Model::xarm7` with `opts`.
    pub fn new(opts: &unibidex_model::Xarm7Options) -> Result<Self, unibidex_model::ModelError> {
        let model = unibidex_model::Model::xarm7(opts);
        let data = unibidex_model::Data::<7>::new(&model)?;
        Ok(Self {
            opts: *opts,
            model,
            data,
            tool: nalgebra::Isometry3::identity(),
        })
    }
}

impl ArmModel for Xarm7Model {
    fn evaluate(&mut self, q: &[f64; 7], tau: &mut [f64; 7], tcp: &mut [f64; 6]) {
        let qv = unibidex_core::JointVec::from_column_slice(q);
        let g = unibidex_model::gravity_torque(&self.model, &mut self.data, &qv);
        for i in 0..7 {
            tau[i] = g[i];
        }
        *tcp = super::kinematics::pose_of(&(self.data.tip * self.tool));
    }

    fn set_tool(&mut self, offset: &[f64; 6], load: &[f64; 4]) {
        self.tool = super::kinematics::iso_of(offset);
        let base = unibidex_model::Model::xarm7(&self.opts);
        let model = if load[0] > 0.0 {
            let payload = unibidex_model::Inertia {
                mass: load[0],
                com: nalgebra::Vector3::new(load[1], load[2], load[3]) / 1000.0,
                inertia: nalgebra::Matrix3::zeros(),
            };
            match base.clone().with_payload("tcp_load", &payload) {
                Ok(m) => m,
                Err(e) => {
                    tracing::warn!(error = %e, "emulator: TCP load not applied");
                    base
                }
            }
        } else {
            base
        };
        match unibidex_model::Data::<7>::new(&model) {
            Ok(data) => {
                self.model = model;
                self.data = data;
            }
            Err(e) => tracing::warn!(error = %e, "emulator: TCP load not applied"),
        }
    }
}

/// Limits and start-up configuration of the simulated arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimArmConfig {
    /// Lower joint limits, rad.
    pub lower: [f64; 7],
    /// Upper joint limits, rad.
    pub upper: [f64; 7],
    /// Joint speed limit, rad/s (servo mode runs at 180°/s).
    pub max_speed: [f64; 7],
    /// Joint acceleration limit in velocity mode and when stopping, rad/s².
    pub max_acc: [f64; 7],
    /// Viscous joint damping for the reported torque, N·m·s/rad.
    pub damping: [f64; 7],
    /// Joint angles at power-on, rad.
    pub initial_q: [f64; 7],
    /// An xArm Gripper is mounted on the tool RS485 bus. Without one, tool-bus requests time
    /// out on the controller and raise error 19 (end-effector communication).
    pub gripper: bool,
}

impl Default for SimArmConfig {
    /// The xArm-7 of the humble URDF (type 7, J4 −11°…225°).
    fn default() -> Self {
        let tau = 2.0 * PI;
        Self {
            lower: [-tau, -2.059, -tau, -0.19198, -tau, -1.69297, -tau],
            upper: [tau, 2.0944, tau, 3.927, tau, PI, tau],
            max_speed: [PI; 7],
            max_acc: [20.0; 7],
            damping: [10.0, 10.0, 5.0, 5.0, 5.0, 2.0, 2.0],
            initial_q: [0.0, -0.5, 0.0, 0.7, 0.0, 1.2, 0.0],
            gripper: true,
        }
    }
}

/// The simulated xArm Gripper (Modbus slave 8 on tool RS485).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimGripper {
    /// Enabled.
    pub enabled: bool,
    /// Mode register.
    pub mode: u16,
    /// Speed register, r/min.
    pub speed: u16,
    /// Target position, pulses.
    pub target: i32,
    /// Current position, pulses.
    pub position: f64,
    /// Error code register.
    pub error: u16,
}

impl Default for SimGripper {
    fn default() -> Self {
        Self {
            enabled: false,
            mode: 0,
            speed: 1500,
            target: gripper::OPEN_PULSES,
            position: f64::from(gripper::OPEN_PULSES),
            error: 0,
        }
    }
}

impl SimGripper {
    fn step(&mut self, dt: f64) {
        if !self.enabled {
            return;
        }
        let v = f64::from(self.speed) * GRIPPER_PULSES_PER_S_PER_RPM;
        let e = f64::from(self.target) - self.position;
        let step = (v * dt).min(e.abs());
        self.position += step * e.signum();
    }

    fn read_reg(&self, addr: u16) -> Option<u16> {
        let pos = self.position.round() as i32;
        let t = self.target;
        Some(match addr {
            gripper::REG_ENABLE => u16::from(self.enabled),
            gripper::REG_MODE => self.mode,
            gripper::REG_SPEED => self.speed,
            gripper::REG_ERROR => self.error,
            a if a == gripper::REG_TARGET_POS => (t >> 16) as u16,
            a if a == gripper::REG_TARGET_POS + 1 => t as u16,
            a if a == gripper::REG_CURRENT_POS => (pos >> 16) as u16,
            a if a == gripper::REG_CURRENT_POS + 1 => pos as u16,
            _ => return None,
        })
    }

    fn write_reg(&mut self, addr: u16, v: u16, hi: &mut u16) -> bool {
        match addr {
            gripper::REG_ENABLE => self.enabled = v != 0,
            gripper::REG_MODE => self.mode = v,
            gripper::REG_SPEED => self.speed = v,
            gripper::REG_RESET_ERROR => self.error = 0,
            a if a == gripper::REG_TARGET_POS => *hi = v,
            a if a == gripper::REG_TARGET_POS + 1 => {
                self.target = ((u32::from(*hi) << 16) | u32::from(v)) as i32;
            }
            _ => return false,
        }
        true
    }

    /// Handles one Modbus-RTU request (without CRC); writes the reply (without CRC, with the
    /// host id first, as the controller relays it) into `out` and returns its length.
    pub fn handle_rtu(&mut self, req: &RtuFrame, out: &mut [u8; 80]) -> usize {
        let b = req.bytes();
        out[0] = req.host_id;
        if b.len() < 2 || b[0] != gripper::GRIPPER_SLAVE || req.host_id != gripper::HOST_TOOL_485 {
            // Nobody answers: the controller relays nothing but the host id.
            return 1;
        }
        let func = b[1];
        let exception = |code: u8, out: &mut [u8; 80]| {
            out[1] = gripper::GRIPPER_SLAVE;
            out[2] = func | 0x80;
            out[3] = code;
            4
        };
        match func {
            gripper::FN_READ if b.len() >= 6 => {
                let addr = u16::from_be_bytes([b[2], b[3]]);
                let count = u16::from_be_bytes([b[4], b[5]]);
                if count == 0 || count > 32 {
                    return exception(3, out);
                }
                out[1] = gripper::GRIPPER_SLAVE;
                out[2] = gripper::FN_READ;
                out[3] = (count * 2) as u8;
                for i in 0..count {
                    let Some(v) = self.read_reg(addr.wrapping_add(i)) else {
                        return exception(2, out);
                    };
                    let at = 4 + 2 * usize::from(i);
                    out[at..at + 2].copy_from_slice(&v.to_be_bytes());
                }
                4 + 2 * usize::from(count)
            }
            gripper::FN_WRITE_MULTI if b.len() >= 7 => {
                let addr = u16::from_be_bytes([b[2], b[3]]);
                let count = u16::from_be_bytes([b[4], b[5]]);
                let nbytes = usize::from(b[6]);
                if nbytes != 2 * usize::from(count) || b.len() < 7 + nbytes {
                    return exception(3, out);
                }
                let mut hi = 0u16;
                for i in 0..count {
                    let at = 7 + 2 * usize::from(i);
                    let v = u16::from_be_bytes([b[at], b[at + 1]]);
                    if !self.write_reg(addr.wrapping_add(i), v, &mut hi) {
                        return exception(2, out);
                    }
                }
                out[1] = gripper::GRIPPER_SLAVE;
                out[2] = gripper::FN_WRITE_MULTI;
                out[3..7].copy_from_slice(&b[2..6]);
                7
            }
            _ => exception(1, out),
        }
    }
}

/// Why a motion command was not accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The arm is not ready (disabled, stopped, or in another mode); the command is ignored.
    NotReady,
    /// The command raised a controller error with this code.
    Fault(u8),
}

/// A point-in-time copy of the simulated arm.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmSnapshot {
    /// Simulated time since power-on, s.
    pub time: f64,
    /// Joint angles, rad.
    pub q: [f64; 7],
    /// Joint velocities, rad/s.
    pub dq: [f64; 7],
    /// Joint torques, N·m (gravity + damping).
    pub tau: [f64; 7],
    /// TCP pose: x, y, z mm; roll, pitch, yaw rad.
    pub tcp: [f64; 6],
    /// Motion state.
    pub state: u8,
    /// Mode.
    pub mode: u8,
    /// Error code.
    pub error_code: u8,
    /// Warning code.
    pub warn_code: u8,
    /// Motors enabled (every joint's servo on).
    pub enabled: bool,
    /// Servo-on bit per joint (bit 0 = J1), the report's enable bits.
    pub servo_bits: u8,
    /// Brake-released bit per joint (bit 0 = J1), the report's brake bits.
    pub brake_bits: u8,
    /// Reporting currents instead of torques.
    pub report_current: bool,
    /// Number of queued commands (always 0: servo and velocity commands are not queued).
    pub cmdnum: u16,
    /// Gripper position, pulses.
    pub gripper_pulses: f64,
}

/// The seven joints' bits.
const ALL_JOINTS: u8 = 0x7f;

/// The joint bits of a servo id: 1–7 one joint, 8 all of them.
fn joint_bits(servo_id: u8) -> Option<u8> {
    match servo_id {
        1..=7 => Some(1 << (servo_id - 1)),
        8 => Some(ALL_JOINTS),
        _ => None,
    }
}

/// The simulated arm.
pub struct SimArm {
    cfg: SimArmConfig,
    model: Box<dyn ArmModel>,
    time: f64,
    q: [f64; 7],
    dq: [f64; 7],
    tau: [f64; 7],
    tcp: [f64; 6],
    servo_target: Option<[f64; 7]>,
    vel_cmd: [f64; 7],
    vel_deadline: Option<f64>,
    state: u8,
    mode: u8,
    enabled: bool,
    servo_bits: u8,
    brake_bits: u8,
    error_code: u8,
    warn_code: u8,
    report_current: bool,
    tcp_offset: [f64; 6],
    tcp_load: [f64; 4],
    /// The gripper on the tool RS485 bus.
    pub gripper: SimGripper,
}

impl std::fmt::Debug for SimArm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimArm")
            .field("q", &self.q)
            .field("state", &self.state)
            .field("mode", &self.mode)
            .field("error_code", &self.error_code)
            .finish_non_exhaustive()
    }
}

impl SimArm {
    /// A powered-on arm: motors disabled (state 5, not ready), mode 0, at `cfg.initial_q`.
    pub fn new(cfg: SimArmConfig, model: Box<dyn ArmModel>) -> Self {
        let mut arm = Self {
            cfg,
            model,
            time: 0.0,
            q: cfg.initial_q,
            dq: [0.0; 7],
            tau: [0.0; 7],
            tcp: [0.0; 6],
            servo_target: None,
            vel_cmd: [0.0; 7],
            vel_deadline: None,
            state: STATE_NOT_READY,
            mode: MODE_POSITION,
            enabled: false,
            servo_bits: 0,
            brake_bits: 0,
            error_code: 0,
            warn_code: 0,
            report_current: false,
            tcp_offset: [0.0; 6],
            tcp_load: [0.0; 4],
            gripper: SimGripper::default(),
        };
        arm.update_torque();
        arm
    }

    /// The configuration.
    pub fn config(&self) -> &SimArmConfig {
        &self.cfg
    }

    /// `true` when motion commands are accepted (enabled, no error, state 1 or 2).
    pub fn ready(&self) -> bool {
        self.enabled && self.error_code == 0 && matches!(self.state, STATE_MOVING | STATE_SLEEPING)
    }

    /// The status byte every reply carries.
    pub fn status(&self) -> StatusByte {
        let mut s = 0;
        if self.error_code != 0 {
            s |= StatusByte::ERROR;
        }
        if self.warn_code != 0 {
            s |= StatusByte::WARNING;
        }
        if !self.ready() {
            s |= StatusByte::NOT_READY;
        }
        StatusByte(s)
    }

    /// Motion state as `get_state` reports it.
    pub fn state(&self) -> u8 {
        self.state
    }

    /// A copy of everything observable.
    pub fn snapshot(&self) -> ArmSnapshot {
        ArmSnapshot {
            time: self.time,
            q: self.q,
            dq: self.dq,
            tau: self.tau,
            tcp: self.tcp,
            state: self.state,
            mode: self.mode,
            error_code: self.error_code,
            warn_code: self.warn_code,
            enabled: self.enabled,
            servo_bits: self.servo_bits,
            brake_bits: self.brake_bits,
            report_current: self.report_current,
            cmdnum: 0,
            gripper_pulses: self.gripper.position,
        }
    }

    /// Joint torques (or currents, when reporting currents) as the controller reports them.
    pub fn reported_effort(&self) -> [f64; 7] {
        if self.report_current {
            self.tau.map(|t| t / TORQUE_CONSTANT)
        } else {
            self.tau
        }
    }

    fn halt(&mut self) {
        self.servo_target = None;
        self.vel_cmd = [0.0; 7];
        self.vel_deadline = None;
    }

    /// Raises a controller error: the arm stops and waits for `clean_error` + `set_state(0)`.
    pub fn raise_error(&mut self, code: u8) {
        tracing::warn!(code, "emulated arm fault");
        self.error_code = code;
        self.state = STATE_STOPPED;
        self.halt();
    }

    /// Raises a controller warning (the arm keeps going).
    pub fn raise_warning(&mut self, code: u8) {
        self.warn_code = code;
    }

    /// `motion_enable(enable)` for all joints (`servo_id` 8) or one (1–7). A joint's servo on
    /// releases its brake; off engages it. The arm is enabled (and can be made ready) when all
    /// seven servos are on; turning any off stops it (state 5, not ready).
    pub fn motion_enable(&mut self, servo_id: u8, enable: bool) {
        let Some(bits) = joint_bits(servo_id) else {
            self.raise_warning(crate::codec::codes::WARN_PARAM);
            return;
        };
        if enable {
            self.servo_bits |= bits;
            self.brake_bits |= bits;
        } else {
            self.servo_bits &= !bits;
            self.brake_bits &= !bits;
        }
        self.update_enabled();
    }

    /// `set_brake(servo_id, release)` (`set_servo_detach` sends release = 1): releasing a
    /// joint's brake turns its servo off, so the joint is free to be moved by hand (the arm
    /// stops, state 5); engaging it (0) holds a joint whose servo is off. Emulator policy: a
    /// free joint holds its angle (the emulator has neither a hand nor a sagging load).
    pub fn set_brake(&mut self, servo_id: u8, release: bool) {
        let Some(bits) = joint_bits(servo_id) else {
            self.raise_warning(crate::codec::codes::WARN_PARAM);
            return;
        };
        if release {
            self.servo_bits &= !bits;
            self.brake_bits |= bits;
        } else {
            self.brake_bits &= !(bits & !self.servo_bits);
        }
        self.update_enabled();
    }

    fn update_enabled(&mut self) {
        self.enabled = self.servo_bits == ALL_JOINTS;
        self.halt();
        self.state = if self.enabled {
            STATE_STOPPED
        } else {
            STATE_NOT_READY
        };
    }

    /// `set_state(s)`.
    pub fn set_state(&mut self, s: u8) {
        match s {
            0 => {
                if self.enabled && self.error_code == 0 {
                    self.state = STATE_SLEEPING;
                }
            }
            3 => {
                if self.ready() {
                    self.state = STATE_PAUSED;
                    self.halt();
                }
            }
            4 | 6 => {
                self.halt();
                if self.enabled {
                    self.state = STATE_STOPPED;
                }
            }
            _ => self.raise_warning(crate::codec::codes::WARN_PARAM),
        }
    }

    /// `set_mode(m)`: takes effect at once; motion stops until `set_state(0)`.
    pub fn set_mode(&mut self, m: u8) {
        if (m > 7 && m != MODE_PLAYBACK) || m == 3 {
            self.raise_warning(crate::codec::codes::WARN_PARAM);
            return;
        }
        self.mode = m;
        self.halt();
        if self.enabled && self.state != STATE_NOT_READY {
            self.state = STATE_STOPPED;
        }
    }

    /// `clean_error()`: clears the code; the arm stays stopped until `set_state(0)`.
    pub fn clean_error(&mut self) {
        self.error_code = 0;
    }

    /// `clean_warn()`.
    pub fn clean_warn(&mut self) {
        self.warn_code = 0;
    }

    /// Relays a Modbus-RTU request to the tool RS485 bus; writes the relayed reply into `out`
    /// and returns its length.
    pub fn tool_rtu(&mut self, req: &RtuFrame, out: &mut [u8; 80]) -> usize {
        if self.cfg.gripper {
            self.gripper.handle_rtu(req, out)
        } else {
            self.raise_error(19);
            out[0] = req.host_id;
            1
        }
    }

    /// `set_tcp_offset` and `set_tcp_load`: the offset (x, y, z mm; roll, pitch, yaw rad, flange
    /// frame) moves the reported pose, the load (kg; centre of mass mm, flange frame) joins the
    /// gravity torques.
    pub fn set_tool(&mut self, offset: [f64; 6], load: [f64; 4]) {
        self.tcp_offset = offset;
        self.tcp_load = load;
        self.model.set_tool(&offset, &load);
        self.update_torque();
    }

    /// The TCP offset and the TCP load as last set.
    pub fn tool(&self) -> ([f64; 6], [f64; 4]) {
        (self.tcp_offset, self.tcp_load)
    }

    /// `set_report_tau_or_i(v)`.
    pub fn set_report_current(&mut self, current: bool) {
        self.report_current = current;
    }

    /// `set_servo_angle_j(q)`: mode 1 only.
    pub fn servo_j(&mut self, target: [f64; 7]) -> Result<(), Refusal> {
        if !self.ready() || self.mode != MODE_SERVO {
            return Err(Refusal::NotReady);
        }
        if target.iter().any(|v| !v.is_finite()) {
            self.raise_warning(crate::codec::codes::WARN_PARAM);
            return Err(Refusal::NotReady);
        }
        for i in 0..7 {
            if target[i] < self.cfg.lower[i] || target[i] > self.cfg.upper[i] {
                self.raise_error(ERR_JOINT_LIMIT);
                return Err(Refusal::Fault(ERR_JOINT_LIMIT));
            }
            if (target[i] - self.q[i]).abs() > MAX_SERVO_STEP_RAD {
                self.raise_error(ERR_SPEED_LIMIT);
                return Err(Refusal::Fault(ERR_SPEED_LIMIT));
            }
        }
        self.servo_target = Some(target);
        Ok(())
    }

    /// Mode 0 (and the online-planning modes 6 and 7): the point of a planned move for this
    /// instant. The emulator's motion
    /// planner supplies one per physics step (with speed and acceleration within the limits);
    /// the arm follows it like a servo target and reports state 1 (moving) while it does.
    pub fn track_planned(&mut self, q: [f64; 7]) -> Result<(), Refusal> {
        if !self.ready() || !is_position_mode(self.mode) {
            return Err(Refusal::NotReady);
        }
        if q.iter().any(|v| !v.is_finite()) {
            return Err(Refusal::NotReady);
        }
        self.servo_target = Some(q);
        self.state = STATE_MOVING;
        Ok(())
    }

    /// `vc_set_joint_velocity(dq, duration)`: mode 4 (and mode 5, where the controller turns
    /// the Cartesian velocity into joint rates every step); `duration` > 0 stops the arm that many
    /// seconds later unless a new command arrives; 0 or `None` runs until the next command.
    pub fn joint_velocity(&mut self, dq: [f64; 7], duration: Option<f64>) -> Result<(), Refusal> {
        if !self.ready() || !matches!(self.mode, MODE_JOINT_VELOCITY | MODE_CARTESIAN_VELOCITY) {
            return Err(Refusal::NotReady);
        }
        if dq.iter().any(|v| !v.is_finite()) {
            self.raise_warning(crate::codec::codes::WARN_PARAM);
            return Err(Refusal::NotReady);
        }
        for i in 0..7 {
            self.vel_cmd[i] = dq[i].clamp(-self.cfg.max_speed[i], self.cfg.max_speed[i]);
        }
        self.vel_deadline = match duration {
            Some(d) if d.is_finite() && d > 0.0 => Some(self.time + d),
            _ => None,
        };
        Ok(())
    }

    fn update_torque(&mut self) {
        let mut g = [0.0; 7];
        self.model.evaluate(&self.q, &mut g, &mut self.tcp);
        for (i, t) in self.tau.iter_mut().enumerate() {
            *t = g[i] + self.cfg.damping[i] * self.dq[i];
        }
    }

    /// Advances the arm by `dt` seconds.
    pub fn step(&mut self, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        self.time += dt;
        if let Some(deadline) = self.vel_deadline
            && self.time >= deadline
        {
            self.vel_cmd = [0.0; 7];
            self.vel_deadline = None;
        }
        let active = self.ready();
        let mut moving = false;
        for i in 0..7 {
            let vmax = self.cfg.max_speed[i];
            let amax = self.cfg.max_acc[i] * dt;
            let v = match (active, self.mode, self.servo_target) {
                (true, m, Some(t)) if m == MODE_SERVO || is_position_mode(m) => {
                    ((t[i] - self.q[i]) / dt).clamp(-vmax, vmax)
                }
                (true, MODE_JOINT_VELOCITY | MODE_CARTESIAN_VELOCITY, _) => {
                    let want = self.vel_cmd[i];
                    self.dq[i] + (want - self.dq[i]).clamp(-amax, amax)
                }
                // Stopping: decelerate at the acceleration limit.
                _ => self.dq[i] - self.dq[i].clamp(-amax, amax),
            };
            self.dq[i] = v;
            self.q[i] += v * dt;
            if v.abs() > 1e-9 {
                moving = true;
            }
        }
        for i in 0..7 {
            if self.q[i] < self.cfg.lower[i] || self.q[i] > self.cfg.upper[i] {
                self.q[i] = self.q[i].clamp(self.cfg.lower[i], self.cfg.upper[i]);
                self.dq = [0.0; 7];
                self.raise_error(ERR_JOINT_LIMIT);
                moving = false;
                break;
            }
        }
        if self.ready() {
            self.state = if moving { STATE_MOVING } else { STATE_SLEEPING };
        }
        self.gripper.step(dt);
        self.update_torque();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ready_arm(mode: u8) -> SimArm {
        let mut a = SimArm::new(SimArmConfig::default(), Box::new(NoGravity));
        a.motion_enable(8, true);
        a.set_mode(mode);
        a.set_state(0);
        assert!(a.ready());
        a
    }

    #[test]
    fn model_gives_gravity_and_the_zero_pose() {
        let cfg = SimArmConfig {
            initial_q: [0.0; 7],
            ..SimArmConfig::default()
        };
        let m = Xarm7Model::new(&Default::default()).unwrap();
        let a = SimArm::new(cfg, Box::new(m));
        let s = a.snapshot();
        assert!((s.tau[1] + 7.390).abs() < 1e-3, "{:?}", s.tau);
        assert!((s.tau[3] - 4.298).abs() < 1e-3);
        assert!((s.tcp[0] - 206.0).abs() < 0.1 && (s.tcp[2] - 120.5).abs() < 0.1);
        assert!((s.tcp[3].abs() - PI).abs() < 1e-3, "roll 180°: {:?}", s.tcp);
    }

    #[test]
    fn power_on_is_not_ready() {
        let a = SimArm::new(SimArmConfig::default(), Box::new(NoGravity));
        assert_eq!(a.state(), STATE_NOT_READY);
        assert!(a.status().not_ready());
    }

    #[test]
    fn velocity_mode_integrates_and_deadman_stops() {
        let mut a = ready_arm(MODE_JOINT_VELOCITY);
        let q0 = a.snapshot().q;
        a.joint_velocity([0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], Some(0.2))
            .unwrap();
        for _ in 0..500 {
            a.step(0.002);
        }
        let s = a.snapshot();
        // 0.2 s at 0.5 rad/s, minus the acceleration ramps (20 rad/s²).
        let moved = s.q[0] - q0[0];
        assert!((moved - 0.1).abs() < 0.01, "moved {moved}");
        assert_eq!(s.dq[0], 0.0);
        assert_eq!(s.state, STATE_SLEEPING);
    }

    #[test]
    fn servo_mode_tracks_at_speed_limit_and_faults_on_big_step() {
        let mut a = ready_arm(MODE_SERVO);
        let mut t = a.snapshot().q;
        t[1] += 0.3;
        a.servo_j(t).unwrap();
        a.step(0.05);
        // Capped at π rad/s.
        assert!((a.snapshot().q[1] - (t[1] - 0.3 + PI * 0.05)).abs() < 1e-9);
        for _ in 0..100 {
            a.step(0.002);
        }
        assert!((a.snapshot().q[1] - t[1]).abs() < 1e-9);
        let mut far = t;
        far[2] += 1.0;
        assert_eq!(a.servo_j(far), Err(Refusal::Fault(ERR_SPEED_LIMIT)));
        assert!(a.status().has_error());
        assert_eq!(a.state(), STATE_STOPPED);
        // Requires clean_error + set_state(0).
        a.clean_error();
        assert!(!a.ready());
        a.set_state(0);
        assert!(a.ready());
    }

    #[test]
    fn joint_limit_violation_is_error_23() {
        let mut a = ready_arm(MODE_SERVO);
        let mut t = a.snapshot().q;
        t[3] = -0.3;
        assert_eq!(a.servo_j(t), Err(Refusal::Fault(ERR_JOINT_LIMIT)));
        let mut a = ready_arm(MODE_JOINT_VELOCITY);
        a.joint_velocity([0.0, 0.0, 0.0, -PI, 0.0, 0.0, 0.0], None)
            .unwrap();
        for _ in 0..1000 {
            a.step(0.002);
        }
        let s = a.snapshot();
        assert_eq!(s.error_code, ERR_JOINT_LIMIT);
        assert!((s.q[3] - SimArmConfig::default().lower[3]).abs() < 1e-12);
    }

    #[test]
    fn gripper_rtu_write_and_read() {
        let mut g = SimGripper::default();
        let mut out = [0u8; 80];
        let n = g.handle_rtu(
            &gripper::write_u16(gripper::REG_ENABLE, 1).unwrap(),
            &mut out,
        );
        assert_eq!(&out[..n], &[9, 8, 0x10, 0x01, 0x00, 0x00, 0x01]);
        g.handle_rtu(
            &gripper::write_i32(gripper::REG_TARGET_POS, 500).unwrap(),
            &mut out,
        );
        assert_eq!(g.target, 500);
        g.position = 420.0;
        let n = g.handle_rtu(
            &gripper::read(gripper::REG_CURRENT_POS, 2).unwrap(),
            &mut out,
        );
        assert_eq!(&out[..n], &[9, 8, 3, 4, 0, 0, 1, 0xa4]);
        assert_eq!(gripper::decode_read_i32(&out[..n]), Ok(420));
    }
}
