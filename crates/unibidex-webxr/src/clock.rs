//! The monotonic clock that stamps VR samples.

use std::sync::OnceLock;
use std::time::Instant;
use unibidex_core::Nanos;

static EPOCH: OnceLock<Instant> = OnceLock::new();

/// The process-wide epoch of [`now`] (set on first use).
pub fn epoch() -> Instant {
    *EPOCH.get_or_init(Instant::now)
}

/// Monotonic time since [`epoch`]. Allocation-free.
pub fn now() -> Nanos {
    Nanos(u64::try_from(epoch().elapsed().as_nanos()).unwrap_or(u64::MAX))
}
