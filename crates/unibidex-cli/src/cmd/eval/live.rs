//! `unibidex eval --operator vr|leader:…`: the Table I routine with a person at the controls,
//! and `unibidex eval --tabulate FILE`: the user study's table over participants.
//!
//! The subtasks are staged one after another in the simulated cell as the automated suite
//! stages them (the same scenes for the same `--seed`, the arms starting where the previous
//! subtask left them), run through the real-time session loop `sim` uses, and judged by the
//! suite's judge (`unibidex_eval::live`). Each subtask's row goes to `--results FILE` as soon as
//! it ends.

use super::EvalArgs;
use anyhow::Context;
use clap::{Args, ValueEnum};
use std::hash::{BuildHasher, Hasher};
use std::io::BufRead;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use unibidex_core::Modality;
use unibidex_eval::Subtask;
use unibidex_eval::live::{LiveEnd, LiveOperator, LiveOptions};
use unibidex_eval::study::{StudyRow, append_rows, read_rows, study_markdown, tabulate, utc_date};
use unibidex_pipeline::{ControllerKind, QRefSet};
use unibidex_station::{FileConfig, InputSpec};

/// The flags of `unibidex eval` for runs with a person and for the study's table.
#[derive(Debug, Args)]
pub struct LiveArgs {
    /// Run the routine with a person instead of the simulated operator: `vr` (the WebXR page
    /// in the headset), `leader:LEFT_PORT,RIGHT_PORT` (GELLO leader arms), or `leader:EMULATED`
    /// (emulated leader arms moved by the suite's simulated person, to try the whole path).
    #[arg(long, value_name = "INPUT")]
    pub operator: Option<InputSpec>,
    /// With --operator: the controller of this run, `unibidex` or `naive` (the modality's
    /// naive baseline).
    #[arg(long = "controller", value_enum, conflicts_with = "blind")]
    pub live_controller: Option<LiveController>,
    /// With --operator: draw the controller at random and reveal it after the run.
    #[arg(long)]
    pub blind: bool,
    /// With --operator: the participant's id in the results file.
    #[arg(long)]
    pub participant: Option<String>,
    /// With --operator: append one JSON line per subtask to this file.
    #[arg(long, value_name = "FILE")]
    pub results: Option<PathBuf>,
    /// Print the user study's table from a results file (success per modality, controller and
    /// subtask with Wilson 95 % intervals; `--json` for JSON) instead of running anything.
    #[arg(long, value_name = "FILE", conflicts_with = "operator")]
    pub tabulate: Option<PathBuf>,
    /// With --operator: scale of every subtask's time limit (1: the suite's limits, 20–25 s).
    #[arg(long, default_value_t = 1.0, value_parser = parse_scale)]
    pub time_limit_scale: f64,
    /// With --operator: config file (the [vr] server, the leader calibration and haptics, the
    /// control loop's settings).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// With --operator: the live 3D view of the cell, restarted for each subtask's scene.
    #[command(flatten)]
    pub view: crate::cmd::view::ViewArgs,
}

/// The controllers a person runs: the paper's and the modality's naive baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LiveController {
    /// UniBiDex.
    Unibidex,
    /// naive-vr with VR input, naive-lf with leader arms.
    Naive,
}

impl LiveController {
    fn name(self) -> &'static str {
        match self {
            LiveController::Unibidex => "unibidex",
            LiveController::Naive => "naive",
        }
    }

    fn kind(self, modality: Modality) -> ControllerKind {
        match (self, modality) {
            (LiveController::Unibidex, _) => ControllerKind::Unibidex,
            (LiveController::Naive, Modality::Vr) => ControllerKind::NaiveVr,
            (LiveController::Naive, Modality::Lf) => ControllerKind::NaiveLf,
        }
    }
}

fn parse_scale(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if !(0.1..=100.0).contains(&v) {
        return Err(format!("time limit scale {v} is outside 0.1–100"));
    }
    Ok(v)
}

