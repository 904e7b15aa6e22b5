//! `unibidex view LOG.mcap`: the live view's page on a recorded session, with a timeline to
//! play, pause, change speed and scrub.
//!
//! The raw log is read once: a cycle record is rebuilt per `/control/cycle` message (as
//! `dataset export` does) and fed through the live view's own observer, so each frame is the
//! state a live viewer would have received at that tick (at most 60 per second of session time).
//! The page then asks the server for the state at its clock's time over the WebSocket.
//!
//! A raw log of the simulated cell holds its geometry (`/scene/model`) and its bodies' poses
//! at 30 Hz (`/scene/poses`): the page then draws the cell as it was, items included. A log
//! without them (real arms, or a log written before they were logged) is drawn as the robot
//! model's capsule chain at the logged joints, and with `--cell sim` (the default) the table
//! and fixed geometry of the simulated cell as the config describes it around them.
//!
//! The logged camera frames (`/camera/<name>`, JPEG) are kept at most 10 a second per camera
//! (within a memory budget) and shown as thumbnails at the timeline's instant.

use anyhow::{Context, bail};
use clap::{Args, ValueEnum};
use std::net::{IpAddr, Ipv4Addr};
use std::path::PathBuf;
use std::time::Duration;
use unibidex_core::{CycleRecord, Modality, SceneState};
use unibidex_hal::BimanualFollower;
use unibidex_pipeline::ControllerKind;
use unibidex_record::rawlog::{LogEvent, read_log};
use unibidex_station::{FileConfig, build_pipeline};
use unibidex_view::scene::MeshDesc;
use unibidex_view::{RecordingBuilder, SceneDesc, ViewConfig, ViewServer};

/// The geometry drawn around the recorded arms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CellArg {
    /// The simulated cell's table and fixed geometry (from the config, else the default cell).
    Sim,
    /// Nothing but the arms, their targets and a floor grid (a recording of real arms).
    None,
}

/// Arguments of `unibidex view`.
#[derive(Debug, Args)]
pub struct ViewLogArgs {
    /// The raw log (`DIR/raw/session-….mcap` of `sim --record DIR` or `teleop --record DIR`).
    #[arg(value_name = "LOG.mcap")]
    pub file: PathBuf,
    /// Port of the view (0: any free port).
    #[arg(long, default_value_t = 8090)]
    pub port: u16,
    /// Address the view listens on (default: every interface; 127.0.0.1 keeps it on this
    /// machine).
    #[arg(long, value_name = "IP")]
    pub bind: Option<IpAddr>,
    /// Config file of the recorded session (the arms' bases, the robot model, the cell), if it
    /// was not the default.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Geometry drawn around the arms (the log does not record the cell).
    #[arg(long, value_enum, default_value = "sim")]
    pub cell: CellArg,
}

/// The simulated cell's table and fixed meshes, in the world frame (the table at its pose at
/// the start of a session).
fn sim_cell_statics(cfg: &FileConfig) -> anyhow::Result<(Vec<MeshDesc>, [u8; 3])> {
    let cell =
        unibidex_sim::SimCell::new(cfg.sim_config(0)).context("building the simulated cell")?;
    let model = cell.scene_model();
    let mut state = SceneState::default();
    let posed = cell.scene_state(&mut state);
    let mut out: Vec<MeshDesc> = model.statics.iter().map(MeshDesc::from_mesh).collect();
    for (i, mesh) in model.bodies.iter().enumerate() {
        let is_table = model.labels.get(i).is_some_and(|l| l == "table");
        let Some(p) = state.bodies().get(i).filter(|_| posed && is_table) else {
            continue;
        };
        let pose = p.to_pose();
        let mut m = mesh.clone();
        for v in &mut m.positions {
            let w = pose * nalgebra::Point3::new(f64::from(v[0]), f64::from(v[1]), f64::from(v[2]));
            *v = [w.x as f32, w.y as f32, w.z as f32];
        }
        out.push(MeshDesc::from_mesh(&m));
    }
    Ok((out, model.background))
}

