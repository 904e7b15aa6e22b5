//! GELLO leader arms as an [`InputDevice`]: one reader thread per arm does a Sync Read of all
//! eight servos (velocity + position, `@128 ×8`, as GELLO does) as fast as the bus allows and
//! publishes the mapped joints through a lock-free latest-value slot; `poll` only reads the slots
//! and runs forward kinematics of the leader's own model.
//!
//! A real GELLO has no clutch: an arm is reported `engaged` (and `tracked`) while its bus is
//! healthy (its last read succeeded, or fewer than [`LeaderOptions::unhealthy_after`] reads in a
//! row failed). Start safety belongs to [`crate::engage::EngageGate`].

use crate::bus::{Bus, BusConfig};
use crate::calib::{ALL_IDS, Calibration, CalibrationFile, JointMap, RawPose};
use crate::compensation::{Compensator, LeaderCompensation, Rendered};
use crate::control_table::{self as ct, ServoModel};
use crate::emulator::{ArmBuild, BusEmulator, EmulatedTransport, EmulatorHandle, Motion};
use crate::serial::SerialTransport;
use crate::slot::SeqSlot;
use crate::transport::Transport;
use crate::{DxlError, calib};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use unibidex_core::{Arm, Bimanual, JointVec, Modality, Nanos, Sample};
use unibidex_hal::{DecodeCounts, InputDevice, Poll, SampleTiming, SharedHistogram};
use unibidex_model::{Data, Model, Xarm7Options, forward_kinematics};

/// Words in a published arm reading: stamp, healthy, q[7], dq[7], gripper, reads, errors,
/// current[7], started.
const READING_WORDS: usize = 27;
/// Words in a haptic command: mode, contact torques[7] (f64 bits, robot convention, N·m), the
/// command's hand-off time (monotonic ns).
const HAPTIC_WORDS: usize = 9;
/// Words in a rendered record: currents[8], total[7], gravity[7], contact[7], cue version.
const RENDERED_WORDS: usize = 30;

/// One arm's latest reading.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmReading {
    /// When the read completed (process monotonic clock).
    pub stamp: Nanos,
    /// When the read began: its instruction went out on the bus (process monotonic clock).
    pub started: Nanos,
    /// Whether the bus is healthy.
    pub healthy: bool,
    /// Joint angles, rad.
    pub q: [f64; 7],
    /// Joint velocities, rad/s.
    pub dq: [f64; 7],
    /// Gripper 0 (open) .. 1 (closed).
    pub gripper: f64,
    /// Sync Reads completed.
    pub reads: u64,
    /// Sync Reads failed.
    pub errors: u64,
    /// Present Current of the joint servos, in the servo's current units (1 mA on XL330,
    /// 2.69 mA on XM430).
    pub current: [i16; 7],
}

impl ArmReading {
    fn to_words(self) -> [u64; READING_WORDS] {
        let mut w = [0u64; READING_WORDS];
        w[0] = self.stamp.0;
        w[1] = u64::from(self.healthy);
        for j in 0..7 {
            w[2 + j] = self.q[j].to_bits();
            w[9 + j] = self.dq[j].to_bits();
        }
        w[16] = self.gripper.to_bits();
        w[17] = self.reads;
        w[18] = self.errors;
        for j in 0..7 {
            w[19 + j] = self.current[j] as u16 as u64;
        }
        w[26] = self.started.0;
        w
    }

    fn from_words(w: &[u64; READING_WORDS]) -> Self {
        let mut r = ArmReading {
            stamp: Nanos(w[0]),
            started: Nanos(w[26]),
            healthy: w[1] != 0,
            gripper: f64::from_bits(w[16]),
            reads: w[17],
            errors: w[18],
            ..Default::default()
        };
        for j in 0..7 {
            r.q[j] = f64::from_bits(w[2 + j]);
            r.dq[j] = f64::from_bits(w[9 + j]);
            r.current[j] = w[19 + j] as u16 as i16;
        }
        r
    }
}

