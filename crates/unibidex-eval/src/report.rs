//! The outputs: the JSON summary, the Markdown table in the shape of the paper's Table I, and the
//! report folder with SVG plots.

use crate::EvalError;
use crate::claims::CLAIMS;
use crate::qref::QrefVariant;
use crate::stats::{self, Interval};
use crate::suite::{CellResult, SuiteResult};
use crate::task::Subtask;
use crate::trial::{Failure, TracePoint};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use unibidex_pipeline::ControllerKind;

/// Mean and standard deviation (over successful trials; `null` without any).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanStd {
    /// Mean, s.
    pub mean: Option<f64>,
    /// Sample standard deviation, s.
    pub std: Option<f64>,
}

impl MeanStd {
    /// Of the given values.
    pub fn of(v: &[f64]) -> Self {
        if v.is_empty() {
            return Self {
                mean: None,
                std: None,
            };
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = if v.len() > 1 {
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Self {
            mean: Some(round6(mean)),
            std: Some(round6(var.sqrt())),
        }
    }
}

fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

/// One subtask column of a cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubtaskSummary {
    /// Subtask name.
    pub name: String,
    /// Successful trials.
    pub successes: usize,
    /// Trials.
    pub trials: usize,
    /// Success rate, successes / trials.
    pub rate: f64,
    /// 95 % Wilson score interval of the success rate.
    pub ci95: Interval,
    /// 95 % exact (Clopper–Pearson) interval of the success rate.
    pub ci95_exact: Interval,
    /// Completion time over successful trials.
    pub time_s: MeanStd,
    /// Failures by reason.
    pub failures: BTreeMap<String, usize>,
}

/// The whole routine of a cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OverallSummary {
    /// Trials in which every subtask succeeded.
    pub successes: usize,
    /// Trials.
    pub trials: usize,
    /// Success rate, successes / trials.
    pub rate: f64,
    /// 95 % Wilson score interval of the success rate.
    pub ci95: Interval,
    /// 95 % exact (Clopper–Pearson) interval of the success rate.
    pub ci95_exact: Interval,
    /// Total time over fully successful trials.
    pub time_s: MeanStd,
}

/// Control-stack metrics of a cell, over all its trials and subtasks.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellMetrics {
    /// Mean position tracking error over engaged arm-ticks, m.
    pub tracking_error_mean_m: f64,
    /// Largest position tracking error, m.
    pub tracking_error_max_m: f64,
    /// RMS tool jerk (tool centre point, sampled at 25 Hz), m/s³.
    pub jerk_rms_m_s3: f64,
    /// Mean IK residual per arm-tick.
    pub ik_residual_mean: f64,
    /// Largest IK residual.
    pub ik_residual_max: f64,
    /// Smallest manipulability seen.
    pub min_manipulability: f64,
    /// Smallest inter-arm capsule distance, m.
    pub min_inter_arm_distance_m: f64,
    /// Mean time stalled per subtask trial, s.
    pub stalled_s_mean: f64,
    /// Mean operator submovements per subtask trial.
    pub submovements_mean: f64,
    /// Mean clutch re-grips per subtask trial (VR).
    pub regrips_mean: f64,
}

/// One cell of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellSummary {
    /// `vr` or `lf`.
    pub modality: String,
    /// Controller name.
    pub controller: String,
    /// The `Q_ref` set the controller used: `task` (each task's recorded set) or `global` (the
    /// shipped set); absent for a baseline, which uses none.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub qref: Option<String>,
    /// The row title of the tables (the `Q_ref` set named when the run has both).
    #[serde(skip)]
    pub title: String,
    /// Per subtask.
    pub subtasks: Vec<SubtaskSummary>,
    /// The whole routine.
    pub overall: OverallSummary,
    /// Control-stack metrics.
    pub metrics: CellMetrics,
    /// The paper's other claims, per trial of the routine: mean with its 95 % t interval
    /// ([`crate::claims`]).
    pub claims: Vec<ClaimSummary>,
}

/// One claim of a cell ([`crate::claims::CLAIMS`]): the mean of its per-trial values with the
/// 95 % Student-t interval, and their median and range.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClaimSummary {
    /// The claim's name.
    pub name: String,
    /// Unit of the values.
    pub unit: String,
    /// Trials with a value.
    pub n: usize,
    /// Mean over the trials.
    pub mean: f64,
    /// 95 % Student-t interval of the mean.
    pub ci95: Interval,
    /// Median over the trials.
    pub median: f64,
    /// Smallest trial value.
    pub min: f64,
    /// Largest trial value.
    pub max: f64,
}

/// One claim compared between a controller and its baseline on the paired trials (the same
/// trial seeds): the Wilcoxon signed-rank test of the per-trial differences (method −
/// baseline), and the mean difference with its paired 95 % t interval.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClaimComparison {
    /// `vr` or `lf`.
    pub modality: String,
    /// The paper's method (controller name).
    pub method: String,
    /// The baseline (controller name).
    pub baseline: String,
    /// The `Q_ref` set of the method.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub method_qref: Option<String>,
    /// The `Q_ref` set of the baseline (when it is UniBiDex with the other set).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baseline_qref: Option<String>,
    /// Title of the method in the tables.
    #[serde(skip)]
    pub method_title: String,
    /// Title of the baseline in the tables.
    #[serde(skip)]
    pub baseline_title: String,
    /// The claim's name.
    pub claim: String,
    /// Unit of the values.
    pub unit: String,
    /// Whether lower is better for this claim.
    pub lower_is_better: bool,
    /// Paired trials with a value in both cells.
    pub pairs: usize,
    /// Mean of the method over those pairs.
    pub method_mean: f64,
    /// Mean of the baseline over those pairs.
    pub baseline_mean: f64,
    /// Mean of the differences (method − baseline).
    pub difference_mean: f64,
    /// 95 % paired-t interval of the mean difference.
    pub difference_ci95: Interval,
    /// Median of the differences.
    pub difference_median: f64,
    /// Non-zero differences (the Wilcoxon test's sample size).
    pub wilcoxon_n: usize,
    /// Sum of the ranks of the positive differences, W⁺.
    pub wilcoxon_w_plus: f64,
    /// Two-sided Wilcoxon signed-rank p-value.
    pub wilcoxon_p: f64,
    /// Whether the exact null distribution was used (else the normal approximation).
    pub wilcoxon_exact: bool,
    /// The p-value adjusted by Holm over every claim comparison of the run (a family of its
    /// own, apart from the success comparisons).
    pub wilcoxon_p_holm: f64,
    /// Significant at α after Holm's correction.
    pub significant: bool,
    /// Significant at α without a correction.
    pub significant_uncorrected: bool,
    /// Which side the differences favour when significant after the correction (`method`,
    /// `baseline`), else `none`.
    pub favours: String,
}

