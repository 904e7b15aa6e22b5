//! `unibidex sim`: a bimanual session in the simulated cell (the main job).

use super::common::open_input;
use super::session_args::{
    ConfigArg, ControllerArg, DurationArg, JsonArg, ModalityFlag, SeedArg, TraceArg,
};
use anyhow::Context;
use clap::{Args, ValueEnum};
use unibidex_core::Modality;
use unibidex_hal::BimanualFollower;
use unibidex_pipeline::ControllerKind;
use unibidex_runtime::kinematic::KinematicCell;
use unibidex_runtime::trace::TraceWriter;
use unibidex_runtime::{CycleObserver, Session, SessionOptions, Summary};
use unibidex_station::{FileConfig, InputSpec, build_pipeline};

/// Which follower the session drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FollowerKind {
    /// The rapier3d physics cell (default).
    Sim,
    /// Ideal kinematic arms (no physics).
    Kinematic,
}

/// Input modality of the scripted operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModalityArg {
    /// VR controller poses.
    Vr,
    /// Leader-arm joint angles.
    Lf,
}

/// Arguments of `unibidex sim`.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// Control law.
    #[command(flatten)]
    pub controller: ControllerArg,
    /// Config file.
    #[command(flatten)]
    pub config: ConfigArg,
    /// Input: scripted, replay:FILE, vr, leader:EMULATED or leader:LEFT_PORT,RIGHT_PORT.
    #[arg(long, default_value = "scripted")]
    pub input: InputSpec,
    /// The scripted operator's motion: `default`, or `press` (each tool pressed onto the table;
    /// the trace carries the simulator's contact force).
    #[arg(long, value_enum, default_value_t = super::haptics::Script::Default)]
    pub scripted: super::haptics::Script,
    /// Modality of the scripted operator.
    #[command(flatten)]
    pub modality: ModalityFlag,
    /// Session length.
    #[command(flatten)]
    pub duration: DurationArg,
    /// Random seed.
    #[command(flatten)]
    pub seed: SeedArg,
    /// Run in real time instead of as fast as possible (implied by live input).
    #[arg(long)]
    pub realtime: bool,
    /// The summary as JSON.
    #[command(flatten)]
    pub summary: JsonArg,
    /// The per-tick trace.
    #[command(flatten)]
    pub trace: TraceArg,
    /// The follower to drive.
    #[arg(long, value_enum, default_value = "sim")]
    pub follower: FollowerKind,
    /// Recording.
    #[command(flatten)]
    pub rec: super::record_args::RecordArgs,
    /// Episodes.
    #[command(flatten)]
    pub episodes: super::record_args::EpisodeArgs,
    /// With --record: which cameras to record: `all` (default: the config's `[[cameras]]`, or
    /// the simulated cell's scene and wrist cameras), `none`, or names separated by commas.
    #[arg(long, default_value = "all")]
    pub cameras: super::cameras::CameraSelection,
    /// The live 3D view.
    #[command(flatten)]
    pub view: super::view::ViewArgs,
}

/// Parses a controller name.
pub fn parse_controller(s: &str) -> Result<ControllerKind, String> {
    ControllerKind::from_name(s)
        .ok_or_else(|| format!("unknown controller `{s}`: use unibidex, naive-vr or naive-lf"))
}

/// The default scripted modality for a controller.
pub fn default_modality(c: ControllerKind, m: Option<ModalityArg>) -> Modality {
    match m {
        Some(ModalityArg::Vr) => Modality::Vr,
        Some(ModalityArg::Lf) => Modality::Lf,
        None if c == ControllerKind::NaiveLf => Modality::Lf,
        None => Modality::Vr,
    }
}

/// Builds the follower for the simulated cell.
pub fn build_follower(
    kind: FollowerKind,
    cfg: &FileConfig,
    seed: u64,
) -> anyhow::Result<Box<dyn BimanualFollower>> {
    Ok(build_follower_with_scene(kind, cfg, seed)?.0)
}