/// Haptic modes the reader thread applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum HapticMode {
    /// Torque off: the passive leader.
    Off = 0,
    /// Operating Mode 0: Goal Current drives the joints.
    Current = 1,
    /// Operating Mode 5: current-based position (Goal Current limits the holding torque).
    CurrentBasedPosition = 2,
}

/// What an arm's reader thread shares with the control thread.
#[derive(Debug)]
pub struct ArmShared {
    reading: SeqSlot<READING_WORDS>,
    haptic: SeqSlot<HAPTIC_WORDS>,
    rendered: SeqSlot<RENDERED_WORDS>,
    /// A new torque rendering for the reader thread, which takes it with a `try_lock` (it never
    /// waits on it).
    next_compensator: Mutex<Option<Box<Compensator>>>,
    alive: AtomicBool,
    cycles: AtomicU64,
    last_error: Mutex<Option<String>>,
    /// A haptic command's hand-off ([`ArmShared::command_torques`]) to the end of the first
    /// goal-current Sync Write that carries it, ns (recorded by the reader thread).
    haptic_out: SharedHistogram,
    /// Joint servo model (for current conversion).
    pub joint_model: ServoModel,
    /// Calibration signs (robot joint direction → servo direction).
    pub signs: [f64; 7],
    /// Current limit of the joint servos in current units.
    pub current_limit: u16,
}

impl ArmShared {
    /// The latest reading and its version (0 = none yet).
    pub fn reading(&self) -> (ArmReading, u64) {
        // A reader only fails when a writer keeps racing it: try again, as a seqlock does.
        let (w, v) = loop {
            if let Some(r) = self.reading.read() {
                break r;
            }
        };
        (ArmReading::from_words(&w), v)
    }

    /// The last bus error, if any (for status displays; not for the control loop).
    pub fn last_error(&self) -> Option<String> {
        match self.last_error.lock() {
            Ok(g) => g.clone(),
            Err(p) => p.into_inner().clone(),
        }
    }

    /// Publishes the contact torque to render (robot joint convention, N·m) in a mode; the reader
    /// thread adds the compensation and turns the sum into goal currents after each read.
    /// Allocation- and lock-free.
    pub fn command_torques(&self, mode: HapticMode, torques: &[f64; 7]) {
        let mut w = [0u64; HAPTIC_WORDS];
        w[0] = mode as u64;
        for (k, t) in torques.iter().enumerate() {
            w[1 + k] = t.to_bits();
        }
        w[8] = unibidex_core::monotonic_now().0;
        self.haptic.write(&w);
    }

    /// Each haptic command's hand-off to the end of the first goal-current Sync Write that
    /// carries it, ns (the leader's command-out stage).
    pub fn haptic_out(&self) -> &SharedHistogram {
        &self.haptic_out
    }

    /// The version of the last [`ArmShared::command_torques`] (the number of commands so far).
    pub fn command_version(&self) -> u64 {
        self.haptic.version()
    }

    /// What the reader thread last wrote to the servos (none before its first write).
    pub fn rendered(&self) -> Option<Rendered> {
        let (w, v) = loop {
            if let Some(r) = self.rendered.read() {
                break r;
            }
        };
        if v == 0 {
            return None;
        }
        let mut r = Rendered::default();
        for k in 0..8 {
            r.currents[k] = w[k] as u16 as i16;
        }
        for j in 0..7 {
            r.total[j] = f64::from_bits(w[8 + j]);
            r.gravity[j] = f64::from_bits(w[15 + j]);
            r.contact[j] = f64::from_bits(w[22 + j]);
        }
        r.cue = w[29];
        Some(r)
    }

    fn publish_rendered(&self, r: &Rendered) {
        let mut w = [0u64; RENDERED_WORDS];
        for k in 0..8 {
            w[k] = r.currents[k] as u16 as u64;
        }
        for j in 0..7 {
            w[8 + j] = r.total[j].to_bits();
            w[15 + j] = r.gravity[j].to_bits();
            w[22 + j] = r.contact[j].to_bits();
        }
        w[29] = r.cue;
        self.rendered.write(&w);
    }

