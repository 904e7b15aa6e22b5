//! Round-trip statistics of the command socket: a fixed-bucket latency histogram on atomics
//! (written by the command thread, read from anywhere, no locks, no allocation).

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

const BUCKETS: usize = 160;
/// Lower edge of bucket 0, ns.
const FIRST_NS: f64 = 10_000.0;
/// Ratio between consecutive bucket edges (≈ 5 % resolution).
const RATIO: f64 = 1.1;

/// A log-bucketed latency histogram from 10 µs to ~40 s.
#[derive(Debug)]
pub struct LatencyHistogram {
    counts: [AtomicU64; BUCKETS],
    total: AtomicU64,
    sum_ns: AtomicU64,
    max_ns: AtomicU64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            counts: std::array::from_fn(|_| AtomicU64::new(0)),
            total: AtomicU64::new(0),
            sum_ns: AtomicU64::new(0),
            max_ns: AtomicU64::new(0),
        }
    }
}

fn bucket_of(ns: u64) -> usize {
    let x = ns as f64;
    if x < FIRST_NS {
        return 0;
    }
    (((x / FIRST_NS).ln() / RATIO.ln()).floor() as usize + 1).min(BUCKETS - 1)
}

fn upper_edge_ns(b: usize) -> f64 {
    FIRST_NS * RATIO.powi(b as i32)
}

impl LatencyHistogram {
    /// Records one sample.
    pub fn record(&self, d: Duration) {
        let ns = d.as_nanos().min(u128::from(u64::MAX)) as u64;
        self.counts[bucket_of(ns)].fetch_add(1, Ordering::Relaxed);
        self.total.fetch_add(1, Ordering::Relaxed);
        self.sum_ns.fetch_add(ns, Ordering::Relaxed);
        self.max_ns.fetch_max(ns, Ordering::Relaxed);
    }

    /// Number of samples.
    pub fn count(&self) -> u64 {
        self.total.load(Ordering::Relaxed)
    }

    /// The `p` quantile (0..1), as the upper edge of its bucket (≤ 10 % high); zero when empty.
    pub fn quantile(&self, p: f64) -> Duration {
        let total = self.count();
        if total == 0 {
            return Duration::ZERO;
        }
        let p = if p.is_finite() {
            p.clamp(0.0, 1.0)
        } else {
            1.0
        };
        let rank = ((p * total as f64).ceil() as u64).max(1);
        let mut acc = 0;
        for (i, c) in self.counts.iter().enumerate() {
            acc += c.load(Ordering::Relaxed);
            if acc >= rank {
                let edge = upper_edge_ns(i).min(self.max_ns.load(Ordering::Relaxed) as f64);
                return Duration::from_nanos(edge as u64);
            }
        }
        self.max()
    }

    /// The largest sample.
    pub fn max(&self) -> Duration {
        Duration::from_nanos(self.max_ns.load(Ordering::Relaxed))
    }

    /// The mean.
    pub fn mean(&self) -> Duration {
        let n = self.count();
        Duration::from_nanos(
            self.sum_ns
                .load(Ordering::Relaxed)
                .checked_div(n)
                .unwrap_or(0),
        )
    }
}

/// A snapshot of one arm connection's counters.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriverStats {
    /// Requests answered on the command socket.
    pub round_trips: u64,
    /// Median round-trip time.
    pub rtt_p50: Duration,
    /// 99th-percentile round-trip time.
    pub rtt_p99: Duration,
    /// Largest round-trip time.
    pub rtt_max: Duration,
    /// Mean round-trip time.
    pub rtt_mean: Duration,
    /// Replies slower than the stall threshold.
    pub stalls: u64,
    /// Motion commands sent.
    pub commands_sent: u64,
    /// Commands written by the control loop but not sent: replaced by a newer one first, or
    /// dropped while faulted.
    pub commands_superseded: u64,
    /// Report frames received.
    pub reports: u64,
    /// Report frames that failed to decode.
    pub bad_reports: u64,
    /// Successful reconnections after a connection loss.
    pub reconnects: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_within_a_bucket() {
        let h = LatencyHistogram::default();
        for us in 1..=1000u64 {
            h.record(Duration::from_micros(us));
        }
        let p50 = h.quantile(0.5).as_secs_f64() * 1e6;
        let p99 = h.quantile(0.99).as_secs_f64() * 1e6;
        assert!((500.0..=550.0).contains(&p50), "p50 {p50}");
        assert!((990.0..=1000.0).contains(&p99), "p99 {p99}");
        assert_eq!(h.max(), Duration::from_micros(1000));
        assert_eq!(h.count(), 1000);
    }
}
