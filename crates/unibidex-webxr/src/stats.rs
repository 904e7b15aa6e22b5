//! Link statistics: pose rate, pose age, jitter, dropped messages, page clock offset.

use serde::{Deserialize, Serialize};

/// A fixed-size window of recent values (allocated once).
#[derive(Debug, Clone)]
pub struct Window {
    buf: Vec<f64>,
    next: usize,
    len: usize,
}

/// Summary of a [`Window`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Standard deviation.
    pub std: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

impl Window {
    /// A window of `cap` values (at least 1).
    pub fn new(cap: usize) -> Self {
        Self {
            buf: vec![0.0; cap.max(1)],
            next: 0,
            len: 0,
        }
    }

    /// Adds a value (non-finite values are ignored).
    pub fn push(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        self.buf[self.next] = v;
        self.next = (self.next + 1) % self.buf.len();
        self.len = (self.len + 1).min(self.buf.len());
    }

    /// Empties the window.
    pub fn clear(&mut self) {
        self.len = 0;
        self.next = 0;
    }

    /// Mean, standard deviation, 95th percentile and maximum (allocates; not for the control path).
    pub fn summary(&self) -> Summary {
        if self.len == 0 {
            return Summary::default();
        }
        let mut v: Vec<f64> = self.buf[..self.len].to_vec();
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
        v.sort_by(|a, b| a.total_cmp(b));
        let idx = ((0.95 * (v.len() - 1) as f64).round() as usize).min(v.len() - 1);
        Summary {
            n: v.len(),
            mean,
            std: var.sqrt(),
            p95: v[idx],
            max: v[v.len() - 1],
        }
    }
}

/// Estimates the offset between the page clock and the server clock from ping/pong round trips,
/// keeping the estimate of the round trip with the smallest delay among the last few.
#[derive(Debug, Clone, Default)]
pub struct ClockSync {
    recent: [(f64, f64); 8],
    n: usize,
    next: usize,
}

impl ClockSync {
    /// Records a round trip: ping sent at server time `sent_ns`, answered by the page at page
    /// time `page_ms`, answer received at server time `recv_ns`. Returns the round-trip time, ms.
    pub fn record(&mut self, sent_ns: u64, page_ms: f64, recv_ns: u64) -> Option<f64> {
        if recv_ns < sent_ns || !page_ms.is_finite() {
            return None;
        }
        let rtt = (recv_ns - sent_ns) as f64;
        let offset = sent_ns as f64 + rtt / 2.0 - page_ms * 1e6;
        self.recent[self.next] = (rtt, offset);
        self.next = (self.next + 1) % self.recent.len();
        self.n = (self.n + 1).min(self.recent.len());
        Some(rtt / 1e6)
    }

    /// Server time (ns) of a page time (ms), once at least one round trip was seen.
    pub fn to_server_ns(&self, page_ms: f64) -> Option<f64> {
        let best = self.recent[..self.n]
            .iter()
            .min_by(|a, b| a.0.total_cmp(&b.0))?;
        Some(page_ms * 1e6 + best.1)
    }

    /// The shortest round trip among the last few, ns: the offset's uncertainty is half of it.
    pub fn best_rtt_ns(&self) -> Option<f64> {
        self.recent[..self.n]
            .iter()
            .map(|r| r.0)
            .min_by(f64::total_cmp)
    }

    /// Forgets all round trips (a new page connection has a new clock).
    pub fn reset(&mut self) {
        self.n = 0;
        self.next = 0;
    }
}

/// Per-controller part of [`VrStats`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct HandStats {
    /// The controller is present and its pose tracked.
    pub tracked: bool,
    /// Engaged (clutch held).
    pub engaged: bool,
    /// Gripper command 0..1.
    pub gripper: f64,
    /// Latest grip position in the `local-floor` frame, m.
    pub pos: [f64; 3],
    /// Frames in which this controller was tracked.
    pub tracked_frames: u64,
    /// Transitions from tracked to lost.
    pub dropouts: u64,
}

/// Dropped-message counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Dropped {
    /// Messages that failed to decode (bad kind, version, values, JSON).
    pub malformed: u64,
    /// Messages larger than allowed.
    pub oversized: u64,
    /// Pose frames whose sequence number was not newer than the last one.
    pub out_of_order: u64,
}

/// A snapshot of the server's link statistics.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct VrStats {
    /// A paired page is connected.
    pub connected: bool,
    /// What the page runs: `immersive-ar`, `immersive-vr`, `desktop` or `none`.
    pub mode: String,
    /// Pose frames accepted since the server started.
    pub frames: u64,
    /// Pose frames per second over the last window.
    pub rate_hz: f64,
    /// Inter-arrival interval of pose frames, ms (its `std` is the arrival jitter).
    pub interval_ms: Summary,
    /// Pose age at arrival (server receive time − XR frame time), ms.
    pub age_ms: Summary,
    /// Latest ping round trip, ms.
    pub rtt_ms: Option<f64>,
    /// Dropped messages.
    pub dropped: Dropped,
    /// Connections refused (bad or expired token, second operator, foreign `Origin` or `Host`,
    /// requests to the control endpoint that are not from a local program).
    pub refused: u64,
    /// Operator connections closed for sending too much (over the size or rate limits).
    #[serde(default)]
    pub limit_closes: u64,
    /// Successful pairings and reconnections.
    pub connections: u64,
    /// Vibration requests sent to the page.
    pub buzz_sent: u64,
    /// Vibrations the page reported as played on an actuator.
    pub buzz_played: u64,
    /// Per-controller state.
    pub left: HandStats,
    /// Per-controller state.
    pub right: HandStats,
    /// Recording flag shown in the headset.
    pub recording: bool,
}

impl VrStats {
    /// `good`, `fair` or `poor`, from rate, age and jitter.
    pub fn quality(&self) -> &'static str {
        if !self.connected || self.rate_hz < 20.0 {
            return "poor";
        }
        let age = if self.age_ms.n > 0 {
            self.age_ms.p95
        } else {
            0.0
        };
        if self.rate_hz >= 50.0 && age < 50.0 && self.interval_ms.std < 8.0 {
            "good"
        } else if age < 150.0 {
            "fair"
        } else {
            "poor"
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_summary_matches_hand_computation() {
        let mut w = Window::new(4);
        for v in [1.0, 2.0, 3.0, 4.0, 5.0, f64::NAN] {
            w.push(v);
        }
        let s = w.summary();
        assert_eq!(s.n, 4);
        assert!((s.mean - 3.5).abs() < 1e-12);
        assert!((s.std - 1.25f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.max, 5.0);
    }

    #[test]
    fn clock_sync_prefers_short_round_trips() {
        let mut c = ClockSync::default();
        // Page clock = server clock − 1 s. A slow, asymmetric trip gives a poorer estimate.
        c.record(10_000_000_000, 9_000.0 + 40.0, 10_050_000_000);
        c.record(20_000_000_000, 19_000.0 + 1.0, 20_002_000_000);
        let s = c.to_server_ns(19_500.0).expect("synced");
        assert!((s - 20_500_000_000.0).abs() < 1e5, "{s}");
    }
}