    /// Hands a new torque rendering to the reader thread (it takes it after its next read).
    pub fn set_compensator(&self, c: Compensator) {
        let mut g = match self.next_compensator.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        };
        *g = Some(Box::new(c));
    }

    /// `true` while the reader thread runs.
    pub fn alive(&self) -> bool {
        self.alive.load(Ordering::Acquire)
    }
}

/// Options of the leader reader threads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderOptions {
    /// Minimum period between reads (`None`: as fast as the bus allows).
    pub min_period: Option<Duration>,
    /// Reads failing in a row before an arm is reported unhealthy.
    pub unhealthy_after: u32,
    /// Bus settings.
    pub bus: BusConfig,
}

impl Default for LeaderOptions {
    fn default() -> Self {
        Self {
            min_period: None,
            unhealthy_after: 3,
            bus: BusConfig {
                retries: 0,
                ..BusConfig::default()
            },
        }
    }
}

/// Reads the raw pose (rad) of all eight servos with one Sync Read of position.
pub fn read_raw_pose<T: Transport>(bus: &mut Bus<T>) -> Result<RawPose, DxlError> {
    let mut buf = [0u8; 32];
    bus.sync_read(ct::PRESENT_POSITION, 4, &ALL_IDS, &mut buf)?;
    let mut p = RawPose {
        joints: [0.0; 7],
        gripper: 0.0,
    };
    for k in 0..8 {
        let v = i32::from_le_bytes([buf[4 * k], buf[4 * k + 1], buf[4 * k + 2], buf[4 * k + 3]]);
        let r = ct::ticks_to_rad(v);
        if k < 7 {
            p.joints[k] = r;
        } else {
            p.gripper = r;
        }
    }
    Ok(p)
}

/// Checks that all eight servos answer a Ping and returns the joint servos' model.
pub fn probe_arm<T: Transport>(bus: &mut Bus<T>) -> Result<ServoModel, DxlError> {
    let mut joint_model = None;
    for id in ALL_IDS {
        let p = bus.ping(id)?;
        let m = ServoModel::from_number(p.model).ok_or_else(|| {
            DxlError::Protocol(format!(
                "servo {id} is model {} which this driver does not know (XL330-M288 = 1200, XM430-W350 = 1020)",
                p.model
            ))
        })?;
        if id == 1 {
            joint_model = Some(m);
        }
    }
    joint_model.ok_or_else(|| DxlError::Protocol("no joint servo 1".into()))
}

