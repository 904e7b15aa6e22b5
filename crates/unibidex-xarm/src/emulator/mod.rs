//! A protocol-faithful xArm controller emulator: the command socket (502) and the four report
//! sockets (30000–30003) at their real rates and byte layouts, backed by a [`SimArm`].
//!
//! Every socket is served from its own thread; the arm is stepped by a physics thread. Any bind
//! address works (two emulators on 127.0.0.1 and 127.0.0.2 at the real port numbers), and port 0
//! picks a free port (see [`EmulatorHandle::addrs`]).
//!
//! # What is emulated, what is refused
//!
//! The emulator answers only what it emulates. Every other request is refused, never
//! acknowledged: the reply sets the status bit 0x08, which the official SDK reports as code 10
//! (the warning and not-ready bits would not do: the SDK turns codes 1, 2 and 9 into 0 for every
//! request that is not a move), and carries [`controller::REFUSAL_DATA_LEN`] zero bytes so that
//! the SDK's reply parser never runs short.
//!
//! | request (register) | answer |
//! |---|---|
//! | `get_version` (1), `get_robot_sn` (2), `motion_enable` of all joints or one (11), `set_state` 0/3/4/6 (12), `get_state` (13), `get_cmdnum` (14), `get_err_warn_code` (15), `clean_error`/`clean_warn` (16/17), `set_mode` 0/1/2/4/5/6/7 (19), `get_position` (41), `get_servo_angle` (42), `get_joints_torque` (55), `get/set_report_tau_or_i` (5/70) | emulated |
//! | `set_servo_angle_j` (29, mode 1), `vc_set_joint_velocity` (81, mode 4) | emulated |
//! | `set_servo_angle` (23, 24 with a radius), `move_gohome` (25), mode 0 | emulated: a queue (`cmdnum`, up to 1024) of moves, each a synchronised trapezoid at the commanded speed and acceleration (capped at 180°/s, 20 rad/s²), state 1 while moving, 2 when done; a target beyond a joint limit raises error 23 (SDK code 1); outside mode 0: refused, code 10 |
//! | `set_position` (21, 22), `set_tool_position` (21 tool frame, 28), `set_position_aa` (92), relative moves (83: Cartesian, or joints for `set_servo_angle(relative=True)`), mode 0 | emulated ([`position`], [`cartesian`]): a straight line of the TCP with the orientation slerped, solved by IK on the model every 2 mm before it is queued, run with a trapezoid at the commanded mm/s and mm/s² (capped at 1000 mm/s and at `set_tcp_maxacc`, 50000 mm/s² by default), slowed down where a joint would exceed its speed or acceleration limit; a target or path without a solution raises error 21 (SDK code 1) and the arm does not move; a blending radius is accepted but the arm stops at each corner |
//! | `move_circle` (27), `set_pause_time` (26), `set_counter_reset`/`set_counter_increase` (74/75), mode 0 | emulated: the arc through the current point and two poses for `percent` % of the circle (three points on a line: error 32), a queued dwell, a counter run in queue order and reported in the rich report |
//! | `set_servo_cartesian` (30), `set_servo_cartesian_aa` (93), mode 1 | emulated: the pose solved by IK from the current joints, then a servo joint target with the checks of `set_servo_angle_j` |
//! | `get_forward_kinematics` (44), `get_inverse_kinematics` (43) | emulated from the model, with the TCP offset; no IK solution: warning 14 and refused (code 10) |
//! | `set_tcp_offset` (35), `set_tcp_load` (36) | emulated: the offset moves the reported pose, the IK and FK frame; the load (kg, centre of mass mm) joins the gravity torques; both in the reports |
//! | `set_tcp_jerk`/`maxacc`, `set_joint_jerk`/`maxacc` (31–34) | kept and reported in the rich report, whose TCP and joint speed, acceleration and jerk limits carry the SDK's defaults; the TCP acceleration caps Cartesian moves |
//! | reduced mode (47–50, 52, 53, 58–60) | emulated: on, the TCP speed (default 250 mm/s) and joint speed (default 60°/s) cap the moves and the reduced joint ranges refuse targets (error 23); with the fence on, a Cartesian target outside the TCP boundary raises error 35 |
//! | `is_joint_limit` (45) | emulated |
//! | `set_servo_detach` / `set_brake` (18), `set_servo_attach`, `motion_enable` of one joint (11) | emulated ([`sim_arm::SimArm::set_brake`]): per-joint servo-on and brake bits in the reports; any joint off leaves the arm not ready (state 5) until all are on again and `set_state(0)`; a released joint holds its angle (no hand, no sagging load) |
//! | controller GPIO (131–139, 142, 144, 147), tool GPIO (127/128 at 0x0A12–0x0A18, 143, 145) | emulated ([`gpio`]): outputs, analog outputs, input and output functions, the GPIO state, `sync` writes queued with the moves, delayed and position-triggered writes; inputs read their idle levels |
//! | teach mode (mode 2), trajectories (61–65) | emulated ([`traj`]): recording in mode 2 at 100 Hz, save and load (in memory, or files in [`EmulatorConfig::trajectory_dir`]), playback in mode 11 at 1, 2 or 4 times the speed; recording outside mode 2 refused, code 10 |
//! | `set_feedback_type` (254), `check_feedback` (253) | emulated ([`feedback`]): task start, finish, discard and trigger events on the command socket, as asked |
//! | tool RS485 (124: the xArm Gripper), tool baud register 0x0A0B (127/128) | emulated |
//! | `vc_set_cartesian_velocity` (82), mode 5 | emulated: the velocity (mm/s, rad/s; base or tool axes) turned into joint rates by damped least squares every physics step, within the joint speed limits; the duration (> 0) stops it |
//! | every other register the controller defines: sensitivities, world offset, IO stop reset, F/T sensor, servo registers, … | refused: status bit 0x08 (SDK code 10, "result invalid"), 280 zero data bytes, a warning line naming the register |
//! | `set_mode` 3 or above 7, check-only moves, `motion_type` ≠ 0, circles in the tool frame, other tool board registers | refused, code 10 |
//! | bad parameters (`set_state(9)`, `set_mode(3)`, malformed) | refused, code 10, warning 12 |
//! | a register the controller does not define | refused, code 10, warning 13 |
//! | a move on a full queue | refused, code 10, warning 11 |
//! | standard Modbus-TCP (protocol 0) | emulated ([`modbus`]) with the map of UFACTORY's ModbusTCP manual; another function: exception 1, an address outside the map: exception 2 (SDK code 0x80 + exception) |
//! | heartbeat (protocol 1) | no reply (the SDK reads none) |

