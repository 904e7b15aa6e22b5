//! `unibidex replay` and `unibidex dataset`.

use anyhow::Context;
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use unibidex_record::dataset::{DatasetOptions, summarize};
use unibidex_record::{McapInput, export_log};

/// Arguments of `unibidex replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The raw log (`…/raw/session-….mcap`) whose device samples are fed back.
    #[arg(value_name = "LOG.mcap")]
    pub raw_log: PathBuf,
    /// Controller to replay through (default: the one of the configuration).
    #[arg(long)]
    pub controller: Option<String>,
    /// Follower to drive (`sim`).
    #[arg(long, default_value = "sim")]
    pub follower: String,
    /// Record the replayed session into this dataset directory.
    #[arg(long)]
    pub record: Option<PathBuf>,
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
        /// Also save an episode the log ends inside (a session that was killed).
        #[arg(long)]
        keep_partial: bool,
    },
}

/// Runs `unibidex replay`.
pub fn run_replay(args: ReplayArgs) -> anyhow::Result<()> {
    let input = McapInput::open(&args.raw_log)
        .with_context(|| format!("reading {}", args.raw_log.display()))?;
    anyhow::bail!(
        "`unibidex replay` needs the runtime's session API, which is not wired yet \
         ({} recorded samples read from {})",
        input.len(),
        args.raw_log.display()
    )
}

/// Runs a dataset subcommand.
pub fn run_dataset(cmd: DatasetCmd) -> anyhow::Result<()> {
    match cmd {
        DatasetCmd::Info { dir, json } => info(&dir, json),
        DatasetCmd::Export {
            raw_log,
            dir,
            fps,
            keep_partial,
        } => export(&raw_log, &dir, fps, keep_partial),
    }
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
        println!(
            "episode {:>4}  {:>6} frames  {:>7.2} s  {}  {}",
            e.episode_index,
            e.length,
            e.duration_s,
            e.data_file,
            e.tasks.join("; ")
        );
    }
    Ok(())
}

fn export(
    log: &std::path::Path,
    dir: &std::path::Path,
    fps: u32,
    keep_partial: bool,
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
    let report = export_log(log, dir, opts, keep_partial, |done, total| {
        bar.set_length(total);
        bar.set_position(done);
    })
    .with_context(|| format!("exporting {} into {}", log.display(), dir.display()))?;
    bar.finish_and_clear();
    println!(
        "exported {} episodes ({} frames) from {} cycles into {}{}{}",
        report.episodes,
        report.frames,
        report.cycles,
        dir.display(),
        if report.discarded > 0 {
            format!("; {} discarded takes skipped", report.discarded)
        } else {
            String::new()
        },
        if report.read.truncated {
            if report.recovered_partial {
                "; the log was cut short, its last episode was recovered"
            } else {
                "; the log was cut short (its unfinished episode is not exported; --keep-partial saves it)"
            }
        } else {
            ""
        }
    );
    Ok(())
}
