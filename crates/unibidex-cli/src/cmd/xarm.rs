//! `unibidex xarm` and `unibidex xarm-emulator`.

use anyhow::Context;
use clap::{Args, Subcommand};
use std::net::{IpAddr, SocketAddr};
use std::time::{Duration, Instant};
use unibidex_xarm::codec::ReportKind;
use unibidex_xarm::codec::codes::{error_meaning, warn_meaning};
use unibidex_xarm::driver::XarmClient;
use unibidex_xarm::driver::point_to_point::{self, MoveEnd, Target};
use unibidex_xarm::emulator::{self, EmulatorConfig};

/// xArm subcommands.
#[derive(Debug, Subcommand)]
pub enum XarmCmd {
    /// Print state, mode, errors and joints of a controller.
    Status {
        /// Controller IP address.
        #[arg(long)]
        ip: IpAddr,
        /// Command port.
        #[arg(long, default_value_t = 502, value_parser = super::settings::int_in::<u16>(1, 65535, ""))]
        port: u16,
        /// Real-time (30003 layout) report port, read once for the mode.
        #[arg(long, default_value_t = 30003, value_parser = super::settings::int_in::<u16>(1, 65535, ""))]
        report_port: u16,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Measure command-socket round trips (`get_state`, which never moves the arm).
    Rtt {
        /// Controller IP address.
        #[arg(long)]
        ip: IpAddr,
        /// Command port.
        #[arg(long, default_value_t = 502, value_parser = super::settings::int_in::<u16>(1, 65535, ""))]
        port: u16,
        /// Number of requests.
        #[arg(long, default_value_t = 1000, value_parser = super::settings::int_in::<u32>(1, 10_000_000, ""))]
        count: u32,
        /// Request rate, Hz.
        #[arg(long, default_value_t = 250.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::open_closed(0.0, 10_000.0).unit("Hz")))]
        rate: f64,
        /// A reply slower than this counts as a stall, ms.
        #[arg(long, default_value_t = 50.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::open_closed(0.0, 60_000.0).unit("ms")))]
        stall_ms: f64,
    },
    /// Move every joint to zero (`move_gohome`), slowly, and wait for the move to end.
    /// Ctrl-C or SIGTERM stops the arm where it is.
    Home {
        /// Controller IP address.
        #[arg(long)]
        ip: IpAddr,
        /// Command port.
        #[arg(long, default_value_t = 502, value_parser = super::settings::int_in::<u16>(1, 65535, ""))]
        port: u16,
        /// Speed of the farthest-moving joint, °/s.
        #[arg(long, default_value_t = 15.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::open_closed(0.0, 90.0).unit("°/s")))]
        speed: f64,
        /// Give up (and stop the arm) after this many seconds.
        #[arg(long, default_value_t = 120.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::open_closed(0.0, 3600.0).unit("s")))]
        timeout: f64,
    },
    /// Move the joints to the given angles (`set_servo_angle`, mode 0), slowly, and wait for the
    /// move to end. Ctrl-C or SIGTERM stops the arm where it is.
    Move {
        /// Controller IP address.
        #[arg(long)]
        ip: IpAddr,
        /// Command port.
        #[arg(long, default_value_t = 502, value_parser = super::settings::int_in::<u16>(1, 65535, ""))]
        port: u16,
        /// Target joint angles J1..J7, degrees (comma-separated, e.g. `--joints=0,-30,0,40,0,70,0`).
        #[arg(long, required = true, value_delimiter = ',', allow_hyphen_values = true, value_parser = super::settings::f64_in(unibidex_core::setting::Range::closed(-360.0, 360.0).unit("°")))]
        joints: Vec<f64>,
        /// Speed of the farthest-moving joint, °/s.
        #[arg(long, default_value_t = 15.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::open_closed(0.0, 90.0).unit("°/s")))]
        speed: f64,
        /// Give up (and stop the arm) after this many seconds.
        #[arg(long, default_value_t = 120.0, value_parser = super::settings::f64_in(unibidex_core::setting::Range::open_closed(0.0, 3600.0).unit("s")))]
        timeout: f64,
    },
    /// Emergency stop: `set_state(4)` until the controller reports state 4.
    Estop {
        /// Controller IP address.
        #[arg(long)]
        ip: IpAddr,
        /// Command port.
        #[arg(long, default_value_t = 502, value_parser = super::settings::int_in::<u16>(1, 65535, ""))]
        port: u16,
    },
}

/// Arguments of `unibidex xarm-emulator`.
#[derive(Debug, Args)]
pub struct EmulatorArgs {
    /// Address to bind every socket to (e.g. 127.0.0.2 for a second arm).
    #[arg(long, default_value = "127.0.0.1")]
    bind: IpAddr,
    /// Command port (0 = any free port).
    #[arg(long, default_value_t = 502)]
    port: u16,
    /// Real-time report port, 804-byte frames at 200 Hz (0 = any free port).
    #[arg(long, default_value_t = 30000)]
    rt_port: u16,
    /// Normal report port, 145-byte frames at 5 Hz (0 = any free port).
    #[arg(long, default_value_t = 30001)]
    report_port: u16,
    /// Rich report port, 587-byte frames at 5 Hz (0 = any free port).
    #[arg(long, default_value_t = 30002)]
    rich_port: u16,
    /// Real report port, 135-byte frames at 100 Hz (0 = any free port).
    #[arg(long, default_value_t = 30003)]
    real_port: u16,
    /// Joint angles at power-on, rad (7 comma-separated values, e.g. `--initial-q=0,-0.5,0,0.7,0,1.2,0`).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_parser = super::settings::f64_in(unibidex_core::setting::Range::closed(-7.0, 7.0).unit("rad")))]
    initial_q: Option<Vec<f64>>,
    /// Exit after this many seconds (default: run until killed).
    #[arg(long)]
    duration: Option<f64>,
}

/// Runs an xArm subcommand.
pub fn run(cmd: XarmCmd) -> anyhow::Result<()> {
    match cmd {
        XarmCmd::Status {
            ip,
            port,
            report_port,
            json,
        } => status(SocketAddr::new(ip, port), report_port, json),
        XarmCmd::Rtt {
            ip,
            port,
            count,
            rate,
            stall_ms,
        } => rtt(SocketAddr::new(ip, port), count, rate, stall_ms),
        XarmCmd::Home {
            ip,
            port,
            speed,
            timeout,
        } => point_to_point(SocketAddr::new(ip, port), Target::Home, speed, timeout),
        XarmCmd::Move {
            ip,
            port,
            joints,
            speed,
            timeout,
        } => {
            let q: [f64; 7] = joints
                .try_into()
                .map_err(|_| anyhow::anyhow!("--joints needs 7 values (J1..J7, degrees)"))?;
            let q = q.map(|d| d.to_radians() as f32);
            point_to_point(SocketAddr::new(ip, port), Target::Joints(q), speed, timeout)
        }
        XarmCmd::Estop { ip, port } => {
            let addr = SocketAddr::new(ip, port);
            let mut c = XarmClient::connect(addr, Duration::from_secs(2))
                .with_context(|| format!("connecting to {addr}"))?;
            c.emergency_stop(20).context("emergency stop")?;
            let state = c.state().context("get_state")?;
            println!("{addr}: stopped (state {state} = {})", state_name(state));
            Ok(())
        }
    }
}

fn status(addr: SocketAddr, report_port: u16, json: bool) -> anyhow::Result<()> {
    let mut c = XarmClient::connect(addr, Duration::from_secs(2))
        .with_context(|| format!("connecting to {addr}"))?;
    let version = c.version().context("get_version")?;
    let state = c.state().context("get_state")?;
    let (err, warn) = c.err_warn().context("get_err_warn_code")?;
    let (q, dq, tau) = c.joint_states().context("get_joint_states")?;
    let mode = mode_of(SocketAddr::new(addr.ip(), report_port));
    if json {
        let v = serde_json::json!({
            "addr": addr.to_string(),
            "version": version,
            "state": state,
            "mode": mode,
            "error_code": err,
            "error": error_meaning(err),
            "warn_code": warn,
            "warning": warn_meaning(warn),
            "q": q,
            "dq": dq,
            "tau": tau,
        });
        println!("{v}");
    } else {
        println!("controller {addr}: {version}");
        println!("state      {state} ({})", state_name(state));
        match mode {
            Some(m) => println!("mode       {m}"),
            None => println!("mode       (report socket unavailable)"),
        }
        println!("error      {err} ({})", error_meaning(err));
        println!("warning    {warn} ({})", warn_meaning(warn));
        println!("q [rad]    {}", fmt7(&q));
        println!("dq [rad/s] {}", fmt7(&dq));
        println!("tau [N·m]  {}", fmt7(&tau));
    }
    Ok(())
}

fn rtt(addr: SocketAddr, count: u32, rate: f64, stall_ms: f64) -> anyhow::Result<()> {
    anyhow::ensure!(rate.is_finite() && rate > 0.0, "--rate must be positive");
    let mut c = XarmClient::connect(addr, Duration::from_secs(2))
        .with_context(|| format!("connecting to {addr}"))?;
    c.version().context("get_version")?;
    c.set_protocol(unibidex_xarm::codec::PROT_PRIVATE_V3);
    let hist = unibidex_xarm::driver::LatencyHistogram::default();
    let period = Duration::from_secs_f64(1.0 / rate);
    let stall = Duration::from_secs_f64(stall_ms.max(0.0) / 1e3);
    let mut stalls = 0;
    let start = Instant::now();
    let mut next = start;
    for _ in 0..count {
        let t0 = Instant::now();
        c.state().context("get_state")?;
        let dt = t0.elapsed();
        hist.record(dt);
        if dt > stall {
            stalls += 1;
        }
        next += period;
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    println!(
        "{addr}: {count} round trips in {:.2} s: p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms, mean {:.3} ms, stalls (> {stall_ms} ms) {stalls}",
        start.elapsed().as_secs_f64(),
        ms(hist.quantile(0.5)),
        ms(hist.quantile(0.99)),
        ms(hist.max()),
        ms(hist.mean()),
    );
    Ok(())
}

/// Joint acceleration of operator moves: the speed reached in half a second.
const OPERATOR_ACC_PER_SPEED: f64 = 2.0;

/// `xarm home` and `xarm move`.
fn point_to_point(
    addr: SocketAddr,
    target: Target,
    speed_deg: f64,
    timeout: f64,
) -> anyhow::Result<()> {
    let mut c = XarmClient::connect(addr, Duration::from_secs(2))
        .with_context(|| format!("connecting to {addr}"))?;
    let speed = speed_deg.to_radians();
    let what = match target {
        Target::Home => "home (all joints 0)".to_string(),
        Target::Joints(q) => format!("joints [{}] rad", fmt7(&q)),
    };
    eprintln!("{addr}: moving to {what} at {speed_deg} °/s; Ctrl-C stops the arm");
    let end = point_to_point::move_joints(
        &mut c,
        target,
        speed as f32,
        (speed * OPERATOR_ACC_PER_SPEED) as f32,
        Duration::from_secs_f64(timeout),
        &unibidex_runtime::stop::stop_requested,
    )
    .with_context(|| format!("moving {addr} to {what}"))?;
    match end {
        MoveEnd::Reached(q) => println!("{addr}: reached, q [rad] {}", fmt7(&q)),
        MoveEnd::Stopped(q) => println!("{addr}: stopped on request, q [rad] {}", fmt7(&q)),
    }
    Ok(())
}

/// The mode is only in the report frames: read one 30003 frame.
fn mode_of(report: SocketAddr) -> Option<u8> {
    unibidex_xarm::driver::read_one_report(report, ReportKind::Real, Duration::from_millis(500))
        .ok()
        .map(|r| r.mode)
}

fn state_name(s: u8) -> &'static str {
    match s {
        0 => "ready",
        1 => "moving",
        2 => "sleeping",
        3 => "paused",
        4 => "stopped",
        5 => "not ready",
        _ => "unknown",
    }
}

fn fmt7(v: &[f32; 7]) -> String {
    v.iter()
        .map(|x| format!("{x:+.4}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Runs the xArm emulator.
pub fn run_emulator(args: EmulatorArgs) -> anyhow::Result<()> {
    let mut cfg = EmulatorConfig {
        bind: args.bind,
        command_port: args.port,
        report_ports: vec![
            (ReportKind::Realtime, args.rt_port),
            (ReportKind::Normal, args.report_port),
            (ReportKind::Rich, args.rich_port),
            (ReportKind::Real, args.real_port),
        ],
        ..EmulatorConfig::default()
    };
    if let Some(q) = args.initial_q {
        let q: [f64; 7] = q
            .try_into()
            .map_err(|_| anyhow::anyhow!("--initial-q needs 7 values"))?;
        cfg.arm.initial_q = q;
    }
    let emu = emulator::start(cfg).context("starting the xArm emulator")?;
    let a = emu.addrs();
    let reports: serde_json::Map<String, serde_json::Value> = a
        .reports
        .iter()
        .map(|(k, addr)| {
            (
                k.default_port().to_string(),
                serde_json::Value::String(addr.to_string()),
            )
        })
        .collect();
    // One line on stdout that scripts can wait for (ports resolved when 0 was asked for).
    println!(
        "{}",
        serde_json::json!({ "listening": { "command": a.command.to_string(), "reports": reports } })
    );
    let start = Instant::now();
    // Until `--duration` ends or a stop signal (then the exit status is 128 + the signal).
    while !unibidex_runtime::stop::stop_requested() {
        std::thread::sleep(Duration::from_millis(100));
        if let Some(d) = args.duration
            && start.elapsed().as_secs_f64() >= d
        {
            break;
        }
    }
    drop(emu);
    Ok(())
}