fn worker<T: Transport>(
    mut bus: Bus<T>,
    cal: Calibration,
    shared: Arc<ArmShared>,
    stop: Arc<AtomicBool>,
    opts: LeaderOptions,
    mut comp: Box<Compensator>,
) {
    let mut map = JointMap::new(&cal);
    let mut buf = [0u8; 80];
    let mut reading = ArmReading::default();
    let mut fails = 0u32;
    let mut haptic_version = 0u64;
    // The hand-off time of a command not yet written to the bus.
    let mut pending_since: Option<u64> = None;
    let mut mode = HapticMode::Off;
    let mut currents = [0u8; 16];
    let mut raw = [0.0; 7];
    let mut contact = [0.0; 7];
    while !stop.load(Ordering::Relaxed) {
        let t0 = Instant::now();
        let started = unibidex_core::monotonic_now();
        // GELLO reads velocity + position (@128 ×8); two more bytes per servo bring Present
        // Current (@126) for the haptic loop.
        let read_ok = match bus.sync_read(ct::PRESENT_CURRENT, 10, &ALL_IDS, &mut buf) {
            Ok(()) => {
                let mut vel = [0.0; 8];
                let mut grip_raw = 0.0;
                for k in 0..8 {
                    let b = &buf[10 * k..10 * k + 10];
                    let c = i16::from_le_bytes([b[0], b[1]]);
                    let v = i32::from_le_bytes([b[2], b[3], b[4], b[5]]);
                    let p = i32::from_le_bytes([b[6], b[7], b[8], b[9]]);
                    vel[k] = ct::velocity_to_rad_s(v);
                    if k < 7 {
                        raw[k] = ct::ticks_to_rad(p);
                        reading.current[k] = c;
                    } else {
                        grip_raw = ct::ticks_to_rad(p);
                    }
                }
                reading.q = map.map(&raw);
                for j in 0..7 {
                    reading.dq[j] = cal.signs[j] * vel[j];
                }
                reading.gripper = cal.gripper(grip_raw);
                reading.reads += 1;
                reading.healthy = true;
                reading.started = started;
                reading.stamp = unibidex_core::monotonic_now();
                fails = 0;
                shared.reading.write(&reading.to_words());
                true
            }
            Err(e) => {
                reading.errors += 1;
                fails += 1;
                if fails == opts.unhealthy_after {
                    tracing::warn!(error = %e, "leader bus unhealthy");
                    if let Ok(mut g) = shared.last_error.lock() {
                        *g = Some(e.to_string());
                    }
                }
                if fails >= opts.unhealthy_after && reading.healthy {
                    reading.healthy = false;
                    reading.stamp = unibidex_core::monotonic_now();
                    shared.reading.write(&reading.to_words());
                }
                if matches!(e, DxlError::Io { .. } | DxlError::Serial { .. }) {
                    // The port is gone.
                    reading.healthy = false;
                    shared.reading.write(&reading.to_words());
                    break;
                }
                false
            }
        };
        // A new rendering, if one waits (never waits for it; the old one is freed here, off the
        // control thread).
        if let Ok(mut g) = shared.next_compensator.try_lock()
            && let Some(c) = g.take()
        {
            comp = c;
        }
        // Haptic commands (latest value).
        let (w, v) = shared
            .haptic
            .read()
            .unwrap_or(([0; HAPTIC_WORDS], haptic_version));
        if v != haptic_version {
            haptic_version = v;
            let want = match w[0] {
                1 => HapticMode::Current,
                2 => HapticMode::CurrentBasedPosition,
                _ => HapticMode::Off,
            };
            if want != mode {
                if let Err(e) = switch_mode(&mut bus, want, &raw, &cal) {
                    tracing::warn!(error = %e, "could not switch leader haptic mode");
                } else {
                    mode = want;
                }
            }
            for j in 0..7 {
                contact[j] = f64::from_bits(w[1 + j]);
            }
            pending_since = (w[8] != 0).then_some(w[8]);
        }
        // Goal currents after every good read while the servos render: the compensation follows
        // the arm at the bus rate, whatever the control loop does.
        if mode != HapticMode::Off && read_ok {
            let mut r = comp.currents(&reading.q, &reading.dq, &contact);
            r.cue = haptic_version;
            for k in 0..8 {
                let c = r.currents[k].to_le_bytes();
                currents[2 * k] = c[0];
                currents[2 * k + 1] = c[1];
            }
            match bus.sync_write(ct::GOAL_CURRENT, 2, &ALL_IDS, &currents) {
                Ok(()) => {
                    if let Some(since) = pending_since.take() {
                        let now = unibidex_core::monotonic_now().0;
                        shared.haptic_out.record_ns(now.saturating_sub(since));
                    }
                    shared.publish_rendered(&r);
                }
                Err(e) => tracing::debug!(error = %e, "goal current sync write failed"),
            }
        } else if mode == HapticMode::Off {
            // Nothing is written while torque is off: no command is waiting for the bus.
            pending_since = None;
        }
        shared.cycles.fetch_add(1, Ordering::Relaxed);
        if let Some(p) = opts.min_period {
            let el = t0.elapsed();
            if el < p {
                std::thread::sleep(p - el);
            }
        }
    }
    if mode != HapticMode::Off {
        let _ = bus.set_torque(&ALL_IDS, false);
    }
    shared.alive.store(false, Ordering::Release);
}

