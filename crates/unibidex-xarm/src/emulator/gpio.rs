//! Controller and tool GPIO as the SDK reads and writes them.
//!
//! Controller box (registers 131–139, 142, 144, 147): 16 digital inputs (CI0–CI7 in bits 0–7,
//! DI0–DI7 in bits 8–15), 16 digital outputs (CO0–CO7, DO0–DO7), two analog inputs and two
//! analog outputs (12 bits for 0–10 V), a function per digital input and output (255 or 0:
//! general purpose). Tool board (through `TGPIO_R16B`/`TGPIO_W16B`, register 143 and 145): the
//! digital inputs (0x0A14, 0x0A12), outputs (written at 0x0A15, read at 0x0A18; the SDK's
//! `ionum` k drives bit k of the output word) and the two analog inputs (0x0A16/0x0A17,
//! 12 bits for 0–3.3 V).
//!
//! Emulator policies (the vendor gives no figure; nothing is wired to the emulator): every
//! controller digital input reads 1 and every tool input 0 (what the SDK's own simulation mode
//! reports), the analog inputs read 0 V, and an input's function never fires. An output with a
//! function shows its state: 2 in motion, 11 has error, 12 has warning, 14 in teaching, 16 in
//! reduced mode, 17 enabled (1, 13, 15 and 18 read 0: no E-stop, collision or offline task).
//!
//! A write with the SDK's `sync` byte set (the default on firmware ≥ 2.4.101) waits in the
//! motion queue behind the moves before it; without it, or on an empty queue, it applies at
//! once. Delayed writes (142/143) apply that many seconds later; position writes (144, 145,
//! 147) are queued, and once they reach the front of the queue fire when the TCP comes within
//! the tolerance radius of their point (feedback type 4).

use super::controller::{ControllerState, Outcome, Refusal};
use super::feedback::{TRIGGER, Tag};
use super::motion::Queued;
use super::sim_arm::{MODE_TEACH, STATE_MOVING, SimArm};
use crate::codec::command::{ParamReader, ParamWriter};

const REG_CGPIO_GET_DIGIT: u8 = 131;
const REG_CGPIO_GET_ANALOG1: u8 = 132;
const REG_CGPIO_GET_ANALOG2: u8 = 133;
const REG_CGPIO_SET_DIGIT: u8 = 134;
const REG_CGPIO_SET_ANALOG1: u8 = 135;
const REG_CGPIO_SET_ANALOG2: u8 = 136;
const REG_CGPIO_SET_IN_FUN: u8 = 137;
const REG_CGPIO_SET_OUT_FUN: u8 = 138;
const REG_CGPIO_GET_STATE: u8 = 139;
const REG_DELAYED_CGPIO_SET: u8 = 142;
const REG_DELAYED_TGPIO_SET: u8 = 143;
const REG_POSITION_CGPIO_SET: u8 = 144;
const REG_POSITION_TGPIO_SET: u8 = 145;
const REG_POSITION_CGPIO_SET_ANALOG: u8 = 147;

/// Tool board: digital inputs TI0, TI1 (and bits 2, 3 as the SDK reads them).
pub const TOOL_DIGITAL_IN: u16 = 0x0A14;
/// Tool board: digital output register (mask in the high byte, levels in the low byte).
pub const TOOL_DIGITAL_OUT: u16 = 0x0A15;
/// Tool board: analog input 1.
pub const TOOL_ANALOG_IN1: u16 = 0x0A16;
/// Tool board: analog input 2.
pub const TOOL_ANALOG_IN2: u16 = 0x0A17;
/// Tool board: the output levels.
pub const TOOL_DIGITAL_OUT_STATE: u16 = 0x0A18;
/// Tool board: digital input TI2 (bit 0).
pub const TOOL_DIGITAL_IN2: u16 = 0x0A12;

/// Largest 12-bit analog value.
const ANALOG_MAX: u16 = 4095;

