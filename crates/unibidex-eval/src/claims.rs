//! The paper's other claims, measured per trial: smoother tool motion, fewer stalls, wider
//! safety margins (joint limits, the other arm), less overshoot after large Cartesian errors,
//! fewer limit clamps. Each is one number per trial of the routine (all its subtasks); a cell
//! reports their mean with a 95 % Student-t interval, and each controller is compared with its
//! baseline on the paired trials (the same trial seeds) by the Wilcoxon signed-rank test, with
//! the paired-t interval of the mean difference.
//!
//! Why a t interval and not a bootstrap: it needs no resampling seed (the reports stay
//! byte-reproducible), it is checked against scipy exactly, and with the suite's 40–200 trials
//! per cell the mean of a bounded per-trial value is close to normal. Several of these values are
//! skewed, with many zeros (clamp counts, time stalled), so the interval describes the mean only;
//! the comparison rests on the rank-based Wilcoxon test, which assumes no normality.

use crate::suite::TrialResult;
use crate::trial::TrialMetrics;

/// One measured claim.
#[derive(Debug, Clone, Copy)]
pub struct Claim {
    /// Name in the JSON.
    pub name: &'static str,
    /// Column title in the tables.
    pub title: &'static str,
    /// Unit of the JSON values.
    pub unit: &'static str,
    /// Whether a lower value is the better one (the paper's direction).
    pub lower_is_better: bool,
    /// Scale from the JSON unit to the table's unit.
    pub table_scale: f64,
    /// The table's unit.
    pub table_unit: &'static str,
    /// The trial's value (`None`: not measured in this trial).
    pub value: fn(&TrialResult) -> Option<f64>,
}

fn metrics(t: &TrialResult) -> impl Iterator<Item = &TrialMetrics> {
    t.subtasks.iter().map(|o| &o.metrics)
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn jerk_rms(t: &TrialResult) -> Option<f64> {
    let (sq, n) = metrics(t).fold((0.0, 0u64), |(s, n), m| (s + m.jerk_sq_sum, n + m.jerk_n));
    (n > 0).then(|| (sq / n as f64).sqrt())
}

fn stalled(t: &TrialResult) -> Option<f64> {
    finite(metrics(t).map(|m| m.stalled_s).sum())
}

fn limit_margin(t: &TrialResult) -> Option<f64> {
    finite(
        metrics(t)
            .map(|m| m.min_limit_margin_rad)
            .fold(f64::INFINITY, f64::min),
    )
}

fn inter_arm(t: &TrialResult) -> Option<f64> {
    finite(
        metrics(t)
            .map(|m| m.min_inter_arm_m)
            .fold(f64::INFINITY, f64::min),
    )
}

fn overshoot(t: &TrialResult) -> Option<f64> {
    finite(metrics(t).map(|m| m.overshoot_max_m).fold(0.0, f64::max))
}

fn events(t: &TrialResult) -> Option<f64> {
    Some(metrics(t).map(|m| f64::from(m.overshoot_events)).sum())
}

fn position_clamps(t: &TrialResult) -> Option<f64> {
    Some(metrics(t).map(|m| m.position_clamps as f64).sum())
}

fn rate_clamps(t: &TrialResult) -> Option<f64> {
    Some(
        metrics(t)
            .map(|m| (m.velocity_clamps + m.acceleration_clamps) as f64)
            .sum(),
    )
}

/// The claims, in the order of the tables.
pub const CLAIMS: [Claim; 8] = [
    Claim {
        name: "jerk_rms",
        title: "tool jerk RMS",
        unit: "m/s³",
        lower_is_better: true,
        table_scale: 1.0,
        table_unit: "m/s³",
        value: jerk_rms,
    },
    Claim {
        name: "stalled",
        title: "time stalled",
        unit: "s",
        lower_is_better: true,
        table_scale: 1.0,
        table_unit: "s",
        value: stalled,
    },
    Claim {
        name: "joint_limit_margin",
        title: "closest to a joint limit",
        unit: "rad",
        lower_is_better: false,
        table_scale: 180.0 / std::f64::consts::PI,
        table_unit: "°",
        value: limit_margin,
    },
    Claim {
        name: "inter_arm_distance",
        title: "closest to the other arm",
        unit: "m",
        lower_is_better: false,
        table_scale: 1e3,
        table_unit: "mm",
        value: inter_arm,
    },
    Claim {
        name: "overshoot",
        title: "peak overshoot",
        unit: "m",
        lower_is_better: true,
        table_scale: 1e3,
        table_unit: "mm",
        value: overshoot,
    },
    Claim {
        name: "large_error_events",
        title: "large-error events",
        unit: "events",
        lower_is_better: true,
        table_scale: 1.0,
        table_unit: "",
        value: events,
    },
    Claim {
        name: "position_clamps",
        title: "position-limit clamps",
        unit: "joint-ticks",
        lower_is_better: true,
        table_scale: 1.0,
        table_unit: "",
        value: position_clamps,
    },
    Claim {
        name: "rate_clamps",
        title: "velocity/acceleration clamps",
        unit: "joint-ticks",
        lower_is_better: true,
        table_scale: 1.0,
        table_unit: "",
        value: rate_clamps,
    },
];