fn switch_mode<T: Transport>(
    bus: &mut Bus<T>,
    mode: HapticMode,
    raw: &[f64; 7],
    _cal: &Calibration,
) -> Result<(), DxlError> {
    bus.set_torque(&ALL_IDS, false)?;
    let op = match mode {
        HapticMode::Off => return Ok(()),
        HapticMode::Current => ct::OperatingMode::Current,
        HapticMode::CurrentBasedPosition => ct::OperatingMode::CurrentBasedPosition,
    };
    for id in ALL_IDS {
        bus.write_u8(id, ct::OPERATING_MODE, op as u8)?;
        // Start from zero current; in mode 5 hold the present position.
        bus.write(id, ct::GOAL_CURRENT, &0i16.to_le_bytes())?;
        if mode == HapticMode::CurrentBasedPosition {
            let p = bus.read_i32(id, ct::PRESENT_POSITION)?;
            bus.write_i32(id, ct::GOAL_POSITION, p)?;
        }
    }
    let _ = raw;
    bus.set_torque(&ALL_IDS, true)
}

struct ArmLink {
    shared: Arc<ArmShared>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    last_version: u64,
    model: Model,
    data: Data<7>,
}

impl Drop for ArmLink {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Two GELLO leader arms as an input device.
pub struct LeaderInput {
    arms: Bimanual<ArmLink>,
    calibrations: Bimanual<Calibration>,
    seq: u64,
    emulators: Option<Bimanual<EmulatorHandle>>,
    compensation: Bimanual<LeaderCompensation>,
    /// The newest fresh sample's bus read: began, completed.
    timing: Option<SampleTiming>,
}

impl std::fmt::Debug for LeaderInput {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LeaderInput")
            .field("seq", &self.seq)
            .finish()
    }
}

fn model_error(e: unibidex_model::ModelError) -> DxlError {
    DxlError::Config(format!("leader model: {e}"))
}

