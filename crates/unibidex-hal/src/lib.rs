//! The edge traits of unibidex.
//!
//! Everything that talks to the outside world plugs in behind one of three traits: an
//! [`InputDevice`] (VR page, leader arms, scripted operator, replayed log), a [`BimanualFollower`]
//! (the simulated cell, a pair of xArm drivers, emulators) and a [`HapticOutput`] (leader goal
//! currents, VR vibration). The control loop only ever calls these non-blocking methods; drivers do
//! their I/O on their own threads and meet the loop through latest-value slots.
//!
//! Besides the traits: the last-line command limiter ([`limiter`]) and the foot-pedal driver for
//! episode control ([`pedal`]).

use unibidex_core::{Bimanual, FollowerState, HapticCue, JointCommand, Modality, Nanos, Sample};

pub mod limiter;
pub mod output;
pub mod pedal;

pub use limiter::{
    CommandLimiter, FollowerLimits, Intervention, InterventionCounts, LimiterCounts, LimiterReport,
};
pub use output::{HapticStage, OutputStages, SharedHistogram, StageSource};

/// Errors a device can report to the control loop. `Copy` with static text so that reporting
/// never allocates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DeviceError {
    /// The device is not connected (yet, or any more).
    #[error("device disconnected: {0}")]
    Disconnected(&'static str),
    /// The device reported a fault; the code is device-specific.
    #[error("device fault {code}: {what}")]
    Fault {
        /// Device-specific fault code.
        code: u32,
        /// What the code means.
        what: &'static str,
    },
    /// The device rejected a command.
    #[error("command rejected: {0}")]
    Rejected(&'static str),
}

/// What [`InputDevice::poll`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Poll {
    /// A new sample was written.
    Fresh,
    /// No new sample since the last poll; the output holds the last one.
    Stale,
    /// The device is gone; the output is unchanged.
    Disconnected,
    /// The input has ended (a scripted operator or a replayed log ran out).
    Ended,
}

/// An operator input device.
pub trait InputDevice: Send {
    /// Which modality this device provides.
    fn modality(&self) -> Modality;

    /// Writes the newest sample at or before `now` into `out`. Never blocks.
    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll;

    /// Observes the follower state (used by simulated operators that close the loop on the tool).
    /// The default ignores it.
    fn observe(&mut self, _now: Nanos, _state: &Bimanual<FollowerState>) {}

    /// What the device's decoder refused before any sample reached the pipeline (lines of a
    /// replayed log that do not parse, samples with unusable timestamps). The default is none.
    fn decode_counts(&self) -> DecodeCounts {
        DecodeCounts::default()
    }

    /// Where the newest sample (the one the last fresh [`poll`](Self::poll) wrote) began and
    /// when it reached this process, for the device → server latency. The default, `None`, is
    /// for inputs whose samples begin where they arrive (scripted, replayed): zero by definition.
    fn sample_timing(&self) -> Option<SampleTiming> {
        None
    }

    /// The uncertainty of the device clock's offset that [`SampleTiming::origin`] carries
    /// (e.g. half the best round trip of the clock probes). `None`: no device clock involved.
    fn clock_offset_uncertainty(&self) -> Option<Nanos> {
        None
    }

    /// Whether a sample newer than the last fresh [`poll`](Self::poll)'s has arrived, without
    /// taking it (lock-free; for a loop that runs a tick on a sample's arrival). The default,
    /// `false`, is for inputs whose samples follow the loop's own time (scripted, replayed).
    fn fresh_pending(&self) -> bool {
        false
    }
}

/// The journey of one input sample into this process (see [`InputDevice::sample_timing`]), on
/// the control loop's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SampleTiming {
    /// When the sample began: the XR frame time of a VR page (through the clock offset), the
    /// start of a leader arm's bus read.
    pub origin: Nanos,
    /// When it reached this process: the server's receipt, the bus read's completion.
    pub arrival: Nanos,
}

