//! One xArm follower connection: shared state between the control loop and the driver threads.

use super::XarmError;
use super::client::XarmClient;
use super::options::{XarmEndpoint, XarmOptions};
use super::slot::SeqSlot;
use super::stats::{DriverStats, LatencyHistogram};
use super::{command_task, report_task};
use crate::codec::Report;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};
use std::thread::{JoinHandle, Thread};
use std::time::{Duration, Instant};
use unibidex_core::{CommandMode, FollowerState, JointCommand, JointVec, Nanos};

/// Words of an encoded [`JointCommand`] and the time it was handed to the driver.
pub(crate) const CMD_WORDS: usize = 18;
/// Words of an encoded report state: stamp, q, dq, tau.
pub(crate) const STATE_WORDS: usize = 22;

pub(crate) fn encode_command(c: &JointCommand, handed: Nanos, origin: Nanos) -> [u64; CMD_WORDS] {
    let mut w = [0u64; CMD_WORDS];
    w[0] = match c.mode {
        CommandMode::JointVelocity => 0,
        CommandMode::ServoJoint => 1,
        CommandMode::Hold => 2,
    };
    for i in 0..7 {
        w[1 + i] = c.velocity[i].to_bits();
        w[8 + i] = c.position[i].to_bits();
    }
    w[15] = c.gripper.to_bits();
    w[16] = handed.0;
    w[17] = origin.0;
    w
}

/// When an encoded command was handed to the driver.
pub(crate) fn command_handed(w: &[u64; CMD_WORDS]) -> Nanos {
    Nanos(w[16])
}

/// The origin of the input sample a command was produced from (0: none, or not a new sample).
pub(crate) fn command_origin(w: &[u64; CMD_WORDS]) -> Nanos {
    Nanos(w[17])
}

pub(crate) fn decode_command(w: &[u64; CMD_WORDS]) -> JointCommand {
    JointCommand {
        mode: match w[0] {
            0 => CommandMode::JointVelocity,
            1 => CommandMode::ServoJoint,
            _ => CommandMode::Hold,
        },
        velocity: JointVec::from_fn(|i, _| f64::from_bits(w[1 + i])),
        position: JointVec::from_fn(|i, _| f64::from_bits(w[8 + i])),
        gripper: f64::from_bits(w[15]),
    }
}

/// State shared by the control loop and the driver threads of one arm. Every field is atomic.
#[derive(Debug)]
pub(crate) struct ArmShared {
    pub name: &'static str,
    pub opts: XarmOptions,
    pub command: SeqSlot<CMD_WORDS>,
    pub state: SeqSlot<STATE_WORDS>,
    pub gripper_closure: AtomicU64,
    /// The gripper answered its set-up and its reads.
    pub gripper_ok: AtomicBool,
    pub error_code: AtomicU8,
    pub warn_code: AtomicU8,
    pub controller_state: AtomicU8,
    pub controller_mode: AtomicU8,
    /// Latched on a controller error or warning; cleared only by `clear_fault`.
    pub fault: AtomicBool,
    pub estopped: AtomicBool,
    pub estop_request: AtomicBool,
    pub clear_request: AtomicBool,
    pub command_online: AtomicBool,
    pub report_online: AtomicBool,
    pub last_report_ns: AtomicU64,
    pub shutdown: AtomicBool,
    pub rtt: LatencyHistogram,
    /// Commands handed over to their bytes written.
    pub command_out: super::command_out::CommandOut,
    /// Commands written to the report that reflects them.
    pub follower: super::follower::FollowerTrack,
    pub stalls: AtomicU64,
    pub commands_sent: AtomicU64,
    pub reports: AtomicU64,
    pub bad_reports: AtomicU64,
    pub reconnects: AtomicU64,
}

impl ArmShared {
    fn new(name: &'static str, opts: XarmOptions) -> Self {
        Self {
            name,
            opts,
            command: SeqSlot::default(),
            state: SeqSlot::default(),
            gripper_closure: AtomicU64::new(0f64.to_bits()),
            gripper_ok: AtomicBool::new(false),
            error_code: AtomicU8::new(0),
            warn_code: AtomicU8::new(0),
            controller_state: AtomicU8::new(0),
            controller_mode: AtomicU8::new(0),
            fault: AtomicBool::new(false),
            estopped: AtomicBool::new(false),
            estop_request: AtomicBool::new(false),
            clear_request: AtomicBool::new(false),
            command_online: AtomicBool::new(false),
            report_online: AtomicBool::new(false),
            last_report_ns: AtomicU64::new(0),
            shutdown: AtomicBool::new(false),
            rtt: LatencyHistogram::default(),
            command_out: super::command_out::CommandOut::new(),
            follower: super::follower::FollowerTrack::new(),
            stalls: AtomicU64::new(0),
            commands_sent: AtomicU64::new(0),
            reports: AtomicU64::new(0),
            bad_reports: AtomicU64::new(0),
            reconnects: AtomicU64::new(0),
        }
    }

