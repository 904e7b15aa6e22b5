//! Real-time scheduling of the control thread: where the process may, a real-time session's
//! control thread runs in the `SCHED_FIFO` class, so camera renderers, video encoders and other
//! work on the same cores cannot delay its ticks; where it may not, it says so once and runs in the
//! normal class.

/// The `SCHED_FIFO` priority the control thread asks for (1–99; the default of `chrt -f`).
pub const CONTROL_PRIORITY: i32 = 50;

/// What [`raise_control_thread`] achieved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scheduling {
    /// The calling thread now runs in `SCHED_FIFO` at this priority.
    Fifo(i32),
    /// The process may not use a real-time class (no `CAP_SYS_NICE`, or an `RLIMIT_RTPRIO` of 0):
    /// the thread stays in the normal class.
    Normal,
}

/// Puts the calling thread (only it: threads it starts later inherit the class, threads started
/// before keep theirs) in `SCHED_FIFO` at `priority`, or leaves it as it is and says why once.
/// Set `UNIBIDEX_NO_RT=1` to keep the normal class.
pub fn raise_control_thread(priority: i32) -> Scheduling {
    if std::env::var_os("UNIBIDEX_NO_RT").is_some() {
        return Scheduling::Normal;
    }
    let param = libc::sched_param {
        sched_priority: priority.clamp(1, 99),
    };
    // SAFETY: `sched_setscheduler` with pid 0 changes only the calling thread's policy; `param`
    // is a valid, initialised struct that outlives the call.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        tracing::info!(priority, "control thread runs in SCHED_FIFO");
        Scheduling::Fifo(param.sched_priority)
    } else {
        let e = std::io::Error::last_os_error();
        tracing::warn!(
            "control thread stays in the normal scheduling class ({e}): ticks may be late while \
             other work (cameras, encoders) loads the cores; run as root, with CAP_SYS_NICE or an \
             RLIMIT_RTPRIO for real-time scheduling"
        );
        Scheduling::Normal
    }
}

/// Returns the calling thread to the normal class (after a real-time session).
pub fn lower_control_thread() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: as in `raise_control_thread`; SCHED_OTHER takes priority 0.
    let _ = unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
}
