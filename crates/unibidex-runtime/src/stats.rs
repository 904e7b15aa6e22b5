//! Session statistics: percentiles over preallocated sample buffers, and the end-of-run summary.

use serde::{Deserialize, Serialize};
use unibidex_core::{Arm, Bimanual, CycleRecord};

/// A growable sample buffer whose capacity is reserved up front, so pushing during a run does not
/// allocate (until the reserved capacity is exceeded).
#[derive(Debug, Clone, Default)]
pub struct Samples {
    v: Vec<f64>,
}

/// p50/p95/max of a quantity.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Spread {
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

/// p50/p99 of a time, ns.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Timing {
    /// Median, ns.
    pub p50: f64,
    /// 99th percentile, ns.
    pub p99: f64,
}

impl Samples {
    /// A buffer with room for `n` samples.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            v: Vec::with_capacity(n),
        }
    }

    /// Adds a sample (non-finite values are ignored).
    pub fn push(&mut self, x: f64) {
        if x.is_finite() {
            self.v.push(x);
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.v.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.v.is_empty()
    }

    /// The `p`-quantile (0..=1, nearest rank), 0 when empty. Sorts in place.
    pub fn quantile(&mut self, p: f64) -> f64 {
        if self.v.is_empty() {
            return 0.0;
        }
        self.v.sort_by(f64::total_cmp);
        let i = ((p * self.v.len() as f64).ceil() as usize).clamp(1, self.v.len()) - 1;
        self.v[i]
    }

    /// Mean, 0 when empty.
    pub fn mean(&self) -> f64 {
        if self.v.is_empty() {
            0.0
        } else {
            self.v.iter().sum::<f64>() / self.v.len() as f64
        }
    }

    /// p50/p95/max.
    pub fn spread(&mut self) -> Spread {
        Spread {
            p50: self.quantile(0.5),
            p95: self.quantile(0.95),
            max: self.quantile(1.0),
        }
    }

    /// p50/p99.
    pub fn timing(&mut self) -> Timing {
        Timing {
            p50: self.quantile(0.5),
            p99: self.quantile(0.99),
        }
    }
}

/// The end-of-session summary (`unibidex sim --json` prints it).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Summary {
    /// Control law used.
    pub controller: String,
    /// Input modality.
    pub modality: String,
    /// Control ticks run.
    pub ticks: u64,
    /// Simulated (or wall) time covered, s.
    pub duration_s: f64,
    /// Tool position error vs. target over engaged ticks, m.
    pub tracking_error_m: Spread,
    /// Tool rotation error vs. target over engaged ticks, rad.
    pub tracking_error_rad: Spread,
    /// Joint-ticks clamped at a position limit.
    pub joint_limit_hits: u64,
    /// Joint-ticks clamped at a velocity limit.
    pub velocity_limit_hits: u64,
    /// Joint-ticks clamped at an acceleration limit.
    pub acceleration_limit_hits: u64,
    /// Watchdog trips.
    pub watchdog_trips: u64,
    /// Smallest capsule distance between the arms, m.
    pub min_inter_arm_distance_m: f64,
    /// IK residual `|J dq − e|` over engaged ticks.
    pub ik_residual: Spread,
    /// Control step time, ns.
    pub step_time_ns: Timing,
    /// Smallest manipulability seen on an engaged arm.
    pub min_manipulability: f64,
    /// Ticks with a fresh device sample.
    pub fresh_samples: u64,
    /// Device samples rejected or held by preprocessing (non-finite, non-unit, spikes, out of order).
    pub rejected_samples: u64,
    /// Arm-ticks spent in an input dropout.
    pub dropout_ticks: u64,
    /// Input that could not be decoded into samples: lines of a replayed log that do not
    /// parse, VR messages that do not decode or are over the size limit, leader-arm Sync Reads
    /// that failed.
    pub input_parse_errors: u64,
    /// Input samples skipped for a timestamp that is not finite, out of range or out of order
    /// (replayed logs; VR pose frames out of sequence order).
    #[serde(default)]
    pub input_bad_timestamps: u64,
    /// Ticks each arm was engaged (the only ticks the tracking error and IK residual cover).
    #[serde(default)]
    pub engaged_ticks: Bimanual<u64>,
    /// Time each arm was engaged, s.
    #[serde(default)]
    pub engaged_s: Bimanual<f64>,
    /// How the session ended: `duration`, `end of input`, `e-stop`, `stop requested`, or the
    /// signal that stopped it (`SIGINT`, `SIGTERM`, `SIGHUP`).
    #[serde(default)]
    pub ended: String,
    /// Highest joint speed measured on any joint, rad/s.
    pub max_joint_speed: f64,
    /// Whether any measured joint position left the model's limits.
    pub joint_limit_violated: bool,
    /// Contacts the haptics stage detected on each arm (ticks on which a contact began).
    #[serde(default)]
    pub contact_events: Bimanual<u64>,
    /// Ticks each arm was in contact.
    #[serde(default)]
    pub contact_ticks: Bimanual<u64>,
}

