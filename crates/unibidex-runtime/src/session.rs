//! The control loop: its schedule around [`crate::tick::tick`], the one loop body (which reads
//! the device and the followers, runs the pipeline, sends the commands and the haptic cues, and
//! hands the cycle record to observers).
//!
//! Off-line (the default for the simulated cell) the loop runs as fast as possible on simulated
//! time; in real time it keeps a fixed period with a sleep-then-spin wait (the last 200 µs are
//! spun), and reports its tick jitter.

use crate::lateness::{Lateness, LatenessQuantiles};
use crate::stages::{StageHistograms, StageLatency};
use crate::stats::{StatsCollector, Summary};
use crate::tick::{TickEnd, TickState};
use crate::{CycleObserver, RuntimeError};
use std::time::{Duration, Instant};
use unibidex_core::{Nanos, monotonic_now};
use unibidex_hal::{BimanualFollower, HapticOutput, InputDevice};
use unibidex_pipeline::Pipeline;

pub use crate::stop::{install_signal_handlers, request_stop};

/// The most ticks whose statistics are reserved up front (10 minutes at 250 Hz): a longer
/// session grows its buffers as it goes instead of reserving memory by its stated duration.
const MAX_PREALLOCATED_TICKS: u64 = 10 * 60 * 250;

/// How a session runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionOptions {
    /// Keep wall-clock time (needed with live devices); otherwise run on simulated time as fast as
    /// possible.
    pub realtime: bool,
    /// Stop after this long, s (`None`: when the input ends).
    pub duration_s: Option<f64>,
}

/// What the loop measured beyond the pipeline statistics.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct LoopReport {
    /// Lateness of tick starts vs. their deadlines in real time, ns (`ticks`, `p50`, `p99`,
    /// `p999`, `max`).
    pub tick_lateness_ns: LatenessQuantiles,
    /// The whole lateness distribution (to merge runs; not serialised).
    #[serde(skip)]
    pub tick_lateness: Lateness,
    /// Ticks whose start was later than one period.
    pub overruns: u64,
    /// Whether the session ended on an e-stop request.
    pub estopped: bool,
    /// Follower errors reported during the session.
    pub follower_errors: u64,
    /// The control thread's scheduling class in real time (`SCHED_FIFO 50`, `normal`).
    #[serde(default)]
    pub scheduling: String,
    /// Latency per stage, ns (`count`, `p50`, `p99`, `p999`, `max` of each). Not serialised
    /// with the loop report: the commands print it as the summary's `latency_ns`.
    #[serde(skip)]
    pub latency_ns: StageLatency,
    /// The per-stage distributions (to merge runs and add the followers' stages; not
    /// serialised).
    #[serde(skip)]
    pub stages: StageHistograms,
}

/// A control session.
pub struct Session {
    /// The pipeline.
    pub pipeline: Pipeline,
    /// The operator's device.
    pub input: Box<dyn InputDevice>,
    /// The followers.
    pub follower: Box<dyn BimanualFollower>,
    /// Haptic output on the operator side.
    pub haptics: Box<dyn HapticOutput>,
}