impl LeaderInput {
    /// Starts one reader thread per arm over already-open buses.
    pub fn from_buses<T: Transport + 'static>(
        buses: Bimanual<(Bus<T>, Calibration)>,
        opts: LeaderOptions,
    ) -> Result<Self, DxlError> {
        let model = Model::xarm7(&Xarm7Options::default());
        let (l, r) = (buses.left, buses.right);
        let calibrations = Bimanual::new(l.1.clone(), r.1.clone());
        let left = Self::spawn(Arm::Left, l.0, l.1, &model, opts)?;
        let right = Self::spawn(Arm::Right, r.0, r.1, &model, opts)?;
        Ok(Self {
            arms: Bimanual::new(left, right),
            calibrations,
            seq: 0,
            emulators: None,
            compensation: Bimanual::default(),
            timing: None,
        })
    }

    fn spawn<T: Transport + 'static>(
        arm: Arm,
        mut bus: Bus<T>,
        cal: Calibration,
        model: &Model,
        opts: LeaderOptions,
    ) -> Result<ArmLink, DxlError> {
        let joint_model = probe_arm(&mut bus)?;
        // GELLO starts passive: torque off on every servo.
        bus.set_torque(&ALL_IDS, false)?;
        let current_limit = bus.read_u16(1, ct::CURRENT_LIMIT)?;
        bus.set_config(opts.bus);
        let shared = Arc::new(ArmShared {
            reading: SeqSlot::default(),
            haptic: SeqSlot::default(),
            rendered: SeqSlot::default(),
            next_compensator: Mutex::new(None),
            alive: AtomicBool::new(true),
            cycles: AtomicU64::new(0),
            last_error: Mutex::new(None),
            haptic_out: SharedHistogram::new(),
            joint_model,
            signs: cal.signs,
            current_limit,
        });
        let stop = Arc::new(AtomicBool::new(false));
        let (s2, st2) = (shared.clone(), stop.clone());
        let comp = Box::new(Compensator::new(
            &LeaderCompensation::default(),
            crate::compensation::gello_xarm7_model()?,
            joint_model,
            cal.signs,
            current_limit,
        )?);
        let thread = std::thread::Builder::new()
            .name(format!("leader-{}", arm.name()))
            .spawn(move || worker(bus, cal, s2, st2, opts, comp))
            .map_err(|source| DxlError::Io {
                port: format!("leader-{} thread", arm.name()),
                source,
            })?;
        Ok(ArmLink {
            shared,
            stop,
            thread: Some(thread),
            last_version: 0,
            model: model.clone(),
            data: Data::<7>::new(model).map_err(model_error)?,
        })
    }

    /// Opens two leader arms on serial ports (by-id paths recommended) with their calibrations
    /// from `calib_file` (looked up by each adapter's serial number).
    pub fn open(left_port: &str, right_port: &str, calib_file: &Path) -> Result<Self, DxlError> {
        let file = CalibrationFile::load(calib_file)?;
        let open = |port: &str| -> Result<(Bus<SerialTransport>, Calibration), DxlError> {
            let adapter = adapter_id_for(port);
            let cal = file.get(&adapter, port, calib_file)?.clone();
            let t = SerialTransport::open(port, cal.baud)?;
            Ok((Bus::new(t), cal))
        };
        let l = open(left_port)?;
        let r = open(right_port)?;
        Self::from_buses(Bimanual::new(l, r), LeaderOptions::default())
    }

    /// Two emulated GELLO arms on in-process buses at 4 Mbps with real bus timing (Return Delay
    /// Time 0), calibrated with the real procedure (calibration pose, then check pose), then moved
    /// by the scripted operator seeded with `seed`.
    ///
    /// The reader threads pace themselves to at most one read per millisecond (the emulator's
    /// timing is real, so free-running readers would spin a core each).
    pub fn emulated(seed: u64) -> Result<Self, DxlError> {
        Self::emulated_with(
            seed,
            LeaderOptions {
                min_period: Some(Duration::from_millis(1)),
                ..LeaderOptions::default()
            },
        )
    }

    /// As [`LeaderInput::emulated`], with the emulated operators' motions (started once both
    /// arms are calibrated, a replay at its first frame) instead of the scripted one; `exact` as
    /// in an assembly without errors (the mapped joints are the motion's).
    pub fn emulated_following(
        seed: u64,
        motions: Bimanual<Motion>,
        exact: bool,
    ) -> Result<Self, DxlError> {
        let me = Self::emulated_built(
            seed,
            LeaderOptions {
                min_period: Some(Duration::from_millis(1)),
                ..LeaderOptions::default()
            },
            exact,
        )?;
        let t0 = unibidex_core::monotonic_now();
        if let Some(h) = me.emulator_handles() {
            for arm in Arm::BOTH {
                h[arm].start_motion(motions[arm].clone());
            }
        }
        // The first reading a caller sees is of the new motion.
        let waited = Instant::now();
        while waited.elapsed() < Duration::from_secs(1)
            && !Arm::BOTH
                .iter()
                .all(|&arm| me.arms[arm].shared.reading().0.started > t0)
        {
            std::thread::sleep(Duration::from_millis(1));
        }
        Ok(me)
    }

    /// As [`LeaderInput::emulated`], with reader options.
    pub fn emulated_with(seed: u64, opts: LeaderOptions) -> Result<Self, DxlError> {
        Self::emulated_built(seed, opts, false)
    }

    /// `exact`: the arms are assembled without the emulator's assembly errors (up to 2° per
    /// servo, which the calibration cannot see), so the mapped joints are the operator's.
    fn emulated_built(seed: u64, opts: LeaderOptions, exact: bool) -> Result<Self, DxlError> {
        let mut handles = Vec::new();
        let mut buses = Vec::new();
        for (k, arm) in Arm::BOTH.iter().enumerate() {
            let mut build = ArmBuild::gello_xarm7(seed.wrapping_add(k as u64));
            if exact {
                for m in &mut build.mountings {
                    let q = std::f64::consts::FRAC_PI_2;
                    m.offset = (m.offset / q).round() * q;
                }
            }
            let emu = BusEmulator::gello(&build, 4_000_000, 0, Motion::Script { seed });
            let t = EmulatedTransport::new(emu, true, &format!("emulated-{}", arm.name()));
            let h = t.handle();
            let mut bus = Bus::new(t);
            let cal = calibrate_emulated(&mut bus, &h)?;
            h.set_motion(Motion::Script {
                seed: seed.wrapping_add(17 * k as u64),
            });
            handles.push(h);
            buses.push((bus, cal));
        }
        let r = buses.pop();
        let l = buses.pop();
        let (Some(l), Some(r)) = (l, r) else {
            return Err(DxlError::Config("emulated arms".into()));
        };
        let mut me = Self::from_buses(Bimanual::new(l, r), opts)?;
        let hr = handles.pop();
        let hl = handles.pop();
        if let (Some(hl), Some(hr)) = (hl, hr) {
            me.emulators = Some(Bimanual::new(hl, hr));
        }
        Ok(me)
    }

    /// The emulators' handles (motion, faults) when built by [`LeaderInput::emulated`].
    pub fn emulator_handles(&self) -> Option<&Bimanual<EmulatorHandle>> {
        self.emulators.as_ref()
    }

    /// Uses a different kinematic model for one arm's tool pose (a leader URDF that is not
    /// isomorphic to the follower); the model must have 7 joints.
    pub fn set_leader_model(&mut self, arm: Arm, model: Model) -> Result<(), DxlError> {
        let data = Data::<7>::new(&model).map_err(model_error)?;
        let link = &mut self.arms[arm];
        link.model = model;
        link.data = data;
        Ok(())
    }

    /// Uses a leader URDF for one arm's tool pose (7 movable joints; `tip` defaults to the end of
    /// the deepest chain).
    pub fn set_leader_urdf(
        &mut self,
        arm: Arm,
        path: &Path,
        tip: Option<&str>,
    ) -> Result<(), DxlError> {
        let model = Model::from_urdf_file(path, tip).map_err(model_error)?;
        self.set_leader_model(arm, model)
    }

    /// The shared state of one arm (readings, haptic commands).
    pub fn shared(&self, arm: Arm) -> Arc<ArmShared> {
        self.arms[arm].shared.clone()
    }

    /// Sets one arm's torque rendering (gravity compensation, damping, contact scale, current
    /// bound, joint-limit margin); the reader thread takes it after its next read.
    pub fn set_compensation(&mut self, arm: Arm, cfg: &LeaderCompensation) -> Result<(), DxlError> {
        let s = &self.arms[arm].shared;
        let c = Compensator::new(cfg, cfg.model()?, s.joint_model, s.signs, s.current_limit)?;
        if cfg.gravity {
            tracing::info!(
                arm = arm.name(),
                model = c.model_name(),
                "leader gravity compensation on"
            );
        }
        s.set_compensator(c);
        self.compensation[arm] = cfg.clone();
        Ok(())
    }

    /// Each arm's torque rendering as last set.
    pub fn compensation(&self) -> &Bimanual<LeaderCompensation> {
        &self.compensation
    }

    /// The haptic output of these leaders.
    pub fn haptics(&self, mode: HapticMode) -> crate::haptic::LeaderHaptics {
        crate::haptic::LeaderHaptics::with_gains(
            Bimanual::new(self.shared(Arm::Left), self.shared(Arm::Right)),
            mode,
            Bimanual::new(
                self.compensation.left.contact_gain,
                self.compensation.right.contact_gain,
            ),
        )
    }

    /// Reads the current joints of both arms and checks them against the calibrations' check
    /// pose (waiting up to 1 s for the first reading). The teleop start calls this (with the
    /// operator holding the check pose) and refuses to run on an error, whose message says what
    /// to do.
    pub fn verify_check_pose(&self) -> Result<(), DxlError> {
        let cals = &self.calibrations;
        for arm in Arm::BOTH {
            // Right after opening, the reader thread may not have finished its first read.
            let t0 = Instant::now();
            let (mut r, mut v) = self.arms[arm].shared.reading();
            while (v == 0 || !r.healthy) && t0.elapsed() < Duration::from_secs(1) {
                std::thread::sleep(Duration::from_millis(5));
                (r, v) = self.arms[arm].shared.reading();
            }
            if v == 0 || !r.healthy {
                let why = self.arms[arm]
                    .shared
                    .last_error()
                    .unwrap_or_else(|| "no reading within 1 s".into());
                return Err(DxlError::Calibration(format!(
                    "the {} leader has no healthy reading: {why}",
                    arm.name()
                )));
            }
            cals[arm].check(&r.q, r.gripper)?;
        }
        Ok(())
    }

    /// The calibrations in use.
    pub fn calibrations(&self) -> &Bimanual<Calibration> {
        &self.calibrations
    }

    /// Read cycles completed per arm (for rate measurements).
    pub fn cycles(&self) -> Bimanual<u64> {
        Bimanual::new(
            self.arms.left.shared.cycles.load(Ordering::Relaxed),
            self.arms.right.shared.cycles.load(Ordering::Relaxed),
        )
    }
}

