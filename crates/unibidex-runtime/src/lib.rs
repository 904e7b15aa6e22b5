//! The control loop of unibidex and its built-in inputs and followers.
//!
//! - [`tick`]: the one loop body every control loop runs (sessions, evaluation trials,
//!   benchmarks), and the last-line limiter's limits for a pipeline's follower.
//! - [`session`]: the tick loop (off-line on simulated time, or real time with low jitter).
//! - [`gate`]: the leader start gate (leader arms engage only near the followers' pose).
//! - [`scripted`]: the built-in scripted operator (VR poses or leader joints).
//! - [`replay`]: a JSON-lines input log as an input device.
//! - [`kinematic`]: an ideal kinematic follower for tests and benchmarks.
//! - [`trace`]: the per-tick JSON-lines trace.
//! - [`haptics_check`]: the haptics estimate against a simulated cell's true contact force.
//! - [`stats`]: percentiles and the end-of-run summary.
//! - [`lateness`]: the tick-lateness histogram and the machine's floor (a bare `clock_nanosleep`
//!   loop).
//! - [`stages`]: latency per stage (device → server, sample age, the step's stages, command out).
//! - [`chain`]: glass to wire, each input frame matched to the command bytes it produced.
//! - [`stop`]: clean stops on SIGINT, SIGTERM and SIGHUP, and the exit status they give.

pub mod bench;
pub mod chain;
pub mod gate;
pub mod haptics_check;
pub mod kinematic;
pub mod lateness;
pub mod press;
pub mod replay;
pub mod rt;
pub mod scripted;
pub mod session;
pub mod stages;
pub mod stats;
pub mod stop;
pub mod tick;
pub mod trace;

pub use session::{LoopReport, Session, SessionOptions};
pub use stats::Summary;
pub use tick::{TickEnd, TickOutcome, TickState, tick};

use unibidex_core::CycleRecord;

/// Sees every cycle record (trace writer, recorder, live view). Called on the control thread:
/// implementations hand the record on without blocking (except where the caller allows it).
pub trait CycleObserver {
    /// One tick's record.
    fn on_cycle(&mut self, rec: &CycleRecord);
    /// One tick's record, with the followers it came from (before they advance), for observers
    /// that read more than the record, e.g. the simulated cameras reading the scene. The
    /// session calls this one; by default it calls [`on_cycle`](Self::on_cycle).
    fn on_cycle_with(&mut self, rec: &CycleRecord, _follower: &dyn unibidex_hal::BimanualFollower) {
        self.on_cycle(rec);
    }
    /// The session ended: flush and report errors.
    fn finish(&mut self) -> Result<(), RuntimeError> {
        Ok(())
    }
}

/// Errors of the runtime.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RuntimeError {
    /// An I/O operation failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The cause.
        source: std::io::Error,
    },
    /// A background thread died.
    #[error("the {0} thread panicked")]
    Thread(&'static str),
    /// Something else failed (e.g. a recorder).
    #[error("{0}")]
    Other(String),
}
