//! The whole suite: every (modality, controller) cell × seeded trials × the five subtasks, on
//! worker threads. Each trial owns its own cells and pipelines, and a trial's seed depends only on
//! the suite seed and the trial number (every controller meets the same scenes and the same
//! operator draws: a paired comparison), so results do not depend on scheduling.

use crate::EvalError;
use crate::qref::{QrefVariant, RecordedQref, record_seed, record_task_qref};
use crate::task::Subtask;
use crate::trial::{SubtaskOutcome, TrialOptions, run_subtask_with};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use unibidex_core::{Bimanual, JointVec, Modality};
use unibidex_pipeline::{ControllerKind, QRefSet};

/// The four cells of Table I: each modality with the paper's method and its own baseline.
pub const CELLS: [(Modality, ControllerKind); 4] = [
    (Modality::Vr, ControllerKind::Unibidex),
    (Modality::Vr, ControllerKind::NaiveVr),
    (Modality::Lf, ControllerKind::Unibidex),
    (Modality::Lf, ControllerKind::NaiveLf),
];

/// Trials per cell of the default suite. A 40-trial pilot (seed 0) saw the leader-arm overall
/// difference as 8 against 4 discordant trials (UniBiDex LF alone 20 %, Naive LF alone 10 %); at
/// those rates the exact McNemar test has about 70 % power at α = 0.05 with 200 paired trials
/// (80 % needs about 250); 200 trials per cell take about 11 minutes on 2 free cores (timed:
/// 11 min 7 s; 180 fit in 10). The VR
/// pilot showed no overall difference (4 against 4): no number of trials gives power for that.
/// The default runs the UniBiDex cells with the per-task `Q_ref` sets only (four cells; the
/// recording of the five sets adds about 3 s of CPU time); `--qref both` runs six cells, 1.5 times
/// as long (about 17 minutes at 200 trials on 2 free cores).
pub const DEFAULT_TRIALS: usize = 200;

/// Settings of a suite run.
#[derive(Debug, Clone)]
pub struct SuiteOptions {
    /// Trials per cell.
    pub trials: usize,
    /// Suite seed.
    pub seed: u64,
    /// Worker threads (default: the available cores, [`default_threads`]).
    pub threads: usize,
    /// The subtasks (default all five, in order).
    pub subtasks: Vec<Subtask>,
    /// The cells to run.
    pub cells: Vec<(Modality, ControllerKind)>,
    /// The `Q_ref` sets each UniBiDex cell runs with, one cell per variant (default: the
    /// per-task sets, the paper's protocol; the baselines use no `Q_ref` and run once).
    pub qref: Vec<QrefVariant>,
    /// Per-trial settings.
    pub trial: TrialOptions,
}

impl Default for SuiteOptions {
    fn default() -> Self {
        Self {
            trials: DEFAULT_TRIALS,
            seed: 0,
            threads: default_threads(),
            subtasks: Subtask::ALL.to_vec(),
            cells: CELLS.to_vec(),
            qref: vec![QrefVariant::Task],
            trial: TrialOptions::default(),
        }
    }
}

/// The number of cores available to this process (1 when unknown).
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// One trial of the routine: the subtasks in order.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TrialResult {
    /// The seed of the suite run the trial belongs to.
    pub suite_seed: u64,
    /// The trial's seed.
    pub seed: u64,
    /// One outcome per subtask.
    pub subtasks: Vec<SubtaskOutcome>,
}

impl TrialResult {
    /// The routine succeeded: every subtask did.
    pub fn success(&self) -> bool {
        !self.subtasks.is_empty() && self.subtasks.iter().all(|s| s.success)
    }

    /// Total time of the routine, s.
    pub fn time_s(&self) -> f64 {
        self.subtasks.iter().map(|s| s.time_s).sum()
    }
}

/// All trials of one cell.
#[derive(Debug, Clone, PartialEq)]
pub struct CellResult {
    /// Input modality.
    pub modality: Modality,
    /// Controller.
    pub controller: ControllerKind,
    /// The `Q_ref` set the controller used (`None`: a baseline, which uses none).
    pub qref: Option<QrefVariant>,
    /// The trials, in order.
    pub trials: Vec<TrialResult>,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq)]
