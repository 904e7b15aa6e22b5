//! `unibidex replay` and `unibidex dataset`.

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use unibidex_core::CycleRecord;
use unibidex_hal::NoHaptics;
use unibidex_record::dataset::{DatasetOptions, DatasetWriter, summarize};
use unibidex_record::{
    CycleSink, EpisodeCmd, ExportRules, McapInput, Recorder, RecorderConfig, RecorderSink,
    ReplayEvent, export_until,
};
use unibidex_runtime::{CycleObserver, Session, SessionOptions};

use super::session_args::{ConfigArg, ControllerArg, JsonArg, SeedArg};
use super::sim::{FollowerKind, build_follower_with_scene, print_summary, progress_bar};
use unibidex_station::build_pipeline;

/// Arguments of `unibidex replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The raw log (`…/raw/session-….mcap`) whose device samples are fed back.
    #[arg(value_name = "LOG.mcap")]
    pub raw_log: PathBuf,
    /// Control law to replay through.
    #[command(flatten)]
    pub controller: ControllerArg,
    /// The follower to drive.
    #[arg(long, value_enum, default_value = "sim")]
    pub follower: FollowerKind,
    /// Config file.
    #[command(flatten)]
    pub config: ConfigArg,
    /// Random seed of the simulated cell.
    #[command(flatten)]
    pub seed: SeedArg,
    /// Recording.
    #[command(flatten)]
    pub rec: super::record_args::RecordArgs,
    /// Frames per second of the recorded dataset.
    #[arg(long, default_value_t = 30, value_parser = super::settings::int_in::<u32>(1, 1000, "fps"))]
    pub fps: u32,
    /// Replay in real time (the recorded pace) instead of as fast as possible.
    #[arg(long)]
    pub realtime: bool,
    /// The summary as JSON.
    #[command(flatten)]
    pub summary: JsonArg,
    /// The live 3D view.
    #[command(flatten)]
    pub view: super::view::ViewArgs,
}

