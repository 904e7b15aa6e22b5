//! Standard Modbus-TCP (protocol id 0) on the command port, with the register map of
//! UFACTORY's `UF_ModbusTCP_Manual` (shipped with the xArm-Python-SDK): function codes 0x01–0x06,
//! 0x0F, 0x10, 0x16 and 0x17; big-endian data; exception 1 for another function, 2 for an
//! address outside the map, 3 for a malformed request.
//!
//! | table | address | content |
//! |---|---|---|
//! | coils | 0–31 | controller digital outputs (0–15 effective) |
//! | coils | 32–39 | tool digital outputs |
//! | coils | 128–159 | brake bits, enable bits, reduced mode, fence, paused, stopped, mode 0–13 (read only here) |
//! | coils | 256–511 | general purpose |
//! | discrete inputs | 0–31, 32–39 | controller and tool digital inputs |
//! | holding | 0–1, 2 | controller and tool digital outputs, a bit per output |
//! | holding | 3–6, 7–10 | controller and tool analog outputs, mV (3 and 4 effective) |
//! | holding | 32, 33 | mode and state (read only here) |
//! | holding | 256–511 | general purpose |
//! | input | 0–1, 2 | controller and tool digital inputs |
//! | input | 3–6, 7–10 | controller and tool analog inputs, mV |
//! | input | 32, 33, 34–35 | error, warning, counter (high word first) |
//! | input | 64–72 | TCP x, y, z, roll, pitch, yaw, rx, ry, rz ×10 (mm, degrees) |
//! | input | 73–76, 77–82, 83–88 | payload (kg ×1000, centre of mass mm ×10), TCP offset ×10, world offset ×10 |
//! | input | 89–95, 96–102, 103–109, 110 | joint angles ×10 (°), temperatures (°C), joint speeds ×10 (°/s), TCP speed ×10 (mm/s) |
//!
//! Writes to the status coils and registers (128–159; holding 32, 33) and the offline-task
//! registers (48–63), which start motion or Blockly projects on the controller, are not
//! emulated: exception 2 and a warning line. Tool analog outputs and controller outputs
//! beyond the 16th are kept and read back but drive nothing, as on the controller.

use super::controller::ControllerState;
use super::gpio::Output;
use super::kinematics::iso_of;
use super::sim_arm::SimArm;
use crate::codec::{StatusByte, encode_response};

/// Modbus exception: illegal function.
pub const ILLEGAL_FUNCTION: u8 = 0x01;
/// Modbus exception: illegal data address.
pub const ILLEGAL_ADDRESS: u8 = 0x02;
/// Modbus exception: illegal data value.
pub const ILLEGAL_VALUE: u8 = 0x03;

/// Registers and coils of the map that only hold what a client wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModbusStore {
    /// General-purpose coils 256–511.
    coils: [bool; 256],
    /// General-purpose holding registers 256–511.
    regs: [u16; 256],
    /// Controller outputs 16–31 (not wired).
    outputs_high: u16,
    /// Controller analog outputs 3 and 4 (holding 5, 6; not wired), mV.
    analog_extra: [u16; 2],
    /// Tool analog outputs (holding 7–10; not effective on the controller), mV.
    tool_analog: [u16; 4],
}

impl Default for ModbusStore {
    fn default() -> Self {
        Self {
            coils: [false; 256],
            regs: [0; 256],
            outputs_high: 0,
            analog_extra: [0; 2],
            tool_analog: [0; 4],
        }
    }
}

/// 12-bit value (0–10 V) to mV.
fn raw_to_mv(raw: u16) -> u16 {
    (f64::from(raw) * 10_000.0 / 4095.0).round() as u16
}

/// mV to the 12-bit value (0–10 V).
fn mv_to_raw(mv: u16) -> u16 {
    (f64::from(mv.min(10_000)) * 4095.0 / 10_000.0).round() as u16
}

fn x10(v: f64) -> u16 {
    (v * 10.0)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16 as u16
}

fn bit(word: u16, i: u16) -> bool {
    i < 16 && word >> i & 1 == 1
}