/// Runs the calibration procedure on an emulated arm: hold the calibration pose, read; hold the
/// check pose, read; solve.
pub fn calibrate_emulated<T: Transport>(
    bus: &mut Bus<T>,
    h: &EmulatorHandle,
) -> Result<Calibration, DxlError> {
    h.set_motion(Motion::Hold {
        q: calib::CALIB_POSE,
        gripper: 0.0,
    });
    let a = read_raw_pose(bus)?;
    h.set_motion(Motion::Hold {
        q: calib::CHECK_POSE,
        gripper: 1.0,
    });
    let b = read_raw_pose(bus)?;
    let adapter = bus.transport().adapter_id();
    let name = bus.transport().name();
    let baud = bus.transport().baud();
    calib::solve(&adapter, &name, baud, &a, &b)
}

/// The key of a port's calibration: the adapter's USB serial number, else the resolved path.
pub fn adapter_id_for(port: &str) -> String {
    let p = Path::new(port);
    crate::serial::usb_serial_number(p).unwrap_or_else(|| {
        std::fs::canonicalize(p)
            .map(|r| r.display().to_string())
            .unwrap_or_else(|_| port.to_string())
    })
}

impl InputDevice for LeaderInput {
    fn modality(&self) -> Modality {
        Modality::Lf
    }