/// Dataset subcommands.
#[derive(Debug, Subcommand)]
pub enum DatasetCmd {
    /// Describe a LeRobot v3.0 dataset: version, fps, features, tasks, episodes, files.
    Info {
        /// The dataset directory.
        dir: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Roll back an interrupted save and repair the files against the episodes metadata (the
    /// recorder does this itself when it reopens a dataset).
    Repair {
        /// The dataset directory.
        dir: PathBuf,
    },
    /// Convert a raw log (MCAP) into a LeRobot v3.0 dataset (created, or appended to).
    Export {
        /// The raw log.
        #[arg(value_name = "LOG.mcap")]
        raw_log: PathBuf,
        /// The dataset directory.
        dir: PathBuf,
        /// Frames per second of the dataset.
        #[arg(long, default_value_t = 30)]
        fps: u32,
        /// Drop a cut-off episode (one the recording ended inside: the session's end, a signal,
        /// a killed process) instead of saving it marked `unibidex/cut_off`, as
        /// `sim --record --drop-partial` does.
        #[arg(long, conflicts_with = "keep_partial")]
        drop_partial: bool,
        /// Save a cut-off episode (the default; kept for scripts written before it was).
        #[arg(long, hide = true)]
        keep_partial: bool,
        /// Export episodes that are already in the dataset (the same raw log and start tick)
        /// again; by default they are skipped and counted.
        #[arg(long)]
        allow_duplicates: bool,
    },
}

/// A [`CycleObserver`] that hands every cycle to a [`Recorder`] (never blocking the control
/// thread) and issues episode commands at given ticks (counted from the session's first cycle;
/// a command at tick `n` applies from cycle `n + 1` on). Used by `unibidex replay --record` and
/// usable by any session (`sim --record`: one scheduled start/stop pair per scripted motion).
pub struct RecorderObserver {
    sink: RecorderSink,
    events: Vec<(u64, EpisodeCmd)>,
    next: usize,
    ticks: u64,
    on_interrupt: super::common::OnInterrupt,
}

impl RecorderObserver {
    /// An observer feeding `recorder`, with episode commands at the given ticks (sorted).
    pub fn new(recorder: &Recorder, mut events: Vec<(u64, EpisodeCmd)>) -> Self {
        events.sort_by_key(|e| e.0);
        Self {
            sink: recorder.sink(),
            events,
            next: 0,
            ticks: 0,
            on_interrupt: super::common::OnInterrupt::Save,
        }
    }

    /// What a stop by a signal does with the episode in progress (default: save it, as the
    /// recorder does with an episode still open when it finishes).
    pub fn with_on_interrupt(mut self, on_interrupt: super::common::OnInterrupt) -> Self {
        self.on_interrupt = on_interrupt;
        self
    }
}

impl CycleObserver for RecorderObserver {
    fn on_cycle(&mut self, rec: &CycleRecord) {
        while let Some((at, cmd)) = self.events.get(self.next) {
            if *at >= self.ticks {
                break;
            }
            self.sink.episode(*cmd);
            self.next += 1;
        }
        self.sink.push(rec);
        self.ticks += 1;
    }

    fn finish(&mut self) -> Result<(), unibidex_runtime::RuntimeError> {
        if self.on_interrupt.final_command() == EpisodeCmd::Discard {
            self.sink.episode(EpisodeCmd::Discard);
        }
        Ok(())
    }
}

fn schedule(recorder: &Recorder, events: &[ReplayEvent]) -> Vec<(u64, EpisodeCmd)> {
    events
        .iter()
        .filter_map(|e| {
            let cmd = match e.event.as_str() {
                "start" => EpisodeCmd::Start(recorder.intern_task(e.task.as_deref().unwrap_or(""))),
                // The recorded session's end cut that episode off: the replay's own end does
                // the same, by the same rule.
                "stop" if e.cut_off => return None,
                "stop" => EpisodeCmd::Stop,
                "discard" => EpisodeCmd::Discard,
                _ => return None,
            };
            Some((e.tick, cmd))
        })
        .collect()
}

/// Runs `unibidex replay`: the recorded device samples are fed through the full control stack
/// (closed loop, on simulated time).
pub fn run_replay(args: ReplayArgs) -> anyhow::Result<()> {
    let input = McapInput::open(&args.raw_log)
        .with_context(|| format!("reading {}", args.raw_log.display()))?;
    if input.is_empty() {
        anyhow::bail!("{} has no device samples", args.raw_log.display());
    }
    if input.read_report().truncated {
        tracing::warn!("the raw log was cut short; replaying up to the cut");
    }
    let events = input.episode_events().to_vec();
    let cfg = args.config.load()?;
    // Before any thread starts: a pinned control CPU is kept free of them.
    unibidex_runtime::rt::apply_loop_settings(&cfg.loop_settings, args.realtime)?;
    let controller = args.controller.of(&cfg);
    let seed = args.seed.of(&cfg);
    let modality = unibidex_hal::InputDevice::modality(&input);
    let pipeline = build_pipeline(&cfg, controller, modality)?;
    let (follower, scene) = build_follower_with_scene(args.follower, &cfg, seed)?;
    let mut session = Session {
        pipeline,
        input: Box::new(input),
        follower,
        haptics: Box::new(NoHaptics),
    };
    let mut recorder = match &args.rec.record {
        Some(dir) => {
            let mut rc = RecorderConfig::new(dir);
            rc.dataset.fps = args.fps;
            rc.queue_capacity = 1 << 16;
            rc.session = super::common::session_info(controller, modality);
            rc.keep_partial = !args.rec.drop_partial;
            rc.lossless = !args.realtime;
            Some(Recorder::start(rc).with_context(|| format!("recording into {}", dir.display()))?)
        }
        None => None,
    };
    let mut observer = recorder.as_ref().map(|r| {
        RecorderObserver::new(r, schedule(r, &events)).with_on_interrupt(args.rec.on_interrupt)
    });
    let title = format!("replay · {} · {}", controller.name(), modality.name());
    let mut view = super::view::start(
        &args.view,
        scene.as_deref(),
        &session.pipeline,
        &title,
        args.rec.record.is_some(),
    )?;
    let mut observers: Vec<&mut dyn CycleObserver> = vec![];
    if let Some(o) = observer.as_mut() {
        observers.push(o);
    }
    if let Some(v) = view.as_mut() {
        observers.push(&mut v.observer);
    }
    let bar = progress_bar(None);
    let (summary, report) = session.run(
        SessionOptions {
            realtime: args.realtime,
            duration_s: None,
        },
        &mut observers,
        &mut |t| bar.set_position((t * 1000.0) as u64),
    )?;
    bar.finish_and_clear();
    drop(observers);
    if let Some(v) = view {
        v.finish();
    }
    drop(observer);
    let rec_status = match recorder.take() {
        Some(r) => Some(r.finish().context("finishing the recording")?),
        None => None,
    };
    if args.summary.json {
        let mut v = serde_json::to_value(&summary)?;
        if let (Some(o), true) = (v.as_object_mut(), args.realtime) {
            o.insert("loop".into(), serde_json::to_value(report)?);
        }
        if let (Some(o), Some(st)) = (v.as_object_mut(), &rec_status) {
            o.insert(
                "recording".into(),
                serde_json::json!({"episodes_saved": st.episodes_saved,
                    "frames_saved": st.frames_saved, "dropped": st.dropped}),
            );
        }
        println!("{}", serde_json::to_string(&v)?);
    } else {
        print_summary(&summary);
        if args.realtime {
            println!(
                "tick lateness          p50 {:.1} µs, p99 {:.1} µs ({} overruns)",
                report.tick_lateness_ns.p50 / 1e3,
                report.tick_lateness_ns.p99 / 1e3,
                report.overruns
            );
        }
        if let Some(st) = rec_status {
            println!(
                "recorded               {} episodes, {} frames ({} records dropped)",
                st.episodes_saved, st.frames_saved, st.dropped
            );
        }
    }
    Ok(())
}

/// Runs a dataset subcommand.
pub fn run_dataset(cmd: DatasetCmd) -> anyhow::Result<()> {
    match cmd {
        DatasetCmd::Info { dir, json } => info(&dir, json),
        DatasetCmd::Repair { dir } => repair(&dir),
        DatasetCmd::Export {
            raw_log,
            dir,
            fps,
            drop_partial,
            keep_partial: _,
            allow_duplicates,
        } => export(
            &raw_log,
            &dir,
            fps,
            ExportRules {
                keep_partial: !drop_partial,
                allow_duplicates,
            },
        ),
    }
}

/// The options an existing dataset was written with: its fps, robot type and video features.
fn existing_options(dir: &std::path::Path) -> anyhow::Result<DatasetOptions> {
    let s = summarize(dir).with_context(|| format!("reading dataset {}", dir.display()))?;
    let info = unibidex_record::dataset::layout::read_info(dir)?;
    let mut opts = DatasetOptions {
        fps: u32::try_from(s.fps).unwrap_or(30),
        robot_type: s.robot_type,
        ..DatasetOptions::default()
    };
    for v in unibidex_record::dataset::layout::video_features(&info) {
        opts.video = unibidex_record::video::VideoSettings::for_codec(v.codec);
        opts.features = opts.features.clone().with_camera(v);
    }
    Ok(opts)
}

/// Adds the episodes a session could not save (a video encoder failed: listed in
/// `raw/unsaved-episodes.jsonl`; a session killed inside an episode: its partial videos are
/// left in `raw/.video-<pid>/`) by rebuilding them from the raw log.
fn rebuild_unsaved(dir: &std::path::Path, opts: &DatasetOptions) -> anyhow::Result<()> {
    let raw = dir.join("raw");
    let list = raw.join(unibidex_record::recorder::UNSAVED_EPISODES);
    let mut jobs: Vec<(PathBuf, Vec<u64>, bool)> = Vec::new();
    if let Ok(text) = std::fs::read_to_string(&list) {
        for line in text.lines().filter(|l| !l.trim().is_empty()) {
            let v: serde_json::Value = serde_json::from_str(line)
                .with_context(|| format!("a malformed line in {}", list.display()))?;
            let (Some(log), Some(tick)) = (v["raw_log"].as_str(), v["start_tick"].as_u64()) else {
                bail!("a line of {} lacks raw_log or start_tick", list.display());
            };
            jobs.push((PathBuf::from(log), vec![tick], false));
        }
    }
    let mut leftovers = Vec::new();
    if let Ok(entries) = std::fs::read_dir(&raw) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(pid) = name.strip_prefix(".video-") else {
                continue;
            };
            leftovers.push(e.path());
            // The killed session's log ends inside its last episode.
            let log = std::fs::read_dir(&raw)?
                .flatten()
                .map(|f| f.path())
                .find(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.ends_with(&format!("-{pid}.mcap")))
                });
            let Some(log) = log else { continue };
            let mut last_start = None;
            unibidex_record::rawlog::read_log(&log, |ev| {
                if let unibidex_record::rawlog::LogEvent::Episode(ep) = ev {
                    last_start = (ep.event == "start").then_some(ep.tick);
                }
            })?;
            if let Some(t) = last_start {
                jobs.push((log, vec![t], true));
            }
        }
    }
    for (log, ticks, partial) in &jobs {
        let r = unibidex_record::export_episodes(
            log,
            dir,
            opts.clone(),
            *partial,
            Some(ticks),
            |_, _| {},
        )
        .with_context(|| format!("rebuilding an episode from {}", log.display()))?;
        if r.duplicates_skipped > 0 && r.episodes == 0 {
            println!(
                "{}: its episode at tick {} is already in the dataset; not added again",
                log.display(),
                ticks.first().copied().unwrap_or(0)
            );
            continue;
        }
        println!(
            "rebuilt {} episode ({} frames, cameras {}) from {}",
            r.episodes,
            r.frames,
            r.cameras.join(", "),
            log.display()
        );
    }
    if list.exists() {
        std::fs::remove_file(&list).with_context(|| format!("removing {}", list.display()))?;
    }
    for d in leftovers {
        std::fs::remove_dir_all(&d).with_context(|| format!("removing {}", d.display()))?;
    }
    Ok(())
}