/// Delayed writes and armed position triggers kept at most (an emulator policy: the length of
/// the motion queue). A delayed write beyond it is refused (warning 11, cache full); an armed
/// trigger beyond it drops the oldest.
pub const PENDING_CAPACITY: usize = 1024;

/// An output change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// Controller digital outputs: bits of `mask` take their level in `value`.
    Controller {
        /// Outputs changed (CO0–CO7 bits 0–7, DO0–DO7 bits 8–15).
        mask: u16,
        /// Their levels.
        value: u16,
    },
    /// A controller analog output (0 or 1), 12-bit value.
    Analog {
        /// Channel.
        ch: usize,
        /// 0–4095 for 0–10 V.
        raw: u16,
    },
    /// Tool digital outputs: bits of `mask` take their level in `value`.
    Tool {
        /// Outputs changed.
        mask: u16,
        /// Their levels.
        value: u16,
    },
}

/// A position-triggered output: fires when the TCP is within `tol` mm of `xyz` (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trigger {
    /// What it sets.
    pub output: Output,
    /// The point, base frame, mm.
    pub xyz: [f64; 3],
    /// Tolerance radius, mm.
    pub tol: f64,
}

/// A GPIO command queued with the moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Set outputs when it reaches the front.
    Set(Output),
    /// Arm a position trigger when it reaches the front.
    Arm(Trigger),
}

/// The GPIO state of the controller box and the tool board.
#[derive(Debug, Clone, PartialEq)]
pub struct Gpio {
    /// Controller digital input levels.
    pub inputs: u16,
    /// Controller digital output levels (general-purpose outputs).
    pub outputs: u16,
    /// Controller analog inputs, 12 bits.
    pub analog_in: [u16; 2],
    /// Controller analog outputs, 12 bits.
    pub analog_out: [u16; 2],
    /// Function of each digital input.
    pub in_fun: [u8; 16],
    /// Function of each digital output.
    pub out_fun: [u8; 16],
    /// Tool digital input levels.
    pub tool_inputs: u16,
    /// Tool digital output levels.
    pub tool_outputs: u16,
    /// Tool analog inputs, 12 bits.
    pub tool_analog_in: [u16; 2],
    /// Delayed writes: when (arm time, s) and what.
    timers: Vec<(f64, Output)>,
    /// Position triggers waiting for the TCP.
    armed: Vec<(Trigger, Option<Tag>)>,
}

impl Default for Gpio {
    fn default() -> Self {
        Self {
            inputs: 0xFFFF,
            outputs: 0,
            analog_in: [0; 2],
            analog_out: [0; 2],
            in_fun: [255; 16],
            out_fun: [255; 16],
            tool_inputs: 0,
            tool_outputs: 0,
            tool_analog_in: [0; 2],
            timers: Vec::new(),
            armed: Vec::new(),
        }
    }
}

impl Gpio {
    /// Applies an output change.
    pub fn apply(&mut self, o: Output) {
        match o {
            Output::Controller { mask, value } => {
                self.outputs = (self.outputs & !mask) | (value & mask);
            }
            Output::Analog { ch, raw } => {
                if let Some(v) = self.analog_out.get_mut(ch) {
                    *v = raw;
                }
            }
            Output::Tool { mask, value } => {
                self.tool_outputs = (self.tool_outputs & !mask) | (value & mask);
            }
        }
    }

    /// The controller's digital output levels, functional outputs showing their state.
    pub fn output_levels(&self, arm: &SimArm, reduced: bool) -> u16 {
        let s = arm.snapshot();
        let mut out = 0u16;
        for (i, &f) in self.out_fun.iter().enumerate() {
            let on = match f {
                0 | 255 => self.outputs >> i & 1 == 1,
                2 => s.state == STATE_MOVING,
                11 => s.error_code != 0,
                12 => s.warn_code != 0,
                14 => s.mode == MODE_TEACH,
                16 => reduced,
                17 => s.enabled,
                _ => false,
            };
            out |= u16::from(on) << i;
        }
        out
    }

