//! The emulated bus: parses instructions, lets the addressed servos answer, and schedules the
//! replies with the bus timing of the line's baud rate.

use super::gravity::LeaderGravity;
use super::motion::{ArmFrame, Motion};
use super::servo::{DATA_LENGTH_ERROR, EmulatedServo, INSTRUCTION_ERROR, Mounting, Shaft};
use crate::control_table::{self as ct, ServoModel};
use crate::crc;
use crate::packet::{self, BROADCAST_ID, Instruction, Scan, StatusError};
use crate::transport::wire_time;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// The parameters of Clear Multi-turn (Clear, option 0x01 and its fixed key).
const CLEAR_MULTI_TURN: [u8; 5] = [0x01, 0x44, 0x58, 0x4C, 0x22];

/// Faults to inject.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// IDs that stop answering.
    pub silent: Vec<u8>,
    /// Probability that a reply's CRC is corrupted.
    pub crc_error_rate: f64,
    /// Probability that a reply loses one byte.
    pub drop_rate: f64,
}

/// The parts of an emulator that can be changed while it runs (from another thread).
#[derive(Debug, Clone)]
pub struct Control {
    /// How the operator moves the arm.
    pub motion: Motion,
    /// Injected faults.
    pub faults: Faults,
    /// Set to request a power cycle of every servo.
    pub power_cycle: bool,
    /// When the motion's own clock started ([`EmulatorHandle::start_motion`]); `None`: the
    /// motion runs on the emulator's clock.
    pub motion_start: Option<Instant>,
}

/// A handle to change a running emulator.
#[derive(Debug, Clone)]
pub struct EmulatorHandle(Arc<Mutex<Control>>);

impl EmulatorHandle {
    fn lock(&self) -> MutexGuard<'_, Control> {
        match self.0.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        }
    }

    /// Replaces the motion (on the emulator's clock).
    pub fn set_motion(&self, m: Motion) {
        let mut c = self.lock();
        c.motion = m;
        c.motion_start = None;
    }

    /// Replaces the motion and starts it now: it is sampled at the time since this call (a
    /// replayed motion starts at its first frame).
    pub fn start_motion(&self, m: Motion) {
        let mut c = self.lock();
        c.motion = m;
        c.motion_start = Some(Instant::now());
    }

    /// Replaces the faults.
    pub fn set_faults(&self, f: Faults) {
        self.lock().faults = f;
    }

    /// The current faults.
    pub fn faults(&self) -> Faults {
        self.lock().faults.clone()
    }

    /// Power-cycles every servo at its next access.
    pub fn power_cycle(&self) {
        self.lock().power_cycle = true;
    }

    /// The operator's arm state at `t`.
    pub fn sample(&self, t: f64) -> ArmFrame {
        self.lock().motion.sample(t)
    }
}

/// The physical build of an emulated GELLO arm.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmBuild {
    /// Model of the 7 joint servos (IDs 1–7).
    pub joint_model: ServoModel,
    /// Mounting of each joint servo.
    pub mountings: [Mounting; 7],
    /// Gripper raw angle when open, degrees.
    pub gripper_open_deg: f64,
    /// Gripper raw angle when closed, degrees.
    pub gripper_closed_deg: f64,
}

impl ArmBuild {
    /// A GELLO xArm-7 leader as in gello_software's example config (offsets
    /// `(3π/2, π, π/2, 2π, π, 3π/2, 2π)`, signs `(1, −1, 1, 1, 1, −1, 1)`, gripper 195°/152°),
    /// with small assembly errors (≤ 2°) drawn from `seed`. Joint 7 is mounted 1° short of a full
    /// turn, so in the calibration pose it reads 359°.
    pub fn gello_xarm7(seed: u64) -> Self {
        use std::f64::consts::PI;
        let offsets = [
            3.0 * PI / 2.0,
            PI,
            PI / 2.0,
            2.0 * PI,
            PI,
            3.0 * PI / 2.0,
            2.0 * PI,
        ];
        let signs = [1.0, -1.0, 1.0, 1.0, 1.0, -1.0, 1.0];
        let mut s = seed ^ 0xD1B5_4A32_D192_ED03;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) as f64 / (1u64 << 31) as f64) * 2.0 - 1.0
        };
        let mut mountings = [Mounting {
            sign: 1.0,
            offset: 0.0,
        }; 7];
        for j in 0..7 {
            let err = if j == 6 {
                -1.0f64.to_radians()
            } else {
                2.0f64.to_radians() * next()
            };
            mountings[j] = Mounting {
                sign: signs[j],
                offset: offsets[j] + err,
            };
        }
        Self {
            joint_model: ct::XL330_M288,
            mountings,
            gripper_open_deg: 195.0,
            gripper_closed_deg: 152.0,
        }
    }
}