pub mod cartesian;
pub mod controller;
pub mod feedback;
pub mod gpio;
pub mod kinematics;
pub mod modbus;
pub mod motion;
pub mod position;
pub mod registers;
pub mod services;
pub mod sim_arm;
pub mod traj;

use self::sim_arm::{ArmModel, ArmSnapshot, NoGravity, SimArm, SimArmConfig, Xarm7Model};
use crate::codec::{
    Report, ReportKind, RequestFrame, RichStatic, decode_request, encode_report, frame_len,
};
pub use controller::{ControllerState, Identity};
use std::io::{ErrorKind, Read, Write};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Errors starting the emulator.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmulatorError {
    /// A socket could not be bound.
    #[error("cannot bind {addr}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
    /// The robot model could not be built.
    #[error("robot model")]
    Model(#[from] unibidex_model::ModelError),
    /// A thread could not be spawned.
    #[error("cannot spawn emulator thread: {0}")]
    Spawn(std::io::Error),
}

/// Emulator configuration.
#[derive(Debug, Clone)]
pub struct EmulatorConfig {
    /// Address every socket binds to.
    pub bind: IpAddr,
    /// Command port (502 on a real controller; 0 = any free port).
    pub command_port: u16,
    /// Report sockets to serve: kind and port (0 = any free port).
    pub report_ports: Vec<(ReportKind, u16)>,
    /// Physics rate, Hz.
    pub physics_hz: f64,
    /// The simulated arm.
    pub arm: SimArmConfig,
    /// Identity strings.
    pub identity: Identity,
    /// Use the built-in xArm-7 model for gravity torques and the TCP pose (otherwise zeros).
    pub with_model: bool,
    /// Where saved trajectories are kept, so that they outlive the emulator as on the
    /// controller's disk (`None`: in memory).
    pub trajectory_dir: Option<std::path::PathBuf>,
}

impl Default for EmulatorConfig {
    /// All sockets at their real ports on 127.0.0.1.
    fn default() -> Self {
        Self {
            bind: IpAddr::V4(Ipv4Addr::LOCALHOST),
            command_port: 502,
            report_ports: ReportKind::ALL
                .into_iter()
                .map(|k| (k, k.default_port()))
                .collect(),
            physics_hz: 500.0,
            arm: SimArmConfig::default(),
            identity: Identity::default(),
            with_model: true,
            trajectory_dir: Some(
                std::env::temp_dir()
                    .join("unibidex-xarm-emulator")
                    .join("trajectories"),
            ),
        }
    }
}

impl EmulatorConfig {
    /// Every socket on a free port of `bind` (for tests).
    pub fn ephemeral(bind: IpAddr) -> Self {
        Self {
            bind,
            command_port: 0,
            report_ports: ReportKind::ALL.into_iter().map(|k| (k, 0)).collect(),
            trajectory_dir: None,
            ..Self::default()
        }
    }
}

/// Where a running emulator listens.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EmulatorAddrs {
    /// The command socket.
    pub command: SocketAddr,
    /// The report sockets.
    pub reports: Vec<(ReportKind, SocketAddr)>,
}

