//! What a follower measures of its own output: the **command out** stage (a tick's command
//! handed to the follower, to its bytes written to the socket or bus, or to the command applied
//! by a simulator) and the **follower** stage (the command's bytes written, to the first state
//! report that reflects it, where the protocol shows it).
//!
//! A follower keeps these in [`SharedHistogram`]s (allocated once, recorded without allocating
//! from its own threads or the control thread) and hands out an [`OutputStages`] handle
//! ([`crate::BimanualFollower::output_stages`]) that the session's summary and the live status
//! read from another thread. A stage a follower cannot measure says why.

use hdrhistogram::Histogram;
use std::sync::Mutex;

/// The largest latency kept exactly, ns (larger values count as this).
pub const HIGHEST_NS: u64 = 60_000_000_000;

/// One latency distribution in ns, shared between the thread that records it and the threads
/// that read it (a mutex that only the recorder holds for more than a copy).
#[derive(Debug)]
pub struct SharedHistogram {
    hist: Mutex<Histogram<u64>>,
}

impl Default for SharedHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl SharedHistogram {
    /// An empty distribution (the one allocation).
    pub fn new() -> Self {
        let hist = Histogram::new_with_bounds(1, HIGHEST_NS, 3)
            .expect("constant bounds: 1 <= low, high >= 2 low, 3 significant digits");
        Self {
            hist: Mutex::new(hist),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Histogram<u64>> {
        match self.hist.lock() {
            Ok(h) => h,
            Err(p) => p.into_inner(),
        }
    }

    /// Records `ns` (allocation-free; 0 counts as 1 ns, beyond [`HIGHEST_NS`] as that).
    pub fn record_ns(&self, ns: u64) {
        self.lock().saturating_record(ns.clamp(1, HIGHEST_NS));
    }

    /// Values recorded.
    pub fn len(&self) -> u64 {
        self.lock().len()
    }

    /// `true` before the first value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// A copy of the distribution (allocates: not on the control thread).
    pub fn copy(&self) -> Histogram<u64> {
        self.lock().clone()
    }

    /// The values of several distributions in one (say both arms'; allocates: not on the control
    /// thread).
    pub fn merged(parts: &[&SharedHistogram]) -> Histogram<u64> {
        let mut parts = parts.iter();
        let Some(first) = parts.next() else {
            return SharedHistogram::new().copy();
        };
        let mut all = first.copy();
        for p in parts {
            // Every SharedHistogram has the same bounds: adding cannot fail.
            let _ = all.add(&*p.lock());
        }
        all
    }
}

/// One output stage as a follower reports it.
#[derive(Debug, Clone)]
pub enum StageSource {
    /// Its values so far, ns.
    Measured(Histogram<u64>),
    /// The follower does not measure it, and why (shown next to the empty stage).
    NotMeasured(&'static str),
}

/// A haptic output's own stage, read off the control thread (reading allocates): a tick's cue
/// handed to the output, to its bytes written to the device (the leader arms' goal currents on
/// their buses).
pub trait HapticStage: Send + Sync + std::fmt::Debug {
    /// The tick's cue handed over, to its bytes written.
    fn haptic_out(&self) -> StageSource;
}

/// A follower's output stages, read off the control thread (reading allocates).
pub trait OutputStages: Send + Sync + std::fmt::Debug {
    /// The tick's command handed to the follower, to its bytes written (or applied).
    fn command_out(&self) -> StageSource;
    /// The command's bytes written, to the first state report that reflects it.
    fn follower(&self) -> StageSource;
    /// Glass to wire, measured at the follower's own wire: an input sample's origin to the bytes
    /// of the command produced from it ([`crate::BimanualFollower::wire_origin`]), or `None`
    /// for a follower that leaves it to the control loop (the default).
    fn glass_to_wire(&self) -> Option<StageSource> {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_and_copies() {
        let h = SharedHistogram::new();
        assert!(h.is_empty());
        h.record_ns(50_000);
        h.record_ns(0);
        h.record_ns(u64::MAX);
        let c = h.copy();
        assert_eq!(c.len(), 3);
        assert!(c.value_at_quantile(0.5).abs_diff(50_000) <= 50);
        assert_eq!(c.min(), 1);
    }
}
