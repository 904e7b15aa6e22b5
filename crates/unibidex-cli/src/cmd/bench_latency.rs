//! `unibidex bench latency`: the whole chain from an input frame to the command bytes at the
//! follower, on loopback in one process, next to the machine's floor from the same run.
//!
//! - VR (`--input vr`): a WebSocket client thread pairs with the real WebXR server as the page
//!   does (token, clock probes answered) and sends pose frames at 90 Hz; each frame's origin is
//!   the moment it is sent (less `--frame-age`, a page's own delay before the send).
//! - Leader arms (`--input leader`): two emulated GELLO buses ([`super::bench_leader`]); a
//!   sample's origin is the start of the bus read that produced it.
//!
//! The real pipeline, last-line limiter and session loop run, in real time, and the real xArm
//! driver sends to two xArm emulators on loopback, which stamp each command's bytes as they are
//! read. Every frame is matched to its command exactly (see [`unibidex_runtime::chain`]): by its
//! sequence number to the first tick that used it, and by the bytes of that tick's command to
//! the emulator's receipt. The floor (a bare `clock_nanosleep` loop, as in `bench loop`) and the
//! chain take turns of `--block` seconds, and so do the loop phases given with `--phase`, so that
//! each meets the same load.

use anyhow::Context;
use clap::{Args, ValueEnum};
use std::net::{IpAddr, Ipv4Addr};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use unibidex_core::setting::Range;
use unibidex_core::{Bimanual, CommandMode, Modality};
use unibidex_hal::{BimanualFollower, HapticOutput, InputDevice};
use unibidex_pipeline::ControllerKind;
use unibidex_runtime::chain::{
    ChainLatency, CommandKeys, CommandTap, FrameLog, Origins, Receipt, TickLog, join, wire_key,
};
use unibidex_runtime::lateness::Lateness;
use unibidex_runtime::rt::{Phase, apply_loop_settings, configured_phase, set_phase};
use unibidex_runtime::{Session, SessionOptions};
use unibidex_station::{FileConfig, build_pipeline};
use unibidex_xarm::codec::ReportKind;
use unibidex_xarm::emulator::{self, EmulatorConfig, EmulatorHandle};

/// The input device of the chain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum BenchInput {
    /// A WebSocket client sending VR pose frames at 90 Hz to the WebXR server.
    Vr,
    /// Two emulated GELLO leader arms on emulated Dynamixel buses.
    Leader,
}

/// A loop phase to measure (`[loop] phase`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PhaseArg {
    /// Ticks on the fixed schedule.
    Fixed,
    /// A tick also on a new sample's arrival.
    OnSample,
}

impl From<PhaseArg> for Phase {
    fn from(p: PhaseArg) -> Self {
        match p {
            PhaseArg::Fixed => Phase::Fixed,
            PhaseArg::OnSample => Phase::OnSample,
        }
    }
}

/// Arguments of `unibidex bench latency`.
#[derive(Debug, Args)]
pub struct LatencyArgs {
    /// Seconds of the chain in all, per phase (the floor runs as long again).
    #[arg(long, default_value_t = 10.0, value_parser = super::settings::f64_in(Range::closed(1.0, 3600.0).unit("s")))]
    pub seconds: f64,
    /// Seconds of one turn before the next loop's.
    #[arg(long, default_value_t = 1.0, value_parser = super::settings::f64_in(Range::closed(0.2, 60.0).unit("s")))]
    pub block: f64,
    /// The input device.
    #[arg(long, value_enum, default_value = "vr")]
    pub input: BenchInput,
    /// Loop phases to measure, taking turns (comma-separated; default: the config's `[loop]
    /// phase`). The first one's figures are the top-level ones.
    #[arg(long, value_enum, value_delimiter = ',')]
    pub phase: Vec<PhaseArg>,
    /// VR: each frame's origin is this long before it is sent, ms (a page's render time; the
    /// figures then include it).
    #[arg(long, default_value_t = 0.0, value_parser = super::settings::f64_in(Range::closed(0.0, 1000.0).unit("ms")))]
    pub frame_age: f64,
    /// Config file (as for `unibidex sim`; its control rate sets the period).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Leave the WebXR server's threads in the normal scheduling class (default: `SCHED_FIFO`
    /// below the loop, as sessions run them), to see what the real-time class buys.
    #[arg(long)]
    pub vr_normal_class: bool,
    /// Print one JSON object: `floor`, `glass_to_wire`, `tick_wait`, `ours`, each
    /// `{"p50_us", "p99_us", "max_us"}`, and more.
    #[arg(long)]
    pub json: bool,
}

/// Commands received by one emulated arm.
type Receipts = Arc<Mutex<Vec<Receipt>>>;