impl EmulatorAddrs {
    /// The address of one report stream, if served.
    pub fn report(&self, kind: ReportKind) -> Option<SocketAddr> {
        self.reports
            .iter()
            .find(|(k, _)| *k == kind)
            .map(|(_, a)| *a)
    }
}

/// Counters of a running emulator.
#[derive(Debug, Default)]
struct Counters {
    requests: AtomicU64,
    report_frames: AtomicU64,
    /// Bumped to close every open connection (simulated cable pull).
    generation: AtomicU64,
    /// Extra delay before each reply, µs (simulated stall).
    reply_delay_us: AtomicU64,
    /// Delay between a report frame's state and its bytes written, µs (a late report).
    report_delay_us: AtomicU64,
    /// Numbers the command connections (for their task feedback).
    connections: AtomicU64,
}

/// Sees every decoded request on the command socket with the time its last bytes were read
/// ([`unibidex_core::monotonic_now`]), on the connection's thread, before it is served (see
/// [`EmulatorHandle::set_request_observer`]).
pub type RequestObserver = Arc<dyn Fn(&RequestFrame<'_>, unibidex_core::Nanos) + Send + Sync>;

struct Shared {
    arm: Mutex<SimArm>,
    /// Called with every request and its receive time (latency benchmarks).
    observer: Mutex<Option<RequestObserver>>,
    /// Locked after `arm`, never before it.
    ctl: Mutex<ControllerState>,
    identity: Identity,
    stop: AtomicBool,
    counters: Counters,
}

impl Shared {
    fn arm(&self) -> MutexGuard<'_, SimArm> {
        // A panic while holding the lock leaves a usable arm; keep serving.
        self.arm.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn ctl(&self) -> MutexGuard<'_, ControllerState> {
        self.ctl.lock().unwrap_or_else(|p| p.into_inner())
    }
}

/// A running emulator; dropping it stops every thread.
pub struct EmulatorHandle {
    shared: Arc<Shared>,
    addrs: EmulatorAddrs,
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for EmulatorHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EmulatorHandle")
            .field("addrs", &self.addrs)
            .finish_non_exhaustive()
    }
}

fn bind(addr: SocketAddr) -> Result<TcpListener, EmulatorError> {
    let l = TcpListener::bind(addr).map_err(|source| EmulatorError::Bind { addr, source })?;
    l.set_nonblocking(true)
        .map_err(|source| EmulatorError::Bind { addr, source })?;
    Ok(l)
}

fn spawn(name: &str, f: impl FnOnce() + Send + 'static) -> Result<JoinHandle<()>, EmulatorError> {
    std::thread::Builder::new()
        .name(name.to_string())
        .spawn(f)
        .map_err(EmulatorError::Spawn)
}