/// The scene model simulated cameras render, shared by their threads.
pub type SharedScene = std::sync::Arc<unibidex_camera::render::SceneModel>;

/// Builds the follower and, for the physics cell, the scene its simulated cameras render.
pub fn build_follower_with_scene(
    kind: FollowerKind,
    cfg: &FileConfig,
    seed: u64,
) -> anyhow::Result<(Box<dyn BimanualFollower>, Option<SharedScene>)> {
    build_follower_feeling(kind, cfg, seed, None)
}

/// [`build_follower_with_scene`], with the physics cell publishing its contact forces on `feel`
/// (the press scene's operator presses by them). The kinematic cell has no contacts: it refuses
/// a feed.
pub fn build_follower_feeling(
    kind: FollowerKind,
    cfg: &FileConfig,
    seed: u64,
    feel: Option<unibidex_core::ContactFeed>,
) -> anyhow::Result<(Box<dyn BimanualFollower>, Option<SharedScene>)> {
    if feel.is_some() && kind == FollowerKind::Kinematic {
        anyhow::bail!("--scripted press needs the physics cell: drop --follower kinematic");
    }
    Ok(match kind {
        FollowerKind::Sim => {
            let mut cell = unibidex_sim::SimCell::new(cfg.sim_config(seed))
                .context("building the simulated cell")?;
            if let Some(feel) = feel {
                cell.publish_contact_force(feel);
            }
            let scene = std::sync::Arc::new(cell.scene_model());
            (Box::new(cell), Some(scene))
        }
        FollowerKind::Kinematic => (
            Box::new(KinematicCell::new(cfg.follower_model(), cfg.home())?),
            None,
        ),
    })
}