impl Session {
    /// Runs the session. `progress(t, total)` is called about 20 times a second of simulated time.
    pub fn run(
        &mut self,
        opts: SessionOptions,
        observers: &mut [&mut dyn CycleObserver],
        progress: &mut dyn FnMut(f64),
    ) -> Result<(Summary, LoopReport), RuntimeError> {
        let dt = self.pipeline.config().dt();
        // A duration that is not a positive finite number of seconds runs no tick (the command
        // line refuses such values before this).
        let max_ticks = opts.duration_s.map(|d| {
            if d.is_finite() && d > 0.0 {
                (d / dt).round() as u64
            } else {
                0
            }
        });
        let expect = max_ticks.unwrap_or(60 * 250).min(MAX_PREALLOCATED_TICKS) as usize;
        let joints = self.pipeline.model().joints();
        let lower: [f64; 7] = std::array::from_fn(|i| joints[i].lower);
        let upper: [f64; 7] = std::array::from_fn(|i| joints[i].upper);
        let mut stats = StatsCollector::new(expect, lower, upper);
        let mut lateness = Lateness::new();
        let mut stages = StageHistograms::new();
        let mut report = LoopReport::default();
        // A session of a given length runs on when its input ends; one without ends with it.
        let mut st = TickState::new(max_ticks.is_none());
        let mut schedule_tick: u64 = 0;
        let period = Duration::from_secs_f64(dt);
        let mut tick: u64 = 0;
        let progress_every = ((0.05 / dt).round() as u64).max(1);
        if opts.realtime {
            let cpu = crate::rt::prepare_control_thread();
            report.scheduling =
                match crate::rt::raise_control_thread(crate::rt::configured_priority()) {
                    crate::rt::Scheduling::Fifo(p) => format!("SCHED_FIFO {p}"),
                    crate::rt::Scheduling::Normal => "normal".to_string(),
                };
            if let Some(c) = cpu {
                report.scheduling.push_str(&format!(", CPU {c}"));
            }
        }
        let phase = crate::rt::configured_phase();
        tracing::info!(
            realtime = opts.realtime,
            phase = phase.name(),
            "session running"
        );
        // The schedule starts now, after the setup above: the first tick is due at once.
        let mut schedule = Instant::now();
        let mut last_start = schedule;
        // Whether the last tick used a new sample.
        let mut last_new = false;
        let mut ended = Ended::Duration;
        loop {
            if max_ticks.is_some_and(|m| tick >= m) {
                break;
            }
            if crate::stop::stop_requested() {
                ended = match crate::stop::stop_signal() {
                    Some(sig) => Ended::Signal(sig),
                    None => Ended::Requested,
                };
                break;
            }
            let now = if opts.realtime {
                let deadline = schedule + period * (tick - schedule_tick) as u32;
                let early = match phase {
                    crate::rt::Phase::Fixed => {
                        wait_until(deadline);
                        false
                    }
                    // Only an input slower than the loop moves the tick: after a tick that had
                    // a new sample the next one keeps its deadline.
                    crate::rt::Phase::OnSample if !last_new => {
                        wait_until_or_sample(deadline, last_start + period / 2, self.input.as_ref())
                    }
                    crate::rt::Phase::OnSample => {
                        wait_until(deadline);
                        false
                    }
                };
                let started = Instant::now();
                last_start = started;
                let late = started.saturating_duration_since(deadline);
                if early {
                    // A tick on a sample's arrival: the schedule restarts from it.
                    schedule = started;
                    schedule_tick = tick;
                } else {
                    lateness.record(late);
                }
                if !early && late > period {
                    // Overrun: count it and re-base the schedule instead of bursting to catch up.
                    report.overruns += 1;
                    schedule = Instant::now();
                    schedule_tick = tick;
                }
                monotonic_now()
            } else {
                Nanos((tick as f64 * dt * 1e9).round() as u64)
            };
            let out = crate::tick::tick(
                &mut st,
                now,
                &mut self.pipeline,
                self.input.as_mut(),
                self.follower.as_mut(),
                self.haptics.as_mut(),
                observers,
            );
            report.follower_errors += out.follower_errors();
            last_new = out.new_sample;
            if out.end == TickEnd::EndOfInput {
                ended = Ended::EndOfInput;
                break;
            }
            stages.record_tick(&st.record.stages, out.new_sample, st.record.step_ns);
            if out.end == TickEnd::Estop {
                report.estopped = true;
                ended = Ended::Estop;
                break;
            }
            stats.push(&st.record);
            tick += 1;
            if tick.is_multiple_of(progress_every) {
                progress(tick as f64 * dt);
            }
        }
        if opts.realtime {
            crate::rt::lower_control_thread();
        }
        self.follower.hold();
        self.haptics.silence();
        for o in observers.iter_mut() {
            o.finish()?;
        }
        let mut summary = stats.summary();
        summary.duration_s = tick as f64 * dt;
        summary.controller = self.pipeline.config().controller.name().to_string();
        summary.modality = self.input.modality().name().to_string();
        let p = self.pipeline.preprocess_stats();
        summary.rejected_samples =
            p.rejected_non_finite + p.rejected_quaternion + p.spikes_held + p.out_of_order;
        summary.dropout_ticks = p.dropout_ticks;
        let decode = self.input.decode_counts();
        summary.input_parse_errors = decode.parse_errors;
        summary.input_bad_timestamps = decode.bad_timestamps;
        summary.engaged_s = summary.engaged_ticks.map(|n| n as f64 * dt);
        summary.ended = ended.describe();
        report.tick_lateness_ns = lateness.quantiles();
        report.tick_lateness = lateness;
        // The follower's own output stages (command out, follower), or why it has none.
        match self.follower.output_stages() {
            Some(o) => stages.add_output(o.as_ref()),
            None => stages.note_unmeasured_output(),
        }
        // The haptic output's own stage (the leader arms' goal currents), where it has one.
        if let Some(h) = self.haptics.stage() {
            stages.add_haptic(h.as_ref());
        }
        report.latency_ns = stages.report();
        report.latency_ns.clock_offset_uncertainty =
            self.input.clock_offset_uncertainty().map(|n| n.0);
        report.stages = stages;
        Ok((summary, report))
    }
}

/// Why a session ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ended {
    /// It ran for the duration it was given.
    Duration,
    /// The input ended (a scripted or replayed input without a duration).
    EndOfInput,
    /// The operator asked for an e-stop.
    Estop,
    /// A stop was asked for from inside the program.
    Requested,
    /// A signal (SIGINT, SIGTERM, SIGHUP).
    Signal(i32),
}

impl Ended {
    fn describe(self) -> String {
        match self {
            Self::Duration => "duration".into(),
            Self::EndOfInput => "end of input".into(),
            Self::Estop => "e-stop".into(),
            Self::Requested => "stop requested".into(),
            Self::Signal(sig) => crate::stop::signal_name(sig).into(),
        }
    }
}

/// Waits as [`wait_until`] does, but returns early, with `true`, once `earliest` has passed and
/// the input has a new sample (checked every [`SAMPLE_CHECK`]).
fn wait_until_or_sample(deadline: Instant, earliest: Instant, input: &dyn InputDevice) -> bool {
    let spin = Duration::from_micros(200);
    loop {
        let now = Instant::now();
        if now >= deadline {
            return false;
        }
        if now >= earliest && input.fresh_pending() {
            return true;
        }
        let left = deadline - now;
        if left > spin {
            let until_earliest = earliest.saturating_duration_since(now);
            std::thread::sleep((left - spin).min(until_earliest.max(SAMPLE_CHECK)));
        } else {
            std::hint::spin_loop();
        }
    }
}

/// How often a loop in [`crate::rt::Phase::OnSample`] checks for a new sample while it waits.
const SAMPLE_CHECK: Duration = Duration::from_micros(100);

/// Sleeps until shortly before `deadline`, then spins.
fn wait_until(deadline: Instant) {
    let spin = Duration::from_micros(200);
    loop {
        let now = Instant::now();
        if now >= deadline {
            return;
        }
        let left = deadline - now;
        if left > spin {
            std::thread::sleep(left - spin);
        } else {
            std::hint::spin_loop();
        }
    }
}
