//! The one loop body: every control loop of unibidex (`sim`, `teleop`, `replay`, `calibrate`,
//! `record`, the evaluation's trials and the benchmarks) runs its ticks through [`tick`].
//!
//! One tick reads the followers, lets the input observe them and polls it, runs the pipeline,
//! takes the e-stop path on the operator's request, sends the commands (through whatever
//! wrappers the follower has, e.g. the last-line limiter), renders the haptic cues, hands the
//! cycle record to the observers (with the followers as they were before they advance) and
//! advances simulated time. What a caller needs besides (statistics, trial metrics, success
//! judging, the trace, the recorder) observes the cycle record, as an observer or after the
//! tick from [`TickState::record`].
//!
//! The timing of the loop (the schedule, stop requests, progress) stays with the caller: a tick
//! is given its control time and does no waiting, no locking and no allocation.

use crate::CycleObserver;
use std::time::Instant;
use unibidex_core::{Bimanual, CycleRecord, FollowerState, HapticCue, Nanos, Sample};
use unibidex_hal::{
    BimanualFollower, FollowerLimits, HapticOutput, InputDevice, Poll, SampleTiming,
};
use unibidex_pipeline::{Pipeline, PipelineError};

/// How a tick ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TickEnd {
    /// The tick ran to its end: commands sent, observers called, time advanced.
    #[default]
    Ran,
    /// The input ended (and the loop ends with it): nothing was stepped or sent.
    EndOfInput,
    /// The operator asked for an e-stop: the followers were e-stopped instead of commanded;
    /// the record holds the step, no observer saw it and time did not advance.
    Estop,
}

/// What one tick did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickOutcome {
    /// How it ended.
    pub end: TickEnd,
    /// The input wrote a sample this tick ([`Poll::Fresh`]).
    pub fresh: bool,
    /// The sample is a new one, not a re-publication of the last (a dropout, a button edge):
    /// only a new one has a journey (device → server, sample age) to measure.
    pub new_sample: bool,
    /// Reading the followers failed (the state holds the last one read).
    pub read_failed: bool,
    /// The followers refused the command.
    pub command_failed: bool,
}

impl TickOutcome {
    /// Follower errors of this tick (a failed read and a refused command count one each).
    pub fn follower_errors(&self) -> u64 {
        u64::from(self.read_failed) + u64::from(self.command_failed)
    }
}

/// What a loop carries from one tick to the next: the sample in use, the followers' state, the
/// cycle record, and when the sample in use arrived.
#[derive(Debug, Clone)]
pub struct TickState {
    /// The input's sample in use.
    pub sample: Sample,
    /// The followers' state read this tick.
    pub state: Bimanual<FollowerState>,
    /// This tick's cycle record.
    pub record: CycleRecord,
    /// When the sample in use reached this process.
    arrival: Nanos,
    /// When the sample in use originated (its device's clock, on the session's).
    origin: Nanos,
    /// The stamp and sequence number of the last new sample.
    last_sample: (Nanos, u64),
    /// Whether the end of the input ends the loop ([`TickEnd::EndOfInput`]).
    stop_at_end_of_input: bool,
}

impl TickState {
    /// A loop's state before its first tick. With `stop_at_end_of_input` an input that has
    /// ended ([`Poll::Ended`]) ends the loop; without it (a loop of fixed length) the pipeline
    /// keeps running on the last sample.
    pub fn new(stop_at_end_of_input: bool) -> Self {
        Self {
            sample: Sample::default(),
            state: Bimanual::default(),
            record: CycleRecord::default(),
            arrival: Nanos(0),
            origin: Nanos(0),
            last_sample: (Nanos(u64::MAX), u64::MAX),
            stop_at_end_of_input,
        }
    }
}