/// The test of one difference between a controller and its modality's baseline, on one subtask
/// or the whole routine. The two cells meet the same trial seeds (scenes and operator draws), so
/// their outcomes pair up per trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// `vr` or `lf`.
    pub modality: String,
    /// The paper's method (controller name).
    pub method: String,
    /// The baseline (controller name).
    pub baseline: String,
    /// The `Q_ref` set of the method (`task` or `global`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub method_qref: Option<String>,
    /// The `Q_ref` set of the baseline (set when the baseline is UniBiDex with the other set:
    /// the comparison of task against global `Q_ref`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub baseline_qref: Option<String>,
    /// Title of the method in the tables.
    #[serde(skip)]
    pub method_title: String,
    /// Title of the baseline in the tables.
    #[serde(skip)]
    pub baseline_title: String,
    /// Subtask name, or `overall` for the whole routine.
    pub subtask: String,
    /// Paired trials.
    pub trials: usize,
    /// Successes of the method.
    pub method_successes: usize,
    /// Successes of the baseline.
    pub baseline_successes: usize,
    /// Difference of the success rates, method − baseline.
    pub difference: f64,
    /// Paired trials both succeeded in.
    pub both: usize,
    /// Paired trials only the method succeeded in (discordant).
    pub method_only: usize,
    /// Paired trials only the baseline succeeded in (discordant).
    pub baseline_only: usize,
    /// Paired trials both failed.
    pub neither: usize,
    /// Exact McNemar test (two-sided, on the discordant pairs): the primary test.
    pub mcnemar_p: f64,
    /// The McNemar p-value adjusted by Holm over every comparison of the run (the family).
    pub mcnemar_p_holm: f64,
    /// Fisher's exact test (two-sided, unpaired): the reference.
    pub fisher_p: f64,
    /// Significant at α after Holm's correction (`mcnemar_p_holm ≤ alpha`).
    pub significant: bool,
    /// Significant at α without a correction (`mcnemar_p ≤ alpha`).
    pub significant_uncorrected: bool,
    /// Power of the exact McNemar test at α with these trials, if the true discordance rates
    /// were the observed ones.
    pub power: f64,
    /// Paired trials the exact McNemar test needs for 80 % power at α at the observed
    /// discordance rates (`null`: no difference seen, or more than 10 000).
    pub trials_for_80pct_power: Option<u64>,
}

/// One suite seed of a multi-seed run: its successes per cell and its own tests.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedSummary {
    /// The suite seed.
    pub seed: u64,
    /// Trials per cell in this seed.
    pub trials: usize,
    /// One entry per cell.
    pub results: Vec<CellSummary>,
    /// The comparisons within this seed (Holm over this seed's family).
    pub comparisons: Vec<Comparison>,
}

/// The spread across suite seeds of one cell's success rate on one subtask or overall.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Spread {
    /// `vr` or `lf`.
    pub modality: String,
    /// Controller name.
    pub controller: String,
    /// The `Q_ref` set (as in [`CellSummary::qref`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub qref: Option<String>,
    /// Subtask name or `overall`.
    pub subtask: String,
    /// Mean of the per-seed success rates.
    pub rate_mean: f64,
    /// Sample standard deviation of the per-seed success rates.
    pub rate_std: f64,
    /// Lowest per-seed success rate.
    pub rate_min: f64,
    /// Highest per-seed success rate.
    pub rate_max: f64,
}

/// The JSON document of `unibidex eval --json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Trials per cell (over all suite seeds).
    pub trials: usize,
    /// Suite seed (the first of `seeds`).
    pub seed: u64,
    /// The suite seeds pooled here.
    pub seeds: Vec<u64>,
    /// Significance level of the tests.
    pub alpha: f64,
    /// How the family of tests is corrected for multiple comparisons (`holm`: Holm's step-down
    /// over every comparison of the run, on the McNemar p-values).
    pub correction: String,
    /// One entry per cell (all seeds pooled).
    pub results: Vec<CellSummary>,
    /// Every controller against its baseline, per subtask and overall (all seeds pooled).
    pub comparisons: Vec<Comparison>,
    /// Every controller against its baseline on each of the paper's other claims (all seeds
    /// pooled; Holm over these).
    pub claim_comparisons: Vec<ClaimComparison>,
    /// Per suite seed (only with more than one seed).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub per_seed: Vec<SeedSummary>,
    /// The spread of the success rates across suite seeds (only with more than one seed).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub spread: Vec<Spread>,
    /// The per-task `Q_ref` sets the simulated operator recorded (only when a cell used them).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub task_qref: Vec<TaskQrefSummary>,
    /// Set when the run was stopped before it finished (`SIGINT after 12 of 200 trials per
    /// cell`): the results cover the trials that finished in every cell.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stopped: Option<String>,
}

/// One recorded per-task `Q_ref` set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskQrefSummary {
    /// The suite seed it was recorded for.
    pub seed: u64,
    /// Subtask name.
    pub subtask: String,
    /// Pairs recorded.
    pub pairs: usize,
    /// Simulated time the recording took, s.
    pub recording_s: f64,
    /// The pairs' names, in order.
    pub names: Vec<String>,
}

/// Whether a run has UniBiDex cells with more than one `Q_ref` variant (the tables then name the
/// set in each UniBiDex row).
pub fn shows_qref(r: &SuiteResult) -> bool {
    let mut v: Vec<_> = r.cells.iter().filter_map(|c| c.qref).collect();
    v.sort();
    v.dedup();
    v.len() > 1
}

/// A cell's title: the controller's, with its `Q_ref` set when `show`.
fn cell_title(controller: &str, modality: &str, qref: Option<&str>, show: bool) -> String {
    let base = controller_title(controller, modality);
    match qref {
        Some(q) if show => format!("{base}, {q} Q_ref"),
        _ => base,
    }
}

/// The significance level of the reports.
pub const ALPHA: f64 = 0.05;

fn rate_and_intervals(k: usize, n: usize) -> (f64, Interval, Interval) {
    let rate = if n > 0 { k as f64 / n as f64 } else { 0.0 };
    let w = stats::wilson(k as u64, n as u64, stats::Z95);
    let e = stats::clopper_pearson(k as u64, n as u64, ALPHA);
    let r = |i: Interval| Interval {
        lo: round6(i.lo),
        hi: round6(i.hi),
    };
    (round6(rate), r(w), r(e))
}

fn r6(x: f64) -> f64 {
    if x.is_finite() { round6(x) } else { 0.0 }
}

