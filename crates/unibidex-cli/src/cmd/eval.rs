//! `unibidex eval`: the evaluation suite (the paper's Table I in the simulated cell).

pub mod live;
pub mod person;

use anyhow::Context;
use clap::Args;
use std::path::PathBuf;
use unibidex_eval::report::{markdown, summarize, write_report};
use unibidex_eval::{QrefVariant, Subtask, SuiteOptions, SuiteResult, run_suite_until};

/// Arguments of `unibidex eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Seeded trials per (modality, controller) cell (per suite seed). The default, 200, gives
    /// the exact McNemar test about 70 % power for the leader-arm overall difference seen in a
    /// 40-trial pilot; it takes about 11 minutes on 2 free cores (180 fits in 10).
    #[arg(long, default_value_t = unibidex_eval::suite::DEFAULT_TRIALS, value_parser = super::settings::int_in::<usize>(1, 100_000, ""))]
    pub trials: usize,
    /// A quick run for CI: 2 trials per cell (overrides `--trials`).
    #[arg(long)]
    pub quick: bool,
    /// Suite seed (same seed, same results).
    #[arg(long, default_value_t = 0, conflicts_with = "seeds")]
    pub seed: u64,
    /// Several suite seeds in one run: `A..B` (A to B, both included) or a list `1,5,9`. Each
    /// seed runs `--trials` trials per cell; the table pools them (the tests on the pooled
    /// trials) and lists each seed's overall results with the spread across seeds.
    #[arg(long, value_parser = parse_seeds)]
    pub seeds: Option<SeedList>,
    /// Print the JSON summary instead of the Markdown table.
    #[arg(long)]
    pub json: bool,
    /// Write the report folder (table, JSON, SVG plots, index.html) here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Worker threads (each trial owns its simulated cell and pipeline); default: the available
    /// cores. Results do not depend on it.
    #[arg(long, value_parser = super::settings::int_in::<usize>(1, 1024, ""))]
    pub threads: Option<usize>,
    /// Run only these subtasks (repeatable): item-unpacking, shelf-organization, towel-folding,
    /// towel-placement, clamp-attachment.
    #[arg(long = "subtask", value_parser = parse_subtask)]
    pub subtasks: Vec<Subtask>,
    /// Hide the progress bar.
    #[arg(long)]
    pub no_progress: bool,
    /// The Q_ref set of the UniBiDex cells: `task` (the paper's protocol: before each task the
    /// simulated operator records that task's 10 reference pairs with the leader arms, through
    /// the code `unibidex calibrate` uses), `global` (the shipped set for every task), or `both`
    /// (each UniBiDex cell twice, side by side, with the task-vs-global differences tested).
    #[arg(long, value_enum, default_value_t = QrefArg::Task)]
    pub qref: QrefArg,
    /// Operator speed scale S: the simulated person's peak hand speed range (0.5–1.5 m/s) times
    /// S and its Fitts'-law movement durations divided by S (reaction delay, noise and the clutch
    /// unchanged). 1 is the documented operator.
    #[arg(long, default_value_t = 1.0, value_parser = parse_speed)]
    pub operator_speed: f64,
    /// Leader calibration offset scale K: the leader joints' calibration offsets, drawn per
    /// trial in ±3°, times K (0: a perfectly calibrated leader). 1 is the documented operator.
    #[arg(long, default_value_t = 1.0, value_parser = parse_calib)]
    pub calib_offset_scale: f64,
    /// Run the sensitivity sweep instead of one suite: operator speed S = 0.5, 0.75, 1, 1.5, 2
    /// (all cells), then calibration offset scale K = 0, 0.5, 2, 3 (leader-arm cells), each
    /// point with `--trials` trials per cell and `--seed`. Prints the sweep's table (`--json`:
    /// every point's summary); `--report DIR` writes `sensitivity.md` and `sensitivity.json`.
    #[arg(long, conflicts_with_all = ["seeds", "operator_speed", "calib_offset_scale"])]
    pub sensitivity: bool,
    /// A person at the controls, and the user study's table.
    #[command(flatten)]
    pub live: live::LiveArgs,
}