fn read_coil(arm: &SimArm, ctl: &ControllerState, a: u16) -> Option<bool> {
    let s = arm.snapshot();
    Some(match a {
        0..=15 => bit(ctl.gpio.output_levels(arm, ctl.reduced.on), a),
        16..=31 => bit(ctl.modbus.outputs_high, a - 16),
        32..=39 => bit(ctl.gpio.tool_outputs, a - 32),
        128..=134 => s.brake_bits >> (a - 128) & 1 == 1,
        135..=141 => s.servo_bits >> (a - 135) & 1 == 1,
        142 => ctl.reduced.on,
        143 => ctl.reduced.fence_on,
        144 => s.state == super::sim_arm::STATE_PAUSED,
        145 => s.state == super::sim_arm::STATE_STOPPED,
        146..=159 => u16::from(s.mode) == a - 146,
        256..=511 => ctl.modbus.coils[usize::from(a - 256)],
        _ => return None,
    })
}

fn read_input_bit(ctl: &ControllerState, a: u16) -> Option<bool> {
    match a {
        0..=15 => Some(bit(ctl.gpio.inputs, a)),
        16..=31 => Some(false),
        32..=39 => Some(bit(ctl.gpio.tool_inputs, a - 32)),
        _ => None,
    }
}

fn read_holding(arm: &SimArm, ctl: &ControllerState, a: u16) -> Option<u16> {
    let s = arm.snapshot();
    Some(match a {
        0 => ctl.gpio.output_levels(arm, ctl.reduced.on),
        1 => ctl.modbus.outputs_high,
        2 => ctl.gpio.tool_outputs & 0xFF,
        3 | 4 => raw_to_mv(ctl.gpio.analog_out[usize::from(a - 3)]),
        5 | 6 => ctl.modbus.analog_extra[usize::from(a - 5)],
        7..=10 => ctl.modbus.tool_analog[usize::from(a - 7)],
        11..=31 => 0,
        32 => u16::from(s.mode),
        33 => u16::from(s.state),
        256..=511 => ctl.modbus.regs[usize::from(a - 256)],
        _ => return None,
    })
}

fn read_input_reg(arm: &SimArm, ctl: &mut ControllerState, a: u16) -> Option<u16> {
    let s = arm.snapshot();
    let (offset, load) = arm.tool();
    let deg = |r: f64| r.to_degrees();
    Some(match a {
        0 => ctl.gpio.inputs,
        1 => 0,
        2 => ctl.gpio.tool_inputs & 0xFF,
        3 | 4 => raw_to_mv(ctl.gpio.analog_in[usize::from(a - 3)]),
        5 | 6 => 0,
        7 | 8 => (f64::from(ctl.gpio.tool_analog_in[usize::from(a - 7)]) * 3300.0 / 4095.0).round()
            as u16,
        9 | 10 => 0,
        32 => u16::from(s.error_code),
        33 => u16::from(s.warn_code),
        34 => (ctl.planner.counter() >> 16) as u16,
        35 => (ctl.planner.counter() & 0xFFFF) as u16,
        64..=66 => x10(s.tcp[usize::from(a - 64)]),
        67..=69 => x10(deg(s.tcp[usize::from(a - 64)])),
        70..=72 => {
            let rv = iso_of(&s.tcp).rotation.scaled_axis();
            x10(deg(rv[usize::from(a - 70)]))
        }
        73 => (load[0] * 1000.0).round().clamp(0.0, 65535.0) as u16,
        74..=76 => x10(load[usize::from(a - 73)]),
        77..=79 => x10(offset[usize::from(a - 77)]),
        80..=82 => x10(deg(offset[usize::from(a - 77)])),
        // World offset: not settable in the emulator, always zero.
        83..=88 => 0,
        89..=95 => x10(deg(s.q[usize::from(a - 89)])),
        96..=102 => 35,
        103..=109 => x10(deg(s.dq[usize::from(a - 103)])),
        110 => {
            // The TCP's linear speed from the joint rates, by a 1 ms finite difference.
            let h = 1e-3;
            let p0 = ctl.kin.fk(&s.q).translation.vector;
            let mut q1 = s.q;
            for (q, dq) in q1.iter_mut().zip(s.dq) {
                *q += dq * h;
            }
            let p1 = ctl.kin.fk(&q1).translation.vector;
            x10((p1 - p0).norm() * 1000.0 / h)
        }
        11..=31 | 36..=63 | 111..=127 => 0,
        _ => return None,
    })
}

