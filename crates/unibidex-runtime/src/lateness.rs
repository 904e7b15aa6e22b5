//! Tick lateness: how long after its deadline each real-time tick started, kept in an HDR
//! histogram (`hdrhistogram`: 1 ns to 60 s at 3 significant digits, allocated once, so recording
//! on the control thread never allocates however long the session runs), and the machine's floor
//! for it: a bare `clock_nanosleep` loop at the same period and in the same scheduling class.

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// The largest lateness recorded exactly, ns (larger values count as this).
const HIGHEST_NS: u64 = 60_000_000_000;

/// A tick-lateness distribution, ns.
#[derive(Debug, Clone, PartialEq)]
pub struct Lateness {
    hist: Histogram<u64>,
}

impl Default for Lateness {
    fn default() -> Self {
        Self::new()
    }
}

impl Lateness {
    /// An empty distribution (the one allocation: the histogram's counts).
    pub fn new() -> Self {
        let hist = Histogram::new_with_bounds(1, HIGHEST_NS, 3)
            .expect("constant bounds: 1 <= low, high >= 2 low, 3 significant digits");
        Self { hist }
    }

    /// Records one tick that started `late` after its deadline (allocation-free).
    #[inline]
    pub fn record(&mut self, late: Duration) {
        let ns = u64::try_from(late.as_nanos()).unwrap_or(u64::MAX);
        self.hist.saturating_record(ns.clamp(1, HIGHEST_NS));
    }

    /// Records one value given in ns (allocation-free; 0 is kept as 0).
    #[inline]
    pub fn record_ns(&mut self, ns: u64) {
        self.hist.saturating_record(ns.min(HIGHEST_NS));
    }

    /// Adds every value of an HDR histogram of ns kept elsewhere (e.g. by a driver thread);
    /// values beyond this one's range count as its largest.
    pub fn add_hdr(&mut self, other: &Histogram<u64>) {
        for v in other.iter_recorded() {
            let ns = other
                .highest_equivalent(v.value_iterated_to())
                .min(HIGHEST_NS);
            let _ = self.hist.record_n(ns, v.count_at_value());
        }
    }

    /// Adds every tick of `other`.
    pub fn add(&mut self, other: &Lateness) {
        // Same bounds on both sides: `add` cannot fail.
        let _ = self.hist.add(&other.hist);
    }

    /// Ticks recorded.
    pub fn len(&self) -> u64 {
        self.hist.len()
    }

    /// No tick recorded.
    pub fn is_empty(&self) -> bool {
        self.hist.is_empty()
    }

    /// The quantiles that describe it (all 0 when empty).
    pub fn quantiles(&self) -> LatenessQuantiles {
        if self.hist.is_empty() {
            return LatenessQuantiles::default();
        }
        let q = |p: f64| self.hist.value_at_quantile(p) as f64;
        LatenessQuantiles {
            ticks: self.hist.len(),
            p50: q(0.5),
            p99: q(0.99),
            p999: q(0.999),
            max: self.hist.max() as f64,
        }
    }
}

/// Quantiles of a lateness distribution, ns (HDR histogram values: 3 significant digits).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LatenessQuantiles {
    /// Ticks measured.
    pub ticks: u64,
    /// Median, ns.
    pub p50: f64,
    /// 99th percentile, ns.
    pub p99: f64,
    /// 99.9th percentile, ns.
    pub p999: f64,
    /// Largest, ns.
    pub max: f64,
}

/// The machine's floor: a loop that does nothing but `clock_nanosleep(CLOCK_MONOTONIC,
/// TIMER_ABSTIME)` to deadlines `period` apart for `duration`, recording how late each wake-up
/// is. Runs on the calling thread, in its scheduling class.
pub fn floor_loop(period: Duration, duration: Duration, out: &mut Lateness) {
    let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX).max(1);
    let ticks = (duration.as_nanos() / u128::from(period_ns)) as u64;
    let start = now_ns();
    for k in 1..=ticks {
        let deadline = start.saturating_add(k.saturating_mul(period_ns));
        sleep_until_ns(deadline);
        let late = now_ns().saturating_sub(deadline);
        out.record(Duration::from_nanos(late));
    }
}

/// `CLOCK_MONOTONIC` now, ns.
fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// Sleeps until `CLOCK_MONOTONIC` reads `deadline_ns` (absolute), retrying after signals.
fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_known_values() {
        let mut l = Lateness::new();
        assert_eq!(l.quantiles(), LatenessQuantiles::default());
        for us in 1..=1000u64 {
            l.record(Duration::from_micros(us));
        }
        let q = l.quantiles();
        assert_eq!(q.ticks, 1000);
        // 3 significant digits.
        assert!((q.p50 - 500_000.0).abs() <= 500.0, "{q:?}");
        assert!((q.p99 - 990_000.0).abs() <= 1000.0, "{q:?}");
        assert!((q.p999 - 999_000.0).abs() <= 1000.0, "{q:?}");
        assert!((q.max - 1_000_000.0).abs() <= 1000.0, "{q:?}");
        let mut m = Lateness::new();
        m.add(&l);
        m.add(&l);
        assert_eq!(m.quantiles().ticks, 2000);
        // Absurd values saturate instead of failing.
        m.record(Duration::from_secs(3600));
        assert!(m.quantiles().max >= 59e9);
    }

    #[test]
    fn the_floor_loop_wakes_after_each_deadline() {
        let mut l = Lateness::new();
        let t0 = std::time::Instant::now();
        floor_loop(Duration::from_millis(4), Duration::from_millis(200), &mut l);
        let took = t0.elapsed();
        assert_eq!(l.len(), 50);
        // 50 deadlines 4 ms apart: at least 200 ms (an absolute-deadline sleep never returns early).
        assert!(took >= Duration::from_millis(200), "{took:?}");
        assert!(l.quantiles().p50 > 0.0);
    }
}