impl Summary {
    /// Whether any arm was engaged on any tick (otherwise the tracking error, rotation error,
    /// IK residual and manipulability cover nothing and read 0).
    pub fn any_engaged(&self) -> bool {
        self.engaged_ticks.left + self.engaged_ticks.right > 0
    }
}

/// Accumulates per-tick records into a [`Summary`].
#[derive(Debug, Clone)]
pub struct StatsCollector {
    err_m: Samples,
    err_rad: Samples,
    ik: Samples,
    step: Samples,
    summary: Summary,
    lower: [f64; 7],
    upper: [f64; 7],
    in_contact: Bimanual<bool>,
}

impl StatsCollector {
    /// A collector for about `ticks` ticks of arms with the given joint limits.
    pub fn new(ticks: usize, lower: [f64; 7], upper: [f64; 7]) -> Self {
        Self {
            err_m: Samples::with_capacity(2 * ticks),
            err_rad: Samples::with_capacity(2 * ticks),
            ik: Samples::with_capacity(2 * ticks),
            step: Samples::with_capacity(ticks),
            summary: Summary {
                min_inter_arm_distance_m: f64::INFINITY,
                min_manipulability: f64::INFINITY,
                ..Summary::default()
            },
            lower,
            upper,
            in_contact: Bimanual::default(),
        }
    }

    /// Adds one tick.
    pub fn push(&mut self, rec: &CycleRecord) {
        let s = &mut self.summary;
        s.ticks += 1;
        s.fresh_samples += rec.input_fresh as u64;
        self.step.push(rec.step_ns as f64);
        s.watchdog_trips = rec.watchdog_trips as u64;
        s.min_inter_arm_distance_m = s.min_inter_arm_distance_m.min(rec.inter_arm_distance_m);
        for arm in Arm::BOTH {
            let a = &rec.arms[arm];
            s.joint_limit_hits += a.joint_limit_hits as u64;
            s.velocity_limit_hits += a.velocity_limit_hits as u64;
            s.acceleration_limit_hits += a.acceleration_limit_hits as u64;
            for i in 0..7 {
                let q = a.state.q[i];
                if q < self.lower[i] - 1e-6 || q > self.upper[i] + 1e-6 {
                    s.joint_limit_violated = true;
                }
                s.max_joint_speed = s.max_joint_speed.max(a.state.dq[i].abs());
            }
            let contact = a.haptic.contact;
            if contact {
                s.contact_ticks[arm] += 1;
                if !self.in_contact[arm] {
                    s.contact_events[arm] += 1;
                }
            }
            self.in_contact[arm] = contact;
            if a.engaged {
                s.engaged_ticks[arm] += 1;
                self.err_m.push(a.tracking_error_m);
                self.err_rad.push(a.tracking_error_rad);
                self.ik.push(a.ik_residual);
                s.min_manipulability = s.min_manipulability.min(a.manipulability);
            }
        }
    }

    /// The summary so far.
    pub fn summary(&mut self) -> Summary {
        let mut s = self.summary.clone();
        s.tracking_error_m = self.err_m.spread();
        s.tracking_error_rad = self.err_rad.spread();
        s.ik_residual = self.ik.spread();
        s.step_time_ns = self.step.timing();
        if !s.min_inter_arm_distance_m.is_finite() {
            s.min_inter_arm_distance_m = 0.0;
        }
        if !s.min_manipulability.is_finite() {
            s.min_manipulability = 0.0;
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_by_nearest_rank() {
        let mut s = Samples::with_capacity(100);
        for i in 1..=100 {
            s.push(i as f64);
        }
        assert_eq!(s.quantile(0.5), 50.0);
        assert_eq!(s.quantile(0.99), 99.0);
        assert_eq!(s.quantile(1.0), 100.0);
        s.push(f64::NAN);
        assert_eq!(s.len(), 100);
    }
}