fn parse_speed(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if !(0.1..=10.0).contains(&v) {
        return Err(format!("operator speed {v} is outside 0.1–10"));
    }
    Ok(v)
}

fn parse_calib(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if !(0.0..=20.0).contains(&v) {
        return Err(format!("calibration offset scale {v} is outside 0–20"));
    }
    Ok(v)
}

/// The values of `--qref`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum QrefArg {
    /// Each task's recorded set.
    Task,
    /// The shipped global set.
    Global,
    /// Both, side by side.
    Both,
}

impl QrefArg {
    fn variants(self) -> Vec<QrefVariant> {
        match self {
            QrefArg::Task => vec![QrefVariant::Task],
            QrefArg::Global => vec![QrefVariant::Global],
            QrefArg::Both => vec![QrefVariant::Task, QrefVariant::Global],
        }
    }
}

/// The suite seeds of `--seeds`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SeedList(pub Vec<u64>);

fn parse_seeds(s: &str) -> Result<SeedList, String> {
    let num = |t: &str| {
        t.trim()
            .parse::<u64>()
            .map_err(|_| format!("`{t}` is not a seed (a whole number ≥ 0)"))
    };
    let seeds: Vec<u64> = if let Some((a, b)) = s.split_once("..") {
        let (a, b) = (num(a)?, num(b.trim_start_matches('='))?);
        if b < a {
            return Err(format!("empty seed range `{s}`"));
        }
        if b - a >= 1000 {
            return Err(format!("`{s}`: at most 1000 seeds"));
        }
        (a..=b).collect()
    } else {
        s.split(',').map(num).collect::<Result<_, _>>()?
    };
    let mut seen = std::collections::BTreeSet::new();
    if let Some(d) = seeds.iter().find(|x| !seen.insert(**x)) {
        return Err(format!("seed {d} is listed twice"));
    }
    if seeds.is_empty() {
        return Err("no seed given".into());
    }
    Ok(SeedList(seeds))
}

fn parse_subtask(s: &str) -> Result<Subtask, String> {
    Subtask::ALL
        .into_iter()
        .find(|t| t.name() == s)
        .ok_or_else(|| format!("unknown subtask `{s}`"))
}