    /// Arms a position trigger.
    pub fn arm(&mut self, t: Trigger, tag: Option<Tag>) {
        if self.armed.len() >= PENDING_CAPACITY {
            tracing::warn!("emulator: too many armed position triggers; the oldest is dropped");
            self.armed.remove(0);
        }
        self.armed.push((t, tag));
    }

    /// Drops the armed triggers (the queue was cleared).
    pub fn disarm(&mut self) {
        self.armed.clear();
    }

    /// Runs the delayed writes that are due at `time` (s) and the triggers whose point the TCP
    /// `tcp_mm` is near; returns the tags of the triggers that fired.
    pub fn step(&mut self, time: f64, tcp_mm: [f64; 3]) -> Vec<Tag> {
        let mut due = Vec::new();
        self.timers.retain(|&(t, o)| {
            if t <= time {
                due.push(o);
                false
            } else {
                true
            }
        });
        let mut fired = Vec::new();
        self.armed.retain(|(t, tag)| {
            let d = (0..3)
                .map(|i| (tcp_mm[i] - t.xyz[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            if d <= t.tol {
                due.push(t.output);
                fired.extend(*tag);
                false
            } else {
                true
            }
        });
        for o in due {
            self.apply(o);
        }
        fired
    }
}

/// `true` for the GPIO registers this module answers.
pub(super) fn handles(reg: u8) -> bool {
    matches!(
        reg,
        REG_CGPIO_GET_DIGIT
            ..=REG_CGPIO_GET_STATE
                | REG_DELAYED_CGPIO_SET
                | REG_DELAYED_TGPIO_SET
                | REG_POSITION_CGPIO_SET
                | REG_POSITION_TGPIO_SET
                | REG_POSITION_CGPIO_SET_ANALOG
    )
}

/// `true` for a tool-board address this module answers through `TGPIO_R16B`/`TGPIO_W16B`.
pub(super) fn handles_tool(addr: u16, write: bool) -> bool {
    if write {
        addr == TOOL_DIGITAL_OUT
    } else {
        matches!(
            addr,
            TOOL_DIGITAL_IN
                | TOOL_DIGITAL_IN2
                | TOOL_ANALOG_IN1
                | TOOL_ANALOG_IN2
                | TOOL_DIGITAL_OUT_STATE
        )
    }
}

/// A digital write of the SDK: the mask in the high byte, the levels in the low byte.
fn masked(word: u16) -> (u16, u16) {
    let mask = word >> 8;
    (mask, word & mask)
}

/// An output change, at once or queued behind the moves (`sync`).
fn set(ctl: &mut ControllerState, o: Output, sync: bool) -> Outcome {
    if sync && ctl.planner.busy() {
        if !ctl
            .planner
            .push_queued(Queued::Action(Action::Set(o)), None)
        {
            return Outcome::Refused(Refusal::QueueFull);
        }
    } else {
        ctl.gpio.apply(o);
    }
    Outcome::Done
}

/// The optional trailing `sync` byte (absent: at once, as firmware before 2.4.101 did).
fn sync_flag(r: &mut ParamReader<'_>) -> Result<bool, Refusal> {
    if r.remaining() == 0 {
        return Ok(false);
    }
    match r.u8() {
        Ok(0) => Ok(false),
        Ok(1) => Ok(true),
        _ => Err(Refusal::BadParameters),
    }
}

fn finite_f32(r: &mut ParamReader<'_>) -> Result<f64, Refusal> {
    match r.f32() {
        Ok(v) if v.is_finite() => Ok(f64::from(v)),
        _ => Err(Refusal::BadParameters),
    }
}

fn bit(ionum: u8, max: u8) -> Result<u16, Refusal> {
    if ionum < max {
        Ok(1 << ionum)
    } else {
        Err(Refusal::BadParameters)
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

fn answer(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    reg: u8,
    params: &[u8],
    w: &mut ParamWriter<'_>,
) -> Result<Outcome, Refusal> {
    let mut r = ParamReader::new(params);
    let bad = |_| Refusal::BadParameters;
    match reg {
        REG_CGPIO_GET_DIGIT => {
            w.u16_be(ctl.gpio.inputs);
        }
        REG_CGPIO_GET_ANALOG1 | REG_CGPIO_GET_ANALOG2 => {
            w.u16_be(ctl.gpio.analog_in[usize::from(reg - REG_CGPIO_GET_ANALOG1)]);
        }
        REG_CGPIO_SET_DIGIT => {
            let co = r.u16_be().map_err(bad)?;
            let dout = if r.remaining() >= 2 {
                r.u16_be().map_err(bad)?
            } else {
                0
            };
            let sync = sync_flag(&mut r)?;
            let (m0, v0) = masked(co);
            let (m1, v1) = masked(dout);
            let o = Output::Controller {
                mask: m0 | m1 << 8,
                value: v0 | v1 << 8,
            };
            return Ok(set(ctl, o, sync));
        }
        REG_CGPIO_SET_ANALOG1 | REG_CGPIO_SET_ANALOG2 => {
            let raw = r.u16_be().map_err(bad)?;
            let sync = sync_flag(&mut r)?;
            if raw > ANALOG_MAX {
                return Err(Refusal::BadParameters);
            }
            let ch = usize::from(reg - REG_CGPIO_SET_ANALOG1);
            return Ok(set(ctl, Output::Analog { ch, raw }, sync));
        }
        REG_CGPIO_SET_IN_FUN | REG_CGPIO_SET_OUT_FUN => {
            let (num, fun) = (r.u8().map_err(bad)?, r.u8().map_err(bad)?);
            let known = if reg == REG_CGPIO_SET_IN_FUN {
                matches!(fun, 0..=2 | 11..=14 | 255)
            } else {
                matches!(fun, 0..=2 | 11..=18 | 255)
            };
            if num >= 16 || !known {
                return Err(Refusal::BadParameters);
            }
            let table = if reg == REG_CGPIO_SET_IN_FUN {
                &mut ctl.gpio.in_fun
            } else {
                &mut ctl.gpio.out_fun
            };
            table[usize::from(num)] = fun;
        }
        REG_CGPIO_GET_STATE => {
            // State and error of the GPIO module, the input and output words (functional
            // and configurable: the same levels here), analog in and out, then the functions
            // of CI/CO 0–7 and of DI/DO 0–7 (50 bytes, as a 16-channel box answers).
            let g = &ctl.gpio;
            let out = g.output_levels(arm, ctl.reduced.on);
            w.u8(0).u8(0);
            for v in [
                g.inputs,
                g.inputs,
                out,
                out,
                g.analog_in[0],
                g.analog_in[1],
                g.analog_out[0],
                g.analog_out[1],
            ] {
                w.u16_be(v);
            }
            w.bytes(&g.in_fun[..8]).bytes(&g.out_fun[..8]);
            w.bytes(&g.in_fun[8..]).bytes(&g.out_fun[8..]);
        }
        REG_DELAYED_CGPIO_SET | REG_DELAYED_TGPIO_SET => {
            let (ionum, on) = (r.u8().map_err(bad)?, r.u8().map_err(bad)?);
            let delay = finite_f32(&mut r)?;
            if delay < 0.0 || on > 1 {
                return Err(Refusal::BadParameters);
            }
            let o = if reg == REG_DELAYED_CGPIO_SET {
                let b = bit(ionum, 16)?;
                Output::Controller {
                    mask: b,
                    value: if on == 1 { b } else { 0 },
                }
            } else {
                let b = bit(ionum, 5)?;
                Output::Tool {
                    mask: b,
                    value: if on == 1 { b } else { 0 },
                }
            };
            if ctl.gpio.timers.len() >= PENDING_CAPACITY {
                return Err(Refusal::QueueFull);
            }
            let t = arm.snapshot().time + delay;
            ctl.gpio.timers.push((t, o));
        }
        REG_POSITION_CGPIO_SET | REG_POSITION_TGPIO_SET | REG_POSITION_CGPIO_SET_ANALOG => {
            let ionum = r.u8().map_err(bad)?;
            let output = match reg {
                REG_POSITION_CGPIO_SET_ANALOG => {
                    let raw = r.u16_be().map_err(bad)?;
                    if ionum > 1 || raw > ANALOG_MAX {
                        return Err(Refusal::BadParameters);
                    }
                    Output::Analog {
                        ch: usize::from(ionum),
                        raw,
                    }
                }
                _ => {
                    let on = r.u8().map_err(bad)?;
                    if on > 1 {
                        return Err(Refusal::BadParameters);
                    }
                    let b = bit(ionum, if reg == REG_POSITION_CGPIO_SET { 16 } else { 5 })?;
                    let value = if on == 1 { b } else { 0 };
                    if reg == REG_POSITION_CGPIO_SET {
                        Output::Controller { mask: b, value }
                    } else {
                        Output::Tool { mask: b, value }
                    }
                }
            };
            let xyz = [
                finite_f32(&mut r)?,
                finite_f32(&mut r)?,
                finite_f32(&mut r)?,
            ];
            let tol = finite_f32(&mut r)?;
            if tol < 0.0 {
                return Err(Refusal::BadParameters);
            }
            let t = Trigger { output, xyz, tol };
            if !arm.ready() {
                // Not ready to move: the status byte says so and nothing is queued.
                return Ok(Outcome::Done);
            }
            let start = arm.snapshot().q;
            if !ctl
                .planner
                .push_queued(Queued::Action(Action::Arm(t)), Some(start))
            {
                return Err(Refusal::QueueFull);
            }
        }
        _ => return Err(Refusal::NotEmulated),
    }
    Ok(Outcome::Done)
}

/// A tool-board read at `addr` (see [`handles_tool`]): the 4-byte big-endian value.
pub(super) fn tool_read(ctl: &ControllerState, addr: u16, w: &mut ParamWriter<'_>) {
    let g = &ctl.gpio;
    let v = match addr {
        TOOL_DIGITAL_IN => g.tool_inputs & 0x000F,
        TOOL_DIGITAL_IN2 => g.tool_inputs >> 2 & 1,
        TOOL_ANALOG_IN1 => g.tool_analog_in[0],
        TOOL_ANALOG_IN2 => g.tool_analog_in[1],
        _ => g.tool_outputs,
    };
    w.bytes(&i32::from(v).to_be_bytes());
}

/// A tool-board write of `value` (the SDK sends it as an fp32) at [`TOOL_DIGITAL_OUT`], with
/// the rest of the parameters (the `sync` byte).
pub(super) fn tool_write(ctl: &mut ControllerState, value: f32, rest: &[u8]) -> Outcome {
    if !(value.is_finite() && value.fract() == 0.0 && (0.0..=65535.0).contains(&value)) {
        return Outcome::Refused(Refusal::BadParameters);
    }
    let mut r = ParamReader::new(rest);
    let sync = match sync_flag(&mut r) {
        Ok(s) => s,
        Err(e) => return Outcome::Refused(e),
    };
    let (mask, value) = masked(value as u16);
    set(ctl, Output::Tool { mask, value }, sync)
}

/// Feedback for the triggers that fired.
pub(super) fn trigger_events(ctl: &mut ControllerState, fired: Vec<Tag>, time: f64) {
    for tag in fired {
        ctl.feedback.emit(tag, TRIGGER, 0, time);
    }
}
