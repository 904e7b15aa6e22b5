//! The command thread: owns the command socket, sends the latest command, measures round trips,
//! watches the status byte, and reconnects with backoff.

use super::XarmError;
use super::arm::{ArmShared, command_handed, command_origin, decode_command};
use super::client::XarmClient;
use super::follower::Target;
use super::options::XarmEndpoint;
use crate::codec::codes::{MODE_JOINT_VELOCITY, MODE_SERVO};
use crate::codec::message::VersionInfo;
use crate::codec::{Command, PROT_PRIVATE_V3, ReportKind, StatusByte, gripper};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use unibidex_core::{CommandMode, FollowerState, JointCommand};

fn xarm_mode(m: CommandMode) -> Option<u8> {
    match m {
        CommandMode::JointVelocity => Some(MODE_JOINT_VELOCITY),
        CommandMode::ServoJoint => Some(MODE_SERVO),
        CommandMode::Hold => None,
    }
}

/// Per-connection facts learnt at start-up.
#[derive(Debug, Clone, Copy)]
struct Link {
    /// Firmware ≥ 1.10.0 takes the detection byte of `set_mode`.
    mode_detection: bool,
    /// Current xArm mode (1 or 4).
    mode: u8,
}

fn firmware_ge(fw: (u32, u32, u32), v: (u32, u32, u32)) -> bool {
    fw >= v
}

/// Checks the status byte of a reply; a set error or warning bit reads the codes and latches
/// the fault.
fn check_status(sh: &ArmShared, c: &mut XarmClient, st: StatusByte) -> Result<(), XarmError> {
    if st.has_error() || st.has_warning() {
        let (e, w) = c.err_warn()?;
        sh.note_codes(e, w);
    }
    Ok(())
}

fn set_mode(
    sh: &ArmShared,
    c: &mut XarmClient,
    link: &mut Link,
    mode: u8,
) -> Result<(), XarmError> {
    let detection = link.mode_detection.then_some(0);
    let st = c.send(&Command::SetMode { mode, detection })?;
    check_status(sh, c, st)?;
    let st = c.send(&Command::SetState(0))?;
    check_status(sh, c, st)?;
    link.mode = mode;
    Ok(())
}