/// Runs `unibidex eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    if live::run_if_asked(&args)? {
        return Ok(());
    }
    let trials = if args.quick { 2 } else { args.trials };
    anyhow::ensure!(trials > 0, "--trials must be at least 1");
    let mut opts = SuiteOptions {
        trials,
        seed: args.seed,
        threads: args
            .threads
            .unwrap_or_else(unibidex_eval::suite::default_threads)
            .max(1),
        qref: args.qref.variants(),
        ..SuiteOptions::default()
    };
    if !args.subtasks.is_empty() {
        opts.subtasks = Subtask::ALL
            .into_iter()
            .filter(|t| args.subtasks.contains(t))
            .collect();
    }
    opts.trial.operator = opts
        .trial
        .operator
        .scaled(args.operator_speed, args.calib_offset_scale);
    if args.sensitivity {
        return run_sensitivity(&args, &opts);
    }
    let seeds = args.seeds.clone().map_or_else(|| vec![args.seed], |s| s.0);
    let cells_n = unibidex_eval::suite::run_cells(&opts).len();
    let total = (cells_n * trials * seeds.len()) as u64;
    let bar = trial_bar(args.no_progress, total, "eval")?;
    let started = std::time::Instant::now();
    let per_run = (cells_n * trials) as u64;
    let mut runs = Vec::with_capacity(seeds.len());
    tracing::info!(trials, seeds = seeds.len(), "evaluation running");
    let stop = || unibidex_runtime::stop::stop_requested();
    for (i, &seed) in seeds.iter().enumerate() {
        if stop() {
            break;
        }
        opts.seed = seed;
        let before = i as u64 * per_run;
        match run_suite_until(
            &opts,
            &|done, of| {
                tracing::debug!(seed, done, of, "trial finished");
                bar.set_position(before + done as u64)
            },
            &stop,
        ) {
            Ok(r) => runs.push(r),
            // Stopped before a trial of this seed finished: report the seeds before it.
            Err(unibidex_eval::EvalError::Interrupted) if !runs.is_empty() => break,
            Err(e) => return Err(stop_error(e)),
        }
    }
    bar.finish_and_clear();
    let complete = runs.iter().map(|r| r.trials).sum::<usize>();
    let mut result = SuiteResult::pooled(runs)?;
    tracing::info!(
        wall_s = started.elapsed().as_secs_f64(),
        "evaluation finished"
    );
    if stop() {
        let why = unibidex_runtime::stop::stop_signal()
            .map_or("a stop request", unibidex_runtime::stop::signal_name);
        let asked = trials * seeds.len();
        let line = format!("{why} after {complete} of {asked} trials per cell");
        eprintln!("eval: stopped by {line}; the results cover those trials");
        result.stopped = Some(line);
    }
    let summary = summarize(&result);
    if let Some(dir) = &args.report {
        let files = write_report(dir, &result)?;
        eprintln!(
            "report written to {} ({} files)",
            dir.display(),
            files.len()
        );
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", markdown(&summary, &result.subtasks));
    }
    eprintln!(
        "{} trials in {:.1} s wall time",
        complete * result.cells.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `unibidex eval --sensitivity`: the sweep of the operator's speed and the leader calibration
/// offsets.
fn run_sensitivity(args: &EvalArgs, opts: &SuiteOptions) -> anyhow::Result<()> {
    use unibidex_eval::sensitivity::{default_sweep, point_options, run_sweep, summarize_sweep};
    let points = default_sweep();
    let per_point: Vec<u64> = points
        .iter()
        .map(|p| {
            (unibidex_eval::suite::run_cells(&point_options(opts, p)).len() * opts.trials) as u64
        })
        .collect();
    let total: u64 = per_point.iter().sum();
    let bar = trial_bar(args.no_progress, total, "sensitivity")?;
    let started = std::time::Instant::now();
    let stop = || unibidex_runtime::stop::stop_requested();
    let runs = run_sweep(
        opts,
        &points,
        &|i, done, _| {
            let before: u64 = per_point.iter().take(i).sum();
            bar.set_position(before + done as u64);
        },
        &stop,
    )
    .map_err(stop_error)?;
    bar.finish_and_clear();
    if runs.len() < points.len() {
        eprintln!(
            "eval: stopped after {} of {} sensitivity points; the results cover those",
            runs.len(),
            points.len()
        );
    }
    let summary = summarize_sweep(&runs);
    let md = unibidex_eval::sensitivity::sweep_markdown(&summary);
    let json = serde_json::to_string_pretty(&summary)?;
    if let Some(dir) = &args.report {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for (name, text) in [("sensitivity.md", &md), ("sensitivity.json", &json)] {
            let p = dir.join(name);
            std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?;
        }
        eprintln!("sensitivity report written to {}", dir.display());
    }
    if args.json {
        println!("{json}");
    } else {
        print!("{md}");
    }
    eprintln!(
        "{} sensitivity points in {:.1} s wall time",
        runs.len(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// A suite error, worded for a run stopped by a signal before any trial finished.
fn stop_error(e: unibidex_eval::EvalError) -> anyhow::Error {
    match (&e, unibidex_runtime::stop::stop_signal()) {
        (unibidex_eval::EvalError::Interrupted, Some(sig)) => anyhow::anyhow!(
            "stopped by {} before the first trial of every cell had finished: nothing to report",
            unibidex_runtime::stop::signal_name(sig)
        ),
        _ => e.into(),
    }
}

/// The progress bar over `total` trials, labelled `what` (hidden with `--no-progress`).
fn trial_bar(hidden: bool, total: u64, what: &str) -> anyhow::Result<indicatif::ProgressBar> {
    let bar = if hidden {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(total)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{spinner}} {what} [{{elapsed_precise}}] {{bar:40}} {{pos}}/{{len}} trials (eta {{eta}})"
        ))
        .context("progress bar template")?,
    );
    Ok(bar)
}
