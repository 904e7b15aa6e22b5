//! Command out: from a command handed to the driver by the control loop to its bytes written
//! to the command socket, in an HDR histogram (`hdrhistogram`, allocated once at connection,
//! so recording on the command thread never allocates). The command thread is the only
//! writer; readers take a copy after (or during) the session.

use hdrhistogram::Histogram;
use std::sync::{Arc, Mutex};
use unibidex_core::Nanos;

/// The largest latency kept exactly, ns (larger values count as this).
const HIGHEST_NS: u64 = 60_000_000_000;

/// One arm's command-out distribution.
#[derive(Debug)]
pub(crate) struct CommandOut {
    hist: Mutex<Histogram<u64>>,
}

impl CommandOut {
    /// An empty distribution (the one allocation).
    pub(crate) fn new() -> Self {
        let hist = Histogram::new_with_bounds(1, HIGHEST_NS, 3)
            .expect("constant bounds: 1 <= low, high >= 2 low, 3 significant digits");
        Self {
            hist: Mutex::new(hist),
        }
    }

    /// Records a command handed over at `handed` whose bytes were written at `written`
    /// (allocation-free; an unset stamp records nothing).
    pub(crate) fn record(&self, handed: Nanos, written: Nanos) {
        if handed.0 == 0 || written < handed {
            return;
        }
        let ns = written.saturating_sub(handed).0.min(HIGHEST_NS);
        let mut h = match self.hist.lock() {
            Ok(h) => h,
            Err(p) => p.into_inner(),
        };
        h.saturating_record(ns);
    }

    fn copy(&self) -> Histogram<u64> {
        match self.hist.lock() {
            Ok(h) => h.clone(),
            Err(p) => p.into_inner().clone(),
        }
    }
}

/// A handle on both arms' command-out distributions of an [`crate::driver::XarmPair`] (taken
/// before the pair goes into a session; reading it allocates, so not on the control thread).
#[derive(Debug, Clone)]
pub struct CommandOutStats {
    pub(crate) arms: [Arc<super::arm::ArmShared>; 2],
}

impl CommandOutStats {
    /// Both arms' values in one histogram, ns: each command handed to the driver, to its bytes
    /// written to the socket.
    pub fn histogram(&self) -> Histogram<u64> {
        let mut all = self.arms[0].command_out.copy();
        // Same bounds on both sides: `add` cannot fail.
        let _ = all.add(self.arms[1].command_out.copy());
        all
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_handed_to_written() {
        let c = CommandOut::new();
        c.record(Nanos(1_000), Nanos(51_000));
        c.record(Nanos(0), Nanos(51_000));
        c.record(Nanos(9_000), Nanos(1_000));
        let h = c.copy();
        assert_eq!(h.len(), 1);
        assert!(h.value_at_quantile(0.5).abs_diff(50_000) <= 50);
    }
}