/// Two xArm emulators on loopback whose command receipts are kept.
struct Followers {
    emulators: [EmulatorHandle; 2],
    receipts: [Receipts; 2],
}

impl Followers {
    fn start(capacity: usize) -> anyhow::Result<Self> {
        let start = || -> anyhow::Result<(EmulatorHandle, Receipts)> {
            let e = emulator::start(EmulatorConfig::ephemeral(IpAddr::V4(Ipv4Addr::LOCALHOST)))
                .context("starting an xArm emulator")?;
            let r: Receipts = Arc::new(Mutex::new(Vec::with_capacity(capacity)));
            let sink = r.clone();
            e.set_request_observer(Some(Arc::new(move |req, received| {
                use unibidex_xarm::codec::command::reg;
                if (req.reg == reg::VC_SET_JOINT_VELOCITY || req.reg == reg::MOVE_SERVOJ)
                    && let Some(key) = wire_key(req.params)
                {
                    let mut v = sink.lock().unwrap_or_else(|p| p.into_inner());
                    if v.len() < v.capacity() {
                        v.push(Receipt { key, received });
                    }
                }
            })));
            Ok((e, r))
        };
        let (l, rl) = start()?;
        let (r, rr) = start()?;
        Ok(Self {
            emulators: [l, r],
            receipts: [rl, rr],
        })
    }

    fn endpoint(&self, i: usize) -> unibidex_xarm::XarmEndpoint {
        let a = self.emulators[i].addrs();
        unibidex_xarm::XarmEndpoint {
            ip: a.command.ip(),
            command_port: a.command.port(),
            report_port: a.report(ReportKind::Real).map(|r| r.port()),
        }
    }

    /// Takes the receipts kept so far.
    fn take(&self) -> Bimanual<Vec<Receipt>> {
        let take = |r: &Receipts| {
            let mut v = r.lock().unwrap_or_else(|p| p.into_inner());
            let out = v.clone();
            v.clear();
            out
        };
        Bimanual::new(take(&self.receipts[0]), take(&self.receipts[1]))
    }
}

/// The input side of the chain: the device for the session and what keeps it running.
pub(crate) struct Rig {
    /// The session's input (taken by the session).
    pub device: Option<Box<dyn InputDevice>>,
    /// Its haptic output (taken by the session).
    pub haptics: Option<Box<dyn HapticOutput>>,
    /// When each sample originated, by sequence number (`None`: as the device reports it).
    pub frames: Option<FrameLog>,
    /// Frames (or bus reads) sent so far.
    pub sent: Arc<AtomicU64>,
    /// Stops the device side when set.
    pub stop: Arc<AtomicBool>,
    /// The device side's threads and servers, dropped after the stop.
    pub keep: Vec<Box<dyn std::any::Any>>,
    /// Threads to join after the stop.
    pub threads: Vec<std::thread::JoinHandle<()>>,
}

impl Rig {
    fn finish(mut self) {
        self.stop.store(true, Ordering::Release);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        drop(self.keep);
    }
}