/// A coil write the emulator carries out, or `None` for an address it refuses.
fn write_coil(ctl: &mut ControllerState, a: u16, on: bool) -> Option<()> {
    match a {
        0..=15 => ctl.gpio.apply(Output::Controller {
            mask: 1 << a,
            value: u16::from(on) << a,
        }),
        16..=31 => {
            let m = 1 << (a - 16);
            ctl.modbus.outputs_high = (ctl.modbus.outputs_high & !m) | if on { m } else { 0 };
        }
        32..=39 => ctl.gpio.apply(Output::Tool {
            mask: 1 << (a - 32),
            value: u16::from(on) << (a - 32),
        }),
        256..=511 => ctl.modbus.coils[usize::from(a - 256)] = on,
        _ => return None,
    }
    Some(())
}

fn write_holding(ctl: &mut ControllerState, a: u16, v: u16) -> Option<()> {
    match a {
        0 => ctl.gpio.apply(Output::Controller {
            mask: 0xFFFF,
            value: v,
        }),
        1 => ctl.modbus.outputs_high = v,
        2 => ctl.gpio.apply(Output::Tool {
            mask: 0xFF,
            value: v & 0xFF,
        }),
        3 | 4 => ctl.gpio.apply(Output::Analog {
            ch: usize::from(a - 3),
            raw: mv_to_raw(v),
        }),
        5 | 6 => ctl.modbus.analog_extra[usize::from(a - 5)] = v,
        7..=10 => ctl.modbus.tool_analog[usize::from(a - 7)] = v,
        256..=511 => ctl.modbus.regs[usize::from(a - 256)] = v,
        _ => return None,
    }
    Some(())
}

fn be16(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_be_bytes([*b.get(at)?, *b.get(at + 1)?]))
}

/// What a request comes to: data after the function code, or an exception code.
type Answer = Result<Vec<u8>, u8>;

fn range(addr: u16, n: u16, max: u16) -> Result<std::ops::Range<u16>, u8> {
    if n == 0 || n > max {
        return Err(ILLEGAL_VALUE);
    }
    let end = addr.checked_add(n).ok_or(ILLEGAL_ADDRESS)?;
    Ok(addr..end)
}

fn pack_bits(bits: &[bool]) -> Vec<u8> {
    let mut out = vec![0u8; 1 + bits.len().div_ceil(8)];
    out[0] = (out.len() - 1) as u8;
    for (i, &b) in bits.iter().enumerate() {
        if b {
            out[1 + i / 8] |= 1 << (i % 8);
        }
    }
    out
}

fn pack_regs(regs: &[u16]) -> Vec<u8> {
    let mut out = Vec::with_capacity(1 + 2 * regs.len());
    out.push((2 * regs.len()) as u8);
    for r in regs {
        out.extend_from_slice(&r.to_be_bytes());
    }
    out
}

fn read_regs(
    arm: &SimArm,
    ctl: &mut ControllerState,
    input: bool,
    addr: u16,
    n: u16,
) -> Result<Vec<u16>, u8> {
    range(addr, n, 125)?
        .map(|a| {
            if input {
                read_input_reg(arm, ctl, a)
            } else {
                read_holding(arm, ctl, a)
            }
            .ok_or(ILLEGAL_ADDRESS)
        })
        .collect()
}