    fn poll(&mut self, _now: Nanos, out: &mut Sample) -> Poll {
        let mut fresh = false;
        let mut alive = false;
        let mut stamp = out.stamp;
        for arm in Arm::BOTH {
            let link = &mut self.arms[arm];
            alive |= link.shared.alive();
            let (r, v) = link.shared.reading();
            if v == 0 || v == link.last_version {
                continue;
            }
            link.last_version = v;
            fresh = true;
            let a = &mut out.arms[arm];
            if r.healthy {
                let q = JointVec::from_column_slice(&r.q);
                forward_kinematics(&link.model, &mut link.data, &q);
                a.pose = link.data.tip;
                a.joints = Some(q);
                a.gripper = r.gripper;
            }
            a.engaged = r.healthy;
            a.tracked = r.healthy;
            if r.stamp > stamp {
                stamp = r.stamp;
                // The sample's newest reading: its read's start is where the sample began.
                self.timing = Some(SampleTiming {
                    origin: r.started.min(r.stamp),
                    arrival: r.stamp,
                });
            }
        }
        if fresh {
            self.seq += 1;
            out.seq = self.seq;
            out.stamp = stamp;
            Poll::Fresh
        } else if !alive {
            Poll::Disconnected
        } else {
            Poll::Stale
        }
    }

    /// The newest sample's bus read: its start (the instruction on the bus) to its completion.
    fn sample_timing(&self) -> Option<SampleTiming> {
        self.timing
    }

    /// A bus read newer than the last poll's has completed on either arm (lock-free).
    fn fresh_pending(&self) -> bool {
        Arm::BOTH.iter().any(|&arm| {
            let link = &self.arms[arm];
            let (_, v) = link.shared.reading();
            v != 0 && v != link.last_version
        })
    }

    /// Sync Reads of both arms that failed (a timeout, a corrupt or missing status packet), as
    /// the bus threads last published them: `parse_errors`. Not on the control path.
    fn decode_counts(&self) -> DecodeCounts {
        let parse_errors = Arm::BOTH
            .iter()
            .map(|&arm| self.arms[arm].shared.reading().0.errors)
            .sum();
        DecodeCounts {
            parse_errors,
            bad_timestamps: 0,
        }
    }
}