fn summarize_cell(c: &CellResult, subtasks: &[Subtask], show_qref: bool) -> CellSummary {
    let n = c.trials.len();
    let mut subs = Vec::with_capacity(subtasks.len());
    for (i, t) in subtasks.iter().enumerate() {
        let outs: Vec<_> = c
            .trials
            .iter()
            .filter_map(|tr| tr.subtasks.get(i))
            .collect();
        let times: Vec<f64> = outs
            .iter()
            .filter(|o| o.success)
            .map(|o| o.time_s)
            .collect();
        let mut failures = BTreeMap::new();
        for o in &outs {
            if let Some(f) = o.failure {
                *failures.entry(f.name().to_string()).or_insert(0) += 1;
            }
        }
        let (rate, ci95, ci95_exact) = rate_and_intervals(times.len(), n);
        subs.push(SubtaskSummary {
            name: t.name().to_string(),
            successes: times.len(),
            trials: n,
            rate,
            ci95,
            ci95_exact,
            time_s: MeanStd::of(&times),
            failures,
        });
    }
    let overall_times: Vec<f64> = c
        .trials
        .iter()
        .filter(|t| t.success())
        .map(|t| t.time_s())
        .collect();
    let all: Vec<_> = c.trials.iter().flat_map(|t| t.subtasks.iter()).collect();
    let sum =
        |f: &dyn Fn(&crate::trial::SubtaskOutcome) -> f64| all.iter().map(|o| f(o)).sum::<f64>();
    let tn = sum(&|o| o.metrics.tracking_n as f64);
    let jn = sum(&|o| o.metrics.jerk_n as f64);
    let ticks = sum(&|o| o.metrics.ticks as f64) * 2.0;
    let k = all.len().max(1) as f64;
    let fold = |f: &dyn Fn(&crate::trial::SubtaskOutcome) -> f64,
                init: f64,
                op: fn(f64, f64) -> f64| { all.iter().map(|o| f(o)).fold(init, op) };
    let min_or_zero = |x: f64| if x.is_finite() { x } else { 0.0 };
    let metrics = CellMetrics {
        tracking_error_mean_m: r6(sum(&|o| o.metrics.tracking_sum_m) / tn.max(1.0)),
        tracking_error_max_m: r6(fold(&|o| o.metrics.tracking_max_m, 0.0, f64::max)),
        jerk_rms_m_s3: r6((sum(&|o| o.metrics.jerk_sq_sum) / jn.max(1.0)).sqrt()),
        ik_residual_mean: r6(sum(&|o| o.metrics.ik_residual_sum) / ticks.max(1.0)),
        ik_residual_max: r6(fold(&|o| o.metrics.ik_residual_max, 0.0, f64::max)),
        min_manipulability: r6(min_or_zero(fold(
            &|o| o.metrics.min_manipulability,
            f64::INFINITY,
            f64::min,
        ))),
        min_inter_arm_distance_m: r6(min_or_zero(fold(
            &|o| o.metrics.min_inter_arm_m,
            f64::INFINITY,
            f64::min,
        ))),
        stalled_s_mean: r6(sum(&|o| o.metrics.stalled_s) / k),
        submovements_mean: r6(sum(&|o| o.operator.submovements as f64) / k),
        regrips_mean: r6(sum(&|o| o.operator.regrips as f64) / k),
    };
    CellSummary {
        claims: claim_summaries(c),
        modality: c.modality.name().to_string(),
        controller: c.controller.name().to_string(),
        qref: c.qref.map(|q| q.name().to_string()),
        title: cell_title(
            c.controller.name(),
            c.modality.name(),
            c.qref.map(|q| q.name()),
            show_qref,
        ),
        subtasks: subs,
        overall: {
            let (rate, ci95, ci95_exact) = rate_and_intervals(overall_times.len(), n);
            OverallSummary {
                successes: overall_times.len(),
                trials: n,
                rate,
                ci95,
                ci95_exact,
                time_s: MeanStd::of(&overall_times),
            }
        },
        metrics,
    }
}

/// Every (method, baseline) pair of cells of the run: the paper's method (with each `Q_ref`
/// set) and the baseline of the same modality, then, for each modality, the method with the
/// per-task sets against the method with the global set.
fn pairs_of_cells(r: &SuiteResult) -> Vec<(usize, usize)> {
    let mut out = vec![];
    for (i, m) in r.cells.iter().enumerate() {
        if m.controller != ControllerKind::Unibidex {
            continue;
        }
        if let Some(j) = r
            .cells
            .iter()
            .position(|b| b.modality == m.modality && b.controller != ControllerKind::Unibidex)
        {
            out.push((i, j));
        }
    }
    for (i, m) in r.cells.iter().enumerate() {
        if m.controller != ControllerKind::Unibidex || m.qref != Some(QrefVariant::Task) {
            continue;
        }
        if let Some(j) = r.cells.iter().position(|b| {
            b.modality == m.modality
                && b.controller == ControllerKind::Unibidex
                && b.qref == Some(QrefVariant::Global)
        }) {
            out.push((i, j));
        }
    }
    out
}

fn compare(
    m: &CellResult,
    b: &CellResult,
    show_qref: bool,
    subtask: String,
    ok: &dyn Fn(&crate::suite::TrialResult) -> bool,
) -> Comparison {
    // Pairs: the same trial (same trial seed) in both cells.
    let (mut both, mut mo, mut bo, mut neither) = (0usize, 0usize, 0usize, 0usize);
    for (tm, tb) in m.trials.iter().zip(&b.trials) {
        debug_assert_eq!(tm.seed, tb.seed, "paired trials share their seed");
        match (ok(tm), ok(tb)) {
            (true, true) => both += 1,
            (true, false) => mo += 1,
            (false, true) => bo += 1,
            (false, false) => neither += 1,
        }
    }
    let n = both + mo + bo + neither;
    let (ms, bs) = (both + mo, both + bo);
    let nf = n.max(1) as f64;
    let (p10, p01) = (mo as f64 / nf, bo as f64 / nf);
    let mcnemar_p = stats::mcnemar_exact(mo as u64, bo as u64);
    Comparison {
        modality: m.modality.name().to_string(),
        method: m.controller.name().to_string(),
        baseline: b.controller.name().to_string(),
        method_qref: m.qref.map(|q| q.name().to_string()),
        baseline_qref: b.qref.map(|q| q.name().to_string()),
        method_title: cell_title(
            m.controller.name(),
            m.modality.name(),
            m.qref.map(|q| q.name()),
            show_qref,
        ),
        baseline_title: cell_title(
            b.controller.name(),
            b.modality.name(),
            b.qref.map(|q| q.name()),
            show_qref,
        ),
        subtask,
        trials: n,
        method_successes: ms,
        baseline_successes: bs,
        difference: round6((ms as f64 - bs as f64) / nf),
        both,
        method_only: mo,
        baseline_only: bo,
        neither,
        mcnemar_p: round_p(mcnemar_p),
        mcnemar_p_holm: 1.0,
        fisher_p: round_p(stats::fisher_exact(
            ms as u64,
            (n - ms) as u64,
            bs as u64,
            (n - bs) as u64,
        )),
        significant: false,
        significant_uncorrected: mcnemar_p <= ALPHA,
        power: round6(stats::mcnemar_power(n as u64, p10, p01, ALPHA)),
        trials_for_80pct_power: stats::trials_for_power(p10, p01, ALPHA, 0.8, 10_000),
    }
}

/// p-values to 8 significant digits (small ones keep their exponent).
fn round_p(p: f64) -> f64 {
    if p <= 0.0 || !p.is_finite() {
        return p.max(0.0);
    }
    let e = p.log10().floor() as i32;
    let scale = 10f64.powi(7 - e);
    (p * scale).round() / scale
}

/// The comparisons of a run (every method against its baseline, per subtask and overall), with
/// Holm's correction over all of them.
pub fn comparisons(r: &SuiteResult) -> Vec<Comparison> {
    let mut out = vec![];
    let show = shows_qref(r);
    for (i, j) in pairs_of_cells(r) {
        let (m, b) = (&r.cells[i], &r.cells[j]);
        for (k, t) in r.subtasks.iter().enumerate() {
            out.push(compare(m, b, show, t.name().to_string(), &|tr| {
                tr.subtasks.get(k).is_some_and(|o| o.success)
            }));
        }
        out.push(compare(m, b, show, "overall".to_string(), &|tr| {
            tr.success()
        }));
    }
    let ps: Vec<f64> = out.iter().map(|c| c.mcnemar_p).collect();
    for (c, adj) in out.iter_mut().zip(stats::holm(&ps)) {
        c.mcnemar_p_holm = round_p(adj);
        c.significant = adj <= ALPHA;
    }
    out
}

fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

