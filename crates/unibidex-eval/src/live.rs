//! A subtask run with a person at the controls (`unibidex eval --operator vr|leader:…`): the
//! scene staged as in the automated suite ([`crate::judge::stage`]), the real-time control loop
//! of every session ([`unibidex_runtime::Session`]) driving it, and the suite's judge
//! ([`crate::judge::Judge`]) ending it on success, on a safety failure, at the time limit, or
//! when the operator skips it.
//!
//! A person is not a plan that says when it is done: a subtask succeeds once every goal has been
//! met for [`SETTLE_S`] without a break (the automated trial likewise judges 0.4 s after the
//! simulated operator's last release).

use crate::EvalError;
use crate::judge::{Judge, Staged};
use crate::task::Subtask;
use crate::trial::Failure;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use unibidex_core::{Arm, Bimanual, CycleRecord, FollowerState, JointCommand, JointVec, Modality};
use unibidex_hal::{
    BimanualFollower, CommandLimiter, DecodeCounts, DeviceError, HapticOutput, InputDevice, Poll,
    SampleTiming,
};
use unibidex_pipeline::Pipeline;
use unibidex_runtime::{CycleObserver, LoopReport, Session, SessionOptions, Summary};
use unibidex_sim::SimCell;

/// How long every goal must hold without a break for a subtask to succeed, s.
pub const SETTLE_S: f64 = 0.4;

/// How a subtask run by a person ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LiveEnd {
    /// Every goal met and held for [`SETTLE_S`].
    Success,
    /// A failure the suite's judge counts (the time limit included).
    Failed(Failure),
    /// The operator skipped the subtask.
    Skipped,
    /// The whole run was stopped (a signal): the subtask is not judged.
    Stopped,
}

impl LiveEnd {
    /// Name for results files: `success`, `skipped`, `stopped` or the failure's name.
    pub fn name(self) -> &'static str {
        match self {
            LiveEnd::Success => "success",
            LiveEnd::Failed(f) => f.name(),
            LiveEnd::Skipped => "skipped",
            LiveEnd::Stopped => "stopped",
        }
    }
}

/// The outcome of one subtask run by a person.
#[derive(Debug, Clone)]
pub struct LiveOutcome {
    /// Which subtask.
    pub subtask: Subtask,
    /// How it ended.
    pub end: LiveEnd,
    /// Time until the goals were met (success), else until it ended, s.
    pub time_s: f64,
    /// Each goal's item's horizontal error at the end, m.
    pub goal_errors_m: Vec<f64>,
    /// The follower joints at the end (where the next subtask starts).
    pub final_q: Bimanual<JointVec>,
    /// The session's statistics.
    pub summary: Summary,
    /// The loop's timing.
    pub report: LoopReport,
}

/// Options of a live subtask.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveOptions {
    /// The subtask's time limit, s.
    pub time_limit_s: f64,
    /// Keep wall-clock time (a person at the controls); `false` runs on simulated time as fast
    /// as possible (tests with a simulated person).
    pub realtime: bool,
}

/// The operator's side of a live routine, kept from one subtask to the next: the input device
/// (a VR server, leader arms) and its haptics.
pub struct LiveOperator {
    input: Option<Box<dyn InputDevice>>,
    haptics: Option<Box<dyn HapticOutput>>,
    end: Arc<AtomicBool>,
}

impl LiveOperator {
    /// The operator behind `input` with its `haptics`.
    pub fn new(input: Box<dyn InputDevice>, haptics: Box<dyn HapticOutput>) -> Self {
        let end = Arc::new(AtomicBool::new(false));
        Self {
            input: Some(Box::new(Endable {
                inner: input,
                end: end.clone(),
            })),
            haptics: Some(haptics),
            end,
        }
    }

    /// The input's modality.
    pub fn modality(&self) -> Option<Modality> {
        self.input.as_ref().map(|i| i.modality())
    }

    /// Runs the staged subtask through a [`Session`] with `pipeline` until it ends: success,
    /// a failure, `opts.time_limit_s`, `skip` set (it is cleared), or a stop request. Every
    /// `observers` entry sees each tick after the judge, as in `sim`.
    pub fn run_subtask(
        &mut self,
        staged: Staged,
        pipeline: Pipeline,
        opts: LiveOptions,
        skip: &Arc<AtomicBool>,
        observers: &mut [&mut dyn CycleObserver],
    ) -> Result<LiveOutcome, EvalError> {
        let (Some(input), Some(haptics)) = (self.input.take(), self.haptics.take()) else {
            return Err(EvalError::Scene("the operator's input was lost"));
        };
        self.end.store(false, Ordering::Relaxed);
        skip.store(false, Ordering::Relaxed);
        let dt = pipeline.config().dt();
        let task = staged.task;
        let judge = Judge::new(&staged);
        let cell = Arc::new(Mutex::new(staged.cell));
        let limits = unibidex_runtime::tick::follower_limits(&pipeline)?;
        let follower = CommandLimiter::new(SharedCell(cell.clone()), limits);
        let mut referee = Referee {
            cell: cell.clone(),
            judge,
            end: self.end.clone(),
            skip: skip.clone(),
            ticks: 0,
            met_since: None,
            limit_ticks: (opts.time_limit_s.max(dt) / dt).round() as u64,
            settle_ticks: (SETTLE_S / dt).round() as u64,
            result: None,
        };
        let mut session = Session {
            pipeline,
            input,
            follower: Box::new(follower),
            haptics,
        };
        let mut all: Vec<&mut dyn CycleObserver> = Vec::with_capacity(observers.len() + 1);
        all.push(&mut referee);
        for o in observers.iter_mut() {
            all.push(&mut **o);
        }
        tracing::info!(task = task.name(), "subtask staged: the operator's turn");
        let run = session.run(
            SessionOptions {
                realtime: opts.realtime,
                duration_s: None,
            },
            &mut all,
            &mut |_| {},
        );
        drop(all);
        let Session { input, haptics, .. } = session;
        self.input = Some(input);
        self.haptics = Some(haptics);
        let (summary, report) = run?;
        let (end, ticks) = match referee.result {
            Some(r) => r,
            None => (LiveEnd::Stopped, referee.ticks),
        };
        let cell = lock(&cell);
        let (_, goal_errors_m) = referee.judge.goals(&cell);
        let final_q = Bimanual::new(
            cell.joint_positions(Arm::Left),
            cell.joint_positions(Arm::Right),
        );
        Ok(LiveOutcome {
            subtask: task,
            end,
            time_s: ticks as f64 * dt,
            goal_errors_m,
            final_q,
            summary,
            report,
        })
    }
}