fn repair(dir: &std::path::Path) -> anyhow::Result<()> {
    let opts = existing_options(dir)?;
    let w = DatasetWriter::open(dir, opts.clone())
        .with_context(|| format!("opening {}", dir.display()))?;
    let r = w.open_report();
    println!(
        "{}: {} episodes, {} frames; {} files restored, {} episodes and {} rows dropped",
        dir.display(),
        r.episodes,
        r.frames,
        r.restored_files,
        r.dropped_episodes,
        r.dropped_rows
    );
    drop(w);
    rebuild_unsaved(dir, &opts)
}

fn info(dir: &std::path::Path, json: bool) -> anyhow::Result<()> {
    let s = summarize(dir).with_context(|| format!("reading dataset {}", dir.display()))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    }
    println!("dataset        {}", dir.display());
    println!("format         LeRobot {}", s.codebase_version);
    println!("robot          {}", s.robot_type);
    println!("fps            {}", s.fps);
    println!("episodes       {}", s.total_episodes);
    println!(
        "frames         {} ({:.1} s)",
        s.total_frames,
        s.total_frames as f64 / s.fps.max(1) as f64
    );
    if let Some(u) = &s.unibidex {
        let list = |k: &str| {
            u.get(k)
                .and_then(serde_json::Value::as_array)
                .map(|a| {
                    a.iter()
                        .filter_map(serde_json::Value::as_str)
                        .collect::<Vec<_>>()
                        .join(", ")
                })
                .filter(|s| !s.is_empty())
                .unwrap_or_else(|| "unknown".into())
        };
        println!(
            "written by     unibidex {}",
            u.get("version")
                .and_then(serde_json::Value::as_str)
                .unwrap_or("?")
        );
        println!("recorded with  unibidex {}", list("recorded_with"));
        println!("controllers    {}", list("controllers"));
        println!("modalities     {}", list("modalities"));
        println!(
            "cut off        {} episodes (the recording ended inside them)",
            u.get("cut_off_episodes")
                .and_then(serde_json::Value::as_u64)
                .unwrap_or(0)
        );
    }
    println!("tasks          {}", s.tasks.len());
    for (i, t) in s.tasks.iter().enumerate() {
        println!("  [{i}] {t}");
    }
    println!("features       {}", s.features.len());
    for f in &s.features {
        println!("  {:<28} {:<8} {:?}", f.key, f.dtype, f.shape);
    }
    println!("data files     {}", s.data_files.len());
    for (f, n) in &s.data_files {
        println!("  {f}  {n} rows");
    }
    for e in &s.episodes {
        let unknown = || "?".to_string();
        let source = match (&e.source_log, e.source_start_tick) {
            (Some(log), Some(tick)) => format!("  log {log} tick {tick}"),
            _ => String::new(),
        };
        let recorded = if e.controller.is_some() || e.modality.is_some() {
            format!(
                "  {}/{} v{}",
                e.controller.clone().unwrap_or_else(unknown),
                e.modality.clone().unwrap_or_else(unknown),
                e.version.clone().unwrap_or_else(unknown)
            )
        } else {
            String::new()
        };
        println!(
            "episode {:>4}  {:>6} frames  {:>7.2} s  {}  {}{recorded}{source}{}",
            e.episode_index,
            e.length,
            e.duration_s,
            e.data_file,
            e.tasks.join("; "),
            if e.cut_off == Some(true) {
                "  (cut off)"
            } else {
                ""
            }
        );
    }
    Ok(())
}