    /// Called by the report thread for every decoded frame, read at `read`.
    pub fn publish_report(&self, r: &Report, dq: &[f32; 7], read: Nanos) {
        self.follower.report(&r.q, r.dq.as_ref(), read.0);
        let now = unibidex_core::monotonic_now();
        let mut w = [0u64; STATE_WORDS];
        w[0] = now.0;
        for i in 0..7 {
            w[1 + i] = f64::from(r.q[i]).to_bits();
            w[8 + i] = f64::from(dq[i]).to_bits();
            w[15 + i] = f64::from(r.tau[i]).to_bits();
        }
        self.state.write(&w);
        self.controller_state.store(r.state, Ordering::Relaxed);
        self.controller_mode.store(r.mode, Ordering::Relaxed);
        self.last_report_ns.store(now.0, Ordering::Relaxed);
        self.report_online.store(true, Ordering::Relaxed);
        self.reports.fetch_add(1, Ordering::Relaxed);
        if let (Some(e), Some(wc)) = (r.error_code, r.warn_code) {
            self.note_codes(e, wc);
        }
    }

    /// Records controller codes; a non-zero code latches the fault.
    pub fn note_codes(&self, err: u8, warn: u8) {
        let old_e = self.error_code.swap(err, Ordering::Relaxed);
        let old_w = self.warn_code.swap(warn, Ordering::Relaxed);
        if err != 0 || warn != 0 {
            let was = self.fault.swap(true, Ordering::SeqCst);
            if !was || old_e != err || old_w != warn {
                tracing::error!(
                    arm = self.name,
                    error = err,
                    error_meaning = crate::codec::codes::error_meaning(err),
                    warning = warn,
                    warning_meaning = crate::codec::codes::warn_meaning(warn),
                    "xArm controller fault: commanding stopped until clear_fault()"
                );
            }
        }
    }

    /// The latest joint state of this arm.
    pub fn read_state(&self, out: &mut FollowerState) {
        if let Some((w, _)) = self.state.read() {
            out.stamp = Nanos(w[0]);
            for i in 0..7 {
                out.q[i] = f64::from_bits(w[1 + i]);
                out.dq[i] = f64::from_bits(w[8 + i]);
                out.tau[i] = f64::from_bits(w[15 + i]);
            }
        }
        out.gripper = f64::from_bits(self.gripper_closure.load(Ordering::Relaxed));
        out.error_code = self.error_code.load(Ordering::Relaxed);
        out.warn_code = self.warn_code.load(Ordering::Relaxed);
        let fresh = unibidex_core::monotonic_now()
            .saturating_sub(Nanos(self.last_report_ns.load(Ordering::Relaxed)))
            .as_secs_f64()
            < 0.5;
        out.online = fresh
            && self.report_online.load(Ordering::Relaxed)
            && self.command_online.load(Ordering::Relaxed);
    }
}

/// A connection to one xArm controller: a command thread and a report thread.
///
/// [`XarmArm::command`] and [`XarmArm::read`] are what the control loop calls: they only touch
/// atomics, never block and never allocate.
#[derive(Debug)]
pub struct XarmArm {
    shared: Arc<ArmShared>,
    command_thread: Thread,
    threads: Vec<JoinHandle<()>>,
    endpoint: XarmEndpoint,
    version: String,
}

/// What the start-up sequence found.
#[derive(Debug, Clone)]
pub(crate) struct Startup {
    pub version: String,
}

impl XarmArm {
    /// Connects to `endpoint`, runs the start-up sequence (clean error and warning, motion
    /// enable, set mode 1 or 4, set state 0, gripper enable), and starts the driver threads.
    /// `name` labels log lines (e.g. `"left"`).
    pub fn connect(
        name: &'static str,
        endpoint: XarmEndpoint,
        opts: &XarmOptions,
    ) -> Result<XarmArm, XarmError> {
        opts.validate()?;
        let mut client = XarmClient::connect(endpoint.command_addr(), opts.connect_timeout)?;
        client.set_timeout(opts.reply_timeout);
        let shared = Arc::new(ArmShared::new(name, opts.clone()));
        let startup = command_task::startup(&shared, &mut client, true)?;
        // The first report frame must arrive before the arm counts as online.
        shared.command_online.store(true, Ordering::SeqCst);
        let mut threads = Vec::new();
        let sh = shared.clone();
        let report_addr = endpoint.report_addr(opts.report);
        let kind = opts.report;
        threads.push(
            std::thread::Builder::new()
                .name(format!("xarm-{name}-report"))
                .spawn(move || report_task::run(&sh, report_addr, kind))
                .map_err(XarmError::Spawn)?,
        );
        let sh = shared.clone();
        let handle = std::thread::Builder::new()
            .name(format!("xarm-{name}-cmd"))
            .spawn(move || command_task::run(&sh, endpoint, client))
            .map_err(XarmError::Spawn)?;
        let command_thread = handle.thread().clone();
        threads.push(handle);
        tracing::info!(arm = name, addr = %endpoint.command_addr(), version = %startup.version, "xArm connected");
        Ok(XarmArm {
            shared,
            command_thread,
            threads,
            endpoint,
            version: startup.version,
        })
    }

