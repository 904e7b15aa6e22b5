//! [`McapInput`]: replays the device samples of a raw log as an input device.

use crate::error::Result;
use crate::rawlog::{LogEvent, ReadReport, read_log};
use std::path::Path;
use unibidex_core::{Modality, Nanos, Sample};
use unibidex_hal::{InputDevice, Poll};

/// An [`InputDevice`] that yields the samples recorded in a raw log at their recorded times.
///
/// Time is aligned on the first poll: the recorded session's first control tick maps to the
/// replay's first `now`, so every sample arrives at the same offset from the start of the
/// control loop as it did when recorded; the yielded samples' stamps are shifted the same way.
#[derive(Debug, Clone)]
pub struct McapInput {
    samples: Vec<Sample>,
    modality: Modality,
    start: Nanos,
    offset: Option<i128>,
    next: usize,
    report: ReadReport,
    events: Vec<ReplayEvent>,
}

/// An episode event of the recorded session, by control tick counted from the session's first
/// tick, so a replayed session can start and stop its episodes at the same moments.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplayEvent {
    /// Ticks after the first recorded tick; the event applies from the next tick on.
    pub tick: u64,
    /// `"start"`, `"stop"` or `"discard"`.
    pub event: String,
    /// The task of a `"start"`.
    pub task: Option<String>,
    /// A `"stop"` that was the end of the recorded session cutting the episode off, not a stop
    /// command.
    pub cut_off: bool,
}

impl McapInput {
    /// Reads the samples of the log at `path` (a log cut short by a crash is read to the cut).
    pub fn open(path: &Path) -> Result<Self> {
        let mut samples = Vec::new();
        let mut start: Option<(u64, u64)> = None;
        let mut raw_events = Vec::new();
        let report = read_log(path, |ev| match ev {
            LogEvent::Sample(s) => samples.push(s.to_sample()),
            LogEvent::Cycle(c) => {
                start.get_or_insert((c.stamp_ns, c.tick));
            }
            LogEvent::Episode(e) => raw_events.push(e),
            _ => {}
        })?;
        let first_tick = start.map_or(0, |s| s.1);
        let mut me = Self::from_samples(samples, start.map(|s| Nanos(s.0)), report);
        me.events = raw_events
            .into_iter()
            .map(|e| ReplayEvent {
                tick: e.tick.saturating_sub(first_tick),
                event: e.event,
                task: e.task,
                cut_off: e.cut_off,
            })
            .collect();
        Ok(me)
    }

    /// A replay of `samples`, the recorded loop having started at `start` (default: the first
    /// sample's stamp).
    pub fn from_samples(
        mut samples: Vec<Sample>,
        start: Option<Nanos>,
        report: ReadReport,
    ) -> Self {
        samples.sort_by_key(|s| s.stamp);
        let modality = if samples
            .iter()
            .any(|s| s.arms.left.joints.is_some() || s.arms.right.joints.is_some())
        {
            Modality::Lf
        } else {
            Modality::Vr
        };
        let start = start
            .or_else(|| samples.first().map(|s| s.stamp))
            .unwrap_or(Nanos::ZERO);
        Self {
            samples,
            modality,
            start,
            offset: None,
            next: 0,
            report,
            events: Vec::new(),
        }
    }

    /// The recorded episode events.
    pub fn episode_events(&self) -> &[ReplayEvent] {
        &self.events
    }

    /// Number of recorded samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// `true` when the log had no samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// What reading the log found.
    pub fn read_report(&self) -> &ReadReport {
        &self.report
    }

    /// The recorded samples, in stamp order.
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    fn shift(&self, t: Nanos) -> Nanos {
        let off = self.offset.unwrap_or(0);
        Nanos((i128::from(t.0) + off).clamp(0, i128::from(u64::MAX)) as u64)
    }
}

impl InputDevice for McapInput {
    fn modality(&self) -> Modality {
        self.modality
    }

    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
        let off = *self
            .offset
            .get_or_insert(i128::from(now.0) - i128::from(self.start.0));
        // The recorded time corresponding to `now`.
        let rec_now = i128::from(now.0) - off;
        let mut newest = None;
        while let Some(s) = self.samples.get(self.next) {
            if i128::from(s.stamp.0) > rec_now {
                break;
            }
            newest = Some(self.next);
            self.next += 1;
        }
        match newest {
            Some(i) => {
                let mut s = self.samples[i];
                s.stamp = self.shift(s.stamp);
                *out = s;
                Poll::Fresh
            }
            None if self.next >= self.samples.len() => Poll::Ended,
            None => Poll::Stale,
        }
    }
}