/// Input a device read but could not turn into samples (see [`InputDevice::decode_counts`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecodeCounts {
    /// Lines or messages that could not be parsed.
    pub parse_errors: u64,
    /// Samples skipped for a timestamp that is not finite, out of range or out of order.
    pub bad_timestamps: u64,
}

/// A bimanual follower: two arms that take joint commands and report their state.
pub trait BimanualFollower: Send {
    /// Writes the latest state of both arms into `out`. Never blocks.
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError>;

    /// Sends one command per arm (latest-value semantics). Never blocks.
    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError>;

    /// The next [`command`](Self::command) was produced from an input sample that originated at
    /// `origin` (the session's clock), or `None` when this tick used no new sample. A follower
    /// with a wire of its own measures glass to wire, from `origin` to that command's bytes on
    /// the wire, and returns `true` (reporting it through [`OutputStages::glass_to_wire`]);
    /// the default returns `false`, and the control loop counts the command's hand-off as its
    /// wire. Allocation-free; called on every tick before `command`.
    fn wire_origin(&mut self, _origin: Option<Nanos>) -> bool {
        false
    }

    /// Advances simulated time by `dt` seconds. Hardware ignores it (time passes by itself).
    fn advance(&mut self, _dt: f64) {}

    /// Stops both arms (hold position). Must be safe to call at any time.
    fn hold(&mut self);

    /// Emergency stop of both arms.
    fn estop(&mut self) {
        self.hold();
    }

    /// Writes the world pose of every body of a simulated scene into `out` (for the simulated
    /// cameras) and returns `true`; followers without a scene (hardware) return `false`.
    fn scene_state(&self, _out: &mut unibidex_core::SceneState) -> bool {
        false
    }

    /// The contact force the environment exerts on each arm, from a simulator's contact solver
    /// (world frame, N; the ground truth of the haptics estimate), or `None` (hardware).
    fn contact_force(&self) -> Option<Bimanual<[f64; 3]>> {
        None
    }

    /// What a last-line limiter ([`CommandLimiter`]) in front of these followers has done so far
    /// (commands checked, interventions per arm and reason), or `None` without one. Lock-free
    /// and allocation-free: observers read it every tick.
    fn interventions(&self) -> Option<LimiterReport> {
        None
    }

    /// A handle on what these followers measure of their output (command out, follower), read
    /// off the control thread, or `None` for a follower that measures neither.
    fn output_stages(&self) -> Option<std::sync::Arc<dyn OutputStages>> {
        None
    }
}

/// A boxed follower is a follower (so that wrappers such as [`CommandLimiter`] take one).
impl<F: BimanualFollower + ?Sized> BimanualFollower for Box<F> {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        (**self).read(out)
    }

    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        (**self).command(cmd)
    }

    fn wire_origin(&mut self, origin: Option<Nanos>) -> bool {
        (**self).wire_origin(origin)
    }

    fn advance(&mut self, dt: f64) {
        (**self).advance(dt);
    }

    fn hold(&mut self) {
        (**self).hold();
    }

    fn estop(&mut self) {
        (**self).estop();
    }

    fn scene_state(&self, out: &mut unibidex_core::SceneState) -> bool {
        (**self).scene_state(out)
    }

    fn contact_force(&self) -> Option<Bimanual<[f64; 3]>> {
        (**self).contact_force()
    }

    fn interventions(&self) -> Option<LimiterReport> {
        (**self).interventions()
    }

    fn output_stages(&self) -> Option<std::sync::Arc<dyn OutputStages>> {
        (**self).output_stages()
    }
}

/// A haptic output on the operator side.
pub trait HapticOutput: Send {
    /// Renders one tick's cues. Never blocks.
    fn render(&mut self, cue: &Bimanual<HapticCue>);

    /// Stops all haptic output.
    fn silence(&mut self);

    /// The output's own stage (the cue to its bytes on the device), where it measures one.
    fn stage(&self) -> Option<std::sync::Arc<dyn HapticStage>> {
        None
    }
}

/// A haptic output that does nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoHaptics;

impl HapticOutput for NoHaptics {
    fn render(&mut self, _cue: &Bimanual<HapticCue>) {}
    fn silence(&mut self) {}
}
