//! The control-step benchmark shared by `unibidex bench` and `cargo bench`: realistic inputs and
//! follower states are recorded from a closed-loop run on the kinematic cell, then the full
//! bimanual step (preprocessing, retargeting, FK, Jacobian, Eq. (1), null space to the nearest
//! Q_ref pair, limits, inter-arm distance, PD, haptics) is replayed through the loop body
//! ([`crate::tick::tick`]) and timed tick by tick: the step as the loop body times it, and the
//! whole tick with the last-line limiter.

use crate::kinematic::KinematicCell;
use crate::stats::Samples;
use crate::tick::{TickState, tick};
use crate::{Session, SessionOptions};
use std::time::Instant;
use unibidex_core::{Bimanual, FollowerState, JointCommand, Modality, Nanos, Sample};
use unibidex_hal::{
    BimanualFollower, CommandLimiter, DeviceError, FollowerLimits, InputDevice, NoHaptics, Poll,
};
use unibidex_pipeline::Pipeline;

/// Recorded inputs of one tick.
#[derive(Debug, Clone, Copy)]
pub struct Tick {
    /// Control time.
    pub now: Nanos,
    /// Device sample.
    pub sample: Sample,
    /// Whether it was fresh.
    pub fresh: bool,
    /// Follower state.
    pub state: Bimanual<FollowerState>,
}

/// Records `n` ticks of `input` driving `pipeline` on a kinematic cell, through the loop body
/// ([`crate::tick::tick`]).
pub fn record_ticks(
    mut pipeline: Pipeline,
    mut input: Box<dyn InputDevice>,
    mut follower: KinematicCell,
    n: usize,
) -> Vec<Tick> {
    let dt = pipeline.config().dt();
    let mut out = Vec::with_capacity(n);
    let mut st = TickState::new(false);
    for k in 0..n {
        let now = Nanos((k as f64 * dt * 1e9) as u64);
        let o = tick(
            &mut st,
            now,
            &mut pipeline,
            input.as_mut(),
            &mut follower,
            &mut NoHaptics,
            &mut [],
        );
        out.push(Tick {
            now,
            sample: st.sample,
            fresh: o.fresh,
            state: st.state,
        });
    }
    out
}

/// Median and p99 of one step, ns.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepTiming {
    /// Median of the control step (`Pipeline::step`, as the loop body times it), ns.
    pub median_ns: f64,
    /// 99th percentile of the control step, ns.
    pub p99_ns: f64,
    /// Steps timed.
    pub steps: usize,
    /// Median of the whole loop body (read, poll, step, last-line limiter, command, haptics),
    /// ns.
    #[serde(default)]
    pub tick_median_ns: f64,
    /// 99th percentile of the whole loop body, ns.
    #[serde(default)]
    pub tick_p99_ns: f64,
}

/// The recorded ticks as an input: each poll writes the next tick's sample.
struct RecordedInput<'a> {
    ticks: &'a [Tick],
    next: usize,
    modality: Modality,
}

impl InputDevice for RecordedInput<'_> {
    fn modality(&self) -> Modality {
        self.modality
    }

    fn poll(&mut self, _now: Nanos, out: &mut Sample) -> Poll {
        let Some(t) = self.ticks.get(self.next) else {
            return Poll::Ended;
        };
        self.next += 1;
        *out = std::hint::black_box(t.sample);
        if t.fresh { Poll::Fresh } else { Poll::Stale }
    }
}

/// The recorded ticks as followers: each read gives the next tick's state; commands are taken
/// and dropped.
struct RecordedFollower<'a> {
    ticks: &'a [Tick],
    next: usize,
}

impl BimanualFollower for RecordedFollower<'_> {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        let t = self
            .ticks
            .get(self.next)
            .ok_or(DeviceError::Disconnected("recorded ticks ran out"))?;
        self.next += 1;
        *out = std::hint::black_box(t.state);
        Ok(())
    }

    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        std::hint::black_box(cmd);
        Ok(())
    }

    fn hold(&mut self) {}
}

/// Replays `ticks` through the loop body ([`crate::tick::tick`]) on a copy of `pipeline`, with
/// the last-line limiter in front of the recorded followers; `each(step_ns, tick_ns)` gets the
/// step's time (as the loop body measures it) and the whole tick's.
fn replay_ticks(
    pipeline: &Pipeline,
    limits: Option<FollowerLimits>,
    ticks: &[Tick],
    each: &mut dyn FnMut(u64, u64),
) {
    let mut p = pipeline.clone();
    let modality = p.modality();
    let mut input = RecordedInput {
        ticks,
        next: 0,
        modality,
    };
    let recorded = RecordedFollower { ticks, next: 0 };
    let mut limited;
    let mut plain;
    let follower: &mut dyn BimanualFollower = match limits {
        Some(l) => {
            limited = CommandLimiter::new(recorded, l);
            &mut limited
        }
        None => {
            plain = recorded;
            &mut plain
        }
    };
    let mut st = TickState::new(false);
    for t in ticks {
        let t0 = Instant::now();
        std::hint::black_box(tick(
            &mut st,
            std::hint::black_box(t.now),
            &mut p,
            &mut input,
            follower,
            &mut NoHaptics,
            &mut [],
        ));
        let el = t0.elapsed();
        each(st.record.step_ns, el.as_nanos() as u64);
    }
}

/// Times the loop body over the recorded ticks, `rounds` times over. Each round starts from a
/// copy of `pipeline` as given, so every pass replays the recorded session from its start (no
/// jump from the last tick's state back to the first one).
pub fn time_steps(pipeline: &Pipeline, ticks: &[Tick], rounds: usize) -> StepTiming {
    let limits = crate::tick::follower_limits(pipeline).ok();
    let mut s = Samples::with_capacity(ticks.len() * rounds);
    let mut whole = Samples::with_capacity(ticks.len() * rounds);
    // Warm up the caches and branch predictors on a throw-away pass.
    replay_ticks(
        pipeline,
        limits,
        &ticks[..ticks.len().min(200)],
        &mut |_, _| {},
    );
    for _ in 0..rounds {
        replay_ticks(pipeline, limits, ticks, &mut |step, t| {
            s.push(step as f64);
            whole.push(t as f64);
        });
    }
    StepTiming {
        median_ns: s.quantile(0.5),
        p99_ns: s.quantile(0.99),
        steps: s.len(),
        tick_median_ns: whole.quantile(0.5),
        tick_p99_ns: whole.quantile(0.99),
    }
}

/// The cost of one `Instant::now()` pair, ns (median), to read the timings against.
pub fn timer_overhead_ns() -> f64 {
    let mut s = Samples::with_capacity(10_000);
    for _ in 0..10_000 {
        let t0 = Instant::now();
        let el = t0.elapsed();
        s.push(el.as_nanos() as f64);
    }
    s.quantile(0.5)
}

/// Runs a whole session as a sanity check of a benchmark setup (returns the tracking error p95).
pub fn check_session(session: &mut Session, seconds: f64) -> f64 {
    match session.run(
        SessionOptions {
            realtime: false,
            duration_s: Some(seconds),
        },
        &mut [],
        &mut |_| {},
    ) {
        Ok((s, _)) => s.tracking_error_m.p95,
        Err(_) => f64::NAN,
    }
}
