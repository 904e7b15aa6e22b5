//! Episode control: the commands, and the builder that turns a stream of cycle records into the
//! frames of one episode.

use crate::dataset::EpisodeFrames;
use crate::features::FeatureSet;
use crate::resample::GridResampler;
use unibidex_core::{Buttons, CycleRecord};

/// An interned task string (see [`Recorder::intern_task`](crate::Recorder::intern_task)), so the
/// control thread can start an episode without allocating.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct TaskId(pub u32);

/// An episode command from the operator (keys, a VR button, a pedal) or a script.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EpisodeCmd {
    /// Start an episode with this task (a running episode is saved first).
    Start(TaskId),
    /// Stop the running episode and save it.
    Stop,
    /// Stop the running episode and throw it away.
    Discard,
}

pub use unibidex_hal::pedal::EpisodeAction;

/// The episode state machine of the operator inputs: maps the device's edge-triggered buttons
/// and pedal presses ([`EpisodeAction`]) to episode commands, and follows the commands other
/// inputs (terminal keys) send, so every input sees the same "is an episode running" state.
/// `record_toggle` / [`EpisodeAction::Toggle`] starts (with `task`) or stops, `discard` throws
/// the running take away. Allocation-free; call it on the control thread.
#[derive(Debug, Clone, Copy, Default)]
pub struct ButtonControl {
    /// The task new episodes get.
    pub task: TaskId,
    recording: bool,
}

impl ButtonControl {
    /// A mapper starting episodes with `task`.
    pub fn new(task: TaskId) -> Self {
        Self {
            task,
            recording: false,
        }
    }

    /// `true` while an episode started from the buttons is running.
    pub fn recording(&self) -> bool {
        self.recording
    }

    /// The command the buttons of one sample ask for, if any (discard wins over toggle).
    pub fn on_buttons(&mut self, b: &Buttons) -> Option<EpisodeCmd> {
        if b.discard && self.recording {
            return self.apply(EpisodeAction::Discard);
        }
        if b.record_toggle {
            return self.apply(EpisodeAction::Toggle);
        }
        None
    }

    /// The command an action asks for now, if any.
    pub fn apply(&mut self, action: EpisodeAction) -> Option<EpisodeCmd> {
        let cmd = match action {
            EpisodeAction::Discard if !self.recording => return None,
            EpisodeAction::Discard => EpisodeCmd::Discard,
            EpisodeAction::Toggle if self.recording => EpisodeCmd::Stop,
            EpisodeAction::Toggle | EpisodeAction::Next => EpisodeCmd::Start(self.task),
        };
        self.observe(cmd);
        Some(cmd)
    }

    /// Follows a command sent by another input (terminal keys, a script).
    pub fn observe(&mut self, cmd: EpisodeCmd) {
        self.recording = matches!(cmd, EpisodeCmd::Start(_));
    }
}

/// A finished episode, ready to be saved.
#[derive(Debug)]
pub struct FinishedEpisode {
    /// Its task.
    pub task: String,
    /// Its frames.
    pub frames: EpisodeFrames,
    /// Tick of its first record.
    pub first_tick: u64,
}

/// Builds the frames of the running episode.
#[derive(Debug)]
pub struct EpisodeBuilder {
    features: FeatureSet,
    fps: u32,
    active: Option<(String, GridResampler, EpisodeFrames, Option<u64>)>,
}

impl EpisodeBuilder {
    /// A builder for `features` at `fps`.
    pub fn new(features: FeatureSet, fps: u32) -> Self {
        Self {
            features,
            fps,
            active: None,
        }
    }

    /// `true` while an episode is running.
    pub fn is_recording(&self) -> bool {
        self.active.is_some()
    }

    /// Frames of the running episode so far.
    pub fn frames(&self) -> usize {
        self.active.as_ref().map_or(0, |a| a.2.len())
    }

    /// Starts an episode; returns the running one, finished, if there was one.
    pub fn start(&mut self, task: &str) -> Option<FinishedEpisode> {
        let prev = self.stop();
        self.active = Some((
            task.to_string(),
            GridResampler::new(self.fps),
            EpisodeFrames::new(&self.features),
            None,
        ));
        prev
    }

    /// Feeds one record to the running episode (ignored when none runs); returns the indices
    /// of the rows it completed (see [`row_instant`](Self::row_instant)).
    pub fn push(&mut self, rec: &CycleRecord) -> std::ops::Range<u64> {
        let features = &self.features;
        if let Some((_, resampler, frames, first)) = &mut self.active {
            first.get_or_insert(rec.tick);
            let before = resampler.frames();
            resampler.push(rec, |_, src| frames.push(features, src));
            before..resampler.frames()
        } else {
            0..0
        }
    }

    /// The instant of row `k` of the running episode (its first record's stamp + `k / fps`).
    pub fn row_instant(&self, k: u64) -> Option<unibidex_core::Nanos> {
        self.active.as_ref().and_then(|a| a.1.grid_time(k))
    }

    /// Stops the running episode and hands it over.
    pub fn stop(&mut self) -> Option<FinishedEpisode> {
        self.active
            .take()
            .map(|(task, _, frames, first)| FinishedEpisode {
                task,
                frames,
                first_tick: first.unwrap_or(0),
            })
    }

    /// Throws the running episode away; returns its frame count.
    pub fn discard(&mut self) -> Option<usize> {
        self.active.take().map(|a| a.2.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buttons_toggle_and_discard() {
        let mut c = ButtonControl::new(TaskId(3));
        let toggle = Buttons {
            record_toggle: true,
            ..Buttons::default()
        };
        let discard = Buttons {
            discard: true,
            ..Buttons::default()
        };
        assert_eq!(c.on_buttons(&Buttons::default()), None);
        assert_eq!(c.on_buttons(&discard), None);
        assert_eq!(c.on_buttons(&toggle), Some(EpisodeCmd::Start(TaskId(3))));
        assert_eq!(c.on_buttons(&toggle), Some(EpisodeCmd::Stop));
        assert_eq!(c.on_buttons(&toggle), Some(EpisodeCmd::Start(TaskId(3))));
        assert_eq!(c.on_buttons(&discard), Some(EpisodeCmd::Discard));
        assert!(!c.recording());
    }

    #[test]
    fn actions_share_the_state_with_buttons_and_other_inputs() {
        let mut c = ButtonControl::new(TaskId(1));
        let start = Some(EpisodeCmd::Start(TaskId(1)));
        assert_eq!(c.apply(EpisodeAction::Discard), None);
        assert_eq!(c.apply(EpisodeAction::Next), start);
        assert_eq!(c.apply(EpisodeAction::Next), start);
        assert!(c.recording());
        let toggle = Buttons {
            record_toggle: true,
            ..Buttons::default()
        };
        // The VR button stops what the pedal started.
        assert_eq!(c.on_buttons(&toggle), Some(EpisodeCmd::Stop));
        assert_eq!(c.apply(EpisodeAction::Toggle), start);
        // A terminal `x` stops it: the next toggle starts again.
        c.observe(EpisodeCmd::Stop);
        assert_eq!(c.apply(EpisodeAction::Toggle), start);
        assert_eq!(c.apply(EpisodeAction::Discard), Some(EpisodeCmd::Discard));
        assert!(!c.recording());
    }
}