    /// Waits up to `timeout` for the first report frame (the arm is `online` from then on).
    pub fn wait_online(&self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        let mut st = FollowerState::default();
        loop {
            self.read(&mut st);
            if st.online {
                return true;
            }
            if Instant::now() >= end {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// `true` when the xArm Gripper answered and is being driven.
    pub fn has_gripper(&self) -> bool {
        self.shared.gripper_ok.load(Ordering::Relaxed)
    }

    /// The controller's version string.
    pub fn version(&self) -> &str {
        &self.version
    }

    /// Where the controller is.
    pub fn endpoint(&self) -> XarmEndpoint {
        self.endpoint
    }

    /// Publishes a command (latest-value semantics: a command not yet sent is replaced).
    /// Never blocks.
    pub fn command(&self, cmd: &JointCommand) {
        self.command_at(cmd, unibidex_core::monotonic_now());
    }

    /// [`XarmArm::command`] handed over at `handed` ([`unibidex_core::monotonic_now`]): the
    /// start of the command-out latency, measured to the command's bytes on the socket.
    pub fn command_at(&self, cmd: &JointCommand, handed: Nanos) {
        self.command_from(cmd, handed, Nanos(0));
    }

    /// [`XarmArm::command_at`] for a command produced from an input sample that originated at
    /// `origin` (the same clock): glass to wire is measured from it to the command's bytes on
    /// the socket (0: not measured).
    pub fn command_from(&self, cmd: &JointCommand, handed: Nanos, origin: Nanos) {
        self.shared
            .command
            .write(&encode_command(cmd, handed, origin));
        self.command_thread.unpark();
    }

    /// The shared state (for the pair's command-out handle).
    pub(crate) fn shared(&self) -> &Arc<ArmShared> {
        &self.shared
    }

    /// Writes the latest state into `out`. Never blocks.
    pub fn read(&self, out: &mut FollowerState) {
        self.shared.read_state(out);
    }

    /// Holds the arm where it is.
    pub fn hold(&self) {
        self.command(&JointCommand::hold());
    }

    /// Requests an emergency stop (`set_state(4)` until state 4); commanding stays off until
    /// [`XarmArm::clear_fault`].
    pub fn estop(&self) {
        self.shared.estopped.store(true, Ordering::SeqCst);
        self.shared.estop_request.store(true, Ordering::SeqCst);
        self.command_thread.unpark();
    }

    /// `true` while a controller fault or an e-stop keeps the driver from commanding.
    pub fn faulted(&self) -> bool {
        self.shared.fault.load(Ordering::SeqCst) || self.shared.estopped.load(Ordering::SeqCst)
    }

    /// The latched controller error and warning codes.
    pub fn codes(&self) -> (u8, u8) {
        (
            self.shared.error_code.load(Ordering::Relaxed),
            self.shared.warn_code.load(Ordering::Relaxed),
        )
    }

    /// Motion state and mode from the last report frame.
    pub fn controller_state_mode(&self) -> (u8, u8) {
        (
            self.shared.controller_state.load(Ordering::Relaxed),
            self.shared.controller_mode.load(Ordering::Relaxed),
        )
    }

    /// Explicitly clears a fault or an e-stop: clean error and warning, motion enable, set the
    /// mode again, set state 0. Runs on the command thread; the driver resumes commanding when it
    /// succeeds.
    pub fn clear_fault(&self) {
        self.shared.clear_request.store(true, Ordering::SeqCst);
        self.command_thread.unpark();
    }

    /// Round-trip and connection counters.
    pub fn stats(&self) -> DriverStats {
        let s = &self.shared;
        DriverStats {
            round_trips: s.rtt.count(),
            rtt_p50: s.rtt.quantile(0.5),
            rtt_p99: s.rtt.quantile(0.99),
            rtt_max: s.rtt.max(),
            rtt_mean: s.rtt.mean(),
            stalls: s.stalls.load(Ordering::Relaxed),
            commands_sent: s.commands_sent.load(Ordering::Relaxed),
            commands_superseded: s
                .command
                .version()
                .saturating_sub(s.commands_sent.load(Ordering::Relaxed)),
            reports: s.reports.load(Ordering::Relaxed),
            bad_reports: s.bad_reports.load(Ordering::Relaxed),
            reconnects: s.reconnects.load(Ordering::Relaxed),
        }
    }
}

impl Drop for XarmArm {
    fn drop(&mut self) {
        self.shared.shutdown.store(true, Ordering::SeqCst);
        self.command_thread.unpark();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
