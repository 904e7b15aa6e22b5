//! The recorder as a cycle observer: [`RecordObserver`] hands every cycle record to a recorder
//! and drives its episodes (one per scripted motion, or start/stop/discard from the device's
//! buttons, a foot pedal and the terminal keys, all through one
//! [`ButtonControl`](crate::episode::ButtonControl) state), so that every front end (the
//! commands, the evaluation, a program of its own) gets the same episodes.

/// What renders frames on the control thread at the ticks the dataset rows hold (the simulated
/// cameras): called with each cycle record and the followers it came from.
pub trait FrameFeed: Send {
    /// One tick; `episode_started` says an episode started at this tick (the frame grid
    /// restarts).
    fn on_tick(
        &mut self,
        rec: &unibidex_core::CycleRecord,
        follower: &dyn unibidex_hal::BimanualFollower,
        episode_started: bool,
    );
}

/// Hands every cycle to a recorder and drives its episodes: one episode per scripted motion, or
/// start/stop/discard from the device's buttons, a foot pedal and the terminal keys, all through
/// one [`ButtonControl`](crate::episode::ButtonControl) state.
pub struct RecordObserver {
    sink: crate::RecorderSink,
    schedule: Vec<(f64, f64, crate::TaskId)>,
    current: Option<usize>,
    buttons: crate::episode::ButtonControl,
    keys: Option<std::sync::mpsc::Receiver<crate::EpisodeCmd>>,
    pedal: Option<crate::PedalInput>,
    sim_feed: Option<Box<dyn FrameFeed>>,
    started_now: bool,
    on_interrupt: OnInterrupt,
    /// The last cycle's stamp and the one before, s.
    last_t: (f64, f64),
    /// The cell's body poses for the raw log's `/scene/poses` (preallocated), and when they
    /// are next due, ns of session time.
    scene: Box<unibidex_core::SceneState>,
    next_scene_ns: Option<u64>,
    /// The limiter's holds last handed to the raw log.
    limiter_held: u64,
}

/// What a stop by a signal does with the episode being recorded (`--on-interrupt`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnInterrupt {
    /// Save it, as a normal stop does.
    #[default]
    Save,
    /// Discard it.
    Discard,
}

impl OnInterrupt {
    /// The command that ends the episode in progress: `Stop` (save) after a normal end or with
    /// `save`, `Discard` after a stop by a signal with `discard`.
    pub fn final_command(self) -> crate::EpisodeCmd {
        match (self, unibidex_runtime::stop::stop_signal()) {
            (Self::Discard, Some(_)) => crate::EpisodeCmd::Discard,
            _ => crate::EpisodeCmd::Stop,
        }
    }
}

/// Reads episode commands typed on the terminal (one per line: `s` start, `x` stop and save,
/// `d` discard) on a thread of its own.
pub fn terminal_episode_keys(task: crate::TaskId) -> std::sync::mpsc::Receiver<crate::EpisodeCmd> {
    let (tx, rx) = std::sync::mpsc::channel();
    let _ = std::thread::Builder::new()
        .name("unibidex-keys".into())
        .spawn(move || {
            use std::io::BufRead;
            for line in std::io::stdin().lock().lines() {
                let Ok(line) = line else { break };
                let cmd = match line.trim() {
                    "s" | "start" => crate::EpisodeCmd::Start(task),
                    "x" | "stop" => crate::EpisodeCmd::Stop,
                    "d" | "discard" => crate::EpisodeCmd::Discard,
                    "" => continue,
                    other => {
                        eprintln!(
                            "unknown key `{other}`: s = start, x = stop and save, d = discard"
                        );
                        continue;
                    }
                };
                if tx.send(cmd).is_err() {
                    break;
                }
            }
        });
    rx
}