fn claim_summaries(c: &CellResult) -> Vec<ClaimSummary> {
    CLAIMS
        .iter()
        .map(|cl| {
            let v: Vec<f64> = c.trials.iter().filter_map(cl.value).collect();
            let mi = stats::mean_t_interval(&v, 0.95);
            ClaimSummary {
                name: cl.name.to_string(),
                unit: cl.unit.to_string(),
                n: v.len(),
                mean: r6(mi.map_or(0.0, |m| m.mean)),
                ci95: Interval {
                    lo: r6(mi.map_or(0.0, |m| m.lo)),
                    hi: r6(mi.map_or(0.0, |m| m.hi)),
                },
                median: r6(median(&v)),
                min: r6(v.iter().copied().fold(f64::INFINITY, f64::min)),
                max: r6(v.iter().copied().fold(f64::NEG_INFINITY, f64::max)),
            }
        })
        .collect()
}

/// The claim comparisons of a run (every method against its baseline on every claim), with
/// Holm's correction over all of them.
pub fn claim_comparisons(r: &SuiteResult) -> Vec<ClaimComparison> {
    let show = shows_qref(r);
    let mut out = vec![];
    for (i, j) in pairs_of_cells(r) {
        let (m, b) = (&r.cells[i], &r.cells[j]);
        for cl in &CLAIMS {
            let pairs: Vec<(f64, f64)> = m
                .trials
                .iter()
                .zip(&b.trials)
                .filter_map(|(tm, tb)| Some(((cl.value)(tm)?, (cl.value)(tb)?)))
                .collect();
            let d: Vec<f64> = pairs.iter().map(|(x, y)| x - y).collect();
            let n = pairs.len().max(1) as f64;
            let w = stats::wilcoxon_signed_rank(&d);
            let di = stats::mean_t_interval(&d, 0.95);
            out.push(ClaimComparison {
                modality: m.modality.name().to_string(),
                method: m.controller.name().to_string(),
                baseline: b.controller.name().to_string(),
                method_qref: m.qref.map(|q| q.name().to_string()),
                baseline_qref: b.qref.map(|q| q.name().to_string()),
                method_title: cell_title(
                    m.controller.name(),
                    m.modality.name(),
                    m.qref.map(|q| q.name()),
                    show,
                ),
                baseline_title: cell_title(
                    b.controller.name(),
                    b.modality.name(),
                    b.qref.map(|q| q.name()),
                    show,
                ),
                claim: cl.name.to_string(),
                unit: cl.unit.to_string(),
                lower_is_better: cl.lower_is_better,
                pairs: pairs.len(),
                method_mean: r6(pairs.iter().map(|p| p.0).sum::<f64>() / n),
                baseline_mean: r6(pairs.iter().map(|p| p.1).sum::<f64>() / n),
                difference_mean: r6(di.map_or(0.0, |x| x.mean)),
                difference_ci95: Interval {
                    lo: r6(di.map_or(0.0, |x| x.lo)),
                    hi: r6(di.map_or(0.0, |x| x.hi)),
                },
                difference_median: r6(median(&d)),
                wilcoxon_n: w.n,
                wilcoxon_w_plus: w.w_plus,
                wilcoxon_p: round_p(w.p),
                wilcoxon_exact: w.exact,
                wilcoxon_p_holm: 1.0,
                significant: false,
                significant_uncorrected: w.p <= ALPHA,
                favours: "none".to_string(),
            });
        }
    }
    let ps: Vec<f64> = out.iter().map(|c| c.wilcoxon_p).collect();
    for (c, adj) in out.iter_mut().zip(stats::holm(&ps)) {
        c.wilcoxon_p_holm = round_p(adj);
        c.significant = adj <= ALPHA;
        if c.significant {
            // W⁺ above its null mean: the method's values tend to be the larger ones.
            let method_larger =
                c.wilcoxon_w_plus > (c.wilcoxon_n * (c.wilcoxon_n + 1)) as f64 / 4.0;
            c.favours = if method_larger != c.lower_is_better {
                "method"
            } else {
                "baseline"
            }
            .to_string();
        }
    }
    out
}

fn spread(per_seed: &[SeedSummary]) -> Vec<Spread> {
    let Some(first) = per_seed.first() else {
        return vec![];
    };
    let mut out = vec![];
    for (ci, c) in first.results.iter().enumerate() {
        let names: Vec<String> = c
            .subtasks
            .iter()
            .map(|s| s.name.clone())
            .chain(std::iter::once("overall".to_string()))
            .collect();
        for (k, name) in names.into_iter().enumerate() {
            let rates: Vec<f64> = per_seed
                .iter()
                .filter_map(|s| s.results.get(ci))
                .map(|cs| cs.subtasks.get(k).map_or(cs.overall.rate, |st| st.rate))
                .collect();
            let ms = MeanStd::of(&rates);
            out.push(Spread {
                modality: c.modality.clone(),
                controller: c.controller.clone(),
                qref: c.qref.clone(),
                subtask: name,
                rate_mean: ms.mean.unwrap_or(0.0),
                rate_std: ms.std.unwrap_or(0.0),
                rate_min: rates.iter().copied().fold(f64::INFINITY, f64::min),
                rate_max: rates.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            });
        }
    }
    out
}

/// The summary of a run (the JSON form): all seeds pooled, and per seed with the spread across
/// seeds when the run has more than one.
pub fn summarize(r: &SuiteResult) -> Summary {
    let per_seed: Vec<SeedSummary> = if r.seeds.len() > 1 {
        r.seeds
            .iter()
            .filter_map(|&s| r.of_seed(s))
            .map(|rs| SeedSummary {
                seed: rs.seed,
                trials: rs.trials,
                results: rs
                    .cells
                    .iter()
                    .map(|c| summarize_cell(c, &rs.subtasks, shows_qref(&rs)))
                    .collect(),
                comparisons: comparisons(&rs),
            })
            .collect()
    } else {
        vec![]
    };
    Summary {
        trials: r.trials,
        seed: r.seed,
        seeds: r.seeds.clone(),
        alpha: ALPHA,
        correction: "holm".to_string(),
        results: r
            .cells
            .iter()
            .map(|c| summarize_cell(c, &r.subtasks, shows_qref(r)))
            .collect(),
        comparisons: comparisons(r),
        claim_comparisons: claim_comparisons(r),
        spread: spread(&per_seed),
        task_qref: r
            .task_qref
            .iter()
            .map(|(seed, q)| TaskQrefSummary {
                seed: *seed,
                subtask: q.task.name().to_string(),
                pairs: q.file.pairs.len(),
                recording_s: r6(q.sim_s),
                names: q.file.pairs.iter().map(|p| p.name.clone()).collect(),
            })
            .collect(),
        per_seed,
        stopped: r.stopped.clone(),
    }
}

fn method_name(c: &CellSummary) -> String {
    c.title.clone()
}

fn fmt_time(t: &MeanStd) -> String {
    match (t.mean, t.std) {
        (Some(m), Some(s)) => format!("{m:.1} ± {s:.1}"),
        _ => "–".into(),
    }
}