/// Runs `unibidex sim`.
pub fn run(args: SimArgs) -> anyhow::Result<()> {
    let cfg = args.config.load()?;
    // Before any thread starts: a pinned control CPU is kept free of them.
    // A session with a live input runs in real time whatever `--realtime` says.
    let realtime_session =
        args.realtime || matches!(args.input, InputSpec::Vr | InputSpec::Leader(_));
    unibidex_runtime::rt::apply_loop_settings(&cfg.loop_settings, realtime_session)?;
    let controller = args.controller.of(&cfg);
    super::settings::check_input_combination(&args.input, controller, args.modality.value)?;
    let seed = args.seed.of(&cfg);
    let modality = args.modality.of(controller);
    let mut cfg = cfg;
    // The press scene's operator presses by the cell's contact force, published on `feel`.
    let feel = unibidex_core::ContactFeed::new();
    let mut press_goal = None;
    let mut input = match args.scripted {
        super::haptics::Script::Press if args.input == InputSpec::Scripted => {
            let (input, goal) = super::haptics::press_input(&cfg, modality, seed, feel.clone())?;
            press_goal = Some(goal);
            input
        }
        super::haptics::Script::Press if matches!(&args.input, InputSpec::Leader(s) if s == "EMULATED") =>
        {
            let (input, goal) = super::haptics::press_leader_input(&cfg, seed, feel.clone())?;
            press_goal = Some(goal);
            input
        }
        super::haptics::Script::Press => {
            anyhow::bail!(
                "--scripted press is a scripted input: drop --input (or use --input leader:EMULATED)"
            )
        }
        super::haptics::Script::Default => open_input(&args.input, &cfg, modality, seed)?,
    };
    if matches!(&args.input, InputSpec::Leader(s) if s == "EMULATED") {
        // Emulated leaders start wherever their script does: place the simulated followers there
        // (a real cell instead waits for the operator to match the poses).
        cfg.sim.home = wait_for_leader_pose(input.device.as_mut())?;
    }
    let modality = input.device.modality();
    let mut pipeline = build_pipeline(&cfg, controller, modality)?;
    let names = unibidex_core::Bimanual::new(
        super::haptics::sim_arm_name(unibidex_core::Arm::Left),
        super::haptics::sim_arm_name(unibidex_core::Arm::Right),
    );
    super::haptics::apply_stored(&cfg, &mut pipeline, &names)?;
    let (follower, scene) = build_follower_feeling(
        args.follower,
        &cfg,
        seed,
        press_goal.is_some().then_some(feel),
    )?;
    let (follower, limiter) = super::limiter::wrap(follower, &pipeline)?;
    let realtime = args.realtime || input.live;
    let duration = args.duration.seconds.or(input.duration_s);
    let mut session = Session {
        pipeline,
        input: input.device,
        follower,
        haptics: input.haptics,
    };
    let mut trace = match &args.trace.file {
        Some(p) => Some(
            TraceWriter::create(p, !realtime)
                .with_context(|| format!("opening the trace file {}", p.display()))?
                .with_limiter(limiter.clone()),
        )
        .map(|t| match &press_goal {
            Some(g) => t.with_goal(g.clone()),
            None => t,
        }),
        None => None,
    };
    let cams = match &args.rec.record {
        // The default cameras are the simulated cell's: a follower without a scene (the
        // kinematic one) has none unless the config names cameras.
        Some(_) if cfg.cameras.is_none() && scene.is_none() => args.cameras.pick(Vec::new())?,
        Some(_) => args.cameras.pick(cfg.camera_configs()?)?,
        // Not recording: the live view still shows the cameras (the simulated ones at its rate).
        None if args.view.view && (cfg.cameras.is_some() || scene.is_some()) => {
            super::cameras::for_view(args.cameras.pick(cfg.camera_configs()?)?)
        }
        None => Vec::new(),
    };
    let title = format!("sim · {} · {}", controller.name(), modality.name());
    // With VR input the headset's page renders the simulated cell too.
    let mut view = super::view::start_with_headset(
        &args.view,
        scene.as_deref(),
        &session.pipeline,
        &title,
        args.rec.record.is_some(),
        super::view::vr_server_in(&input.keep),
    )?;
    let period = std::time::Duration::from_secs_f64(session.pipeline.config().dt());
    let offline_cams = !realtime && args.rec.record.is_some();
    let mut cameras = super::cameras::SessionCameras::start(&cams, scene, period, offline_cams)?;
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
            realtime,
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
        super::common::RecordObserver::new(r, &input.schedule, &args.episodes.task)
            .with_pedal(pedal)
            .with_sim_cameras(cameras.sim_feed.take())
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
    let bar = progress_bar(duration);
    let (summary, report) = session.run(
        SessionOptions {
            realtime,
            duration_s: duration,
        },
        &mut observers,
        &mut |t| bar.set_position((t * 1000.0) as u64),
    )?;
    bar.finish_and_clear();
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
            "recorded {} episodes ({} frames) · {} records dropped · longest save {:.1} ms",
            st.episodes_saved,
            st.frames_saved,
            st.dropped,
            st.max_save.as_secs_f64() * 1e3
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
            if realtime {
                o.insert("loop".into(), serde_json::to_value(report)?);
            }
            o.insert("limiter".into(), serde_json::to_value(limiter.report())?);
        }
        println!("{}", serde_json::to_string(&v)?);
    } else {
        print_summary(&summary);
        super::limiter::print_report(&limiter.report());
        for line in report.latency_ns.lines() {
            println!("{line}");
        }
        if realtime {
            println!(
                "tick lateness          p50 {:.1} µs, p99 {:.1} µs ({} overruns)",
                report.tick_lateness_ns.p50 / 1e3,
                report.tick_lateness_ns.p99 / 1e3,
                report.overruns
            );
        }
    }
    Ok(())
}