pub struct SuiteResult {
    /// Trials per cell (over all suite seeds).
    pub trials: usize,
    /// Suite seed (the first one of [`SuiteResult::seeds`]).
    pub seed: u64,
    /// The suite seeds whose trials this holds, in order (one for a single run).
    pub seeds: Vec<u64>,
    /// The subtasks run.
    pub subtasks: Vec<Subtask>,
    /// One result per cell.
    pub cells: Vec<CellResult>,
    /// The per-task `Q_ref` sets recorded for the run, with their suite seed (empty when no
    /// cell used them).
    pub task_qref: Vec<(u64, RecordedQref)>,
    /// Why the run ended before every trial asked for had run (`SIGINT after 12 of 200 trials
    /// per cell`), set by the front end that stopped it.
    pub stopped: Option<String>,
}

/// The seed of trial `k` of a suite with seed `seed` (SplitMix64).
pub fn trial_seed(seed: u64, k: usize) -> u64 {
    splitmix(seed, (k as u64).wrapping_add(1))
}

/// SplitMix64 of the `m`-th step from `seed`.
pub(crate) fn splitmix(seed: u64, m: u64) -> u64 {
    let mut z = seed
        .wrapping_add(m.wrapping_mul(0x9e37_79b9_7f4a_7c15))
        .wrapping_add(0x632b_e59b_d9b4_e019);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The cells a run of `opts` runs, in order: each of `opts.cells`, a UniBiDex cell once per
/// `Q_ref` variant of `opts.qref` (the task sets first), a baseline once.
pub fn run_cells(opts: &SuiteOptions) -> Vec<(Modality, ControllerKind, Option<QrefVariant>)> {
    let mut variants = opts.qref.clone();
    variants.sort();
    variants.dedup();
    if variants.is_empty() {
        variants.push(QrefVariant::Task);
    }
    opts.cells
        .iter()
        .flat_map(|&(m, c)| {
            if c == ControllerKind::Unibidex {
                variants
                    .iter()
                    .map(|&v| (m, c, Some(v)))
                    .collect::<Vec<_>>()
            } else {
                vec![(m, c, None)]
            }
        })
        .collect()
}

/// Records the `Q_ref` set of every subtask of `opts` for suite seed `opts.seed` (the simulated
/// operator's calibration before the trials, [`record_task_qref`]).
pub fn record_task_sets(opts: &SuiteOptions) -> Result<Vec<RecordedQref>, EvalError> {
    record_task_sets_until(opts, &|| false)
}

/// [`record_task_sets`], checking `stop()` before each task's recording
/// ([`EvalError::Interrupted`] once it is true).
fn record_task_sets_until(
    opts: &SuiteOptions,
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Vec<RecordedQref>, EvalError> {
    opts.subtasks
        .iter()
        .map(|&t| {
            if stop() {
                return Err(EvalError::Interrupted);
            }
            record_task_qref(t, record_seed(opts.seed, t), &opts.trial)
        })
        .collect()
}

/// Runs the suite; `progress(done, total)` is called after each finished trial (from workers).
pub fn run_suite(
    opts: &SuiteOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<SuiteResult, EvalError> {
    run_suite_until(opts, progress, &|| false)
}

/// Runs the suite until `stop()` says so (a Ctrl-C): workers check it before each trial and
/// take no new one once it is true. Trials run trial-major (trial 0 of every cell, then trial
/// 1, …), so an interrupted run keeps the first `K` trials of every cell, paired as in a whole
/// run (the same trial seeds meet every controller); trials after the first incomplete one are
/// dropped, and [`SuiteResult::trials`] is `K`. A stopped run with no complete trial is an
/// error ([`EvalError::Interrupted`]).
pub fn run_suite_until(
    opts: &SuiteOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<SuiteResult, EvalError> {
    let run = run_cells(opts);
    let cells_n = run.len();
    let task_sets = if run.iter().any(|c| c.2 == Some(QrefVariant::Task)) {
        let started = std::time::Instant::now();
        let sets = record_task_sets_until(opts, stop)?;
        tracing::info!(
            seed = opts.seed,
            wall_s = started.elapsed().as_secs_f64(),
            "per-task Q_ref sets recorded"
        );
        sets
    } else {
        vec![]
    };
    let global = QRefSet::default_xarm7();
    let jobs: Vec<(usize, usize)> = (0..opts.trials)
        .flat_map(|k| (0..cells_n).map(move |c| (c, k)))
        .collect();
    let total = jobs.len();
    let slots: Mutex<Vec<Option<Result<TrialResult, EvalError>>>> =
        Mutex::new((0..total).map(|_| None).collect());
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let threads = opts.threads.clamp(1, 64).min(total.max(1));
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    if stop() {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&(c, k)) = jobs.get(i) else { break };
                    let (modality, controller, qref) = run[c];
                    let seed = trial_seed(opts.seed, k);
                    let mut trial = opts.trial;
                    trial.trace = opts.trial.trace || k == 0;
                    // One session: each subtask starts where the arms ended the previous one.
                    let mut start: Option<Bimanual<JointVec>> = None;
                    let r = opts
                        .subtasks
                        .iter()
                        .enumerate()
                        .map(|(n, &t)| {
                            let set = match qref {
                                Some(QrefVariant::Task) => {
                                    task_sets.get(n).map_or(&global, |r: &RecordedQref| &r.set)
                                }
                                _ => &global,
                            };
                            let o = run_subtask_with(
                                t,
                                modality,
                                controller,
                                seed.wrapping_add(n as u64),
                                &trial,
                                start.as_ref(),
                                set,
                                &mut |_, _, _| {},
                            )?;
                            start = Some(o.final_q);
                            Ok(o)
                        })
                        .collect::<Result<Vec<_>, EvalError>>()
                        .map(|subtasks| TrialResult {
                            suite_seed: opts.seed,
                            seed,
                            subtasks,
                        });
                    if let Ok(mut v) = slots.lock() {
                        v[i] = Some(r);
                    }
                    let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                    progress(d, total);
                }
            });
        }
    });
    let slots = slots.into_inner().map_err(|_| EvalError::Worker)?;
    let mut cells: Vec<CellResult> = run
        .iter()
        .map(|&(modality, controller, qref)| CellResult {
            modality,
            controller,
            qref,
            trials: Vec::with_capacity(opts.trials),
        })
        .collect();
    // The complete trials: every cell's trial k, for k below the first trial some cell did not
    // finish (only a stop leaves one unfinished).
    let complete = slots
        .chunks(cells_n.max(1))
        .take_while(|t| t.iter().all(Option::is_some))
        .count();
    if complete < opts.trials && !stop() {
        return Err(EvalError::Worker);
    }
    if complete == 0 && opts.trials > 0 && cells_n > 0 {
        return Err(EvalError::Interrupted);
    }
    for (slot, &(c, _)) in slots.into_iter().zip(&jobs).take(complete * cells_n) {
        let r = slot.ok_or(EvalError::Worker)??;
        cells[c].trials.push(r);
    }
    Ok(SuiteResult {
        trials: complete,
        seed: opts.seed,
        seeds: vec![opts.seed],
        subtasks: opts.subtasks.clone(),
        cells,
        task_qref: task_sets.into_iter().map(|r| (opts.seed, r)).collect(),
        stopped: None,
    })
}