/// The Markdown table in the shape of the paper's Table I, followed by the metrics table.
pub fn markdown(s: &Summary, subtasks: &[Subtask]) -> String {
    let mut out = String::new();
    if let Some(why) = &s.stopped {
        let _ = writeln!(
            out,
            "**Stopped early** ({why}): the table covers the trials that finished in every cell.\n"
        );
    }
    let _ = writeln!(
        out,
        "Completion time (s, simulated, mean ± std over successful trials) and successes per subtask and overall with their 95 % Wilson intervals ({} trials per method, {}).\n",
        s.trials,
        seeds_text(&s.seeds)
    );
    qref_markdown(&mut out, s);
    let mut head = String::from("| Method |");
    let mut sep = String::from("|---|");
    for t in subtasks {
        let _ = write!(head, " {} Time (s) | Succ |", t.title());
        sep.push_str("---:|---:|");
    }
    head.push_str(" Overall Time (s) | Succ |");
    sep.push_str("---:|---:|");
    let _ = writeln!(out, "{head}\n{sep}");
    let cols = 2 * subtasks.len() + 3;
    for (modality, title) in [
        ("vr", "VR-based Methods"),
        ("lf", "Leader–Follower Methods"),
    ] {
        let rows: Vec<_> = s
            .results
            .iter()
            .filter(|c| c.modality == modality)
            .collect();
        if rows.is_empty() {
            continue;
        }
        let _ = writeln!(out, "| *{title}* |{}", " |".repeat(cols - 1));
        for c in rows {
            let mut line = format!("| *{}* |", method_name(c));
            for st in &c.subtasks {
                let _ = write!(
                    line,
                    " {} | {} |",
                    fmt_time(&st.time_s),
                    fmt_succ(st.successes, st.trials, &st.ci95)
                );
            }
            let _ = write!(
                line,
                " {} | {} |",
                fmt_time(&c.overall.time_s),
                fmt_succ(c.overall.successes, c.overall.trials, &c.overall.ci95)
            );
            let _ = writeln!(out, "{line}");
        }
    }
    comparisons_markdown(&mut out, &s.comparisons, s.alpha, "");
    if !s.per_seed.is_empty() {
        per_seed_markdown(&mut out, s);
    }
    let _ = writeln!(
        out,
        "\n| Method | Tracking err mean (mm) | max (mm) | Jerk RMS (m/s³) | IK residual mean | min manipulability | min inter-arm dist (mm) | stalled (s/subtask) | failures |\n|---|---:|---:|---:|---:|---:|---:|---:|---|"
    );
    for c in &s.results {
        let m = &c.metrics;
        let mut fails: BTreeMap<&str, usize> = BTreeMap::new();
        for st in &c.subtasks {
            for (k, v) in &st.failures {
                *fails.entry(k.as_str()).or_insert(0) += v;
            }
        }
        let f = fails
            .iter()
            .map(|(k, v)| format!("{k}: {v}"))
            .collect::<Vec<_>>()
            .join(", ");
        let _ = writeln!(
            out,
            "| {} | {:.2} | {:.1} | {:.2} | {:.2e} | {:.4} | {:.0} | {:.2} | {} |",
            method_name(c),
            m.tracking_error_mean_m * 1e3,
            m.tracking_error_max_m * 1e3,
            m.jerk_rms_m_s3,
            m.ik_residual_mean,
            m.min_manipulability,
            m.min_inter_arm_distance_m * 1e3,
            m.stalled_s_mean,
            if f.is_empty() { "none".into() } else { f }
        );
    }
    claims_markdown(&mut out, s);
    out
}

/// The claims per cell (mean and 95 % t interval per trial of the routine) and their paired
/// comparisons.
fn claims_markdown(out: &mut String, s: &Summary) {
    if s.results.is_empty() {
        return;
    }
    let _ = writeln!(
        out,
        "\nThe paper's other claims, per trial of the routine (all its subtasks): mean (95 % t interval). Jerk: RMS of the tool's third derivative at 25 Hz; stalled: time an engaged arm was > 1 cm from its target and moving < 5 mm/s; joint-limit and inter-arm: the closest approach in the trial; overshoot: the largest, over the trial's large-error events (the tool > {:.0} cm from its target), of how far the tool ran past the target along the error's direction within {:.0} s (0 without an event); clamps: joint-ticks the safety layer clamped.\n",
        crate::overshoot::ONSET_M * 100.0,
        crate::overshoot::WINDOW_S
    );
    let mut head = String::from("| Method |");
    let mut sep = String::from("|---|");
    for cl in &CLAIMS {
        if cl.table_unit.is_empty() {
            let _ = write!(head, " {} |", cl.title);
        } else {
            let _ = write!(head, " {} ({}) |", cl.title, cl.table_unit);
        }
        sep.push_str("---:|");
    }
    let _ = writeln!(out, "{head}\n{sep}");
    for c in &s.results {
        let mut line = format!("| {} |", method_name(c));
        for (cl, v) in CLAIMS.iter().zip(&c.claims) {
            let k = cl.table_scale;
            let _ = write!(
                line,
                " {} ({}–{}) |",
                fmt_num(v.mean * k),
                fmt_num(v.ci95.lo * k),
                fmt_num(v.ci95.hi * k)
            );
        }
        let _ = writeln!(out, "{line}");
    }
    if s.claim_comparisons.is_empty() {
        return;
    }
    let _ = writeln!(
        out,
        "\nClaims, method − baseline on the paired trials: mean difference (95 % paired-t interval); Wilcoxon signed-rank test (two-sided, zero differences dropped); *significant* = Holm-adjusted p ≤ {} over the {} claim comparisons; *favours*: the side the paper's direction prefers.\n",
        s.alpha,
        s.claim_comparisons.len()
    );
    let _ = writeln!(
        out,
        "| Comparison | Claim | Method | Baseline | Δ mean (95 % CI) | Wilcoxon n | p | Holm p | significant |\n|---|---|---:|---:|---:|---:|---:|---:|---|"
    );
    for c in &s.claim_comparisons {
        let Some(cl) = CLAIMS.iter().find(|cl| cl.name == c.claim) else {
            continue;
        };
        let k = cl.table_scale;
        let unit = if cl.table_unit.is_empty() {
            String::new()
        } else {
            format!(" {}", cl.table_unit)
        };
        let sig = if c.significant {
            format!("**yes**, favours {}", c.favours)
        } else if c.significant_uncorrected {
            "no (yes uncorrected)".to_string()
        } else {
            "no".to_string()
        };
        let _ = writeln!(
            out,
            "| {} vs {} | {} | {}{unit} | {}{unit} | {} ({} to {}) | {} | {} | {} | {} |",
            c.method_title,
            c.baseline_title,
            cl.title,
            fmt_num(c.method_mean * k),
            fmt_num(c.baseline_mean * k),
            fmt_signed(c.difference_mean * k),
            fmt_signed(c.difference_ci95.lo * k),
            fmt_signed(c.difference_ci95.hi * k),
            c.wilcoxon_n,
            fmt_p(c.wilcoxon_p),
            fmt_p(c.wilcoxon_p_holm),
            sig
        );
    }
}

/// A measured value to three significant digits (at least one decimal below 100).
fn fmt_num(x: f64) -> String {
    let a = x.abs();
    if a >= 100.0 || a == 0.0 {
        format!("{x:.0}")
    } else if a >= 10.0 {
        format!("{x:.1}")
    } else if a >= 1.0 {
        format!("{x:.2}")
    } else {
        format!("{x:.3}")
    }
}

fn fmt_signed(x: f64) -> String {
    let s = fmt_num(x);
    if x > 0.0 { format!("+{s}") } else { s }
}

