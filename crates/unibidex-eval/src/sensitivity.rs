//! Sensitivity of the comparison to the simulated operator: the same cells for slower and faster
//! operators and for smaller and larger leader calibration offsets, one parameter at a time
//! around the defaults, so a reader sees where the method's advantage comes from and where it
//! vanishes.
//!
//! - Operator speed `S` ([`crate::operator::OperatorParams::scaled`]): the peak hand speed range
//!   (0.5–1.5 m/s by default, people's reaching speeds) times `S`, the Fitts'-law durations
//!   (0.12 s + 0.10 s/bit) divided by `S`; the reaction delay (a perceptual constant), noise,
//!   tremor and the clutch stay. The sweep spans a careful operator at half speed to a hurried one
//!   at twice (peak hand speeds up to 3 m/s, beyond the robot's 1 m/s tool speed limit).
//! - Leader calibration offset scale `K`: the per-trial leader joint offsets, uniform in ±3° by
//!   default (a GELLO's servo horns matched to a reference pose by eye), times `K`: from a
//!   perfectly calibrated leader (0) to ±9° (3, a badly calibrated or worn leader). The offsets
//!   only act on the leader-arm cells (and on the per-task Q_ref sets, which are recorded with
//!   the leader arms); the calibration points run the leader-arm cells only.
//!
//! The points are fixed before any run and are not chosen from results.

use crate::EvalError;
use crate::suite::{SuiteOptions, SuiteResult, run_suite_until};
use serde::Serialize;
use unibidex_core::Modality;

/// One point of the sweep.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SweepPoint {
    /// Operator speed scale `S`.
    pub operator_speed: f64,
    /// Leader calibration offset scale `K`.
    pub calib_offset_scale: f64,
    /// Whether only the leader-arm cells run (the calibration points).
    pub lf_only: bool,
}

/// The default sweep: the speed points (all cells), then the calibration points (leader-arm
/// cells); `(1, 1)`, the default operator, is the first speed point's neighbour and runs once.
pub fn default_sweep() -> Vec<SweepPoint> {
    let speed = [0.5, 0.75, 1.0, 1.5, 2.0].map(|s| SweepPoint {
        operator_speed: s,
        calib_offset_scale: 1.0,
        lf_only: false,
    });
    let calib = [0.0, 0.5, 2.0, 3.0].map(|k| SweepPoint {
        operator_speed: 1.0,
        calib_offset_scale: k,
        lf_only: true,
    });
    speed.into_iter().chain(calib).collect()
}

/// The suite options of one point: `base` with the operator scaled (and the leader-arm cells
/// only, for a calibration point).
pub fn point_options(base: &SuiteOptions, p: &SweepPoint) -> SuiteOptions {
    let mut o = base.clone();
    o.trial.operator = base
        .trial
        .operator
        .scaled(p.operator_speed, p.calib_offset_scale);
    if p.lf_only {
        o.cells.retain(|c| c.0 == Modality::Lf);
    }
    o
}

/// Runs every point of `points` with `base`'s trials and seed; `progress(point, done, total)`
/// after each finished trial. A stop ends the sweep after the points that finished
/// ([`EvalError::Interrupted`] when none did).
pub fn run_sweep(
    base: &SuiteOptions,
    points: &[SweepPoint],
    progress: &(dyn Fn(usize, usize, usize) + Sync),
    stop: &(dyn Fn() -> bool + Sync),
) -> Result<Vec<(SweepPoint, SuiteResult)>, EvalError> {
    let mut out = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        if stop() {
            break;
        }
        let opts = point_options(base, p);
        let started = std::time::Instant::now();
        match run_suite_until(&opts, &|d, t| progress(i, d, t), stop) {
            Ok(r) if r.trials == opts.trials => {
                tracing::info!(
                    speed = p.operator_speed,
                    calib = p.calib_offset_scale,
                    wall_s = started.elapsed().as_secs_f64(),
                    "sensitivity point finished"
                );
                out.push((*p, r));
            }
            Ok(_) | Err(EvalError::Interrupted) => break,
            Err(e) => return Err(e),
        }
    }
    if out.is_empty() {
        return Err(EvalError::Interrupted);
    }
    Ok(out)
}

/// One point of a sweep with the summary of its run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointSummary {
    /// The point.
    #[serde(flatten)]
    pub point: SweepPoint,
    /// Its run, as `unibidex eval --json` reports one (Holm within the point).
    pub summary: crate::report::Summary,
}