/// Runs `unibidex view LOG`.
pub fn run(args: ViewLogArgs) -> anyhow::Result<()> {
    let log = &args.file;
    if !log.is_file() {
        bail!("{}: no such file", log.display());
    }
    let cfg = FileConfig::load(args.config.as_deref())?;
    // The pipeline only for the arms' bases, the robot model and the safety distances.
    let pipeline = build_pipeline(&cfg, ControllerKind::Unibidex, Modality::Vr)?;
    let bases = *pipeline.bases();
    let mut builder =
        RecordingBuilder::new(bases, pipeline.model()).context("the view's arm model")?;
    let mut rec = CycleRecord::default();
    let mut cycles = 0u64;
    let mut scene_model: Option<unibidex_camera::render::SceneModel> = None;
    let mut bad_model = false;
    let mut bad_images = 0u64;
    let report = read_log(log, |ev| {
        match &ev {
            LogEvent::SceneModel(m) if scene_model.is_none() => match m.to_model() {
                Some(m) => scene_model = Some(m),
                None => bad_model = true,
            },
            LogEvent::ScenePoses(p) => builder.push_scene(&p.to_state()),
            // Camera frames at most 10 a second each (only those are decoded).
            LogEvent::Image(img) if builder.wants_image(&img.camera, img.stamp_ns()) => {
                match img.jpeg() {
                    Some(jpeg) => builder.push_image(
                        &img.camera,
                        img.seq,
                        img.stamp_ns(),
                        (img.width, img.height),
                        jpeg,
                    ),
                    None => bad_images += 1,
                }
            }
            _ => {}
        }
        if ev.apply_to(&mut rec) {
            cycles += 1;
            builder.push(&rec);
        } else if let LogEvent::Episode(e) = &ev {
            builder.episode(&e.event, e.stamp_ns, e.task.as_deref(), e.cut_off);
        }
    })
    .with_context(|| format!("reading {}", log.display()))?;
    if cycles == 0 || builder.is_empty() {
        bail!(
            "{}: the log holds no control cycle ({} messages): nothing to view",
            log.display(),
            report.messages
        );
    }
    if report.truncated {
        eprintln!(
            "view: {} ends early (the session was cut short): showing what was written before the cut",
            log.display()
        );
    }
    let name = log
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if bad_images > 0 {
        eprintln!(
            "view: {}: {bad_images} camera frames are not valid base64: skipped",
            log.display()
        );
    }
    if bad_model {
        eprintln!(
            "view: {}: the logged cell geometry is malformed: drawing the arms as capsules",
            log.display()
        );
    }
    // The log's own cell (geometry and body poses, as `sim --record` writes them) when it has
    // one; otherwise the arms as capsules, around the configured cell's fixed geometry.
    let logged = scene_model.filter(|_| builder.has_scene());
    let note = match (&logged, args.cell) {
        (Some(_), _) => "the cell as logged at 30 Hz: arms, grippers, table and any items",
        (None, CellArg::Sim) => {
            "arms drawn as the model's link capsules at their logged joints; the table is the \
             simulated cell's; items are not in this log"
        }
        (None, CellArg::None) => "arms drawn as the model's link capsules at their logged joints",
    };
    let recording = builder.finish(&name, note);
    let safety = &pipeline.config().safety;
    let (slow, stop) = (safety.inter_arm_slow_m, safety.inter_arm_stop_m);
    let mut desc = match &logged {
        Some(m) => SceneDesc::from_model(m, bases, slow, stop),
        None => SceneDesc::empty(bases, slow, stop),
    }
    .with_title(format!("recording {name}"))
    .with_link_radius(safety.link_radius_m);
    if logged.is_none() && args.cell == CellArg::Sim {
        let (statics, background) = sim_cell_statics(&cfg)?;
        desc.statics = statics;
        desc.background = background;
    }
    let tl = recording.timeline().clone();
    let recording_cameras = recording.cameras().clone();
    let view_cfg = ViewConfig {
        bind: args.bind.unwrap_or(IpAddr::V4(Ipv4Addr::UNSPECIFIED)),
        port: args.port,
        ..ViewConfig::default()
    };
    let server = ViewServer::start_playback(&view_cfg, &desc, recording)
        .context("starting the view of the recording")?;
    eprintln!(
        "view: {name}: {cycles} cycles, {} frames, {:.2}–{:.2} s, {} episodes",
        tl.frames,
        tl.start_s,
        tl.end_s,
        tl.episodes.len()
    );
    let cams = recording_cameras.names();
    if !cams.is_empty() {
        eprintln!(
            "view: cameras {} ({} frames kept, {:.1} MB)",
            cams.join(", "),
            cams.iter().map(|c| recording_cameras.len(c)).sum::<usize>(),
            recording_cameras.bytes() as f64 / 1e6
        );
    }
    for url in server.urls() {
        eprintln!("view: {url} (recorded session, read-only; Ctrl-C stops)");
    }
    while !unibidex_runtime::stop::stop_requested() {
        std::thread::sleep(Duration::from_millis(100));
    }
    tracing::info!(viewers = server.viewers(), "view: stopping");
    server.shutdown();
    Ok(())
}
