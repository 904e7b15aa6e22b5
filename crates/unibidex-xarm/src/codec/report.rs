//! Report-socket frames (ports 30000, 30001, 30002, 30003): the controller pushes, the client reads.
//!
//! Every frame starts with a u32 BE total length (including those 4 bytes). Byte 4 (byte 12 on
//! 30000) holds `state = b & 0x0F`, `mode = b >> 4`. Floats are fp32 LE; u16/u32 are BE. Offsets
//! follow the SDK's `ReportDataStructure` (`xarm/x3/report.py`).

use super::CodecError;

/// Which report stream a frame comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ReportKind {
    /// Port 30000: 804 B, 200 Hz, actual and target joint states, currents and torques.
    Realtime,
    /// Port 30001 (`normal`): 145 B, 5 Hz, with error and warn codes.
    Normal,
    /// Port 30002 (`rich`, the SDK default): 587 B, 5 Hz.
    Rich,
    /// Port 30003 (`real`): 135 B, 100 Hz.
    Real,
}

impl ReportKind {
    /// All four kinds.
    pub const ALL: [ReportKind; 4] = [
        ReportKind::Realtime,
        ReportKind::Normal,
        ReportKind::Rich,
        ReportKind::Real,
    ];

    /// Frame size in bytes.
    pub fn size(self) -> usize {
        match self {
            ReportKind::Realtime => 804,
            ReportKind::Normal => 145,
            ReportKind::Rich => 587,
            ReportKind::Real => 135,
        }
    }

    /// The controller's port for this stream.
    pub fn default_port(self) -> u16 {
        match self {
            ReportKind::Realtime => 30000,
            ReportKind::Normal => 30001,
            ReportKind::Rich => 30002,
            ReportKind::Real => 30003,
        }
    }

    /// The controller's push rate, Hz.
    pub fn rate_hz(self) -> f64 {
        match self {
            ReportKind::Realtime => 200.0,
            ReportKind::Normal | ReportKind::Rich => 5.0,
            ReportKind::Real => 100.0,
        }
    }

    /// The kind served on a standard port.
    pub fn from_port(port: u16) -> Option<ReportKind> {
        ReportKind::ALL
            .into_iter()
            .find(|k| k.default_port() == port)
    }
}

/// Everything the report frames carry that unibidex uses (and the emulator fills).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Report {
    /// Motion state (1 moving, 2 sleeping, 3 paused, 4 stopping, 5 not ready).
    pub state: u8,
    /// Motion mode.
    pub mode: u8,
    /// Commands in the controller queue.
    pub cmdnum: u16,
    /// Joint angles, rad.
    pub q: [f32; 7],
    /// Joint velocities, rad/s (30000 only).
    pub dq: Option<[f32; 7]>,
    /// Joint torques (N·m), or currents (A) when the controller reports currents (30001–30003);
    /// the estimated torque on 30000.
    pub tau: [f32; 7],
    /// Joint currents, A (30000 and 30002).
    pub current: Option<[f32; 7]>,
    /// TCP pose: x, y, z mm, roll, pitch, yaw rad.
    pub tcp_pose: [f32; 6],
    /// Controller error code (30001/30002 only).
    pub error_code: Option<u8>,
    /// Controller warning code (30001/30002 only).
    pub warn_code: Option<u8>,
    /// Motor brake bits (30001/30002).
    pub brake_bits: u8,
    /// Motor enable bits (30001/30002).
    pub enable_bits: u8,
    /// TCP offset (30001/30002).
    pub tcp_offset: [f32; 6],
    /// TCP load: mass kg, centre of mass x, y, z mm (30001/30002).
    pub tcp_load: [f32; 4],
    /// The controller's counter (30002).
    pub counter: u32,
    /// Collision sensitivity (30001/30002, ≤ 5).
    pub collision_sens: u8,
    /// Teach sensitivity (30001/30002, ≤ 5).
    pub teach_sens: u8,
    /// Servo temperatures °C (30002).
    pub temperatures: Option<[i8; 7]>,
    /// Joint voltages, V (30002).
    pub voltages: Option<[f32; 7]>,
    /// Time stamp in µs (30000).
    pub timestamp_us: Option<u64>,
    /// Whether the controller is reporting currents instead of torques (30002 config bit 2).
    pub reports_current: Option<bool>,
}