/// Starts an emulator.
pub fn start(cfg: EmulatorConfig) -> Result<EmulatorHandle, EmulatorError> {
    let model: Box<dyn ArmModel> = if cfg.with_model {
        Box::new(Xarm7Model::new(&Default::default())?)
    } else {
        Box::new(NoGravity)
    };
    let mut ctl = ControllerState::default();
    if let Some(dir) = &cfg.trajectory_dir {
        ctl.traj.store = traj::Store::Dir(dir.clone());
    }
    let shared = Arc::new(Shared {
        arm: Mutex::new(SimArm::new(cfg.arm, model)),
        observer: Mutex::new(None),
        ctl: Mutex::new(ctl),
        identity: cfg.identity.clone(),
        stop: AtomicBool::new(false),
        counters: Counters::default(),
    });
    let cmd_listener = bind(SocketAddr::new(cfg.bind, cfg.command_port))?;
    let command = cmd_listener
        .local_addr()
        .map_err(|source| EmulatorError::Bind {
            addr: SocketAddr::new(cfg.bind, cfg.command_port),
            source,
        })?;
    let mut report_listeners = Vec::new();
    let mut reports = Vec::new();
    for &(kind, port) in &cfg.report_ports {
        let addr = SocketAddr::new(cfg.bind, port);
        let l = bind(addr)?;
        let local = l
            .local_addr()
            .map_err(|source| EmulatorError::Bind { addr, source })?;
        reports.push((kind, local));
        report_listeners.push((kind, l));
    }
    let mut threads = Vec::new();
    {
        let sh = shared.clone();
        let hz = if cfg.physics_hz.is_finite() && cfg.physics_hz > 0.0 {
            cfg.physics_hz
        } else {
            500.0
        };
        threads.push(spawn("xarm-emu-physics", move || physics_loop(&sh, hz))?);
    }
    {
        let sh = shared.clone();
        threads.push(spawn("xarm-emu-cmd", move || {
            accept_loop(&sh, &cmd_listener, "xarm-emu-cmd-conn", serve_command)
        })?);
    }
    for (kind, l) in report_listeners {
        let sh = shared.clone();
        threads.push(spawn("xarm-emu-report", move || {
            accept_loop(&sh, &l, "xarm-emu-report-conn", move |sh, s| {
                serve_report(sh, s, kind)
            })
        })?);
    }
    tracing::info!(%command, ?reports, "xArm emulator listening");
    Ok(EmulatorHandle {
        shared,
        addrs: EmulatorAddrs { command, reports },
        threads,
    })
}

impl EmulatorHandle {
    /// Where the sockets listen.
    pub fn addrs(&self) -> &EmulatorAddrs {
        &self.addrs
    }

    /// A copy of the simulated arm's state.
    pub fn snapshot(&self) -> ArmSnapshot {
        self.shared.arm().snapshot()
    }

    /// Runs `f` on the simulated arm (fault injection in tests).
    pub fn with_arm<R>(&self, f: impl FnOnce(&mut SimArm) -> R) -> R {
        f(&mut self.shared.arm())
    }

    /// Requests served so far.
    pub fn requests(&self) -> u64 {
        self.shared.counters.requests.load(Ordering::Relaxed)
    }

    /// Report frames sent so far (all streams).
    pub fn report_frames(&self) -> u64 {
        self.shared.counters.report_frames.load(Ordering::Relaxed)
    }

    /// Closes every open command and report connection (a simulated cable pull); new
    /// connections are accepted as before.
    pub fn drop_connections(&self) {
        self.shared
            .counters
            .generation
            .fetch_add(1, Ordering::SeqCst);
    }

    /// Delays every reply by `d` (a simulated controller stall).
    pub fn set_reply_delay(&self, d: Duration) {
        self.shared.counters.reply_delay_us.store(
            d.as_micros().min(u128::from(u64::MAX)) as u64,
            Ordering::Relaxed,
        );
    }

    /// Writes every report frame `d` after the state it carries was taken (a controller whose
    /// reports arrive late; the follower stage's tests inject it). Below the stream's period
    /// the frame rate is kept; beyond it, frames follow each other `d` apart.
    pub fn set_report_delay(&self, d: Duration) {
        self.shared.counters.report_delay_us.store(
            d.as_micros().min(u128::from(u64::MAX)) as u64,
            Ordering::Relaxed,
        );
    }

    /// Calls `f` with every request decoded on the command socket and the time its bytes were
    /// read, before the request is served (`None` removes it). Applies to the connections opened
    /// after the call.
    pub fn set_request_observer(&self, f: Option<RequestObserver>) {
        *self
            .shared
            .observer
            .lock()
            .unwrap_or_else(|p| p.into_inner()) = f;
    }

    /// `true` once [`EmulatorHandle::stop`] was called.
    pub fn stopped(&self) -> bool {
        self.shared.stop.load(Ordering::Relaxed)
    }

