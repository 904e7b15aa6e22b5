//! The follower stage: a motion command's bytes written to the command socket, to the first
//! report frame read that reflects it.
//!
//! The xArm's report carries no command sequence number (`cmdnum` counts queued moves, and
//! servo and velocity commands are not queued), so a command is recognised by its values:
//!
//! - a **servo-joint** command (mode 1) is reflected by the first report, read after its bytes
//!   were written, whose seven joint angles are all within [`POSITION_TOLERANCE_RAD`] of the
//!   commanded ones;
//! - a **joint-velocity** command (mode 4) is reflected by the first report whose joint
//!   velocities are all within [`VELOCITY_TOLERANCE_RAD_S`] of the commanded ones. Only the
//!   30000 stream carries joint velocities; on the others (30003, the default) velocity
//!   commands are not measured, and the stage says so.
//!
//! A command the arm already shows when it is written (a hold, a repeated target) has nothing
//! to reflect and is not measured. A command that a report shows together with older pending
//! commands is measured with them (each from its own bytes); a pending command older than one a
//! report reflects, that no report showed, was passed between two frames and is dropped
//! (counted as superseded), as is one no report showed within [`HORIZON_NS`].

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use unibidex_hal::SharedHistogram;

/// How close every reported joint angle must be to a servo-joint command's, rad (0.0057°;
/// an f32 angle near π resolves 2.4e-7 rad).
pub const POSITION_TOLERANCE_RAD: f32 = 1e-4;
/// How close every reported joint velocity must be to a velocity command's, rad/s.
pub const VELOCITY_TOLERANCE_RAD_S: f32 = 1e-3;
/// A pending command no report reflected within this long is dropped, ns.
pub const HORIZON_NS: u64 = 1_000_000_000;
/// Commands waiting for their report, per arm (beyond, the oldest is dropped).
const PENDING: usize = 32;

/// What a motion command asks for, as the report shows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Target {
    /// Joint angles, rad.
    Position([f32; 7]),
    /// Joint velocities, rad/s.
    Velocity([f32; 7]),
}

