//! Resampling the control loop's records (250 Hz, irregular) onto the dataset's frame grid.
//!
//! Frame `k` of an episode is the state at `t0 + k / fps`, where `t0` is the stamp of the
//! episode's first record: the newest record at or before that instant (zero-order hold, what the
//! robot was actually doing then). An episode whose records span `T` seconds has
//! `floor(T * fps) + 1` frames, and frame timestamps are exactly `k / fps`.

use unibidex_core::{CycleRecord, Nanos};

/// Turns a stream of cycle records into grid-aligned frames.
#[derive(Debug, Clone)]
pub struct GridResampler {
    fps: u32,
    t0: Option<Nanos>,
    next_frame: u64,
    last: Option<CycleRecord>,
    out_of_order: u64,
}

impl GridResampler {
    /// A resampler for `fps` frames per second (`fps` ≥ 1).
    pub fn new(fps: u32) -> Self {
        Self {
            fps: fps.max(1),
            t0: None,
            next_frame: 0,
            last: None,
            out_of_order: 0,
        }
    }

    /// The grid instant of frame `k`.
    pub fn grid_time(&self, k: u64) -> Option<Nanos> {
        let t0 = self.t0?;
        let offset = (u128::from(k) * 1_000_000_000u128) / u128::from(self.fps);
        Some(Nanos(t0.0.saturating_add(offset as u64)))
    }

    /// Frames emitted so far.
    pub fn frames(&self) -> u64 {
        self.next_frame
    }

    /// Records ignored because their stamp went backwards.
    pub fn out_of_order(&self) -> u64 {
        self.out_of_order
    }

    /// Feeds one record; calls `emit(frame_index, record)` for every grid instant that this
    /// record closes (zero or more).
    pub fn push(&mut self, rec: &CycleRecord, mut emit: impl FnMut(u64, &CycleRecord)) {
        if self.t0.is_none() {
            self.t0 = Some(rec.stamp);
            emit(0, rec);
            self.next_frame = 1;
            self.last = Some(*rec);
            return;
        }
        if let Some(last) = &self.last
            && rec.stamp < last.stamp
        {
            self.out_of_order += 1;
            return;
        }
        while let Some(g) = self.grid_time(self.next_frame) {
            if g > rec.stamp {
                break;
            }
            // The newest record at or before g: this one if it lands exactly on g, else the
            // previous one (whose stamp is < g, since g was not reached before this record).
            let src = if rec.stamp == g {
                rec
            } else {
                match &self.last {
                    Some(l) => l,
                    None => rec,
                }
            };
            emit(self.next_frame, src);
            self.next_frame += 1;
        }
        self.last = Some(*rec);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(tick: u64, ns: u64) -> CycleRecord {
        CycleRecord {
            tick,
            stamp: Nanos(ns),
            ..CycleRecord::default()
        }
    }

    #[test]
    fn one_second_at_250hz_gives_31_frames_at_30fps_with_hold_semantics() {
        let mut r = GridResampler::new(30);
        let mut got = Vec::new();
        for i in 0..=250u64 {
            r.push(&rec(i, 1_000_000 + i * 4_000_000), |k, src| {
                got.push((k, src.tick))
            });
        }
        assert_eq!(got.len(), 31);
        for (n, (k, tick)) in got.iter().enumerate() {
            assert_eq!(*k, n as u64);
            // Newest record at or before k/30 s: floor((k/30) / 0.004).
            let expect = (n as u64 * 1_000_000_000 / 30) / 4_000_000;
            assert_eq!(*tick, expect, "frame {n}");
        }
    }

    #[test]
    fn gaps_repeat_the_held_record_and_backwards_stamps_are_ignored() {
        let mut r = GridResampler::new(10);
        let mut got = Vec::new();
        r.push(&rec(0, 0), |k, s| got.push((k, s.tick)));
        r.push(&rec(1, 50_000_000), |k, s| got.push((k, s.tick)));
        r.push(&rec(2, 10_000_000), |k, s| got.push((k, s.tick)));
        r.push(&rec(3, 350_000_000), |k, s| got.push((k, s.tick)));
        assert_eq!(got, vec![(0, 0), (1, 1), (2, 1), (3, 1)]);
        assert_eq!(r.out_of_order(), 1);
    }
}
