//! The monotonic clock that stamps VR samples: the process-wide clock of `unibidex-core`, so that
//! the control loop and every device agree on what "now" is.

use unibidex_core::Nanos;

/// Starts the process-wide clock if nothing has yet (harmless to call again).
pub fn epoch() {
    let _ = unibidex_core::monotonic_now();
}

/// Monotonic time on the process-wide clock. Allocation-free.
pub fn now() -> Nanos {
    unibidex_core::monotonic_now()
}