/// Which `Q_ref` sets the UniBiDex rows used, and the recorded per-task sets (nothing for a run
/// with the global set only).
fn qref_markdown(out: &mut String, s: &Summary) {
    let has = |v: &str| s.results.iter().any(|c| c.qref.as_deref() == Some(v));
    let (task, global) = (has("task"), has("global"));
    if !task {
        return;
    }
    let what = "each task's own Q_ref set, recorded by the simulated operator with the leader arms before the task's trials";
    if global {
        let _ = writeln!(
            out,
            "UniBiDex rows with *task Q_ref* use {what}; with *global Q_ref* the shipped set (`config/qref-xarm7-bimanual.toml`) for every task. The baselines use no Q_ref.\n"
        );
    } else {
        let _ = writeln!(
            out,
            "UniBiDex uses {what} (`--qref global`: the shipped set for every task).\n"
        );
    }
    let mut by_task: BTreeMap<&str, (usize, usize, f64)> = BTreeMap::new();
    for q in &s.task_qref {
        let e = by_task.entry(q.subtask.as_str()).or_insert((0, 0, 0.0));
        e.0 += 1;
        e.1 += q.pairs;
        e.2 += q.recording_s;
    }
    if by_task.is_empty() {
        return;
    }
    let order: Vec<&str> = Subtask::ALL.iter().map(|t| t.name()).collect();
    let parts: Vec<String> = order
        .iter()
        .filter_map(|t| by_task.get(t).map(|v| (t, v)))
        .map(|(t, &(n, pairs, secs))| {
            let nf = n.max(1) as f64;
            format!(
                "{} {:.0} pairs in {:.1} s",
                subtask_title(t),
                pairs as f64 / nf,
                secs / nf
            )
        })
        .collect();
    let _ = writeln!(
        out,
        "Recorded Q_ref per task (simulated time of the recording{}): {}.\n",
        if s.seeds.len() > 1 {
            ", mean over the suite seeds"
        } else {
            ""
        },
        parts.join("; ")
    );
}

fn seeds_text(seeds: &[u64]) -> String {
    match seeds {
        [s] => format!("seed {s}"),
        [a, .., b] if seeds.windows(2).all(|w| w[1] == w[0] + 1) => {
            format!("suite seeds {a}..{b} pooled")
        }
        _ => format!(
            "suite seeds {} pooled",
            seeds
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

fn fmt_succ(k: usize, n: usize, ci: &Interval) -> String {
    format!("{k}/{n} ({:.0}–{:.0} %)", ci.lo * 100.0, ci.hi * 100.0)
}

fn fmt_p(p: f64) -> String {
    if p >= 0.001 {
        format!("{p:.3}")
    } else {
        format!("{p:.1e}")
    }
}

fn subtask_title(name: &str) -> String {
    Subtask::ALL
        .iter()
        .find(|t| t.name() == name)
        .map_or_else(|| "Overall".to_string(), |t| t.title().to_string())
}

fn controller_title(name: &str, modality: &str) -> String {
    match (name, modality) {
        ("unibidex", "vr") => "UniBiDex (VR)".into(),
        ("unibidex", "lf") => "UniBiDex (LF)".into(),
        ("naive-vr", _) => "Naive VR".into(),
        ("naive-lf", _) => "Naive LF".into(),
        (c, m) => format!("{c} ({m})"),
    }
}

/// The comparisons table: each difference with its paired counts, the exact McNemar p-value
/// (raw and Holm-adjusted), Fisher's p-value, significance and power.
fn comparisons_markdown(out: &mut String, cs: &[Comparison], alpha: f64, indent: &str) {
    if cs.is_empty() {
        return;
    }
    let _ = writeln!(
        out,
        "\n{indent}Differences, method − baseline, on the paired trials (both controllers meet the same trial seeds). Primary test: exact McNemar on the discordant pairs; *significant* = Holm-adjusted p ≤ {alpha} over the {} comparisons of this table; Fisher's exact (unpaired) for reference. Power: of the exact McNemar test at these trials if the true discordance rates were the observed ones.\n",
        cs.len()
    );
    let _ = writeln!(
        out,
        "{indent}| Comparison | Subtask | Method | Baseline | Δ (pp) | both / only method / only baseline / neither | McNemar p | Holm p | Fisher p | significant | power | trials for 80 % power |\n{indent}|---|---|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|"
    );
    for c in cs {
        let sig = if c.significant {
            "**yes**"
        } else if c.significant_uncorrected {
            "no (yes uncorrected)"
        } else {
            "no"
        };
        let need = c
            .trials_for_80pct_power
            .map_or_else(|| "–".to_string(), |n| n.to_string());
        let _ = writeln!(
            out,
            "{indent}| {} vs {} | {} | {}/{} | {}/{} | {:+.1} | {} / {} / {} / {} | {} | {} | {} | {} | {:.2} | {} |",
            c.method_title,
            c.baseline_title,
            subtask_title(&c.subtask),
            c.method_successes,
            c.trials,
            c.baseline_successes,
            c.trials,
            c.difference * 100.0,
            c.both,
            c.method_only,
            c.baseline_only,
            c.neither,
            fmt_p(c.mcnemar_p),
            fmt_p(c.mcnemar_p_holm),
            fmt_p(c.fisher_p),
            sig,
            c.power,
            need
        );
    }
}

/// Per suite seed: each cell's overall successes and each overall difference's p-value, then the
/// spread of the overall rates across the seeds.
fn per_seed_markdown(out: &mut String, s: &Summary) {
    let Some(first) = s.per_seed.first() else {
        return;
    };
    let _ = writeln!(
        out,
        "\nOverall successes per suite seed (the overall differences tested within each seed, exact McNemar p, uncorrected):\n"
    );
    let mut head = String::from("| Seed |");
    let mut sep = String::from("|---:|");
    for c in &first.results {
        let _ = write!(head, " {} |", method_name(c));
        sep.push_str("---:|");
    }
    let overall: Vec<&Comparison> = first
        .comparisons
        .iter()
        .filter(|c| c.subtask == "overall")
        .collect();
    for c in &overall {
        let vs = if c.baseline_qref.is_some() {
            format!(" vs {}", c.baseline_title)
        } else {
            String::new()
        };
        let _ = write!(head, " Δ {}{vs} (p) |", c.method_title);
        sep.push_str("---:|");
    }
    let _ = writeln!(out, "{head}\n{sep}");
    for ps in &s.per_seed {
        let mut line = format!("| {} |", ps.seed);
        for c in &ps.results {
            let _ = write!(line, " {}/{} |", c.overall.successes, c.overall.trials);
        }
        for c in ps.comparisons.iter().filter(|c| c.subtask == "overall") {
            let _ = write!(
                line,
                " {:+.1} pp ({}) |",
                c.difference * 100.0,
                fmt_p(c.mcnemar_p)
            );
        }
        let _ = writeln!(out, "{line}");
    }
    let mut line = String::from("| mean ± std (min–max), % |");
    for c in &first.results {
        if let Some(sp) = s.spread.iter().find(|x| {
            x.modality == c.modality
                && x.controller == c.controller
                && x.qref == c.qref
                && x.subtask == "overall"
        }) {
            let _ = write!(
                line,
                " {:.1} ± {:.1} ({:.0}–{:.0}) |",
                sp.rate_mean * 100.0,
                sp.rate_std * 100.0,
                sp.rate_min * 100.0,
                sp.rate_max * 100.0
            );
        }
    }
    for c in &overall {
        let ds: Vec<f64> = s
            .per_seed
            .iter()
            .flat_map(|ps| {
                ps.comparisons
                    .iter()
                    .filter(|x| {
                        x.subtask == "overall"
                            && x.method_title == c.method_title
                            && x.baseline_title == c.baseline_title
                    })
                    .map(|x| x.difference * 100.0)
            })
            .collect();
        let ms = MeanStd::of(&ds);
        let _ = write!(
            line,
            " {:+.1} ± {:.1} pp |",
            ms.mean.unwrap_or(0.0),
            ms.std.unwrap_or(0.0)
        );
    }
    let _ = writeln!(out, "{line}");
}

const COLORS: [&str; 6] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
];

fn svg_open(w: f64, h: f64, title: &str) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{}\" y=\"20\" text-anchor=\"middle\" font-size=\"15\">{}</text>\n",
        w / 2.0,
        xml(title)
    )
}

fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

fn legend(out: &mut String, names: &[String], x: f64, y: f64) {
    for (i, n) in names.iter().enumerate() {
        let yy = y + i as f64 * 16.0;
        let _ = writeln!(
            out,
            "<rect x=\"{x}\" y=\"{}\" width=\"12\" height=\"12\" fill=\"{}\"/><text x=\"{}\" y=\"{}\">{}</text>",
            yy - 10.0,
            COLORS[i % COLORS.len()],
            x + 16.0,
            yy,
            xml(n)
        );
    }
}

/// Grouped bars: successes per subtask (and overall) per method, with their 95 % Wilson
/// intervals as whiskers.
pub fn success_svg(s: &Summary, subtasks: &[Subtask]) -> String {
    let (w, h) = (900.0, 420.0);
    let (x0, y0, pw, ph) = (60.0, 40.0, 680.0, 320.0);
    let mut out = svg_open(w, h, "Successes per subtask");
    let groups: Vec<String> = subtasks
        .iter()
        .map(|t| t.title().to_string())
        .chain(std::iter::once("Overall".to_string()))
        .collect();
    let n = s.trials.max(1) as f64;
    let _ = writeln!(
        out,
        "<line x1=\"{x0}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/><line x1=\"{x0}\" y1=\"{y0}\" x2=\"{x0}\" y2=\"{}\" stroke=\"black\"/>",
        y0 + ph,
        x0 + pw,
        y0 + ph,
        y0 + ph
    );
    for k in 0..=4 {
        let v = n * k as f64 / 4.0;
        let y = y0 + ph - ph * k as f64 / 4.0;
        let _ = writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{v:.0}</text><line x1=\"{x0}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#ddd\"/>",
            x0 - 5.0,
            y + 4.0,
            x0 + pw
        );
    }
    let gw = pw / groups.len() as f64;
    let cells = s.results.len().max(1) as f64;
    let bw = gw * 0.8 / cells;
    for (g, name) in groups.iter().enumerate() {
        for (ci, c) in s.results.iter().enumerate() {
            let (k, iv) = if g < c.subtasks.len() {
                (c.subtasks[g].successes, c.subtasks[g].ci95)
            } else {
                (c.overall.successes, c.overall.ci95)
            };
            let k = k as f64;
            let bh = ph * k / n;
            let x = x0 + g as f64 * gw + gw * 0.1 + ci as f64 * bw;
            let _ = writeln!(
                out,
                "<rect x=\"{x:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{bh:.1}\" fill=\"{}\"><title>{}: {k}</title></rect>",
                y0 + ph - bh,
                bw * 0.95,
                COLORS[ci % COLORS.len()],
                xml(&method_name(c))
            );
            // The 95 % Wilson interval as a whisker.
            let xm = x + bw * 0.475;
            let _ = writeln!(
                out,
                "<line x1=\"{xm:.1}\" y1=\"{:.1}\" x2=\"{xm:.1}\" y2=\"{:.1}\" stroke=\"black\" stroke-width=\"1\"/>",
                y0 + ph - ph * iv.lo,
                y0 + ph - ph * iv.hi
            );
        }
        let _ = writeln!(
            out,
            "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\" font-size=\"11\">{}</text>",
            x0 + (g as f64 + 0.5) * gw,
            y0 + ph + 18.0,
            xml(name)
        );
    }
    let names: Vec<String> = s.results.iter().map(method_name).collect();
    legend(&mut out, &names, x0 + pw + 20.0, y0 + 20.0);
    out.push_str("</svg>\n");
    out
}

/// Completion times of successful trials per subtask and method (one dot per trial, mean bar).
pub fn times_svg(r: &SuiteResult) -> String {
    let (w, h) = (900.0, 420.0);
    let (x0, y0, pw, ph) = (60.0, 40.0, 680.0, 320.0);
    let mut out = svg_open(w, h, "Completion time of successful trials (s)");
    let mut tmax: f64 = 1.0;
    for c in &r.cells {
        for t in &c.trials {
            for o in &t.subtasks {
                if o.success {
                    tmax = tmax.max(o.time_s);
                }
            }
        }
    }
    let tmax = (tmax / 5.0).ceil() * 5.0;
    let _ = writeln!(
        out,
        "<line x1=\"{x0}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/><line x1=\"{x0}\" y1=\"{y0}\" x2=\"{x0}\" y2=\"{}\" stroke=\"black\"/>",
        y0 + ph,
        x0 + pw,
        y0 + ph,
        y0 + ph
    );
    for k in 0..=5 {
        let v = tmax * k as f64 / 5.0;
        let y = y0 + ph - ph * k as f64 / 5.0;
        let _ = writeln!(
            out,
            "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{v:.0}</text><line x1=\"{x0}\" y1=\"{y}\" x2=\"{}\" y2=\"{y}\" stroke=\"#ddd\"/>",
            x0 - 5.0,
            y + 4.0,
            x0 + pw
        );
    }
    let gw = pw / r.subtasks.len().max(1) as f64;
    let cells = r.cells.len().max(1) as f64;
    let bw = gw * 0.8 / cells;
    for (g, t) in r.subtasks.iter().enumerate() {
        for (ci, c) in r.cells.iter().enumerate() {
            let xc = x0 + g as f64 * gw + gw * 0.1 + (ci as f64 + 0.5) * bw;
            let times: Vec<f64> = c
                .trials
                .iter()
                .filter_map(|tr| tr.subtasks.get(g))
                .filter(|o| o.success)
                .map(|o| o.time_s)
                .collect();
            for (k, tv) in times.iter().enumerate() {
                let jitter = ((k * 37 % 11) as f64 / 10.0 - 0.5) * bw * 0.5;
                let _ = writeln!(
                    out,
                    "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"2.5\" fill=\"{}\" fill-opacity=\"0.6\"/>",
                    xc + jitter,
                    y0 + ph - ph * tv / tmax,
                    COLORS[ci % COLORS.len()]
                );
            }
            if let Some(m) = MeanStd::of(&times).mean {
                let y = y0 + ph - ph * m / tmax;
                let _ = writeln!(
                    out,
                    "<line x1=\"{:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"black\" stroke-width=\"2\"/>",
                    xc - bw * 0.4,
                    xc + bw * 0.4
                );
            }
        }
        let _ = writeln!(
            out,
            "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\" font-size=\"11\">{}</text>",
            x0 + (g as f64 + 0.5) * gw,
            y0 + ph + 18.0,
            xml(t.title())
        );
    }
    let names: Vec<String> = r
        .cells
        .iter()
        .map(|c| method_name(&summarize_cell(c, &r.subtasks, shows_qref(r))))
        .collect();
    legend(&mut out, &names, x0 + pw + 20.0, y0 + 20.0);
    out.push_str("</svg>\n");
    out
}