/// The JSON document of `unibidex eval --sensitivity --json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepSummary {
    /// Trials per cell at each point.
    pub trials: usize,
    /// Suite seed.
    pub seed: u64,
    /// The points, in the order run.
    pub points: Vec<PointSummary>,
}

/// The summary of a sweep.
pub fn summarize_sweep(runs: &[(SweepPoint, SuiteResult)]) -> SweepSummary {
    SweepSummary {
        trials: runs.first().map_or(0, |r| r.1.trials),
        seed: runs.first().map_or(0, |r| r.1.seed),
        points: runs
            .iter()
            .map(|(p, r)| PointSummary {
                point: *p,
                summary: crate::report::summarize(r),
            })
            .collect(),
    }
}

fn fmt_p(p: f64) -> String {
    if p >= 0.001 {
        format!("{p:.3}")
    } else {
        format!("{p:.1e}")
    }
}

/// The Markdown of a sweep: the overall successes and differences per point, then the claims'
/// mean differences per point and modality.
pub fn sweep_markdown(s: &SweepSummary) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "Sensitivity, {} trials per cell at each point, seed {}: operator speed S (peak hand speed 0.5–1.5 m/s × S, Fitts'-law durations ÷ S) and leader calibration offset scale K (±3° × K; leader-arm cells only). Overall successes; Δ = UniBiDex − baseline on the paired trials, exact McNemar p (uncorrected; * = significant after Holm within the point's 12 comparisons).\n",
        s.trials, s.seed
    );
    let _ = writeln!(
        out,
        "| S | K | UniBiDex (VR) | Naive VR | Δ VR (p) | UniBiDex (LF) | Naive LF | Δ LF (p) |\n|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    let cell = |sum: &crate::report::Summary, m: &str, c: &str| {
        sum.results
            .iter()
            .find(|r| r.modality == m && r.controller == c && r.qref.as_deref() != Some("global"))
            .map_or_else(
                || "–".to_string(),
                |r| {
                    format!(
                        "{}/{} ({:.0}–{:.0} %)",
                        r.overall.successes,
                        r.overall.trials,
                        r.overall.ci95.lo * 100.0,
                        r.overall.ci95.hi * 100.0
                    )
                },
            )
    };
    let diff = |sum: &crate::report::Summary, m: &str| {
        sum.comparisons
            .iter()
            .find(|c| c.modality == m && c.subtask == "overall" && c.baseline_qref.is_none())
            .map_or_else(
                || "–".to_string(),
                |c| {
                    format!(
                        "{:+.1} pp ({}{})",
                        c.difference * 100.0,
                        fmt_p(c.mcnemar_p),
                        if c.significant { " *" } else { "" }
                    )
                },
            )
    };
    for p in &s.points {
        let sum = &p.summary;
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            p.point.operator_speed,
            p.point.calib_offset_scale,
            cell(sum, "vr", "unibidex"),
            cell(sum, "vr", "naive-vr"),
            diff(sum, "vr"),
            cell(sum, "lf", "unibidex"),
            cell(sum, "lf", "naive-lf"),
            diff(sum, "lf")
        );
    }
    let _ = writeln!(
        out,
        "\nThe claims at each point: mean difference UniBiDex − baseline per trial of the routine (Wilcoxon signed-rank p; * = significant after Holm within the point).\n"
    );
    let mut head = String::from("| S | K | modality |");
    let mut sep = String::from("|---:|---:|---|");
    for cl in &crate::claims::CLAIMS {
        if cl.table_unit.is_empty() {
            let _ = write!(head, " {} |", cl.title);
        } else {
            let _ = write!(head, " {} ({}) |", cl.title, cl.table_unit);
        }
        sep.push_str("---:|");
    }
    let _ = writeln!(out, "{head}\n{sep}");
    for p in &s.points {
        for m in ["vr", "lf"] {
            let cs: Vec<_> = p
                .summary
                .claim_comparisons
                .iter()
                .filter(|c| c.modality == m && c.baseline_qref.is_none())
                .collect();
            if cs.is_empty() {
                continue;
            }
            let mut line = format!(
                "| {} | {} | {m} |",
                p.point.operator_speed, p.point.calib_offset_scale
            );
            for cl in &crate::claims::CLAIMS {
                match cs.iter().find(|c| c.claim == cl.name) {
                    Some(c) => {
                        let _ = write!(
                            line,
                            " {:+.3} ({}{}) |",
                            c.difference_mean * cl.table_scale,
                            fmt_p(c.wilcoxon_p),
                            if c.significant { " *" } else { "" }
                        );
                    }
                    None => line.push_str(" – |"),
                }
            }
            let _ = writeln!(out, "{line}");
        }
    }
    out
}