/// Runs one tick at control time `now` (see the module documentation for what it does).
pub fn tick(
    st: &mut TickState,
    now: Nanos,
    pipeline: &mut Pipeline,
    input: &mut dyn InputDevice,
    follower: &mut dyn BimanualFollower,
    haptics: &mut dyn HapticOutput,
    observers: &mut [&mut dyn CycleObserver],
) -> TickOutcome {
    let mut out = TickOutcome::default();
    if follower.read(&mut st.state).is_err() {
        out.read_failed = true;
    }
    input.observe(now, &st.state);
    let poll = input.poll(now, &mut st.sample);
    if poll == Poll::Ended && st.stop_at_end_of_input {
        out.end = TickEnd::EndOfInput;
        return out;
    }
    let fresh = poll == Poll::Fresh;
    out.fresh = fresh;
    let rec = &mut st.record;
    out.new_sample = fresh && (st.sample.stamp, st.sample.seq) != st.last_sample;
    if out.new_sample {
        st.last_sample = (st.sample.stamp, st.sample.seq);
        // Scripted and replayed samples begin where they arrive: device → server is 0.
        let t = input.sample_timing().unwrap_or(SampleTiming {
            origin: st.sample.stamp,
            arrival: st.sample.stamp,
        });
        rec.stages.device_to_server_ns = t.arrival.saturating_sub(t.origin).0;
        st.arrival = t.arrival;
        st.origin = t.origin;
    }
    rec.stages.sample_age_ns = now.saturating_sub(st.arrival).0;
    let t0 = Instant::now();
    let cmd = pipeline.step(now, &st.sample, fresh, &st.state, rec);
    rec.step_ns = t0.elapsed().as_nanos() as u64;
    if fresh && st.sample.buttons.estop {
        follower.estop();
        tracing::warn!("e-stop requested by the operator");
        out.end = TickEnd::Estop;
        return out;
    }
    // Glass to wire: a follower with a wire of its own measures it there; for the others the
    // command's hand-off is the wire (the sample's origin to the tick's start, plus the step and
    // the hand-off; the follower read and input poll before the step are not in it).
    let own_wire = follower.wire_origin(out.new_sample.then_some(st.origin));
    if follower.command(&cmd).is_err() {
        out.command_failed = true;
    }
    rec.stages.glass_to_wire_ns = if out.new_sample && !own_wire {
        now.saturating_sub(st.origin).0 + t0.elapsed().as_nanos() as u64
    } else {
        0
    };
    let cues: Bimanual<HapticCue> = pipeline.haptics_step(rec);
    haptics.render(&cues);
    for o in observers.iter_mut() {
        o.on_cycle_with(rec, &*follower);
    }
    follower.advance(pipeline.config().dt());
    out
}