/// Static description of the arm, used by the emulator to fill the 30002 frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RichStatic<'a> {
    /// Device type.
    pub device_type: u8,
    /// Number of joints.
    pub axis: u8,
    /// Firmware version string (≤ 30 B).
    pub version: &'a str,
    /// Joint speed limit, rad/s.
    pub joint_max_speed: f32,
    /// Joint acceleration limit, rad/s².
    pub joint_max_acc: f32,
    /// TCP jerk (mm/s³), min and max acceleration (mm/s²), min and max speed (mm/s).
    pub tcp_limits: [f32; 5],
    /// Joint jerk (rad/s³), min acceleration (rad/s²), min speed (rad/s).
    pub joint_min: [f32; 3],
    /// Rotation jerk and the largest rotation acceleration.
    pub rot_limits: [f32; 2],
    /// `true` for an emulated arm (`is_simulation_robot`).
    pub simulated: bool,
}

/// Reads the total length of the frame at the start of `buf` (`None` until 4 bytes arrived).
pub fn report_frame_len(buf: &[u8]) -> Option<usize> {
    if buf.len() < 4 {
        None
    } else {
        Some(u32::from_be_bytes([buf[0], buf[1], buf[2], buf[3]]) as usize)
    }
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn f32s_at<const N: usize>(b: &[u8], at: usize) -> [f32; N] {
    let mut out = [0.0; N];
    for (i, v) in out.iter_mut().enumerate() {
        *v = f32_at(b, at + 4 * i);
    }
    out
}

fn put_f32s(b: &mut [u8], at: usize, v: &[f32]) {
    for (i, x) in v.iter().enumerate() {
        b[at + 4 * i..at + 4 * i + 4].copy_from_slice(&x.to_le_bytes());
    }
}

/// Decodes one report frame of `kind`. The frame must be exactly `kind.size()` bytes long and its
/// length field must say so (the SDK's check); state and mode must be in range (state < 10,
/// mode < 12), and on 30001/30002 the sensitivities ≤ 5.
pub fn decode_report(kind: ReportKind, buf: &[u8]) -> Result<Report, CodecError> {
    let size = kind.size();
    if buf.len() < size {
        return Err(CodecError::Truncated {
            need: size,
            have: buf.len(),
        });
    }
    let declared = report_frame_len(buf).unwrap_or(0);
    if declared != size {
        return Err(CodecError::BadReportSize {
            expected: size,
            declared,
        });
    }
    let sm_at = if kind == ReportKind::Realtime { 12 } else { 4 };
    let sm = buf[sm_at];
    let mut r = Report {
        state: sm & 0x0F,
        mode: sm >> 4,
        ..Report::default()
    };
    if r.state >= 10 || r.mode >= 12 {
        return Err(CodecError::Malformed("report: state or mode out of range"));
    }
    match kind {
        ReportKind::Realtime => {
            r.timestamp_us = Some(u64::from_be_bytes([
                buf[4], buf[5], buf[6], buf[7], buf[8], buf[9], buf[10], buf[11],
            ]));
            r.cmdnum = u16::from_be_bytes([buf[13], buf[14]]);
            r.q = f32s_at(buf, 116);
            r.dq = Some(f32s_at(buf, 144));
            r.current = Some(f32s_at(buf, 200));
            r.tau = f32s_at(buf, 228);
            r.tcp_pose = f32s_at(buf, 472);
        }
        ReportKind::Normal | ReportKind::Rich | ReportKind::Real => {
            r.cmdnum = u16::from_be_bytes([buf[5], buf[6]]);
            r.q = f32s_at(buf, 7);
            r.tcp_pose = f32s_at(buf, 35);
            r.tau = f32s_at(buf, 59);
        }
    }
    if matches!(kind, ReportKind::Normal | ReportKind::Rich) {
        r.brake_bits = buf[87];
        r.enable_bits = buf[88];
        r.error_code = Some(buf[89]);
        r.warn_code = Some(buf[90]);
        r.tcp_offset = f32s_at(buf, 91);
        r.collision_sens = buf[131];
        r.teach_sens = buf[132];
        if r.collision_sens > 5 || r.teach_sens > 5 {
            return Err(CodecError::Malformed("report: sensitivity out of range"));
        }
    }
    if kind == ReportKind::Rich {
        let mut t = [0i8; 7];
        for (i, v) in t.iter_mut().enumerate() {
            *v = buf[245 + i] as i8;
        }
        r.temperatures = Some(t);
        let mut volts = [0.0f32; 7];
        for (i, v) in volts.iter_mut().enumerate() {
            *v = f32::from(u16::from_be_bytes([buf[341 + 2 * i], buf[342 + 2 * i]])) * 0.01;
        }
        r.voltages = Some(volts);
        r.current = Some(f32s_at(buf, 355));
        r.reports_current = Some(buf[494] & 0x04 != 0);
    }
    Ok(r)
}

/// Encodes `r` as a frame of `kind` into `out` (at least `kind.size()` bytes); fields a kind does
/// not carry are ignored, fields unibidex does not model are zero. `rich` fills the 30002 static
/// block. Returns the frame size.
pub fn encode_report(
    kind: ReportKind,
    r: &Report,
    rich: &RichStatic<'_>,
    out: &mut [u8],
) -> Result<usize, CodecError> {
    let size = kind.size();
    if out.len() < size {
        return Err(CodecError::BufferTooSmall {
            need: size,
            have: out.len(),
        });
    }
    let b = &mut out[..size];
    b.fill(0);
    b[0..4].copy_from_slice(&(size as u32).to_be_bytes());
    let sm = (r.state & 0x0F) | (r.mode << 4);
    let zeros = [0.0f32; 7];
    match kind {
        ReportKind::Realtime => {
            b[4..12].copy_from_slice(&r.timestamp_us.unwrap_or(0).to_be_bytes());
            b[12] = sm;
            b[13..15].copy_from_slice(&r.cmdnum.to_be_bytes());
            put_f32s(b, 32, &r.q);
            put_f32s(b, 60, r.dq.as_ref().unwrap_or(&zeros));
            put_f32s(b, 116, &r.q);
            put_f32s(b, 144, r.dq.as_ref().unwrap_or(&zeros));
            put_f32s(b, 200, r.current.as_ref().unwrap_or(&zeros));
            put_f32s(b, 228, &r.tau);
            put_f32s(b, 424, &r.tcp_pose);
            put_f32s(b, 472, &r.tcp_pose);
        }
        ReportKind::Normal | ReportKind::Rich | ReportKind::Real => {
            b[4] = sm;
            b[5..7].copy_from_slice(&r.cmdnum.to_be_bytes());
            put_f32s(b, 7, &r.q);
            put_f32s(b, 35, &r.tcp_pose);
            put_f32s(b, 59, &r.tau);
        }
    }
    if matches!(kind, ReportKind::Normal | ReportKind::Rich) {
        b[87] = r.brake_bits;
        b[88] = r.enable_bits;
        b[89] = r.error_code.unwrap_or(0);
        b[90] = r.warn_code.unwrap_or(0);
        put_f32s(b, 91, &r.tcp_offset);
        put_f32s(b, 115, &r.tcp_load);
        b[131] = r.collision_sens.min(5);
        b[132] = r.teach_sens.min(5);
        // Gravity direction: straight down.
        put_f32s(b, 133, &[0.0, 0.0, -1.0]);
    }
    if kind == ReportKind::Rich {
        b[145] = rich.device_type;
        b[146] = rich.axis;
        let v = rich.version.as_bytes();
        let n = v.len().min(29);
        b[151..151 + n].copy_from_slice(&v[..n]);
        put_f32s(b, 181, &rich.tcp_limits);
        put_f32s(
            b,
            201,
            &[
                rich.joint_min[0],
                rich.joint_min[1],
                rich.joint_max_acc,
                rich.joint_min[2],
                rich.joint_max_speed,
            ],
        );
        put_f32s(b, 221, &rich.rot_limits);
        if let Some(t) = r.temperatures {
            for (i, x) in t.iter().enumerate() {
                b[245 + i] = *x as u8;
            }
        }
        if let Some(dq) = r.dq {
            put_f32s(b, 256, &dq);
        }
        b[284..288].copy_from_slice(&r.counter.to_be_bytes());
        b[314] = u8::from(rich.simulated);
        if let Some(volts) = r.voltages {
            for (i, x) in volts.iter().enumerate() {
                let raw = (x * 100.0).round().clamp(0.0, f32::from(u16::MAX)) as u16;
                b[341 + 2 * i..343 + 2 * i].copy_from_slice(&raw.to_be_bytes());
            }
        }
        put_f32s(b, 355, r.current.as_ref().unwrap_or(&zeros));
        if r.reports_current == Some(true) {
            b[494] |= 0x04;
        }
    }
    Ok(size)
}