fn answer(arm: &mut SimArm, ctl: &mut ControllerState, f: u8, p: &[u8]) -> Answer {
    let addr = be16(p, 0).ok_or(ILLEGAL_VALUE)?;
    match f {
        0x01 | 0x02 => {
            let n = be16(p, 2).ok_or(ILLEGAL_VALUE)?;
            let bits: Result<Vec<bool>, u8> = range(addr, n, 2000)?
                .map(|a| {
                    if f == 0x01 {
                        read_coil(arm, ctl, a)
                    } else {
                        read_input_bit(ctl, a)
                    }
                    .ok_or(ILLEGAL_ADDRESS)
                })
                .collect();
            Ok(pack_bits(&bits?))
        }
        0x03 | 0x04 => {
            let n = be16(p, 2).ok_or(ILLEGAL_VALUE)?;
            Ok(pack_regs(&read_regs(arm, ctl, f == 0x04, addr, n)?))
        }
        0x05 => {
            let on = match be16(p, 2).ok_or(ILLEGAL_VALUE)? {
                0xFF00 => true,
                0x0000 => false,
                _ => return Err(ILLEGAL_VALUE),
            };
            write_coil(ctl, addr, on).ok_or(ILLEGAL_ADDRESS)?;
            Ok(p.get(..4).ok_or(ILLEGAL_VALUE)?.to_vec())
        }
        0x06 => {
            let v = be16(p, 2).ok_or(ILLEGAL_VALUE)?;
            write_holding(ctl, addr, v).ok_or(ILLEGAL_ADDRESS)?;
            Ok(p.get(..4).ok_or(ILLEGAL_VALUE)?.to_vec())
        }
        0x0F => {
            let n = be16(p, 2).ok_or(ILLEGAL_VALUE)?;
            let r = range(addr, n, 1968)?;
            let count = usize::from(*p.get(4).ok_or(ILLEGAL_VALUE)?);
            let data = p.get(5..5 + count).ok_or(ILLEGAL_VALUE)?;
            if count != usize::from(n).div_ceil(8) {
                return Err(ILLEGAL_VALUE);
            }
            // Every address must take a write before any is written.
            if r.clone().any(|a| !matches!(a, 0..=39 | 256..=511)) {
                return Err(ILLEGAL_ADDRESS);
            }
            for (i, a) in r.enumerate() {
                let on = data[i / 8] >> (i % 8) & 1 == 1;
                write_coil(ctl, a, on).ok_or(ILLEGAL_ADDRESS)?;
            }
            Ok(p.get(..4).ok_or(ILLEGAL_VALUE)?.to_vec())
        }
        0x10 => {
            let n = be16(p, 2).ok_or(ILLEGAL_VALUE)?;
            let r = range(addr, n, 123)?;
            let count = usize::from(*p.get(4).ok_or(ILLEGAL_VALUE)?);
            if count != 2 * usize::from(n) || p.len() < 5 + count {
                return Err(ILLEGAL_VALUE);
            }
            if r.clone().any(|a| !matches!(a, 0..=10 | 256..=511)) {
                return Err(ILLEGAL_ADDRESS);
            }
            for (i, a) in r.enumerate() {
                let v = be16(p, 5 + 2 * i).ok_or(ILLEGAL_VALUE)?;
                write_holding(ctl, a, v).ok_or(ILLEGAL_ADDRESS)?;
            }
            Ok(p.get(..4).ok_or(ILLEGAL_VALUE)?.to_vec())
        }
        0x16 => {
            let and = be16(p, 2).ok_or(ILLEGAL_VALUE)?;
            let or = be16(p, 4).ok_or(ILLEGAL_VALUE)?;
            let v = read_holding(arm, ctl, addr).ok_or(ILLEGAL_ADDRESS)?;
            write_holding(ctl, addr, (v & and) | (or & !and)).ok_or(ILLEGAL_ADDRESS)?;
            Ok(p.get(..6).ok_or(ILLEGAL_VALUE)?.to_vec())
        }
        0x17 => {
            let n = be16(p, 2).ok_or(ILLEGAL_VALUE)?;
            let waddr = be16(p, 4).ok_or(ILLEGAL_VALUE)?;
            let wn = be16(p, 6).ok_or(ILLEGAL_VALUE)?;
            let wr = range(waddr, wn, 121)?;
            let count = usize::from(*p.get(8).ok_or(ILLEGAL_VALUE)?);
            if count != 2 * usize::from(wn) || p.len() < 9 + count {
                return Err(ILLEGAL_VALUE);
            }
            range(addr, n, 125)?;
            if wr.clone().any(|a| !matches!(a, 0..=10 | 256..=511)) {
                return Err(ILLEGAL_ADDRESS);
            }
            // The write comes first, then the read.
            for (i, a) in wr.enumerate() {
                let v = be16(p, 9 + 2 * i).ok_or(ILLEGAL_VALUE)?;
                write_holding(ctl, a, v).ok_or(ILLEGAL_ADDRESS)?;
            }
            Ok(pack_regs(&read_regs(arm, ctl, false, addr, n)?))
        }
        _ => Err(ILLEGAL_FUNCTION),
    }
}