fn lock(cell: &Mutex<SimCell>) -> MutexGuard<'_, SimCell> {
    // The cell is only used on the control thread; a poisoned lock still holds a usable world.
    cell.lock().unwrap_or_else(|e| e.into_inner())
}

/// The staged cell as the session's follower, shared with the referee that judges it.
struct SharedCell(Arc<Mutex<SimCell>>);

impl BimanualFollower for SharedCell {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        lock(&self.0).read(out)
    }

    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        lock(&self.0).command(cmd)
    }

    fn advance(&mut self, dt: f64) {
        lock(&self.0).advance(dt);
    }

    fn hold(&mut self) {
        lock(&self.0).hold();
    }

    fn estop(&mut self) {
        lock(&self.0).estop();
    }

    fn scene_state(&self, out: &mut unibidex_core::SceneState) -> bool {
        lock(&self.0).scene_state(out)
    }

    fn contact_force(&self) -> Option<Bimanual<[f64; 3]>> {
        lock(&self.0).contact_force()
    }
}

/// The input, ended (for the session) once the referee has judged the subtask.
struct Endable {
    inner: Box<dyn InputDevice>,
    end: Arc<AtomicBool>,
}

impl InputDevice for Endable {
    fn modality(&self) -> Modality {
        self.inner.modality()
    }

    fn poll(&mut self, now: unibidex_core::Nanos, out: &mut unibidex_core::Sample) -> Poll {
        if self.end.load(Ordering::Relaxed) {
            return Poll::Ended;
        }
        self.inner.poll(now, out)
    }

    fn observe(&mut self, now: unibidex_core::Nanos, state: &Bimanual<FollowerState>) {
        self.inner.observe(now, state);
    }

    fn decode_counts(&self) -> DecodeCounts {
        self.inner.decode_counts()
    }

    fn sample_timing(&self) -> Option<SampleTiming> {
        self.inner.sample_timing()
    }

    fn fresh_pending(&self) -> bool {
        self.inner.fresh_pending()
    }

    fn clock_offset_uncertainty(&self) -> Option<unibidex_core::Nanos> {
        self.inner.clock_offset_uncertainty()
    }
}

/// The judge as a session observer: it reads the world after every tick and ends the subtask.
struct Referee {
    cell: Arc<Mutex<SimCell>>,
    judge: Judge,
    end: Arc<AtomicBool>,
    skip: Arc<AtomicBool>,
    ticks: u64,
    met_since: Option<u64>,
    limit_ticks: u64,
    settle_ticks: u64,
    result: Option<(LiveEnd, u64)>,
}

impl Referee {
    fn judge(&mut self, rec: &CycleRecord) -> Option<(LiveEnd, u64)> {
        let cell = lock(&self.cell);
        let closed = Bimanual::new(
            rec.arms.left.command.gripper > 0.5,
            rec.arms.right.command.gripper > 0.5,
        );
        if let Some(f) = self.judge.check(&cell, rec, closed) {
            return Some((LiveEnd::Failed(f), self.ticks));
        }
        let (met, _) = self.judge.goals(&cell);
        match (met, self.met_since) {
            (true, None) => self.met_since = Some(self.ticks),
            (false, Some(_)) => self.met_since = None,
            _ => {}
        }
        if let Some(since) = self.met_since
            && self.ticks >= since + self.settle_ticks
        {
            return Some((LiveEnd::Success, since));
        }
        // Skipped from the terminal, or with the input's discard button (B on the right VR
        // controller by default; nothing is recorded in an evaluation run).
        let pressed = rec.input_fresh && rec.sample.buttons.discard;
        if self.skip.swap(false, Ordering::Relaxed) || pressed {
            return Some((LiveEnd::Skipped, self.ticks));
        }
        if self.ticks >= self.limit_ticks {
            return Some((LiveEnd::Failed(Failure::Timeout), self.ticks));
        }
        None
    }
}

impl CycleObserver for Referee {
    fn on_cycle(&mut self, rec: &CycleRecord) {
        if self.result.is_some() {
            return;
        }
        self.ticks += 1;
        if let Some(r) = self.judge(rec) {
            tracing::info!(end = r.0.name(), ticks = r.1, "subtask judged");
            self.result = Some(r);
            self.end.store(true, Ordering::Relaxed);
        }
    }
}