/// Waits (up to 2 s) for a first leader sample with joints on both arms and returns them.
pub(crate) fn wait_for_leader_pose(
    dev: &mut dyn unibidex_hal::InputDevice,
) -> anyhow::Result<unibidex_core::Bimanual<[f64; 7]>> {
    let t0 = std::time::Instant::now();
    let mut s = unibidex_core::Sample::default();
    while t0.elapsed() < std::time::Duration::from_secs(2) {
        dev.poll(unibidex_core::monotonic_now(), &mut s);
        if let (Some(l), Some(r)) = (s.arms.left.joints, s.arms.right.joints) {
            return Ok(unibidex_core::Bimanual::new(l.into(), r.into()));
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    anyhow::bail!("the emulated leader arms sent no joint reading within 2 s")
}

/// A progress bar over simulated seconds (hidden when stderr is not a terminal).
pub fn progress_bar(duration: Option<f64>) -> indicatif::ProgressBar {
    let bar = match duration {
        Some(d) => indicatif::ProgressBar::new((d * 1000.0) as u64),
        None => indicatif::ProgressBar::new_spinner(),
    };
    bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{spinner} [{elapsed_precise}] {wide_bar} {pos}/{len} ms simulated",
    ) {
        bar.set_style(style);
    }
    bar
}

/// Prints the human-readable summary.
pub fn print_summary(s: &Summary) {
    let stopped = match s.ended.as_str() {
        e if e.starts_with("SIG") => format!(" · stopped by {e}"),
        "e-stop" => " · ended by e-stop".to_string(),
        _ => String::new(),
    };
    println!(
        "controller {} · modality {} · {} ticks · {:.2} s{stopped}",
        s.controller, s.modality, s.ticks, s.duration_s
    );
    println!(
        "engaged                left {:.2} s · right {:.2} s",
        s.engaged_s.left, s.engaged_s.right
    );
    if s.any_engaged() {
        println!(
            "tracking error         p50 {:.2} mm, p95 {:.2} mm, max {:.2} mm",
            s.tracking_error_m.p50 * 1e3,
            s.tracking_error_m.p95 * 1e3,
            s.tracking_error_m.max * 1e3
        );
        println!(
            "rotation error         p50 {:.3}°, p95 {:.3}°, max {:.3}°",
            s.tracking_error_rad.p50.to_degrees(),
            s.tracking_error_rad.p95.to_degrees(),
            s.tracking_error_rad.max.to_degrees()
        );
        println!(
            "IK residual            p50 {:.2e}, p95 {:.2e}, max {:.2e}",
            s.ik_residual.p50, s.ik_residual.p95, s.ik_residual.max
        );
    } else {
        println!(
            "tracking error         none measured: no arm was ever engaged (no usable operator \
             input reached the arms)"
        );
    }
    println!(
        "limit hits             joint {} · velocity {} · acceleration {} · watchdog trips {}",
        s.joint_limit_hits, s.velocity_limit_hits, s.acceleration_limit_hits, s.watchdog_trips
    );
    if s.any_engaged() {
        println!(
            "min inter-arm distance {:.3} m · min manipulability {:.4}",
            s.min_inter_arm_distance_m, s.min_manipulability
        );
    } else {
        println!("min inter-arm distance {:.3} m", s.min_inter_arm_distance_m);
    }
    println!(
        "control step           p50 {:.2} µs, p99 {:.2} µs",
        s.step_time_ns.p50 / 1e3,
        s.step_time_ns.p99 / 1e3
    );
    let mut skipped = String::new();
    if s.input_parse_errors > 0 {
        // Replayed logs count lines, the VR server messages, leader arms failed bus reads.
        skipped.push_str(&format!(
            " · {} input lines, messages or bus reads that do not decode",
            s.input_parse_errors
        ));
    }
    if s.input_bad_timestamps > 0 {
        skipped.push_str(&format!(
            " · {} samples with bad timestamps skipped",
            s.input_bad_timestamps
        ));
    }
    println!(
        "input                  {} fresh samples · {} rejected/held · {} dropout arm-ticks{skipped}",
        s.fresh_samples, s.rejected_samples, s.dropout_ticks
    );
}
