//! Stopping a session from outside: SIGINT (Ctrl-C), SIGTERM and SIGHUP.
//!
//! [`install_signal_handlers`] makes the first of these signals a clean stop: the running
//! session ends at its next tick through its normal stop path (the arms hold, observers finish,
//! a recording in progress is saved), and the signal is remembered so that the command can exit
//! with `128 + signal` ([`exit_status`]). A second signal exits at once with `128 +` that signal,
//! without waiting for anything; what is on disk is then left to the recorder's crash safety
//! (the dataset writer's rollback on reopen, the raw log's readable prefix, from which
//! `dataset repair` and `dataset export` rebuild the episode that was cut).
//!
//! A stop can also be asked for from inside ([`request_stop`]); it ends the session the same way
//! but does not change the exit status.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static STOP: AtomicBool = AtomicBool::new(false);
/// What a stop does, as the line said on the first signal tells it ([`set_stop_description`]).
static WHAT: std::sync::OnceLock<&'static str> = std::sync::OnceLock::new();

/// The default of [`set_stop_description`]: what a control session does on a stop.
pub const SESSION_STOP: &str = "the arms hold, a recording in progress is finished";

/// Sets what a stop does in this program, for the line said on the first signal (`SIGINT:
/// stopping (DESCRIPTION); send it again to quit at once`). Default [`SESSION_STOP`]; only the
/// first call counts.
pub fn set_stop_description(what: &'static str) {
    let _ = WHAT.set(what);
}
static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// The signals that stop a session.
pub const STOP_SIGNALS: [i32; 3] = [
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGHUP,
];

/// Asks every running session to stop at its next tick (the arms are then held).
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// Whether a stop was asked for (by a signal or by [`request_stop`]).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// The signal that stopped the session, if one did.
pub fn stop_signal() -> Option<i32> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// The exit status that says how the process ended: 0, or `128 + signal` after a stop by a
/// signal (130 for SIGINT, 143 for SIGTERM, 129 for SIGHUP).
pub fn exit_status() -> u8 {
    stop_signal().map_or(0, |s| u8::try_from(128 + s).unwrap_or(u8::MAX))
}

/// The usual name of a stop signal (`SIGINT`, `SIGTERM`, `SIGHUP`).
pub fn signal_name(sig: i32) -> &'static str {
    match sig {
        signal_hook::consts::SIGINT => "SIGINT",
        signal_hook::consts::SIGTERM => "SIGTERM",
        signal_hook::consts::SIGHUP => "SIGHUP",
        _ => "a signal",
    }
}

/// Makes SIGINT, SIGTERM and SIGHUP stop the running session cleanly, and a second one of them
/// exit at once with `128 +` that signal. The first signal is taken on a thread of their own
/// (nothing runs in the signal handler but signal-hook's flag and self-pipe writes); the second
/// exits from the handler itself, so it works even while the first stop is stuck (a full disk, a
/// blocked pipe). Call it once, before the session starts.
pub fn install_signal_handlers() -> std::io::Result<()> {
    let armed = std::sync::Arc::new(AtomicBool::new(false));
    for sig in STOP_SIGNALS {
        // Registered first, so the first signal finds the flag still down and only arms it.
        signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, armed.clone())?;
        signal_hook::flag::register(sig, armed.clone())?;
    }
    let mut signals = signal_hook::iterator::Signals::new(STOP_SIGNALS)?;
    std::thread::Builder::new()
        .name("unibidex-signals".into())
        .spawn(move || {
            for sig in signals.forever() {
                on_signal(sig);
            }
        })?;
    Ok(())
}

fn on_signal(sig: i32) {
    if SIGNAL
        .compare_exchange(0, sig, Ordering::SeqCst, Ordering::SeqCst)
        .is_ok()
    {
        STOP.store(true, Ordering::SeqCst);
        let name = signal_name(sig);
        tracing::info!(signal = name, "stop requested");
        // Said on stderr whatever the log level: the operator must know the stop was heard.
        let what = WHAT.get().copied().unwrap_or(SESSION_STOP);
        say(&format!(
            "{name}: stopping ({what}); send it again to quit at once"
        ));
    }
}

/// Writes one line to stderr, ignoring a closed or failing stderr.
fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_and_statuses() {
        assert_eq!(signal_name(signal_hook::consts::SIGINT), "SIGINT");
        assert_eq!(signal_name(signal_hook::consts::SIGTERM), "SIGTERM");
        assert_eq!(128 + signal_hook::consts::SIGINT, 130);
        assert_eq!(128 + signal_hook::consts::SIGTERM, 143);
        assert_eq!(exit_status(), 0);
    }
}