impl SuiteResult {
    /// The runs of several suite seeds pooled into one result: each cell's trials of every run,
    /// in the runs' order (the runs must have the same cells and subtasks). Trials of different
    /// suite seeds have different trial seeds, so the pooled trials are independent draws and
    /// the pairing of the controllers (same trial seed) is kept.
    pub fn pooled(runs: Vec<SuiteResult>) -> Result<SuiteResult, EvalError> {
        let mut it = runs.into_iter();
        let Some(mut out) = it.next() else {
            return Err(EvalError::Scene("no suite run to pool"));
        };
        for r in it {
            let same_cells = r.cells.len() == out.cells.len()
                && r.cells.iter().zip(&out.cells).all(|(a, b)| {
                    a.modality == b.modality && a.controller == b.controller && a.qref == b.qref
                });
            if !same_cells || r.subtasks != out.subtasks {
                return Err(EvalError::Scene(
                    "suite runs with different cells or subtasks cannot be pooled",
                ));
            }
            out.trials += r.trials;
            out.seeds.extend(r.seeds);
            out.task_qref.extend(r.task_qref);
            for (c, rc) in out.cells.iter_mut().zip(r.cells) {
                c.trials.extend(rc.trials);
            }
        }
        Ok(out)
    }

    /// The trials of one suite seed only (`None` when the seed is not among [`Self::seeds`]).
    pub fn of_seed(&self, seed: u64) -> Option<SuiteResult> {
        if !self.seeds.contains(&seed) {
            return None;
        }
        let cells: Vec<CellResult> = self
            .cells
            .iter()
            .map(|c| CellResult {
                modality: c.modality,
                controller: c.controller,
                qref: c.qref,
                trials: c
                    .trials
                    .iter()
                    .filter(|t| t.suite_seed == seed)
                    .cloned()
                    .collect(),
            })
            .collect();
        Some(SuiteResult {
            trials: cells.first().map_or(0, |c| c.trials.len()),
            seed,
            seeds: vec![seed],
            subtasks: self.subtasks.clone(),
            cells,
            task_qref: self
                .task_qref
                .iter()
                .filter(|(s, _)| *s == seed)
                .cloned()
                .collect(),
            stopped: None,
        })
    }
}