/// One reply scheduled after the end of the request.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// When the last byte of the reply is on the wire, after the request was handed over.
    pub at: Duration,
    /// The bytes.
    pub bytes: Vec<u8>,
}

/// Counters of the emulator.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EmulatorStats {
    /// Instruction packets received with a good CRC.
    pub packets: u64,
    /// Packets received with a bad CRC (ignored, as servos do).
    pub bad_crc: u64,
    /// Status packets sent.
    pub replies: u64,
}

/// A virtual servo bus.
#[derive(Debug)]
pub struct BusEmulator {
    servos: Vec<EmulatedServo>,
    control: Arc<Mutex<Control>>,
    line_baud: u32,
    rx: Vec<u8>,
    scratch: Vec<u8>,
    scratch2: Vec<u8>,
    start: Instant,
    rng: u64,
    stats: EmulatorStats,
    /// The arm's own dynamics when the operator lets go (GELLO buses).
    gravity: Option<LeaderGravity>,
}

impl BusEmulator {
    /// A bus with one GELLO arm (IDs 1–7 joints, 8 gripper) at `baud`, with the servos' Return
    /// Delay Time set to `return_delay_us` (factory default 500 µs; GELLO/FACTR setups use 0).
    pub fn gello(build: &ArmBuild, baud: u32, return_delay_us: u32, motion: Motion) -> Self {
        let bi = ct::baud_index(baud).unwrap_or(1);
        let mut servos = Vec::with_capacity(8);
        for (j, m) in build.mountings.iter().enumerate() {
            servos.push(EmulatedServo::new(
                build.joint_model,
                (j + 1) as u8,
                bi,
                Shaft::Joint(j, *m),
            ));
        }
        servos.push(EmulatedServo::new(
            ct::XL330_M288,
            8,
            bi,
            Shaft::Gripper {
                open_deg: build.gripper_open_deg,
                closed_deg: build.gripper_closed_deg,
            },
        ));
        let units = (return_delay_us / 2).min(254) as u8;
        for s in &mut servos {
            s.set_return_delay_units(units);
        }
        let mut me = Self::new(servos, baud, motion);
        match LeaderGravity::gello_xarm7() {
            Ok(g) => me.gravity = Some(g),
            Err(e) => tracing::warn!(error = %e, "no leader dynamics: a released arm holds"),
        }
        me
    }

    /// Replaces the dynamics a released arm follows (a GELLO bus has the built-in leader's).
    pub fn set_leader_gravity(&mut self, g: LeaderGravity) {
        self.gravity = Some(g);
    }

    /// A bus with the given servos.
    pub fn new(servos: Vec<EmulatedServo>, baud: u32, motion: Motion) -> Self {
        Self {
            servos,
            control: Arc::new(Mutex::new(Control {
                motion,
                faults: Faults::default(),
                power_cycle: false,
                motion_start: None,
            })),
            line_baud: baud,
            rx: Vec::with_capacity(4096),
            scratch: Vec::with_capacity(1024),
            scratch2: Vec::with_capacity(1024),
            start: Instant::now(),
            rng: 0x2545_F491_4F6C_DD1D,
            stats: EmulatorStats::default(),
            gravity: None,
        }
    }

    /// A handle to change motion and faults while the emulator runs.
    pub fn handle(&self) -> EmulatorHandle {
        EmulatorHandle(self.control.clone())
    }

