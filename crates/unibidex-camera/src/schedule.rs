//! [`FrameSchedule`]: when a simulated camera takes its frames, on the control thread.
//!
//! A dataset row `k` holds, of every stream, the newest sample at or before the row's instant
//! `t0 + k / fps` (`t0`: the stamp of the episode's first tick). A simulated camera following the
//! same grid renders exactly the tick each row holds: the tick whose stamp is at or before a grid
//! instant and whose successor's is after it. The grid restarts at every episode start
//! ([`FrameSchedule::rephase`]), so a camera at the dataset's rate gives each row the render of
//! that row's own state.

use unibidex_core::Nanos;

/// The frame instants of a simulated camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameSchedule {
    fps: u32,
    t0: Option<Nanos>,
    next: u64,
}

impl FrameSchedule {
    /// A schedule at `fps` frames per second (at least 1) starting at the first tick.
    pub fn new(fps: u32) -> Self {
        Self {
            fps: fps.max(1),
            t0: None,
            next: 0,
        }
    }

    /// The grid instant of frame `k`.
    pub fn instant(&self, k: u64) -> Option<Nanos> {
        let t0 = self.t0?;
        let off = u128::from(k) * 1_000_000_000 / u128::from(self.fps);
        Some(Nanos(t0.0.saturating_add(off as u64)))
    }

    /// Restarts the grid at the next tick (an episode starts there).
    pub fn rephase(&mut self) {
        self.t0 = None;
        self.next = 0;
    }

    /// Whether the tick at `stamp`, whose successor is expected at `next_stamp`, is the newest
    /// tick at or before one of the grid's instants (then its state is rendered).
    pub fn due(&mut self, stamp: Nanos, next_stamp: Nanos) -> bool {
        if self.t0.is_none() {
            self.t0 = Some(stamp);
            self.next = 1;
            self.skip_to(next_stamp);
            return true;
        }
        let mut due = false;
        while let Some(g) = self.instant(self.next) {
            if g >= next_stamp {
                break;
            }
            if g >= stamp {
                due = true;
            }
            self.next += 1;
        }
        due
    }

    fn skip_to(&mut self, next_stamp: Nanos) {
        while self.instant(self.next).is_some_and(|g| g < next_stamp) {
            self.next += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ticks a row-`k` zero-order hold picks: the newest tick at or before `t0 + k/fps`.
    fn held_ticks(t0_tick: u64, dt: u64, fps: u64, until_tick: u64) -> Vec<u64> {
        let t0 = t0_tick * dt;
        let mut out = Vec::new();
        let mut k = 0;
        loop {
            let g = t0 + k * 1_000_000_000 / fps;
            let tick = g / dt;
            if tick > until_tick {
                break;
            }
            if out.last() != Some(&tick) {
                out.push(tick);
            }
            k += 1;
        }
        out
    }

    #[test]
    fn renders_exactly_the_ticks_the_rows_hold_and_rephases_at_episode_start() {
        let dt = 4_000_000u64;
        let mut s = FrameSchedule::new(30);
        let mut due = Vec::new();
        for tick in 0..=1000u64 {
            if tick == 377 {
                s.rephase();
            }
            if s.due(Nanos(tick * dt), Nanos((tick + 1) * dt)) {
                due.push(tick);
            }
        }
        let before: Vec<u64> = due.iter().copied().filter(|&t| t < 377).collect();
        let after: Vec<u64> = due.iter().copied().filter(|&t| t >= 377).collect();
        let want_before: Vec<u64> = held_ticks(0, dt, 30, 376);
        assert_eq!(before, want_before);
        assert_eq!(after, held_ticks(377, dt, 30, 1000));
        assert_eq!(after[0], 377);
    }

    #[test]
    fn a_camera_faster_than_the_ticks_renders_every_tick_once() {
        let mut s = FrameSchedule::new(500);
        let n = (0..100u64)
            .filter(|&t| s.due(Nanos(t * 4_000_000), Nanos((t + 1) * 4_000_000)))
            .count();
        assert_eq!(n, 100);
    }
}