/// Runs `eval --tabulate` or `eval --operator` when asked; `false` when neither was.
pub fn run_if_asked(args: &EvalArgs) -> anyhow::Result<bool> {
    if let Some(path) = &args.live.tabulate {
        tabulate_file(path, args.json)?;
        return Ok(true);
    }
    let Some(spec) = &args.live.operator else {
        return Ok(false);
    };
    run_routine(args, spec)?;
    Ok(true)
}

fn tabulate_file(path: &std::path::Path, json: bool) -> anyhow::Result<()> {
    let (rows, bad) = read_rows(path)?;
    if bad > 0 {
        tracing::warn!(
            lines = bad,
            "results file: skipped lines that are not result rows"
        );
        eprintln!(
            "{}: {bad} lines are not result rows (skipped)",
            path.display()
        );
    }
    anyhow::ensure!(!rows.is_empty(), "{} has no result row", path.display());
    let table = tabulate(&rows);
    if json {
        println!("{}", serde_json::to_string_pretty(&table)?);
    } else {
        print!("{}", study_markdown(&table));
    }
    Ok(())
}

/// A random draw for `--blind` (the standard library's per-process random hasher keys).
fn coin() -> bool {
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos()),
    );
    h.finish() & 1 == 1
}

/// Lines on stdin (`s` or `skip`, then Enter) skip the subtask in progress.
fn spawn_skip_reader(skip: Arc<AtomicBool>) {
    let spawned = std::thread::Builder::new()
        .name("skip-reader".into())
        .spawn(move || {
            for line in std::io::stdin().lock().lines() {
                let Ok(line) = line else { break };
                if matches!(line.trim(), "s" | "skip") {
                    skip.store(true, Ordering::Relaxed);
                }
            }
        });
    if let Err(e) = spawned {
        tracing::warn!(error = %e, "no skip reader on stdin");
    }
}