/// The VR side: the WebXR server and a client sending frames at 90 Hz.
fn vr_rig(frame_age: Duration, capacity: usize, normal_class: bool) -> anyhow::Result<Rig> {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(std::process::id().into());
    let token = format!("bench{:016x}", h.finish());
    let cfg = unibidex_webxr::VrConfig {
        transport: unibidex_webxr::Transport::Http,
        bind: Some(IpAddr::V4(Ipv4Addr::LOCALHOST)),
        port: 0,
        control_port: None,
        token: Some(token.clone()),
        io_priority: if normal_class {
            None
        } else {
            unibidex_webxr::VrConfig::default().io_priority
        },
        ..unibidex_webxr::VrConfig::default()
    };
    let (server, input, haptics) =
        unibidex_webxr::VrServer::start(&cfg).context("starting the WebXR server")?;
    let addr = server.local_addr();
    let frames = FrameLog::new(capacity);
    let sent = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let streaming = Arc::new(AtomicBool::new(false));
    let failed = Arc::new(Mutex::new(None::<String>));
    let client = {
        let (frames, sent, stop, streaming, failed) = (
            frames.clone(),
            sent.clone(),
            stop.clone(),
            streaming.clone(),
            failed.clone(),
        );
        std::thread::Builder::new()
            .name("bench-vr-client".into())
            .spawn(move || {
                let r = super::bench_vr_client::run(
                    addr, &token, frame_age, &frames, &sent, &stop, &streaming,
                );
                if let Err(e) = r {
                    *failed.lock().unwrap_or_else(|p| p.into_inner()) = Some(format!("{e:#}"));
                    streaming.store(true, Ordering::Release);
                }
            })
            .context("starting the VR client thread")?
    };
    let t0 = std::time::Instant::now();
    while !streaming.load(Ordering::Acquire) {
        anyhow::ensure!(
            t0.elapsed() < Duration::from_secs(5),
            "the VR client did not start streaming within 5 s"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    if let Some(e) = failed.lock().unwrap_or_else(|p| p.into_inner()).take() {
        anyhow::bail!("the VR client failed: {e}");
    }
    Ok(Rig {
        device: Some(Box::new(input)),
        haptics: Some(Box::new(haptics)),
        frames: Some(frames),
        sent,
        stop,
        keep: vec![Box::new(server)],
        threads: vec![client],
    })
}

/// Quantiles in µs, as `bench latency --json` prints them.
fn us(l: &Lateness) -> serde_json::Value {
    let q = l.quantiles();
    serde_json::json!({
        "p50_us": q.p50 / 1e3,
        "p99_us": q.p99 / 1e3,
        "max_us": q.max / 1e3,
        "count": q.ticks,
    })
}

fn row(name: &str, l: &Lateness) -> String {
    let q = l.quantiles();
    format!(
        "{name:<24} p50 {:>9.1} µs   p99 {:>9.1} µs   max {:>9.1} µs   ({} values)",
        q.p50 / 1e3,
        q.p99 / 1e3,
        q.max / 1e3,
        q.ticks
    )
}

/// What one phase measured over its turns.
#[derive(Default)]
struct PhaseFigures {
    chain: ChainLatency,
    device_to_server: Lateness,
    command_out: Lateness,
    ticks: u64,
}

/// Runs `unibidex bench latency`.
pub fn run(args: LatencyArgs) -> anyhow::Result<()> {
    let cfg = FileConfig::load(args.config.as_deref())?;
    apply_loop_settings(&cfg.loop_settings, true)?;
    let phases: Vec<Phase> = if args.phase.is_empty() {
        vec![configured_phase()]
    } else {
        args.phase.iter().map(|&p| p.into()).collect()
    };
    let dt = cfg.pipeline.dt();
    let period = Duration::from_secs_f64(dt);
    let turns = (args.seconds / args.block).ceil().max(1.0) as u32;
    let ticks_per_turn = (args.block / dt).ceil() as usize + 16;
    // Every frame of the run, with room for the set-up.
    let frame_capacity = ((args.seconds * phases.len() as f64 * 2.0 + 30.0) * 1000.0) as usize;
    let followers = Followers::start(ticks_per_turn * 4)?;
    let (rig, modality) = match args.input {
        BenchInput::Vr => (
            vr_rig(
                Duration::from_secs_f64(args.frame_age / 1e3),
                frame_capacity,
                args.vr_normal_class,
            )?,
            Modality::Vr,
        ),
        BenchInput::Leader => (super::bench_leader::rig(frame_capacity)?, Modality::Lf),
    };
    let opts = unibidex_xarm::XarmOptions {
        mode: CommandMode::JointVelocity,
        ..unibidex_xarm::XarmOptions::default()
    };
    let pair =
        unibidex_xarm::XarmPair::connect(followers.endpoint(0), followers.endpoint(1), &opts)
            .context("connecting to the xArm emulators")?;
    anyhow::ensure!(
        pair.wait_online(Duration::from_secs(5)),
        "the xArm emulators sent no state report within 5 s"
    );
    let command_out_stats = pair.command_out();
    let pipeline = build_pipeline(&cfg, ControllerKind::Unibidex, modality)?;
    // The tap sees each command as it leaves the limiter for the driver.
    let keys = CommandKeys::new(ticks_per_turn);
    let tapped: Box<dyn BimanualFollower> = Box::new(CommandTap::new(Box::new(pair), keys.clone()));
    let (follower, _limiter) = super::limiter::wrap(tapped, &pipeline)?;
    let mut rig = rig;
    let device = rig
        .device
        .take()
        .context("the input device was already taken")?;
    let haptics = rig
        .haptics
        .take()
        .context("the haptic output was already taken")?;
    let mut session = Session {
        pipeline,
        input: device,
        follower,
        haptics,
    };
    let mut floor = Lateness::new();
    let mut figures: Vec<PhaseFigures> = phases.iter().map(|_| PhaseFigures::default()).collect();
    let mut ticks = TickLog::new(ticks_per_turn);
    let mut scheduling = String::from("normal");
    let mut command_out_seen = None;
    for _ in 0..turns {
        if unibidex_runtime::stop::stop_requested() {
            break;
        }
        super::bench_loop::floor_turn(period, args.block, &mut floor);
        for (phase, fig) in phases.iter().zip(figures.iter_mut()) {
            set_phase(*phase);
            // A fresh pipeline each turn: the time since the last turn would read as a dropout
            // and disengage the arms until the operator engages again.
            session.pipeline = build_pipeline(&cfg, ControllerKind::Unibidex, modality)?;
            ticks.clear();
            keys.clear();
            let _ = followers.take();
            let (_, report) = session.run(
                SessionOptions {
                    realtime: true,
                    duration_s: Some(args.block),
                },
                &mut [&mut ticks],
                &mut |_| {},
            )?;
            // The last commands' bytes are on their way.
            std::thread::sleep(Duration::from_millis(5));
            let receipts = followers.take();
            let c = join(
                ticks.ticks(),
                &keys.keys(),
                match &rig.frames {
                    Some(f) => Origins::Frames(f),
                    None => Origins::Device,
                },
                &receipts,
                period.as_nanos() as u64,
            );
            fig.chain.add(&c);
            fig.device_to_server.add(&report.stages.device_to_server);
            fig.ticks += ticks.ticks().len() as u64;
            // The driver's command-out values of this turn: the difference from the last copy.
            let all = command_out_stats.histogram();
            let mut this = all.clone();
            if let Some(prev) = &command_out_seen {
                // Same bounds, and `prev` is a subset of `all`: cannot fail.
                let _ = this.subtract(prev);
            }
            fig.command_out.add_hdr(&this);
            command_out_seen = Some(all);
            scheduling = report.scheduling;
        }
    }
    let frames_sent = rig.sent.load(Ordering::Relaxed);
    drop(session);
    rig.finish();
    drop(followers);
    let first = &figures[0];
    anyhow::ensure!(
        first.chain.matched > 0,
        "no input frame was matched to a command at the emulators ({} frames sent, {} ticks): \
         the chain did not run",
        frames_sent,
        first.ticks
    );
    let fq = floor.quantiles();
    let oq = first.chain.ours.quantiles();
    let excess_us = (oq.p99 - fq.p99) / 1e3;
    let input_name = match args.input {
        BenchInput::Vr => "vr",
        BenchInput::Leader => "leader",
    };
    if args.json {
        let by_phase: serde_json::Map<String, serde_json::Value> = phases
            .iter()
            .zip(&figures)
            .map(|(p, f)| {
                (
                    p.name().to_string(),
                    serde_json::json!({
                        "glass_to_wire": us(&f.chain.glass_to_wire),
                        "tick_wait": us(&f.chain.tick_wait),
                        "ours": us(&f.chain.ours),
                        "to_server": us(&f.chain.to_server),
                        "tick_to_wire": us(&f.chain.tick_to_wire),
                        "command_interval_jitter": us(&f.chain.interval_jitter),
                        "device_to_server": us(&f.device_to_server),
                        "command_out": us(&f.command_out),
                        "matched": f.chain.matched,
                        "replaced": f.chain.replaced,
                        "unknown_origin": f.chain.unknown_origin,
                        "unmatched_receipts": f.chain.unmatched_receipts,
                        "ticks": f.ticks,
                    }),
                )
            })
            .collect();
        let v = serde_json::json!({
            "floor": us(&floor),
            "glass_to_wire": us(&first.chain.glass_to_wire),
            "tick_wait": us(&first.chain.tick_wait),
            "ours": us(&first.chain.ours),
            "ours_p99_over_floor_p99_us": excess_us,
            "goal_met": excess_us <= 200.0,
            "input": input_name,
            "phase": phases[0].name(),
            "by_phase": by_phase,
            "frames_sent": frames_sent,
            "period_ns": period.as_nanos() as u64,
            "scheduling": scheduling,
        });
        println!("{}", serde_json::to_string(&v)?);
    } else {
        println!(
            "glass to wire, {input_name} input, {:.0} Hz loop, {scheduling} ({turns} turns of {:.1} s each)",
            1.0 / dt,
            args.block
        );
        println!("{}", row("floor (tick lateness)", &floor));
        for (p, f) in phases.iter().zip(&figures) {
            println!("phase {}:", p.name());
            println!("{}", row("  glass_to_wire", &f.chain.glass_to_wire));
            println!("{}", row("  tick_wait", &f.chain.tick_wait));
            println!("{}", row("  ours", &f.chain.ours));
            println!("{}", row("    origin → server", &f.chain.to_server));
            println!("{}", row("    tick → wire", &f.chain.tick_to_wire));
            println!("{}", row("  device_to_server", &f.device_to_server));
            println!("{}", row("  command_out", &f.command_out));
            println!(
                "{}",
                row("  command interval jitter", &f.chain.interval_jitter)
            );
            println!(
                "  {} journeys matched, {} first commands replaced before they left, {} receipts unmatched",
                f.chain.matched, f.chain.replaced, f.chain.unmatched_receipts
            );
        }
        println!(
            "ours p99 − floor p99 ({}): {excess_us:.1} µs (goal ≤ 200 µs); {frames_sent} frames sent",
            phases[0].name()
        );
    }
    Ok(())
}
