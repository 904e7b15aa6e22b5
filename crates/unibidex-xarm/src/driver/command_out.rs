//! Command out, from a command handed to the driver by the control loop to its bytes written
//! to the command socket, and the follower stage, from those bytes to the first report that
//! reflects the command ([`super::follower`]), each in an HDR histogram (`hdrhistogram`,
//! allocated once at connection, so recording on the driver's threads never allocates). The
//! command thread is the only writer of the first, the report thread of the second; readers take
//! a copy after (or during) the session.

use crate::codec::ReportKind;
use hdrhistogram::Histogram;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use unibidex_core::Nanos;
use unibidex_hal::{OutputStages, SharedHistogram, StageSource};

/// One arm's command-out distribution.
#[derive(Debug, Default)]
pub(crate) struct CommandOut {
    hist: SharedHistogram,
    /// Glass to wire: an input sample's origin to the bytes of the command made from it.
    glass: SharedHistogram,
}

impl CommandOut {
    /// An empty distribution (the one allocation).
    pub(crate) fn new() -> Self {
        Self::default()
    }

    /// Records a command handed over at `handed` whose bytes were written at `written`
    /// (allocation-free; an unset stamp records nothing).
    pub(crate) fn record(&self, handed: Nanos, written: Nanos) {
        if handed.0 == 0 || written < handed {
            return;
        }
        self.hist.record_ns(written.saturating_sub(handed).0);
    }

    /// Records glass to wire for a command produced from a sample that originated at `origin`
    /// and whose bytes were written at `written` (allocation-free; an unset origin records
    /// nothing).
    pub(crate) fn record_glass(&self, origin: Nanos, written: Nanos) {
        if origin.0 == 0 || written < origin {
            return;
        }
        self.glass.record_ns(written.saturating_sub(origin).0);
    }
}

/// The follower stage's counts, both arms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FollowerCounts {
    /// Commands a report reflected (the stage's values).
    pub measured: u64,
    /// Commands that waited for a report (written while the arm showed something else).
    pub tracked: u64,
    /// Commands the arm already showed when they were written (not measured).
    pub already: u64,
    /// Waiting commands no report showed: passed between two frames, or not within 1 s.
    pub superseded: u64,
}

/// A handle on both arms' command-out and follower distributions of an
/// [`crate::driver::XarmPair`] (taken before the pair goes into a session; reading it
/// allocates, so not on the control thread).
#[derive(Debug, Clone)]
pub struct CommandOutStats {
    pub(crate) arms: [Arc<super::arm::ArmShared>; 2],
}

impl CommandOutStats {
    /// Both arms' values in one histogram, ns: each command handed to the driver, to its bytes
    /// written to the socket.
    pub fn histogram(&self) -> Histogram<u64> {
        SharedHistogram::merged(&[
            &self.arms[0].command_out.hist,
            &self.arms[1].command_out.hist,
        ])
    }

    /// Both arms' glass-to-wire values in one histogram, ns: an input sample's origin to the
    /// bytes of the command produced from it, written to the socket.
    pub fn glass_to_wire_histogram(&self) -> Histogram<u64> {
        SharedHistogram::merged(&[
            &self.arms[0].command_out.glass,
            &self.arms[1].command_out.glass,
        ])
    }

    /// Both arms' follower-stage values in one histogram, ns: each motion command's bytes
    /// written, to the first report read that reflects it ([`super::follower`]).
    pub fn follower_histogram(&self) -> Histogram<u64> {
        SharedHistogram::merged(&[&self.arms[0].follower.hist, &self.arms[1].follower.hist])
    }

    /// Both arms' follower-stage counts.
    pub fn follower_counts(&self) -> FollowerCounts {
        let mut c = FollowerCounts::default();
        for a in &self.arms {
            let f = &a.follower;
            c.measured += f.hist.len();
            c.tracked += f.tracked.load(Ordering::Relaxed);
            c.already += f.already.load(Ordering::Relaxed);
            c.superseded += f.superseded.load(Ordering::Relaxed);
        }
        c
    }
}

impl OutputStages for CommandOutStats {
    fn command_out(&self) -> StageSource {
        StageSource::Measured(self.histogram())
    }

    fn glass_to_wire(&self) -> Option<StageSource> {
        Some(StageSource::Measured(self.glass_to_wire_histogram()))
    }

    fn follower(&self) -> StageSource {
        let h = self.follower_histogram();
        if !h.is_empty() {
            return StageSource::Measured(h);
        }
        let c = self.follower_counts();
        let realtime = self.arms[0].opts.report == ReportKind::Realtime;
        StageSource::NotMeasured(match (c.tracked, realtime) {
            (0, false) => {
                "no servo-joint command moved the arm; velocity commands show only in the 30000 report's joint velocities, not in this stream's"
            }
            (0, true) => "no command moved the arm",
            _ => "no report showed a command within its tolerance",
        })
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
        let h = c.hist.copy();
        assert_eq!(h.len(), 1);
        assert!(h.value_at_quantile(0.5).abs_diff(50_000) <= 50);
        c.record_glass(Nanos(0), Nanos(51_000));
        c.record_glass(Nanos(2_000), Nanos(4_002_000));
        let g = c.glass.copy();
        assert_eq!(g.len(), 1);
        assert!(g.value_at_quantile(0.5).abs_diff(4_000_000) <= 4_000);
    }
}