    /// The servos.
    pub fn servos(&self) -> &[EmulatedServo] {
        &self.servos
    }

    /// The servos, mutably.
    pub fn servos_mut(&mut self) -> &mut [EmulatedServo] {
        &mut self.servos
    }

    /// Counters.
    pub fn stats(&self) -> EmulatorStats {
        self.stats
    }

    /// The baud rate of the line (the host's port setting).
    pub fn line_baud(&self) -> u32 {
        self.line_baud
    }

    /// Sets the baud rate of the line; servos configured for another rate do not understand it.
    pub fn set_line_baud(&mut self, baud: u32) {
        if baud != self.line_baud {
            self.rx.clear();
        }
        self.line_baud = baud;
    }

    /// Seconds since the emulator started.
    pub fn elapsed(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    fn rand(&mut self) -> f64 {
        self.rng ^= self.rng << 13;
        self.rng ^= self.rng >> 7;
        self.rng ^= self.rng << 17;
        (self.rng >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Feeds bytes received from the host; appends the replies (with their times relative to the
    /// end of these bytes on the wire) to `out`.
    pub fn feed(&mut self, bytes: &[u8], out: &mut Vec<Reply>) {
        self.rx.extend_from_slice(bytes);
        let request_wire = wire_time(bytes.len(), self.line_baud);
        let mut t = request_wire;
        loop {
            match packet::scan(&self.rx) {
                Scan::Incomplete => break,
                Scan::Skip(n) => {
                    self.rx.drain(..n.min(self.rx.len()));
                }
                Scan::Packet { len, crc_ok, .. } => {
                    let pkt: Vec<u8> = self.rx.drain(..len).collect();
                    if !crc_ok {
                        self.stats.bad_crc += 1;
                        continue;
                    }
                    self.stats.packets += 1;
                    t = self.handle_packet(&pkt, t, out);
                }
            }
        }
        if self.rx.len() > 8192 {
            self.rx.clear();
        }
    }

    fn answering(&self, id: u8, silent: &[u8]) -> Option<usize> {
        let bi = crate::control_table::baud_index(self.line_baud)?;
        self.servos.iter().position(|s| {
            s.id() == id && !s.silent && !silent.contains(&id) && s.baud_index() == bi
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn push_reply(
        &mut self,
        idx: usize,
        error: StatusError,
        data_from: Option<(u16, u16)>,
        data: &[u8],
        t: &mut Duration,
        faults: &Faults,
        out: &mut Vec<Reply>,
    ) {
        let s = &self.servos[idx];
        let id = s.id();
        let rdt = Duration::from_micros(u64::from(s.return_delay_us()));
        self.scratch2.clear();
        match data_from {
            Some((addr, len)) => {
                let mut d = std::mem::take(&mut self.scratch2);
                let r = s.read_into(addr, len, &mut d);
                self.scratch2 = d;
                if let Err(e) = r {
                    tracing::debug!(id, addr, len, error = e.0, "emulated servo: read refused");
                    let mut bytes = Vec::new();
                    let _ = packet::encode_status(&mut bytes, id, e, &[], &mut self.scratch);
                    self.schedule(bytes, rdt, t, faults, out);
                    return;
                }
            }
            None => self.scratch2.extend_from_slice(data),
        }
        let mut bytes = Vec::with_capacity(packet::status_len(self.scratch2.len()) + 4);
        let d = std::mem::take(&mut self.scratch2);
        let _ = packet::encode_status(&mut bytes, id, error, &d, &mut self.scratch);
        self.scratch2 = d;
        self.schedule(bytes, rdt, t, faults, out);
    }

    fn schedule(
        &mut self,
        mut bytes: Vec<u8>,
        rdt: Duration,
        t: &mut Duration,
        faults: &Faults,
        out: &mut Vec<Reply>,
    ) {
        if faults.crc_error_rate > 0.0 && self.rand() < faults.crc_error_rate {
            let n = bytes.len();
            if n > 0 {
                bytes[n - 1] ^= 0x5A;
            }
        }
        if faults.drop_rate > 0.0 && self.rand() < faults.drop_rate && !bytes.is_empty() {
            let k = ((self.rand() * bytes.len() as f64) as usize).min(bytes.len() - 1);
            bytes.remove(k);
        }
        *t += rdt + wire_time(bytes.len(), self.line_baud);
        self.stats.replies += 1;
        out.push(Reply { at: *t, bytes });
    }

    fn handle_packet(&mut self, pkt: &[u8], mut t: Duration, out: &mut Vec<Reply>) -> Duration {
        let (id, code, params) = match packet::decode(pkt, &mut self.scratch) {
            Ok(d) => (d.id, d.code, d.params.to_vec()),
            Err(_) => return t,
        };
        let (frame, faults) = {
            let now = self.elapsed();
            let mut c = match self.control.lock() {
                Ok(g) => g,
                Err(p) => p.into_inner(),
            };
            if c.power_cycle {
                c.power_cycle = false;
                for s in &mut self.servos {
                    s.power_cycle();
                }
            }
            let motion_t = c.motion_start.map_or(now, |s| s.elapsed().as_secs_f64());
            let frame = match (&c.motion, self.gravity.as_mut()) {
                (Motion::Released { gripper }, Some(g)) => g.step(now, &self.servos, *gripper),
                (m, g) => {
                    let f = m.sample(motion_t);
                    if let Some(g) = g {
                        g.hold(&f);
                    }
                    f
                }
            };
            (frame, c.faults.clone())
        };
        let now = self.elapsed();
        for s in &mut self.servos {
            s.refresh(now, &frame);
        }
        let Some(inst) = Instruction::from_code(code) else {
            if let Some(i) = self.answering(id, &faults.silent) {
                self.push_reply(i, StatusError(0x02), None, &[], &mut t, &faults, out);
            }
            return t;
        };
        let u16_at = |p: &[u8], k: usize| -> Option<u16> {
            Some(u16::from_le_bytes([*p.get(k)?, *p.get(k + 1)?]))
        };
        match inst {
            Instruction::Ping => {
                let targets: Vec<usize> = if id == BROADCAST_ID {
                    (0..self.servos.len())
                        .filter(|&i| {
                            self.answering(self.servos[i].id(), &faults.silent)
                                .is_some()
                        })
                        .collect()
                } else {
                    self.answering(id, &faults.silent).into_iter().collect()
                };
                for i in targets {
                    let d = self.servos[i].ping_data();
                    self.push_reply(i, StatusError(0), None, &d, &mut t, &faults, out);
                }
            }
            Instruction::Read => {
                let Some(i) = self.answering(id, &faults.silent) else {
                    return t;
                };
                if self.servos[i].status_return_level() == 0 {
                    return t;
                }
                match (u16_at(&params, 0), u16_at(&params, 2)) {
                    (Some(a), Some(l)) if params.len() == 4 => {
                        self.push_reply(i, StatusError(0), Some((a, l)), &[], &mut t, &faults, out)
                    }
                    _ => self.push_reply(i, StatusError(0x05), None, &[], &mut t, &faults, out),
                }
            }
            Instruction::Write | Instruction::RegWrite => {
                let Some(a) = u16_at(&params, 0) else {
                    return t;
                };
                let data = &params[2..];
                let targets: Vec<usize> = if id == BROADCAST_ID {
                    (0..self.servos.len()).collect()
                } else {
                    self.answering(id, &faults.silent).into_iter().collect()
                };
                for i in targets {
                    let old_id = self.servos[i].id();
                    let err = if inst == Instruction::Write {
                        self.servos[i].write(a, data)
                    } else {
                        self.servos[i].reg_write(a, data)
                    };
                    if id != BROADCAST_ID && self.servos[i].status_return_level() >= 2 {
                        // The reply comes from the old ID at the old baud.
                        let mut bytes = Vec::new();
                        let _ =
                            packet::encode_status(&mut bytes, old_id, err, &[], &mut self.scratch);
                        let rdt =
                            Duration::from_micros(u64::from(self.servos[i].return_delay_us()));
                        self.schedule(bytes, rdt, &mut t, &faults, out);
                    }
                }
            }
            Instruction::Reboot => {
                let Some(i) = self.answering(id, &faults.silent) else {
                    return t;
                };
                self.push_reply(i, StatusError(0), None, &[], &mut t, &faults, out);
                self.servos[i].power_cycle();
            }
            Instruction::Action => {
                let targets: Vec<usize> = if id == BROADCAST_ID {
                    (0..self.servos.len()).collect()
                } else {
                    self.answering(id, &faults.silent).into_iter().collect()
                };
                for i in targets {
                    let err = self.servos[i].action();
                    if id != BROADCAST_ID && self.servos[i].status_return_level() >= 2 {
                        self.push_reply(i, err, None, &[], &mut t, &faults, out);
                    }
                }
            }
            Instruction::FactoryReset => {
                let option = params.first().copied().unwrap_or(0xFF);
                if id == BROADCAST_ID {
                    // A broadcast Reset All is not executed (it would give every servo ID 1).
                    if option != 0xFF {
                        for s in &mut self.servos {
                            let _ = s.factory_reset(option);
                        }
                    } else {
                        tracing::debug!("emulator: broadcast factory reset 0xFF ignored");
                    }
                    return t;
                }
                let Some(i) = self.answering(id, &faults.silent) else {
                    return t;
                };
                if params.len() != 1 {
                    self.push_reply(i, DATA_LENGTH_ERROR, None, &[], &mut t, &faults, out);
                    return t;
                }
                // The status comes from the old ID at the old baud rate, then the servo resets.
                let mut probe = self.servos[i].clone();
                let answers = self.servos[i].status_return_level() >= 2;
                match probe.factory_reset(option) {
                    Ok(()) => {
                        if answers {
                            self.push_reply(i, StatusError(0), None, &[], &mut t, &faults, out);
                        }
                        self.servos[i] = probe;
                    }
                    Err(e) if answers => self.push_reply(i, e, None, &[], &mut t, &faults, out),
                    Err(_) => {}
                }
            }
            Instruction::Clear => {
                let Some(i) = self.answering(id, &faults.silent) else {
                    if id == BROADCAST_ID && params == CLEAR_MULTI_TURN {
                        for s in &mut self.servos {
                            let _ = s.clear_multi_turn();
                        }
                    }
                    return t;
                };
                let err = if params == CLEAR_MULTI_TURN {
                    match self.servos[i].clear_multi_turn() {
                        Ok(()) => StatusError(0),
                        Err(e) => e,
                    }
                } else {
                    // Other Clear options (error clear on newer models) are not on these.
                    tracing::warn!(id, ?params, "emulator: Clear option refused");
                    INSTRUCTION_ERROR
                };
                if self.servos[i].status_return_level() >= 2 {
                    self.push_reply(i, err, None, &[], &mut t, &faults, out);
                }
            }
            Instruction::SyncRead | Instruction::FastSyncRead => {
                let (Some(a), Some(l)) = (u16_at(&params, 0), u16_at(&params, 2)) else {
                    return t;
                };
                let ids = params.get(4..).unwrap_or(&[]).to_vec();
                if id != BROADCAST_ID || l == 0 {
                    return t;
                }
                if inst == Instruction::SyncRead {
                    for &sid in &ids {
                        // A servo that does not answer leaves a gap; the host times out on it.
                        if let Some(i) = self.answering(sid, &faults.silent) {
                            self.push_reply(
                                i,
                                StatusError(0),
                                Some((a, l)),
                                &[],
                                &mut t,
                                &faults,
                                out,
                            );
                        } else {
                            break;
                        }
                    }
                } else {
                    let reqs: Vec<(u8, u16, u16)> = ids.iter().map(|&i| (i, a, l)).collect();
                    self.fast_reply(&reqs, &mut t, &faults, out);
                }
            }
            Instruction::BulkRead | Instruction::FastBulkRead => {
                if id != BROADCAST_ID {
                    return t;
                }
                let reqs: Vec<(u8, u16, u16)> = params
                    .chunks_exact(5)
                    .map(|c| {
                        (
                            c[0],
                            u16::from_le_bytes([c[1], c[2]]),
                            u16::from_le_bytes([c[3], c[4]]),
                        )
                    })
                    .collect();
                if params.len() % 5 != 0 || reqs.is_empty() {
                    return t;
                }
                if inst == Instruction::FastBulkRead {
                    self.fast_reply(&reqs, &mut t, &faults, out);
                    return t;
                }
                for (sid, a, l) in reqs {
                    if let Some(i) = self.answering(sid, &faults.silent) {
                        self.push_reply(i, StatusError(0), Some((a, l)), &[], &mut t, &faults, out);
                    } else {
                        break;
                    }
                }
            }
            Instruction::SyncWrite => {
                let (Some(a), Some(l)) = (u16_at(&params, 0), u16_at(&params, 2)) else {
                    return t;
                };
                let l = l as usize;
                if l == 0 {
                    return t;
                }
                for chunk in params.get(4..).unwrap_or(&[]).chunks_exact(l + 1) {
                    if let Some(i) = self.servos.iter().position(|s| s.id() == chunk[0]) {
                        let _ = self.servos[i].write(a, &chunk[1..]);
                    }
                }
            }
            Instruction::BulkWrite => {
                let mut k = 0;
                while k + 5 <= params.len() {
                    let sid = params[k];
                    let a = u16::from_le_bytes([params[k + 1], params[k + 2]]);
                    let l = u16::from_le_bytes([params[k + 3], params[k + 4]]) as usize;
                    let Some(data) = params.get(k + 5..k + 5 + l) else {
                        break;
                    };
                    if let Some(i) = self.servos.iter().position(|s| s.id() == sid) {
                        let _ = self.servos[i].write(a, data);
                    }
                    k += 5 + l;
                }
            }
            // A status packet on the line is another servo's reply: servos ignore it.
            Instruction::Status => {}
        }
        t
    }

    /// The one reply of Fast Sync Read and Fast Bulk Read, from ID 0xFE:
    /// `55 [ERR ID DATA CRC]×n`, each CRC the running CRC of the packet so far, the last one the
    /// packet CRC. Every listed servo must answer; a servo that refuses its read sends its error
    /// with zeros.
    fn fast_reply(
        &mut self,
        reqs: &[(u8, u16, u16)],
        t: &mut Duration,
        faults: &Faults,
        out: &mut Vec<Reply>,
    ) {
        let total = 8 + reqs.iter().map(|r| r.2 as usize + 4).sum::<usize>();
        if reqs.is_empty() || total > packet::MAX_PACKET_LEN {
            return;
        }
        let mut idx = Vec::with_capacity(reqs.len());
        for &(sid, _, _) in reqs {
            match self.answering(sid, &faults.silent) {
                Some(i) => idx.push(i),
                None => return,
            }
        }
        let mut bytes = Vec::with_capacity(total);
        bytes.extend_from_slice(&packet::HEADER);
        bytes.push(BROADCAST_ID);
        let plen = (total - 7) as u16;
        bytes.extend_from_slice(&plen.to_le_bytes());
        bytes.push(Instruction::Status as u8);
        let mut rdt = Duration::ZERO;
        let mut data = std::mem::take(&mut self.scratch2);
        for (&i, &(_, addr, len)) in idx.iter().zip(reqs) {
            let s = &self.servos[i];
            rdt += Duration::from_micros(u64::from(s.return_delay_us()));
            match s.read_into(addr, len, &mut data) {
                Ok(()) => {
                    bytes.push(0);
                    bytes.push(s.id());
                    bytes.extend_from_slice(&data);
                }
                Err(e) => {
                    bytes.push(e.0);
                    bytes.push(s.id());
                    bytes.extend(std::iter::repeat_n(0, len as usize));
                }
            }
            let c = crc::crc16(&bytes);
            bytes.extend_from_slice(&c.to_le_bytes());
        }
        self.scratch2 = data;
        self.schedule(bytes, rdt, t, faults, out);
    }
}
