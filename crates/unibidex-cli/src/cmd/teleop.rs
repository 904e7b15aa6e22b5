//! `unibidex teleop`: the full pipeline on real (or emulated) followers, in real time.

use super::common::open_input;
use super::session_args::{ConfigArg, ControllerArg, DurationArg, JsonArg, ModalityFlag, TraceArg};
use super::sim::{FollowerKind, build_follower, print_summary};
use anyhow::Context;
use clap::{Args, ValueEnum};
use std::net::IpAddr;
use unibidex_core::CommandMode;
use unibidex_hal::BimanualFollower;
use unibidex_runtime::trace::TraceWriter;
use unibidex_runtime::{CycleObserver, Session, SessionOptions};
use unibidex_station::{InputSpec, build_pipeline};

/// The followers to drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TeleopFollower {
    /// Two UFACTORY xArm controllers (or emulators) over TCP.
    Xarm,
    /// The simulated cell, in real time.
    Sim,
}

/// How the xArms are commanded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum XarmMode {
    /// Joint velocity (xArm mode 4) with the controller's deadman duration.
    Velocity,
    /// Servo joint targets (xArm mode 1).
    Servo,
}

/// Which report stream the xArm driver reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum XarmReport {
    /// Port 30003, 100 Hz: joint angles (the follower stage measures servo commands only).
    Real,
    /// Port 30000, 200 Hz: joint angles and velocities (the follower stage measures velocity
    /// commands too).
    Realtime,
}

/// Arguments of `unibidex teleop`.
#[derive(Debug, Args)]
pub struct TeleopArgs {
    /// The followers.
    #[arg(long, value_enum, default_value = "xarm")]
    pub follower: TeleopFollower,
    /// Left xArm controller address.
    #[arg(long, required_if_eq("follower", "xarm"))]
    pub left_ip: Option<IpAddr>,
    /// Right xArm controller address.
    #[arg(long, required_if_eq("follower", "xarm"))]
    pub right_ip: Option<IpAddr>,
    /// Command port of both controllers.
    #[arg(long, default_value_t = 502, value_parser = super::settings::int_in::<u16>(1, 65535, ""))]
    pub port: u16,
    /// Report port of both controllers (default: the driver's choice of real-time report).
    #[arg(long, value_parser = super::settings::int_in::<u16>(1, 65535, ""))]
    pub report_port: Option<u16>,
    /// Command mode of the xArms.
    #[arg(long, value_enum, default_value = "velocity")]
    pub mode: XarmMode,
    /// Report stream the xArm driver reads the joint states from (`--report-port` is its port).
    #[arg(long, value_enum, default_value = "real")]
    pub report_stream: XarmReport,
    /// Input: vr, leader:LEFT_PORT,RIGHT_PORT, leader:EMULATED, scripted or replay:FILE.
    #[arg(long, default_value = "vr")]
    pub input: InputSpec,
    /// Modality of a scripted operator.
    #[command(flatten)]
    pub modality: ModalityFlag,
    /// Control law.
    #[command(flatten)]
    pub controller: ControllerArg,
    /// Config file.
    #[command(flatten)]
    pub config: ConfigArg,
    /// Session length.
    #[command(flatten)]
    pub duration: DurationArg,
    /// The summary as JSON.
    #[command(flatten)]
    pub summary: JsonArg,
    /// The per-tick trace.
    #[command(flatten)]
    pub trace: TraceArg,
    /// Recording.
    #[command(flatten)]
    pub rec: super::record_args::RecordArgs,
    /// Episodes.
    #[command(flatten)]
    pub episodes: super::record_args::EpisodeArgs,
    /// The live 3D view.
    #[command(flatten)]
    pub view: super::view::ViewArgs,
}