impl Target {
    fn within(a: &[f32; 7], b: &[f32; 7], tol: f32) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    /// Whether a report with joint angles `q` and velocities `dq` shows this target.
    fn shown_by(&self, q: &[f32; 7], dq: Option<&[f32; 7]>) -> bool {
        match self {
            Target::Position(t) => Self::within(t, q, POSITION_TOLERANCE_RAD),
            Target::Velocity(t) => {
                dq.is_some_and(|dq| Self::within(t, dq, VELOCITY_TOLERANCE_RAD_S))
            }
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    target: Target,
    written_ns: u64,
}

#[derive(Debug)]
struct Pending {
    items: [Option<Entry>; PENDING],
    len: usize,
}

/// One arm's follower-stage accounting.
#[derive(Debug)]
pub(crate) struct FollowerTrack {
    pending: Mutex<Pending>,
    /// Written to reflected, ns.
    pub hist: SharedHistogram,
    /// Commands waiting for a report (counted when written).
    pub tracked: AtomicU64,
    /// Commands the arm already showed when they were written.
    pub already: AtomicU64,
    /// Pending commands no report showed (passed between frames, or beyond the horizon).
    pub superseded: AtomicU64,
}

impl FollowerTrack {
    pub(crate) fn new() -> Self {
        Self {
            pending: Mutex::new(Pending {
                items: [None; PENDING],
                len: 0,
            }),
            hist: SharedHistogram::new(),
            tracked: AtomicU64::new(0),
            already: AtomicU64::new(0),
            superseded: AtomicU64::new(0),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Pending> {
        match self.pending.lock() {
            Ok(p) => p,
            Err(p) => p.into_inner(),
        }
    }

    /// A motion command for `target` was written at `written_ns`; the latest report showed
    /// joint angles `q` and velocities `dq` (`None`: the stream carries none). Allocation-free.
    pub(crate) fn sent(
        &self,
        target: Target,
        written_ns: u64,
        q: &[f32; 7],
        dq: Option<&[f32; 7]>,
    ) {
        if written_ns == 0 {
            return;
        }
        if let Target::Velocity(_) = target
            && dq.is_none()
        {
            // Not shown by this stream: not measured.
            return;
        }
        if target.shown_by(q, dq) {
            self.already.fetch_add(1, Ordering::Relaxed);
            return;
        }
        self.tracked.fetch_add(1, Ordering::Relaxed);
        let mut p = self.lock();
        if p.len == PENDING {
            p.items.copy_within(1.., 0);
            p.len -= 1;
            self.superseded.fetch_add(1, Ordering::Relaxed);
        }
        let n = p.len;
        p.items[n] = Some(Entry { target, written_ns });
        p.len += 1;
    }

    /// A report frame with joint angles `q` and velocities `dq` was read at `read_ns`: records
    /// every pending command it reflects and drops the older ones it passed. Allocation-free.
    pub(crate) fn report(&self, q: &[f32; 7], dq: Option<&[f32; 7]>, read_ns: u64) {
        let mut p = self.lock();
        if p.len == 0 {
            return;
        }
        let len = p.len;
        // The newest pending command this frame reflects.
        let mut newest = None;
        let mut shown = [false; PENDING];
        for (i, e) in p.items[..len].iter().enumerate() {
            if let Some(e) = e
                && e.written_ns <= read_ns
                && e.target.shown_by(q, dq)
            {
                shown[i] = true;
                newest = Some(i);
            }
        }
        let mut keep = 0;
        for (i, &is_shown) in shown.iter().enumerate().take(len) {
            let Some(e) = p.items[i] else { continue };
            if is_shown {
                self.hist.record_ns(read_ns - e.written_ns);
            } else if newest.is_some_and(|n| i < n)
                || read_ns.saturating_sub(e.written_ns) > HORIZON_NS
            {
                self.superseded.fetch_add(1, Ordering::Relaxed);
            } else {
                p.items[keep] = Some(e);
                keep += 1;
            }
        }
        for slot in &mut p.items[keep..len] {
            *slot = None;
        }
        p.len = keep;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q(v: f32) -> [f32; 7] {
        [v, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    }

    #[test]
    fn the_first_report_showing_a_command_measures_it() {
        let t = FollowerTrack::new();
        // Already shown: not measured.
        t.sent(Target::Position(q(0.0)), 1_000, &q(0.0), None);
        assert_eq!(t.already.load(Ordering::Relaxed), 1);
        t.sent(Target::Position(q(0.1)), 1_000, &q(0.0), None);
        t.sent(Target::Position(q(0.2)), 2_000, &q(0.0), None);
        t.sent(Target::Position(q(0.3)), 3_000, &q(0.0), None);
        // A frame between: nothing reflected.
        t.report(&q(0.05), None, 4_000);
        assert!(t.hist.is_empty());
        // 0.2 shown at 10 µs: measured; 0.1, passed, dropped; 0.3 still pending.
        t.report(&q(0.2), None, 10_000);
        let h = t.hist.copy();
        assert_eq!(h.len(), 1);
        assert!(h.max().abs_diff(8_000) <= 8);
        assert_eq!(t.superseded.load(Ordering::Relaxed), 1);
        t.report(&q(0.30005), None, 20_000);
        let h = t.hist.copy();
        assert_eq!(h.len(), 2);
        assert!(h.max().abs_diff(17_000) <= 17);
        // Velocity: only where the report carries velocities.
        t.sent(Target::Velocity(q(0.5)), 30_000, &q(0.3), None);
        assert_eq!(t.tracked.load(Ordering::Relaxed), 3);
        t.sent(Target::Velocity(q(0.5)), 30_000, &q(0.3), Some(&q(0.0)));
        t.report(&q(0.3), Some(&q(0.4999)), 31_000);
        assert_eq!(t.hist.len(), 3);
        // Beyond the horizon: dropped.
        t.sent(Target::Position(q(1.0)), 40_000, &q(0.3), None);
        t.report(&q(0.3), None, 40_000 + HORIZON_NS + 1);
        assert_eq!(t.superseded.load(Ordering::Relaxed), 2);
        assert_eq!(t.hist.len(), 3);
    }
}