fn polyline(points: &[(f64, f64)], color: &str) -> String {
    let mut s = String::from("<polyline fill=\"none\" stroke-width=\"1.2\" stroke=\"");
    s.push_str(color);
    s.push_str("\" points=\"");
    for (x, y) in points {
        let _ = write!(s, "{x:.1},{y:.1} ");
    }
    s.push_str("\"/>\n");
    s
}

/// Tracking error and manipulability traces of trial 0 of a cell (all subtasks in sequence).
pub fn trace_svg(c: &CellResult) -> String {
    let (w, h) = (900.0, 520.0);
    let title = format!(
        "Trial 0, {} / {}: tracking error (mm) and manipulability",
        c.modality.name(),
        c.controller.name()
    );
    let mut out = svg_open(w, h, &title);
    let mut pts: Vec<TracePoint> = Vec::new();
    let mut bounds: Vec<(f64, &str)> = Vec::new();
    let mut t_off = 0.0;
    if let Some(tr) = c.trials.first() {
        for o in &tr.subtasks {
            bounds.push((t_off, o.subtask.name()));
            for p in &o.trace {
                pts.push(TracePoint {
                    t: p.t + t_off,
                    ..*p
                });
            }
            t_off += o.trace.last().map_or(0.0, |p| p.t);
        }
    }
    let tmax = t_off.max(1.0);
    let panels = [
        ("tracking error (mm)", 0usize, 40.0),
        ("manipulability", 1usize, 290.0),
    ];
    let (x0, pw, ph) = (70.0, 780.0, 190.0);
    for (label, kind, y0) in panels {
        let vals = |p: &TracePoint, a: usize| {
            if kind == 0 {
                p.tracking_m[a] * 1e3
            } else {
                p.manipulability[a]
            }
        };
        let vmax = pts
            .iter()
            .flat_map(|p| [vals(p, 0), vals(p, 1)])
            .filter(|v| v.is_finite())
            .fold(1e-6, f64::max);
        let _ = writeln!(
            out,
            "<rect x=\"{x0}\" y=\"{y0}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"black\"/><text x=\"{}\" y=\"{}\" font-size=\"11\">{}</text><text x=\"{}\" y=\"{}\" text-anchor=\"end\">{vmax:.3}</text><text x=\"{}\" y=\"{}\" text-anchor=\"end\">0</text>",
            x0 + 5.0,
            y0 + 14.0,
            xml(label),
            x0 - 4.0,
            y0 + 10.0,
            x0 - 4.0,
            y0 + ph
        );
        for (bt, name) in &bounds {
            let x = x0 + pw * bt / tmax;
            let _ = writeln!(
                out,
                "<line x1=\"{x:.1}\" y1=\"{y0}\" x2=\"{x:.1}\" y2=\"{}\" stroke=\"#bbb\" stroke-dasharray=\"4 3\"/><text x=\"{:.1}\" y=\"{}\" font-size=\"9\" fill=\"#666\">{}</text>",
                y0 + ph,
                x + 3.0,
                y0 + ph - 4.0,
                xml(name)
            );
        }
        for (a, color) in COLORS.iter().enumerate().take(2) {
            let line: Vec<(f64, f64)> = pts
                .iter()
                .map(|p| {
                    let v = vals(p, a);
                    let v = if v.is_finite() { v } else { 0.0 };
                    (
                        x0 + pw * p.t / tmax,
                        y0 + ph - ph * (v / vmax).clamp(0.0, 1.0),
                    )
                })
                .collect();
            out.push_str(&polyline(&line, color));
        }
    }
    legend(
        &mut out,
        &["left arm".to_string(), "right arm".to_string()],
        x0,
        h - 20.0,
    );
    let _ = writeln!(
        out,
        "<text x=\"{}\" y=\"{}\" text-anchor=\"end\">simulated time (s), 0 … {tmax:.1}</text>",
        x0 + pw,
        h - 10.0
    );
    out.push_str("</svg>\n");
    out
}

fn write(dir: &Path, name: &str, text: &str) -> Result<(), EvalError> {
    let p = dir.join(name);
    std::fs::write(&p, text).map_err(|source| EvalError::Io {
        what: format!("writing {}", p.display()),
        source,
    })
}

/// Writes the report folder: `table.md`, `summary.json`, `success.svg`, `times.svg`,
/// `trace-<modality>-<controller>.svg`, `index.html`.
pub fn write_report(dir: &Path, r: &SuiteResult) -> Result<Vec<String>, EvalError> {
    std::fs::create_dir_all(dir).map_err(|source| EvalError::Io {
        what: format!("creating {}", dir.display()),
        source,
    })?;
    let s = summarize(r);
    let mut files = vec![];
    let md = markdown(&s, &r.subtasks);
    write(dir, "table.md", &md)?;
    files.push("table.md".to_string());
    let json = serde_json::to_string_pretty(&s).map_err(|e| EvalError::Io {
        what: "serializing the summary".into(),
        source: std::io::Error::other(e),
    })?;
    write(dir, "summary.json", &json)?;
    files.push("summary.json".to_string());
    write(dir, "success.svg", &success_svg(&s, &r.subtasks))?;
    files.push("success.svg".to_string());
    write(dir, "times.svg", &times_svg(r))?;
    files.push("times.svg".to_string());
    let show = shows_qref(r);
    for c in &r.cells {
        let name = match c.qref {
            Some(q) if show => format!(
                "trace-{}-{}-{}-qref.svg",
                c.modality.name(),
                c.controller.name(),
                q.name()
            ),
            _ => format!("trace-{}-{}.svg", c.modality.name(), c.controller.name()),
        };
        write(dir, &name, &trace_svg(c))?;
        files.push(name);
    }
    // The recorded per-task sets, in the file format `unibidex calibrate` writes (a config's
    // `qref = "…"` loads them).
    for (seed, q) in &r.task_qref {
        let name = format!("qref-{}-seed{seed}.toml", q.task.name());
        write(dir, &name, &q.toml(*seed)?)?;
        files.push(name);
    }
    let mut html = String::from(
        "<!doctype html><meta charset=\"utf-8\"><title>unibidex eval</title><body style=\"font-family:sans-serif\"><h1>unibidex eval</h1><pre>",
    );
    html.push_str(&xml(&md));
    html.push_str("</pre>");
    for f in files.iter().filter(|f| f.ends_with(".svg")) {
        let _ = write!(html, "<p><img src=\"{f}\" alt=\"{f}\"></p>");
    }
    html.push_str("</body>\n");
    write(dir, "index.html", &html)?;
    files.push("index.html".to_string());
    Ok(files)
}

/// The failure reasons, for documentation and tests.
pub fn failure_names() -> Vec<&'static str> {
    [
        Failure::Timeout,
        Failure::JointLimit,
        Failure::InterArmContact,
        Failure::Watchdog,
        Failure::DroppedItem,
        Failure::Misplaced,
    ]
    .iter()
    .map(|f| f.name())
    .collect()
}