    /// Stops every thread and waits for them.
    pub fn stop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for EmulatorHandle {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The TCP pose the controller reports (x, y, z mm; roll, pitch, yaw rad), as f32.
pub(crate) fn tcp_pose_of(s: &ArmSnapshot) -> [f32; 6] {
    s.tcp.map(|v| v as f32)
}

fn physics_loop(sh: &Shared, hz: f64) {
    let period = Duration::from_secs_f64(1.0 / hz);
    let mut last = Instant::now();
    let mut next = last + period;
    while !sh.stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        }
        let now = Instant::now();
        let dt = (now - last).as_secs_f64().min(0.02);
        last = now;
        next += period;
        if next < now {
            next = now + period;
        }
        let mut arm = sh.arm();
        sh.ctl().step(&mut arm, dt);
        arm.step(dt);
    }
}

fn accept_loop(
    sh: &Arc<Shared>,
    l: &TcpListener,
    name: &'static str,
    serve: impl Fn(&Shared, TcpStream) + Send + Sync + Clone + 'static,
) {
    let mut conns: Vec<JoinHandle<()>> = Vec::new();
    while !sh.stop.load(Ordering::Relaxed) {
        match l.accept() {
            Ok((s, peer)) => {
                tracing::debug!(%peer, name, "emulator: client connected");
                let _ = s.set_nonblocking(false);
                let _ = s.set_nodelay(true);
                let sh2 = sh.clone();
                let serve = serve.clone();
                match std::thread::Builder::new()
                    .name(name.to_string())
                    .spawn(move || serve(&sh2, s))
                {
                    Ok(h) => conns.push(h),
                    Err(e) => tracing::warn!(error = %e, "emulator: cannot spawn connection"),
                }
                conns.retain(|h| !h.is_finished());
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(5));
            }
            Err(e) => {
                tracing::warn!(error = %e, "emulator: accept failed");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
    for h in conns {
        let _ = h.join();
    }
}

/// Writes the task feedback waiting for connection `conn`; `false` when the socket failed.
fn send_feedback(sh: &Shared, s: &mut TcpStream, conn: u64, frames: &mut Vec<u8>) -> bool {
    frames.clear();
    {
        let arm = sh.arm();
        let status = arm.status();
        sh.ctl().feedback.take_frames(conn, status, frames);
    }
    frames.is_empty() || s.write_all(frames).is_ok()
}

fn serve_command(sh: &Shared, s: TcpStream) {
    let conn = sh.counters.connections.fetch_add(1, Ordering::Relaxed) + 1;
    serve_connection(sh, s, conn);
    sh.ctl().feedback.forget(conn);
}

fn serve_connection(sh: &Shared, mut s: TcpStream, conn: u64) {
    let generation = sh.counters.generation.load(Ordering::SeqCst);
    let mut frames = Vec::new();
    let _ = s.set_read_timeout(Some(Duration::from_millis(20)));
    let mut buf = vec![0u8; 4096];
    let mut have = 0usize;
    let mut out = vec![0u8; 512];
    let observer = sh
        .observer
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .clone();
    loop {
        if sh.stop.load(Ordering::Relaxed)
            || sh.counters.generation.load(Ordering::SeqCst) != generation
        {
            let _ = s.shutdown(std::net::Shutdown::Both);
            return;
        }
        let received;
        match s.read(&mut buf[have..]) {
            Ok(0) => return,
            Ok(n) => {
                received = unibidex_core::monotonic_now();
                have += n;
            }
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                if !send_feedback(sh, &mut s, conn, &mut frames) {
                    return;
                }
                continue;
            }
            Err(_) => return,
        }
        // Serve every complete frame in the buffer.
        loop {
            let len = match frame_len(&buf[..have]) {
                Ok(Some(len)) => len,
                Ok(None) => {
                    if have == buf.len() {
                        // A frame larger than the buffer: grow it (LEN is a u16, so this is bounded).
                        buf.resize((buf.len() * 2).min(crate::codec::command::MAX_FRAME_LEN), 0);
                    }
                    break;
                }
                Err(_) => {
                    have = 0;
                    break;
                }
            };
            let reply = match decode_request(&buf[..len]) {
                Ok(req) => {
                    sh.counters.requests.fetch_add(1, Ordering::Relaxed);
                    if let Some(f) = &observer {
                        f(&req, received);
                    }
                    let mut arm = sh.arm();
                    let mut ctl = sh.ctl();
                    ctl.conn = conn;
                    controller::handle_request(&mut arm, &mut ctl, &sh.identity, &req, &mut out)
                }
                Err(e) => {
                    tracing::debug!(error = %e, "emulator: undecodable request dropped");
                    None
                }
            };
            buf.copy_within(len..have, 0);
            have -= len;
            if let Some(n) = reply {
                let delay = sh.counters.reply_delay_us.load(Ordering::Relaxed);
                if delay > 0 {
                    std::thread::sleep(Duration::from_micros(delay));
                }
                if s.write_all(&out[..n]).is_err() {
                    return;
                }
            }
            if !send_feedback(sh, &mut s, conn, &mut frames) {
                return;
            }
        }
    }
}

fn report_of(arm: &SimArm, cmdnum: u16, counter: u32, start: Instant) -> Report {
    let s = arm.snapshot();
    let (tcp_offset, tcp_load) = arm.tool();
    let effort = arm.reported_effort();
    let current = s.tau.map(|t| (t / sim_arm::TORQUE_CONSTANT) as f32);
    Report {
        state: s.state,
        mode: s.mode,
        cmdnum,
        q: s.q.map(|v| v as f32),
        dq: Some(s.dq.map(|v| v as f32)),
        tau: effort.map(|v| v as f32),
        current: Some(current),
        tcp_pose: tcp_pose_of(&s),
        error_code: Some(s.error_code),
        warn_code: Some(s.warn_code),
        brake_bits: s.brake_bits,
        enable_bits: s.servo_bits,
        tcp_offset: tcp_offset.map(|v| v as f32),
        tcp_load: tcp_load.map(|v| v as f32),
        counter,
        collision_sens: 3,
        teach_sens: 3,
        temperatures: Some([35; 7]),
        voltages: Some([48.0; 7]),
        timestamp_us: Some(start.elapsed().as_micros() as u64),
        reports_current: Some(s.report_current),
    }
}

fn serve_report(sh: &Shared, mut s: TcpStream, kind: ReportKind) {
    let generation = sh.counters.generation.load(Ordering::SeqCst);
    let _ = s.set_write_timeout(Some(Duration::from_millis(500)));
    let period = Duration::from_secs_f64(1.0 / kind.rate_hz());
    let start = Instant::now();
    let mut next = Instant::now();
    let mut buf = [0u8; 1024];
    let firmware = sh
        .identity
        .version
        .rsplit(',')
        .next()
        .unwrap_or("v2.6.0")
        .to_string();
    loop {
        if sh.stop.load(Ordering::Relaxed)
            || sh.counters.generation.load(Ordering::SeqCst) != generation
        {
            let _ = s.shutdown(std::net::Shutdown::Both);
            return;
        }
        let (report, speed, acc, limits) = {
            let arm = sh.arm();
            let ctl = sh.ctl();
            let c = arm.config();
            (
                report_of(&arm, ctl.planner.cmdnum(), ctl.planner.counter(), start),
                c.max_speed[0] as f32,
                ctl.limits.joint[2].min(c.max_acc[0] as f32),
                ctl.limits,
            )
        };
        let rich = RichStatic {
            device_type: 7,
            axis: 7,
            version: &firmware,
            joint_max_speed: speed,
            joint_max_acc: acc,
            tcp_limits: limits.tcp,
            joint_min: [limits.joint[0], limits.joint[1], limits.joint[3]],
            rot_limits: limits.rot,
            // `is_simulation_robot` = 1 would make the SDK skip every motion command: the
            // emulator is a real controller as far as clients can tell.
            simulated: false,
        };
        let Ok(n) = encode_report(kind, &report, &rich, &mut buf) else {
            return;
        };
        let delay = sh.counters.report_delay_us.load(Ordering::Relaxed);
        if delay > 0 {
            std::thread::sleep(Duration::from_micros(delay));
        }
        if s.write_all(&buf[..n]).is_err() {
            return;
        }
        sh.counters.report_frames.fetch_add(1, Ordering::Relaxed);
        next += period;
        let now = Instant::now();
        if next > now {
            // Sleep in short slices so that stop and connection drops are noticed quickly.
            while Instant::now() < next {
                if sh.stop.load(Ordering::Relaxed) {
                    return;
                }
                let left = next.saturating_duration_since(Instant::now());
                std::thread::sleep(left.min(Duration::from_millis(20)));
            }
        } else {
            next = now;
        }
    }
}