impl RecordObserver {
    /// An observer feeding `recorder`; `schedule` (possibly empty) gives scripted episodes and
    /// `task` the task of button-started ones.
    pub fn new(
        recorder: &crate::Recorder,
        schedule: &[(f64, f64, &'static str)],
        task: &str,
    ) -> Self {
        Self {
            sink: recorder.sink(),
            schedule: schedule
                .iter()
                .map(|(a, b, n)| (*a, *b, recorder.intern_task(n)))
                .collect(),
            current: None,
            buttons: crate::episode::ButtonControl::new(recorder.intern_task(task)),
            keys: None,
            pedal: None,
            sim_feed: None,
            started_now: false,
            on_interrupt: OnInterrupt::Save,
            last_t: (0.0, 0.0),
            scene: Box::default(),
            next_scene_ns: None,
            limiter_held: 0,
        }
    }

    /// Also takes episode actions from a foot pedal (ignored with a scripted schedule, whose
    /// motions are the episodes).
    pub fn with_pedal(mut self, pedal: Option<crate::PedalInput>) -> Self {
        if pedal.is_some() && !self.schedule.is_empty() {
            tracing::warn!(
                "the scripted operator records one episode per motion: the pedal is not used"
            );
        }
        self.pedal = pedal;
        self
    }

    /// What a stop by a signal does with the episode in progress (default: save it).
    pub fn with_on_interrupt(mut self, on_interrupt: impl Into<OnInterrupt>) -> Self {
        self.on_interrupt = on_interrupt.into();
        self
    }

    /// Also takes episode commands typed on the terminal (see [`terminal_episode_keys`]).
    pub fn with_terminal_keys(mut self, recorder: &crate::Recorder, task: &str) -> Self {
        eprintln!(
            "recording: type s + Enter to start an episode, x to stop and save, d to discard"
        );
        self.keys = Some(terminal_episode_keys(recorder.intern_task(task)));
        self
    }
}

impl RecordObserver {
    fn send(&mut self, cmd: crate::EpisodeCmd) {
        use crate::CycleSink;
        if matches!(cmd, crate::EpisodeCmd::Start(_)) {
            self.started_now = true;
        }
        self.sink.episode(cmd);
    }

    /// Issues this tick's episode commands.
    fn episode_commands(&mut self, rec: &unibidex_core::CycleRecord) {
        use crate::EpisodeCmd;
        let t = rec.stamp.as_secs_f64();
        self.last_t = (t, self.last_t.0);
        if !self.schedule.is_empty() {
            let idx = self.schedule.iter().position(|(a, b, _)| t >= *a && t < *b);
            if idx != self.current {
                match idx {
                    Some(i) => self.send(EpisodeCmd::Start(self.schedule[i].2)),
                    None => self.send(EpisodeCmd::Stop),
                }
                self.current = idx;
            }
        } else {
            if rec.input_fresh
                && let Some(cmd) = self.buttons.on_buttons(&rec.sample.buttons)
            {
                self.send(cmd);
            }
            if let Some(pedal) = &self.pedal {
                let mut cmds = [None; 4];
                for slot in &mut cmds {
                    match pedal.try_action() {
                        Some(action) => *slot = self.buttons.apply(action),
                        None => break,
                    }
                }
                for cmd in cmds.into_iter().flatten() {
                    self.send(cmd);
                }
            }
        }
        if let Some(keys) = &self.keys {
            let mut cmds = [None; 4];
            for slot in &mut cmds {
                match keys.try_recv() {
                    Ok(cmd) => *slot = Some(cmd),
                    Err(_) => break,
                }
            }
            for cmd in cmds.into_iter().flatten() {
                self.buttons.observe(cmd);
                self.send(cmd);
            }
        }
    }

    /// Also triggers the simulated cameras (or any [`FrameFeed`]) on the dataset's frame grid.
    pub fn with_sim_cameras<F: FrameFeed + 'static>(mut self, feed: Option<F>) -> Self {
        self.sim_feed = feed.map(|f| Box::new(f) as Box<dyn FrameFeed>);
        self
    }
}

impl unibidex_runtime::CycleObserver for RecordObserver {
    fn on_cycle(&mut self, rec: &unibidex_core::CycleRecord) {
        use crate::CycleSink;
        self.started_now = false;
        self.episode_commands(rec);
        self.sink.push(rec);
    }

    fn on_cycle_with(
        &mut self,
        rec: &unibidex_core::CycleRecord,
        follower: &dyn unibidex_hal::BimanualFollower,
    ) {
        use crate::CycleSink;
        self.started_now = false;
        self.episode_commands(rec);
        if let Some(feed) = self.sim_feed.as_mut() {
            feed.on_tick(rec, follower, self.started_now);
        }
        self.sink.push(rec);
        // The limiter's counts, on every tick it intervened in.
        if let Some(l) = follower.interventions()
            && l.held() != self.limiter_held
        {
            self.limiter_held = l.held();
            self.sink.push_limiter(rec, &l);
        }
        let period_ns = (1e9 / crate::rawlog::SCENE_POSES_HZ) as u64;
        let t = rec.stamp.0;
        let due = self.next_scene_ns.is_none_or(|next| t >= next);
        if due && follower.scene_state(&mut self.scene) {
            self.scene.stamp = rec.stamp;
            self.scene.tick = rec.tick;
            // On a fixed grid of session time (a late tick does not shift it).
            let next = self.next_scene_ns.map_or(t, |n| n) + period_ns;
            self.next_scene_ns = Some(if next <= t { t + period_ns } else { next });
            self.sink.push_scene(&self.scene);
        }
    }

    fn finish(&mut self) -> Result<(), unibidex_runtime::RuntimeError> {
        use crate::{CycleSink, EpisodeCmd};
        if self.current.is_some() || self.buttons.recording() || self.keys.is_some() {
            let cmd = self.on_interrupt.final_command();
            if cmd == EpisodeCmd::Discard && (self.current.is_some() || self.buttons.recording()) {
                eprintln!(
                    "interrupted: the episode in progress is discarded (--on-interrupt discard)"
                );
            }
            // A scripted motion that ends with the session's last tick is complete: a normal
            // stop. Any other episode still running is cut off by the end of the session, which
            // the recorder handles by its rule (saved and marked, or dropped: --drop-partial).
            let (t, prev) = self.last_t;
            let complete = self
                .current
                .is_some_and(|i| t + (t - prev).max(0.0) >= self.schedule[i].1 - 1e-9);
            if cmd == EpisodeCmd::Discard || complete {
                self.sink.episode(cmd);
            }
        }

        Ok(())
    }
}
