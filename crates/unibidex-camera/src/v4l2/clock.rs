//! Driver timestamps onto the control loop's clock.
//!
//! V4L2 stamps buffers with `CLOCK_MONOTONIC`; the loop's clock
//! ([`unibidex_core::monotonic_now`]) counts from a process-wide epoch. The two tick together, so
//! one offset, measured once, maps one onto the other.

use unibidex_core::{Nanos, monotonic_now};

/// `clock_gettime(CLOCK_MONOTONIC)`, ns.
pub fn clock_monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec.max(0) as u64) * 1_000_000_000 + ts.tv_nsec.max(0) as u64
}

/// The offset from `CLOCK_MONOTONIC` to the loop's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockMap {
    /// `monotonic_now() − CLOCK_MONOTONIC`, ns.
    pub offset_ns: i128,
}

impl ClockMap {
    /// Measures the offset: the tightest of several `now / clock_gettime / now` brackets.
    pub fn measure() -> Self {
        let mut best: Option<(u64, i128)> = None;
        for _ in 0..16 {
            let a = monotonic_now().0;
            let m = clock_monotonic_ns();
            let b = monotonic_now().0;
            let width = b.saturating_sub(a);
            let mid = (a as i128 + b as i128) / 2;
            let off = mid - m as i128;
            if best.is_none_or(|(w, _)| width < w) {
                best = Some((width, off));
            }
        }
        Self {
            offset_ns: best.map_or(0, |(_, o)| o),
        }
    }

    /// A `CLOCK_MONOTONIC` instant on the loop's clock (`None` before the loop clock's epoch).
    pub fn map(&self, mono_ns: u64) -> Option<Nanos> {
        let t = mono_ns as i128 + self.offset_ns;
        (t >= 0 && t <= u64::MAX as i128).then_some(Nanos(t as u64))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn now_maps_onto_now() {
        let m = ClockMap::measure();
        let before = monotonic_now();
        let mapped = m.map(clock_monotonic_ns()).map(|n| n.0 as i128);
        let after = monotonic_now();
        let mapped = mapped.unwrap_or(-1);
        assert!(
            mapped >= before.0 as i128 - 200_000,
            "{mapped} vs {before:?}"
        );
        assert!(mapped <= after.0 as i128 + 200_000, "{mapped} vs {after:?}");
    }
}