/// Answers a standard Modbus-TCP request (`pdu`: function code and data) of unit `unit`; writes
/// the reply into `out` and returns its length.
pub fn request(
    arm: &mut SimArm,
    ctl: &mut ControllerState,
    tid: u16,
    unit: u8,
    pdu: &[u8],
    out: &mut [u8],
) -> Option<usize> {
    let function = pdu.first().copied().unwrap_or(0);
    let rest = pdu.get(1..).unwrap_or(&[]);
    let (status, data) = match answer(arm, ctl, function, rest) {
        Ok(data) => (function, data),
        Err(code) => {
            tracing::warn!(
                unit,
                function,
                address = be16(rest, 0),
                exception = code,
                "emulator: standard Modbus-TCP request refused with an exception"
            );
            (function | 0x80, vec![code])
        }
    };
    encode_response(
        tid,
        crate::codec::PROT_STANDARD,
        unit,
        StatusByte(status),
        &data,
        out,
    )
    .ok()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::emulator::sim_arm::{NoGravity, SimArmConfig};

    fn call(arm: &mut SimArm, ctl: &mut ControllerState, pdu: &[u8]) -> Vec<u8> {
        let mut out = [0u8; 512];
        let n = request(arm, ctl, 1, 1, pdu, &mut out).expect("answered");
        out[7..n].to_vec()
    }

    #[test]
    fn the_manual_examples_and_the_gpio_agree() {
        let mut arm = SimArm::new(SimArmConfig::default(), Box::new(NoGravity));
        let mut ctl = ControllerState::default();
        // Write 3 coils from 2 (all 1), then read 16 coils from 0.
        assert_eq!(
            call(&mut arm, &mut ctl, &[0x0F, 0, 2, 0, 3, 1, 0x07]),
            [0x0F, 0, 2, 0, 3]
        );
        assert_eq!(ctl.gpio.outputs, 0b11100);
        assert_eq!(
            call(&mut arm, &mut ctl, &[0x01, 0, 0, 0, 16]),
            [0x01, 2, 0x1C, 0]
        );
        // The inputs read 1 (open), as get_cgpio_digital reports them.
        assert_eq!(
            call(&mut arm, &mut ctl, &[0x02, 0, 0, 0, 16]),
            [0x02, 2, 0xFF, 0xFF]
        );
        // Reserved: exception 2; unknown function: exception 1.
        assert_eq!(call(&mut arm, &mut ctl, &[0x02, 0, 40, 0, 1]), [0x82, 2]);
        assert_eq!(call(&mut arm, &mut ctl, &[0x2B, 0, 0, 0, 1]), [0xAB, 1]);
        // Writing a status coil is not emulated.
        assert_eq!(
            call(&mut arm, &mut ctl, &[0x05, 0, 128, 0xFF, 0]),
            [0x85, 2]
        );
        // Analog output 1 in mV, read back.
        assert_eq!(
            call(&mut arm, &mut ctl, &[0x06, 0, 3, 0x0A, 0x28]),
            [0x06, 0, 3, 0x0A, 0x28]
        );
        let r = call(&mut arm, &mut ctl, &[0x03, 0, 3, 0, 1]);
        let mv = u16::from_be_bytes([r[2], r[3]]);
        assert!((i32::from(mv) - 2600).abs() <= 3, "{mv}");
        // The TCP x at q = initial, ×10 mm.
        let r = call(&mut arm, &mut ctl, &[0x04, 0, 64, 0, 9]);
        assert_eq!(r[1], 18);
    }
}