/// Runs `unibidex teleop`.
pub fn run(args: TeleopArgs) -> anyhow::Result<()> {
    let cfg = args.config.load()?;
    // Before any thread starts: a pinned control CPU is kept free of them.
    unibidex_runtime::rt::apply_loop_settings(&cfg.loop_settings, true)?;
    let controller = args.controller.of(&cfg);
    super::settings::check_input_combination(&args.input, controller, args.modality.value)?;
    if args.follower == TeleopFollower::Xarm {
        let (Some(l), Some(r)) = (args.left_ip, args.right_ip) else {
            anyhow::bail!("--follower xarm needs --left-ip and --right-ip");
        };
        unibidex_station::check_distinct("xArm address", &l.to_string(), &r.to_string())?;
    }
    let modality = args.modality.of(controller);
    let input = open_input(&args.input, &cfg, modality, 0)?;
    let modality = input.device.modality();
    let mut pipeline = build_pipeline(&cfg, controller, modality)?;
    // The config's haptics identification, for the followers in use: `xarm/IP` entries for
    // xArms (`haptics identify --xarm`), the simulated cell's otherwise.
    let names = match (args.follower, args.left_ip, args.right_ip) {
        (TeleopFollower::Xarm, Some(l), Some(r)) => {
            unibidex_core::Bimanual::new(l, r).map(super::haptics_xarm::xarm_arm_name)
        }
        _ => unibidex_core::Bimanual::new(
            super::haptics::sim_arm_name(unibidex_core::Arm::Left),
            super::haptics::sim_arm_name(unibidex_core::Arm::Right),
        ),
    };
    super::haptics::apply_stored(&cfg, &mut pipeline, &names)?;
    let follower: Box<dyn BimanualFollower> = match args.follower {
        TeleopFollower::Sim => build_follower(FollowerKind::Sim, &cfg, 0)?,
        TeleopFollower::Xarm => {
            let (Some(l), Some(r)) = (args.left_ip, args.right_ip) else {
                anyhow::bail!("--follower xarm needs --left-ip and --right-ip");
            };
            let opts = unibidex_xarm::XarmOptions {
                mode: match args.mode {
                    XarmMode::Velocity => CommandMode::JointVelocity,
                    XarmMode::Servo => CommandMode::ServoJoint,
                },
                report: match args.report_stream {
                    XarmReport::Real => unibidex_xarm::codec::ReportKind::Real,
                    XarmReport::Realtime => unibidex_xarm::codec::ReportKind::Realtime,
                },
                ..unibidex_xarm::XarmOptions::default()
            };
            let ep = |ip: IpAddr| {
                let mut e = unibidex_xarm::XarmEndpoint::new(ip);
                e.command_port = args.port;
                e.report_port = args.report_port;
                e
            };
            let pair = unibidex_xarm::XarmPair::connect(ep(l), ep(r), &opts)
                .with_context(|| format!("connecting to the xArms at {l} and {r}"))?;
            if !pair.wait_online(std::time::Duration::from_secs(5)) {
                anyhow::bail!("the xArms at {l} and {r} sent no state report within 5 s");
            }
            Box::new(pair)
        }
    };
    // Every command passes the last-line limiter just before it leaves.
    let (follower, limiter) = super::limiter::wrap(follower, &pipeline)?;
    let mut session = Session {
        pipeline,
        input: input.device,
        follower,
        haptics: input.haptics,
    };
    let mut trace = match &args.trace.file {
        Some(p) => Some(TraceWriter::create(p, false)?.with_limiter(limiter.clone())),
        None => None,
    };
    // Real followers have no simulated scene: only the config's V4L2 cameras are recorded.
    // Not recording, the live view still shows them.
    let cams = match (&args.rec.record, &cfg.cameras) {
        (Some(_), Some(_)) => cfg.camera_configs()?,
        (None, Some(_)) if args.view.view => super::cameras::for_view(cfg.camera_configs()?),
        _ => Vec::new(),
    };
    let period = std::time::Duration::from_secs_f64(session.pipeline.config().dt());
    let mut cameras = super::cameras::SessionCameras::start(&cams, None, period, false)?;
    let title = format!("teleop · {} · {}", controller.name(), modality.name());
    let mut view = super::view::start(
        &args.view,
        None,
        &session.pipeline,
        &title,
        args.rec.record.is_some(),
    )?;
    let mut view_cams = match &view {
        Some(v) => Some(cameras.show_in_view(v.cameras(), args.rec.record.is_some())?),
        None => None,
    };
    let mut status_obs = view.as_ref().map(|v| {
        let recording = args.rec.record.is_some();
        v.set_output_stages(session.follower.output_stages());
        v.set_haptic_stage(session.haptics.stage());
        v.status_observer(
            &title,
            true,
            period.as_secs_f64(),
            limiter.clone(),
            recording,
        )
    });
    let pedal = super::common::open_pedal(
        args.episodes.pedal.as_deref(),
        &cfg,
        args.rec.record.is_some(),
    )?;
    let recorder = match &args.rec.record {
        Some(dir) => Some(cameras.start_recorder(
            dir,
            &cfg,
            super::common::session_info(controller, modality),
            !args.rec.drop_partial,
        )?),
        None => None,
    };
    let mut record_obs = recorder.as_ref().map(|r| {
        super::common::RecordObserver::new(r, &[], &args.episodes.task)
            .with_terminal_keys(r, &args.episodes.task)
            .with_pedal(pedal)
            .with_on_interrupt(args.rec.on_interrupt)
    });
    let mut observers: Vec<&mut dyn CycleObserver> = vec![];
    if let Some(t) = trace.as_mut() {
        observers.push(t);
    }
    if let Some(r) = record_obs.as_mut() {
        observers.push(r);
    }
    if let Some(v) = view.as_mut() {
        observers.push(&mut v.observer);
    }
    if let Some(c) = view_cams.as_mut() {
        observers.push(c);
    }
    if let Some(s) = status_obs.as_mut() {
        observers.push(s);
    }
    let (summary, report) = session.run(
        SessionOptions {
            realtime: true,
            duration_s: args.duration.seconds.or(input.duration_s),
        },
        &mut observers,
        &mut |_| {},
    )?;
    if let Some(v) = view {
        v.finish();
    }
    drop(input.keep);
    drop(record_obs);
    let render = cameras.finish();
    if let Some(r) = recorder {
        r.set_latency(&report.latency_ns);
        let st = r.finish().context("finishing the recording")?;
        eprintln!(
            "recorded {} episodes ({} frames) · {} records dropped",
            st.episodes_saved, st.frames_saved, st.dropped
        );
        super::cameras::print_camera_report(&st, &render);
        if let Some(e) = st.error {
            anyhow::bail!("recording stopped: {e}");
        }
    }
    if args.summary.json {
        let mut v = serde_json::to_value(&summary)?;
        if let Some(o) = v.as_object_mut() {
            o.insert(
                "latency_ns".into(),
                serde_json::to_value(report.latency_ns)?,
            );
            o.insert("loop".into(), serde_json::to_value(report)?);
            o.insert("limiter".into(), serde_json::to_value(limiter.report())?);
        }
        println!("{}", serde_json::to_string(&v)?);
    } else {
        print_summary(&summary);
        super::limiter::print_report(&limiter.report());
        for line in report.latency_ns.lines() {
            println!("{line}");
        }
        println!(
            "tick lateness          p50 {:.1} µs, p99 {:.1} µs ({} overruns)",
            report.tick_lateness_ns.p50 / 1e3,
            report.tick_lateness_ns.p99 / 1e3,
            report.overruns,
        );
    }
    Ok(())
}