/// The last-line limiter's limits for `pipeline`'s follower: the model's joint ranges and
/// velocity limits, the configured acceleration limit, the pipeline's period.
pub fn follower_limits(pipeline: &Pipeline) -> Result<FollowerLimits, PipelineError> {
    let cfg = pipeline.config();
    let arm =
        unibidex_pipeline::pipeline::arm_limits(pipeline.model(), cfg.safety.acceleration_limit)?;
    Ok(FollowerLimits::new(Bimanual::splat(arm), cfg.dt()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematic::KinematicCell;
    use unibidex_core::{JointCommand, JointVec, Modality};
    use unibidex_hal::DeviceError;
    use unibidex_model::{Model, Xarm7Options};
    use unibidex_pipeline::{CellGeometry, PipelineConfig, QRefSet};

    fn home() -> Bimanual<JointVec> {
        Bimanual::splat(JointVec::from([0.0, -0.2, 0.0, 0.8, 0.0, 1.0, 0.0]))
    }

    fn pipeline() -> Pipeline {
        Pipeline::new(
            &PipelineConfig::default(),
            Model::xarm7(&Xarm7Options::default()),
            QRefSet::default_xarm7(),
            &CellGeometry::default(),
            Modality::Lf,
        )
        .expect("default pipeline")
    }

    /// Leader joints at the followers' home, fresh every poll until `end`; e-stop from `estop`.
    struct Leader {
        polls: u64,
        end: u64,
        estop: u64,
    }

    impl InputDevice for Leader {
        fn modality(&self) -> Modality {
            Modality::Lf
        }

        fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
            if self.polls >= self.end {
                return Poll::Ended;
            }
            self.polls += 1;
            out.stamp = now;
            out.seq = self.polls;
            for arm in unibidex_core::Arm::BOTH {
                let a = &mut out.arms[arm];
                a.joints = Some(home()[arm]);
                a.engaged = true;
                a.tracked = true;
            }
            out.buttons.estop = self.polls > self.estop;
            Poll::Fresh
        }
    }

    /// A follower that counts what reaches it.
    struct Counting {
        cell: KinematicCell,
        commands: u64,
        estops: u64,
        advanced: u64,
    }

    impl BimanualFollower for Counting {
        fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
            self.cell.read(out)
        }
        fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
            self.commands += 1;
            self.cell.command(cmd)
        }
        fn advance(&mut self, dt: f64) {
            self.advanced += 1;
            self.cell.advance(dt);
        }
        fn hold(&mut self) {}
        fn estop(&mut self) {
            self.estops += 1;
        }
    }

    /// Counts the records it sees and the ticks they carry.
    #[derive(Default)]
    struct Seen(Vec<u64>);

    impl CycleObserver for Seen {
        fn on_cycle(&mut self, rec: &CycleRecord) {
            self.0.push(rec.tick);
        }
    }

    fn follower() -> Counting {
        Counting {
            cell: KinematicCell::new(Model::xarm7(&Xarm7Options::default()), home())
                .expect("kinematic cell"),
            commands: 0,
            estops: 0,
            advanced: 0,
        }
    }

    fn run(
        st: &mut TickState,
        n: u64,
        input: &mut Leader,
        f: &mut Counting,
        seen: &mut Seen,
    ) -> Vec<TickOutcome> {
        let mut p = pipeline();
        let dt = p.config().dt();
        (0..n)
            .map(|k| {
                tick(
                    st,
                    Nanos((k as f64 * dt * 1e9).round() as u64),
                    &mut p,
                    input,
                    f,
                    &mut unibidex_hal::NoHaptics,
                    &mut [seen],
                )
            })
            .collect()
    }

    #[test]
    fn a_tick_commands_observes_and_advances_once() {
        let mut st = TickState::new(true);
        let (mut input, mut f, mut seen) = (
            Leader {
                polls: 0,
                end: u64::MAX,
                estop: u64::MAX,
            },
            follower(),
            Seen::default(),
        );
        let out = run(&mut st, 5, &mut input, &mut f, &mut seen);
        assert!(
            out.iter()
                .all(|o| o.end == TickEnd::Ran && o.fresh && o.new_sample)
        );
        assert_eq!((f.commands, f.advanced, f.estops), (5, 5, 0));
        assert_eq!(seen.0, vec![0, 1, 2, 3, 4]);
        assert_eq!(st.record.tick, 4);
        assert!(st.record.arms.left.state.online);
    }

    #[test]
    fn the_estop_path_stops_the_followers_instead_of_commanding_them() {
        let mut st = TickState::new(true);
        let (mut input, mut f, mut seen) = (
            Leader {
                polls: 0,
                end: u64::MAX,
                estop: 3,
            },
            follower(),
            Seen::default(),
        );
        let out = run(&mut st, 4, &mut input, &mut f, &mut seen);
        assert_eq!(out[3].end, TickEnd::Estop);
        assert!(out[..3].iter().all(|o| o.end == TickEnd::Ran));
        // The e-stop tick sent no command, reached no observer and did not advance time.
        assert_eq!((f.commands, f.advanced, f.estops), (3, 3, 1));
        assert_eq!(seen.0.len(), 3);
    }

    #[test]
    fn the_end_of_input_ends_the_loop_only_when_asked() {
        for stop in [true, false] {
            let mut st = TickState::new(stop);
            let (mut input, mut f, mut seen) = (
                Leader {
                    polls: 0,
                    end: 2,
                    estop: u64::MAX,
                },
                follower(),
                Seen::default(),
            );
            let out = run(&mut st, 4, &mut input, &mut f, &mut seen);
            if stop {
                assert_eq!(out[2].end, TickEnd::EndOfInput);
                assert_eq!(f.commands, 2);
            } else {
                // A loop of fixed length runs on, on the last sample (not fresh).
                assert!(out.iter().all(|o| o.end == TickEnd::Ran));
                assert!(!out[3].fresh);
                assert_eq!(f.commands, 4);
            }
        }
    }

    #[test]
    fn follower_limits_follow_the_pipeline() {
        let p = pipeline();
        let l = follower_limits(&p).expect("limits");
        assert_eq!(l.dt, p.config().dt());
        let j = &p.model().joints()[0];
        assert_eq!(l.arms.left.lower[0], j.lower);
        assert_eq!(l.arms.right.upper[0], j.upper);
    }
}