fn export(
    log: &std::path::Path,
    dir: &std::path::Path,
    fps: u32,
    rules: ExportRules,
) -> anyhow::Result<()> {
    let opts = DatasetOptions {
        fps,
        ..DatasetOptions::default()
    };
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} messages ({eta})")
            .map(|s| s.progress_chars("=> "))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message("exporting");
    let report = export_until(
        log,
        dir,
        opts,
        rules,
        None,
        |done, total| {
            bar.set_length(total);
            bar.set_position(done);
        },
        &unibidex_runtime::stop::stop_requested,
    )
    .with_context(|| format!("exporting {} into {}", log.display(), dir.display()))?;
    bar.finish_and_clear();
    if report.stopped {
        let why = unibidex_runtime::stop::stop_signal()
            .map_or("a stop request", unibidex_runtime::stop::signal_name);
        eprintln!(
            "export stopped by {why}: {} holds the {} episodes written before it; the same \
             command adds the rest (episodes already there are skipped)",
            dir.display(),
            report.episodes
        );
    }
    if report.duplicates_skipped > 0 {
        eprintln!(
            "{}: {} of its episodes are already in {} (exported or recorded there before): \
             skipped (--allow-duplicates adds them again)",
            log.display(),
            report.duplicates_skipped,
            dir.display()
        );
    }
    let mut notes = String::new();
    if report.discarded > 0 {
        notes.push_str(&format!("; {} discarded takes skipped", report.discarded));
    }
    if report.duplicates_skipped > 0 {
        notes.push_str(&format!(
            "; {} already in the dataset, skipped",
            report.duplicates_skipped
        ));
    }
    if report.cut_off_saved > 0 {
        notes.push_str(&format!(
            "; {} cut off by the end of the recording, saved and marked (--drop-partial drops them)",
            report.cut_off_saved
        ));
    }
    if report.cut_off_dropped > 0 {
        notes.push_str(&format!(
            "; {} cut off by the end of the recording, dropped (--drop-partial)",
            report.cut_off_dropped
        ));
    }
    if report.read.truncated {
        notes.push_str("; the log was cut short");
    }
    println!(
        "exported {} episodes ({} frames) from {} cycles into {}{notes}",
        report.episodes,
        report.frames,
        report.cycles,
        dir.display(),
    );
    Ok(())
}
