//! The control-step benchmark shared by `unibidex bench` and `cargo bench`: realistic inputs and
//! follower states are recorded from a closed-loop run on the kinematic cell, then the full
//! bimanual step (preprocessing, retargeting, FK, Jacobian, Eq. (1), null space to the nearest
//! Q_ref pair, limits, inter-arm distance, PD, haptics) is replayed and timed step by step.

use crate::kinematic::KinematicCell;
use crate::stats::Samples;
use crate::{Session, SessionOptions};
use std::time::Instant;
use unibidex_core::{Bimanual, CycleRecord, FollowerState, Nanos, Sample};
use unibidex_hal::{BimanualFollower, InputDevice, Poll};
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

/// Records `n` ticks of `input` driving `pipeline` on a kinematic cell starting at `home`.
pub fn record_ticks(
    mut pipeline: Pipeline,
    mut input: Box<dyn InputDevice>,
    mut follower: KinematicCell,
    n: usize,
) -> Vec<Tick> {
    let dt = pipeline.config().dt();
    let mut out = Vec::with_capacity(n);
    let mut sample = Sample::default();
    let mut state = Bimanual::<FollowerState>::default();
    let mut rec = CycleRecord::default();
    for k in 0..n {
        let now = Nanos((k as f64 * dt * 1e9) as u64);
        let _ = follower.read(&mut state);
        let fresh = input.poll(now, &mut sample) == Poll::Fresh;
        out.push(Tick {
            now,
            sample,
            fresh,
            state,
        });
        let cmd = pipeline.step(now, &sample, fresh, &state, &mut rec);
        let _ = follower.command(&cmd);
        follower.advance(dt);
    }
    out
}

/// Median and p99 of one step, ns.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepTiming {
    /// Median, ns.
    pub median_ns: f64,
    /// 99th percentile, ns.
    pub p99_ns: f64,
    /// Steps timed.
    pub steps: usize,
}

/// Times `pipeline.step` over the recorded ticks, `rounds` times over. Each round starts from a
/// copy of `pipeline` as given, so every pass replays the recorded session from its start (no
/// jump from the last tick's state back to the first one).
pub fn time_steps(pipeline: &Pipeline, ticks: &[Tick], rounds: usize) -> StepTiming {
    let mut rec = CycleRecord::default();
    let mut s = Samples::with_capacity(ticks.len() * rounds);
    // Warm up the caches and branch predictors on a throw-away copy.
    let mut warm = pipeline.clone();
    for t in ticks.iter().take(200) {
        std::hint::black_box(warm.step(t.now, &t.sample, t.fresh, &t.state, &mut rec));
    }
    for _ in 0..rounds {
        let mut p = pipeline.clone();
        for t in ticks {
            let t0 = Instant::now();
            let c = p.step(
                std::hint::black_box(t.now),
                std::hint::black_box(&t.sample),
                t.fresh,
                std::hint::black_box(&t.state),
                &mut rec,
            );
            let el = t0.elapsed();
            std::hint::black_box(c);
            s.push(el.as_nanos() as f64);
        }
    }
    StepTiming {
        median_ns: s.quantile(0.5),
        p99_ns: s.quantile(0.99),
        steps: s.len(),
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