/// The start-up sequence. With `clean`, clears the controller error and warning first;
/// without it (after a reconnection) an existing code latches the fault instead.
pub(crate) fn startup(
    sh: &ArmShared,
    c: &mut XarmClient,
    clean: bool,
) -> Result<super::arm::Startup, XarmError> {
    let version = c.version()?;
    let info = VersionInfo::parse(&version).ok();
    let fw = info.as_ref().map(|i| i.firmware).unwrap_or((0, 0, 0));
    if sh.opts.protocol_v3 && firmware_ge(fw, (1, 8, 6)) {
        c.set_protocol(PROT_PRIVATE_V3);
    }
    if clean {
        c.send(&Command::CleanError)?;
        c.send(&Command::CleanWarn)?;
    }
    let (e, w) = c.err_warn()?;
    if e != 0 {
        sh.note_codes(e, w);
        return Err(XarmError::ControllerError { code: e });
    }
    if w != 0 && !clean {
        sh.note_codes(e, w);
        return Err(XarmError::ControllerWarning { code: w });
    }
    c.send(&Command::MotionEnable {
        servo_id: 8,
        enable: true,
    })?;
    let mut link = Link {
        mode_detection: firmware_ge(fw, (1, 10, 0)),
        mode: 0,
    };
    let mode = xarm_mode(sh.opts.mode).unwrap_or(MODE_JOINT_VELOCITY);
    set_mode(sh, c, &mut link, mode)?;
    let mut ready = false;
    for _ in 0..20 {
        let s = c.state()?;
        if s != 4 && s != 5 {
            ready = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    if !ready {
        return Err(XarmError::NotReady("state stayed 4/5 after set_state(0)"));
    }
    sh.controller_mode.store(mode, Ordering::Relaxed);
    let mut gripper_ok = false;
    if sh.opts.gripper {
        match gripper_init(c, sh.opts.gripper_speed) {
            Ok(()) => gripper_ok = true,
            Err(e) => {
                tracing::warn!(arm = sh.name, error = %e, "gripper did not answer; continuing without it");
                // A missing gripper can leave an end-effector communication error (19, 28):
                // clear it and restart, since it was caused by this probe.
                let (e, _) = c.err_warn()?;
                if e == 19 || e == 28 {
                    c.send(&Command::CleanError)?;
                    c.send(&Command::MotionEnable {
                        servo_id: 8,
                        enable: true,
                    })?;
                    set_mode(sh, c, &mut link, mode)?;
                }
            }
        }
    }
    sh.gripper_ok.store(gripper_ok, Ordering::Relaxed);
    sh.fault.store(false, Ordering::SeqCst);
    sh.error_code.store(0, Ordering::Relaxed);
    sh.warn_code.store(0, Ordering::Relaxed);
    Ok(super::arm::Startup { version })
}

fn gripper_init(c: &mut XarmClient, speed: u16) -> Result<(), XarmError> {
    for f in [
        gripper::write_u16(gripper::REG_ENABLE, 1)?,
        gripper::write_u16(gripper::REG_MODE, 0)?,
        gripper::write_u16(gripper::REG_SPEED, speed)?,
    ] {
        let r = c.request(&Command::Rs485(f))?;
        if r.data.len() < 3 || r.data[2] & 0x80 != 0 {
            return Err(XarmError::NotReady("gripper rejected its set-up"));
        }
    }
    Ok(())
}

struct Loop {
    link: Link,
    last_seq: u64,
    last_poll: Instant,
    last_gripper_cmd: Instant,
    last_gripper_read: Instant,
    gripper_sent: f64,
}

/// Times one request and records stalls.
fn timed<T>(sh: &ArmShared, f: impl FnOnce() -> Result<T, XarmError>) -> Result<T, XarmError> {
    let t0 = Instant::now();
    let r = f();
    let dt = t0.elapsed();
    sh.rtt.record(dt);
    if dt > sh.opts.stall_threshold {
        sh.stalls.fetch_add(1, Ordering::Relaxed);
        tracing::warn!(
            arm = sh.name,
            rtt_ms = dt.as_secs_f64() * 1e3,
            "stalled reply"
        );
    }
    r
}

/// Sends `cmd`'s motion request; returns when its bytes were written (`None`: nothing sent).
fn send_motion(
    sh: &ArmShared,
    c: &mut XarmClient,
    lp: &mut Loop,
    cmd: &JointCommand,
) -> Result<Option<unibidex_core::Nanos>, XarmError> {
    let want = xarm_mode(cmd.mode).unwrap_or(lp.link.mode);
    if want != lp.link.mode {
        tracing::info!(
            arm = sh.name,
            from = lp.link.mode,
            to = want,
            "switching xArm mode"
        );
        set_mode(sh, c, &mut lp.link, want)?;
    }
    let f32s = |v: &unibidex_core::JointVec| -> [f32; 7] { std::array::from_fn(|i| v[i] as f32) };
    let motion = match (cmd.mode, lp.link.mode) {
        (CommandMode::ServoJoint, _) => Some(Command::ServoJ {
            q: f32s(&cmd.position),
            speed: crate::codec::message::SERVOJ_DEFAULT_SPEED,
            acc: crate::codec::message::SERVOJ_DEFAULT_ACC,
            mvtime: 0.0,
        }),
        (CommandMode::JointVelocity, _) => Some(Command::VcSetJointVelocity {
            dq: f32s(&cmd.velocity),
            is_sync: false,
            duration: Some(sh.opts.velocity_duration_s),
        }),
        (CommandMode::Hold, MODE_JOINT_VELOCITY) => Some(Command::VcSetJointVelocity {
            dq: [0.0; 7],
            is_sync: false,
            duration: Some(sh.opts.velocity_duration_s),
        }),
        (CommandMode::Hold, _) => {
            // Servo mode: re-target the measured position.
            let mut st = FollowerState::default();
            sh.read_state(&mut st);
            Some(Command::ServoJ {
                q: f32s(&st.q),
                speed: crate::codec::message::SERVOJ_DEFAULT_SPEED,
                acc: crate::codec::message::SERVOJ_DEFAULT_ACC,
                mvtime: 0.0,
            })
        }
    };
    if let Some(m) = motion {
        if let Command::ServoJ { q, .. } | Command::VcSetJointVelocity { dq: q, .. } = m
            && q.iter().any(|v| !v.is_finite())
        {
            tracing::warn!(arm = sh.name, "non-finite command dropped");
            return Ok(None);
        }
        let st = timed(sh, || c.send(&m))?;
        let written = c.last_written();
        sh.commands_sent.fetch_add(1, Ordering::Relaxed);
        track_follower(sh, &m, written);
        check_status(sh, c, st)?;
        return Ok(Some(written));
    }
    Ok(None)
}

/// Hands a motion command just written to the follower stage, with what the arm showed then.
fn track_follower(sh: &ArmShared, m: &Command, written: unibidex_core::Nanos) {
    let target = match m {
        Command::ServoJ { q, .. } => Target::Position(*q),
        Command::VcSetJointVelocity { dq, .. } => Target::Velocity(*dq),
        _ => return,
    };
    let mut st = FollowerState::default();
    sh.read_state(&mut st);
    let q: [f32; 7] = std::array::from_fn(|i| st.q[i] as f32);
    let dq: [f32; 7] = std::array::from_fn(|i| st.dq[i] as f32);
    // Only the 30000 stream reports joint velocities (the others' are differences of angles).
    let reported_dq = (sh.opts.report == ReportKind::Realtime).then_some(&dq);
    sh.follower.sent(target, written.0, &q, reported_dq);
}

fn gripper_step(
    sh: &ArmShared,
    c: &mut XarmClient,
    lp: &mut Loop,
    closure: f64,
) -> Result<(), XarmError> {
    if !sh.gripper_ok.load(Ordering::Relaxed) {
        return Ok(());
    }
    let min_dt = Duration::from_secs_f64(1.0 / sh.opts.gripper_rate_hz.clamp(0.1, 100.0));
    if closure.is_finite()
        && (lp.gripper_sent.is_nan() || (closure - lp.gripper_sent).abs() > 0.005)
        && lp.last_gripper_cmd.elapsed() >= min_dt
    {
        let f = gripper::write_i32(
            gripper::REG_TARGET_POS,
            gripper::pulses_from_closure(closure),
        )?;
        timed(sh, || c.request(&Command::Rs485(f)).map(|_| ()))?;
        lp.gripper_sent = closure;
        lp.last_gripper_cmd = Instant::now();
    }
    if lp.last_gripper_read.elapsed() >= Duration::from_millis(200) {
        lp.last_gripper_read = Instant::now();
        let f = gripper::read(gripper::REG_CURRENT_POS, 2)?;
        let r = timed(sh, || {
            let r = c.request(&Command::Rs485(f))?;
            Ok(gripper::decode_read_i32(r.data))
        })?;
        match r {
            Ok(p) => sh
                .gripper_closure
                .store(gripper::closure_from_pulses(p).to_bits(), Ordering::Relaxed),
            Err(e) => {
                tracing::warn!(arm = sh.name, error = %e, "gripper read failed; gripper disabled");
                sh.gripper_ok.store(false, Ordering::Relaxed);
            }
        }
    }
    Ok(())
}

fn poll(sh: &ArmShared, c: &mut XarmClient) -> Result<(), XarmError> {
    let (e, w) = timed(sh, || c.err_warn())?;
    sh.note_codes(e, w);
    Ok(())
}

fn clear(sh: &ArmShared, c: &mut XarmClient, lp: &mut Loop) -> Result<(), XarmError> {
    c.send(&Command::CleanError)?;
    c.send(&Command::CleanWarn)?;
    c.send(&Command::MotionEnable {
        servo_id: 8,
        enable: true,
    })?;
    let mode = lp.link.mode;
    set_mode(sh, c, &mut lp.link, mode)?;
    let (e, w) = c.err_warn()?;
    if e == 0 && w == 0 {
        sh.fault.store(false, Ordering::SeqCst);
        sh.estopped.store(false, Ordering::SeqCst);
        sh.error_code.store(0, Ordering::Relaxed);
        sh.warn_code.store(0, Ordering::Relaxed);
        // Do not replay a command written before the clear.
        lp.last_seq = sh.command.version();
        tracing::info!(arm = sh.name, "fault cleared; commanding resumes");
    } else {
        sh.note_codes(e, w);
    }
    Ok(())
}

/// One pass of the loop; an error means the connection is gone.
fn tick(sh: &ArmShared, c: &mut XarmClient, lp: &mut Loop) -> Result<(), XarmError> {
    if sh.estop_request.swap(false, Ordering::SeqCst) {
        tracing::warn!(arm = sh.name, "emergency stop");
        c.emergency_stop(20)?;
    }
    if sh.clear_request.swap(false, Ordering::SeqCst) {
        clear(sh, c, lp)?;
    }
    let faulted = sh.fault.load(Ordering::SeqCst) || sh.estopped.load(Ordering::SeqCst);
    let mut sent = false;
    if !faulted
        && let Some((w, seq)) = sh.command.read()
        && seq != lp.last_seq
    {
        lp.last_seq = seq;
        let cmd = decode_command(&w);
        if let Some(written) = send_motion(sh, c, lp, &cmd)? {
            sh.command_out.record(command_handed(&w), written);
            sh.command_out.record_glass(command_origin(&w), written);
        }
        gripper_step(sh, c, lp, cmd.gripper)?;
        sent = true;
    }
    if sent {
        lp.last_poll = Instant::now();
    } else if lp.last_poll.elapsed() >= sh.opts.poll_interval {
        lp.last_poll = Instant::now();
        poll(sh, c)?;
    }
    Ok(())
}

/// Puts the calling command thread in `SCHED_FIFO` at `priority`; where the process may not,
/// it stays in the normal class and the first refusal is logged.
fn raise_command_thread(arm: &str, priority: Option<i32>) {
    static REFUSED: std::sync::Once = std::sync::Once::new();
    let Some(p) = priority else { return };
    let param = libc::sched_param { sched_priority: p };
    // SAFETY: `sched_setscheduler` with pid 0 changes only the calling thread's policy; `param`
    // is a valid, initialised struct that outlives the call.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        tracing::debug!(arm, priority = p, "xArm command thread runs in SCHED_FIFO");
    } else {
        let e = std::io::Error::last_os_error();
        REFUSED.call_once(|| {
            tracing::info!(
                priority = p,
                "the xArm command threads run in the normal scheduling class (SCHED_FIFO: {e})"
            );
        });
    }
}

pub(crate) fn run(sh: &ArmShared, endpoint: XarmEndpoint, client: XarmClient) {
    if std::env::var_os("UNIBIDEX_NO_RT").is_none() {
        raise_command_thread(sh.name, sh.opts.command_priority);
    }
    let mut client = Some(client);
    let now = Instant::now();
    let mut lp = Loop {
        link: Link {
            mode_detection: true,
            mode: xarm_mode(sh.opts.mode).unwrap_or(MODE_JOINT_VELOCITY),
        },
        last_seq: sh.command.version(),
        last_poll: now,
        last_gripper_cmd: now,
        last_gripper_read: now,
        gripper_sent: f64::NAN,
    };
    if let Some(c) = &client {
        lp.link.mode_detection = c.protocol() == PROT_PRIVATE_V3;
    }
    let mut backoff = sh.opts.backoff_initial;
    let mut next_attempt = Instant::now();
    while !sh.shutdown.load(Ordering::Relaxed) {
        match client.as_mut() {
            Some(c) => {
                if let Err(e) = tick(sh, c, &mut lp) {
                    tracing::warn!(arm = sh.name, error = %e, "command connection lost; reconnecting");
                    sh.command_online.store(false, Ordering::SeqCst);
                    client = None;
                    backoff = sh.opts.backoff_initial;
                    next_attempt = Instant::now() + backoff;
                    continue;
                }
                // Wait for the next command (unparked by `command`) or the next poll.
                std::thread::park_timeout(Duration::from_millis(5));
            }
            None => {
                let now = Instant::now();
                if now < next_attempt {
                    std::thread::park_timeout((next_attempt - now).min(Duration::from_millis(20)));
                    continue;
                }
                match reconnect(sh, endpoint) {
                    Ok(c) => {
                        lp.link.mode = xarm_mode(sh.opts.mode).unwrap_or(MODE_JOINT_VELOCITY);
                        lp.link.mode_detection = c.protocol() == PROT_PRIVATE_V3;
                        lp.last_seq = sh.command.version();
                        client = Some(c);
                        sh.command_online.store(true, Ordering::SeqCst);
                        sh.reconnects.fetch_add(1, Ordering::Relaxed);
                        tracing::info!(arm = sh.name, "command connection re-established");
                    }
                    Err(e) => {
                        tracing::debug!(arm = sh.name, error = %e, ?backoff, "reconnect failed");
                        backoff = (backoff * 2).min(sh.opts.backoff_max);
                        next_attempt = Instant::now() + backoff;
                    }
                }
            }
        }
    }
    // Leave the arm stopped when the driver goes away.
    if let Some(c) = client.as_mut() {
        let stop = if lp.link.mode == MODE_JOINT_VELOCITY {
            Command::VcSetJointVelocity {
                dq: [0.0; 7],
                is_sync: false,
                duration: Some(sh.opts.velocity_duration_s),
            }
        } else {
            Command::SetState(4)
        };
        let _ = c.send(&stop);
    }
}

fn reconnect(sh: &ArmShared, endpoint: XarmEndpoint) -> Result<XarmClient, XarmError> {
    let mut c = XarmClient::connect(endpoint.command_addr(), sh.opts.connect_timeout)?;
    c.set_timeout(sh.opts.reply_timeout);
    // A fault latched before the loss stays latched; a code present now latches too.
    let latched = sh.fault.load(Ordering::SeqCst) || sh.estopped.load(Ordering::SeqCst);
    if latched {
        let v = c.version()?;
        if let Ok(info) = VersionInfo::parse(&v)
            && sh.opts.protocol_v3
            && info.firmware >= (1, 8, 6)
        {
            c.set_protocol(PROT_PRIVATE_V3);
        }
    } else {
        match startup(sh, &mut c, false) {
            // A controller code found now was latched by `startup`; the link itself is fine.
            Ok(_)
            | Err(XarmError::ControllerError { .. } | XarmError::ControllerWarning { .. }) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(c)
}