fn run_routine(args: &EvalArgs, spec: &InputSpec) -> anyhow::Result<()> {
    let live = &args.live;
    anyhow::ensure!(
        matches!(spec, InputSpec::Vr | InputSpec::Leader(_)),
        "--operator takes vr, leader:LEFT_PORT,RIGHT_PORT or leader:EMULATED"
    );
    anyhow::ensure!(
        live.results.is_none() || live.participant.is_some(),
        "--results needs --participant (the id the rows are filed under)"
    );
    let choice = match (live.live_controller, live.blind) {
        (Some(c), _) => c,
        (None, true) if coin() => LiveController::Unibidex,
        (None, true) => LiveController::Naive,
        (None, false) => anyhow::bail!(
            "--operator needs --controller unibidex|naive, or --blind to draw it at random"
        ),
    };
    let cfg = FileConfig::load(live.config.as_deref())?;
    unibidex_runtime::rt::apply_loop_settings(&cfg.loop_settings, true)?;
    let subtasks: Vec<Subtask> = if args.subtasks.is_empty() {
        Subtask::ALL.to_vec()
    } else {
        Subtask::ALL
            .into_iter()
            .filter(|t| args.subtasks.contains(t))
            .collect()
    };
    let operator_name = match spec {
        InputSpec::Vr => "vr".to_string(),
        InputSpec::Leader(s) => format!("leader:{s}"),
        _ => String::new(),
    };
    let (device, haptics, keep, person) = super::person::open(spec, &cfg, args.seed)?;
    let mut op = LiveOperator::new(device, haptics);
    let modality = op.modality().unwrap_or(Modality::Vr);
    let controller = choice.kind(modality);
    if live.blind {
        eprintln!("eval: controller drawn at random, revealed after the run");
    } else {
        eprintln!("eval: controller {}", controller.name());
    }
    let skip = Arc::new(AtomicBool::new(false));
    spawn_skip_reader(skip.clone());
    let participant = live
        .participant
        .clone()
        .unwrap_or_else(|| "anonymous".into());
    let run_id = format!("{participant}-{}", utc_date(std::time::SystemTime::now()));
    let base = unibidex_eval::suite::trial_seed(args.seed, 0);
    let trial_opts = unibidex_eval::TrialOptions::default();
    let mut start = None;
    let mut rows = Vec::new();
    for (n, &task) in subtasks.iter().enumerate() {
        if unibidex_runtime::stop::stop_requested() {
            break;
        }
        let seed = base.wrapping_add(n as u64);
        // The UniBiDex cells of the suite use the task's Q_ref set its operator recorded.
        let qref = match controller {
            ControllerKind::Unibidex => {
                let rs = unibidex_eval::qref::record_seed(args.seed, task);
                unibidex_eval::qref::record_task_qref(task, rs, &trial_opts)?.set
            }
            _ => QRefSet::default_xarm7(),
        };
        let pipeline = unibidex_eval::trial::suite_pipeline(controller, modality, &qref)?;
        let staged =
            unibidex_eval::judge::stage(task, seed, start.as_ref(), pipeline.config().dt())?;
        if let Some(p) = &person {
            p.begin(&staged, &trial_opts.operator, seed)?;
        }
        let limit = task.time_limit_s() * live.time_limit_scale;
        let title = format!("eval · {} · {}/{}", task.title(), n + 1, subtasks.len());
        // The headset's page (VR input) renders each subtask's cell.
        let mut view = crate::cmd::view::start_with_headset(
            &live.view,
            Some(&staged.cell.scene_model()),
            &pipeline,
            &title,
            false,
            crate::cmd::view::vr_server_in(&keep),
        )?;
        eprintln!(
            "subtask {}/{}: {} ({:.0} s; `s` + Enter, or the discard button (B on the right controller), skips it)",
            n + 1,
            subtasks.len(),
            task.title(),
            limit
        );
        let mut observers: Vec<&mut dyn unibidex_runtime::CycleObserver> = Vec::new();
        if let Some(v) = view.as_mut() {
            observers.push(&mut v.observer);
        }
        let o = op.run_subtask(
            staged,
            pipeline,
            LiveOptions {
                time_limit_s: limit,
                realtime: true,
            },
            &skip,
            &mut observers,
        );
        drop(observers);
        if let Some(v) = view {
            v.finish();
        }
        let o = o.with_context(|| format!("running {}", task.name()))?;
        start = Some(o.final_q);
        if o.end == LiveEnd::Stopped {
            eprintln!("subtask {}: stopped (not judged)", task.name());
            break;
        }
        eprintln!(
            "subtask {}: {} after {:.1} s (tick lateness p99 {:.0} µs)",
            task.name(),
            o.end.name(),
            o.time_s,
            o.report.tick_lateness_ns.p99 / 1e3
        );
        let row = StudyRow {
            participant: participant.clone(),
            modality: modality.name().to_string(),
            operator: operator_name.clone(),
            controller: choice.name().to_string(),
            blind: live.blind,
            subtask: task.name().to_string(),
            success: o.end == LiveEnd::Success,
            ended: o.end.name().to_string(),
            time_s: o.time_s,
            seed,
            run: run_id.clone(),
            date: utc_date(std::time::SystemTime::now()),
        };
        if let Some(path) = &live.results {
            append_rows(path, std::slice::from_ref(&row))?;
        }
        rows.push(row);
    }
    drop(keep);
    if live.blind {
        eprintln!(
            "eval: the controller was {} ({})",
            choice.name(),
            controller.name()
        );
    }
    if rows.is_empty() {
        eprintln!("eval: no subtask finished");
        return Ok(());
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        print!("{}", study_markdown(&tabulate(&rows)));
    }
    if let Some(path) = &live.results {
        eprintln!("{} rows appended to {}", rows.len(), path.display());
    }
    Ok(())
}
