//! Latency per stage through a whole session: an input with a known, injected device → server
//! delay and sample age gives exactly those figures; the step's stages are timed and non-zero;
//! and recording them allocates nothing (a counting allocator around the histograms and around
//! every tick of a session).

use unibidex_core::cycle::{STAGE_TIMING_EVERY, StageTimes};
use unibidex_core::{Bimanual, CycleRecord, JointVec, Modality, Nanos, Sample};
use unibidex_hal::{InputDevice, NoHaptics, Poll, SampleTiming};
use unibidex_model::{Model, Xarm7Options};
use unibidex_pipeline::{CellGeometry, ControllerKind, Pipeline, PipelineConfig, QRefSet};
use unibidex_runtime::kinematic::KinematicCell;
use unibidex_runtime::stages::StageHistograms;
use unibidex_runtime::{CycleObserver, LoopReport, Session, SessionOptions};

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

/// Device → server of the injected input, ns.
const TRANSIT_NS: u64 = 2_500_000;
/// Arrival to the tick, ns.
const WAIT_NS: u64 = 700_000;

/// A device whose samples began `TRANSIT_NS + WAIT_NS` before the tick and arrived `WAIT_NS`
/// before it: a fresh one on every second tick from 10 ms on.
struct Delayed {
    polls: u64,
    timing: Option<SampleTiming>,
}

/// Whether [`Delayed`] gives a fresh sample on tick `k` (4 ms ticks).
fn fresh_on(k: u64) -> bool {
    k % 2 == 1 && k * 4_000_000 >= 10_000_000
}

impl InputDevice for Delayed {
    fn modality(&self) -> Modality {
        Modality::Vr
    }

    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
        let k = self.polls;
        self.polls += 1;
        if !fresh_on(k) {
            return Poll::Stale;
        }
        let arrival = Nanos(now.0 - WAIT_NS);
        let origin = Nanos(arrival.0 - TRANSIT_NS);
        out.stamp = origin;
        out.seq = k;
        self.timing = Some(SampleTiming { origin, arrival });
        Poll::Fresh
    }

    fn sample_timing(&self) -> Option<SampleTiming> {
        self.timing
    }

    fn clock_offset_uncertainty(&self) -> Option<Nanos> {
        Some(Nanos(40_000))
    }
}

fn home() -> Bimanual<JointVec> {
    Bimanual::splat(JointVec::from([0.0, -0.2, 0.0, 0.8, 0.0, 1.0, 0.0]))
}

fn session() -> Session {
    let model = Model::xarm7(&Xarm7Options::default());
    let pipeline = Pipeline::new(
        &PipelineConfig {
            controller: ControllerKind::Unibidex,
            ..PipelineConfig::default()
        },
        model.clone(),
        QRefSet::default_xarm7(),
        &CellGeometry::default(),
        Modality::Vr,
    )
    .expect("pipeline");
    Session {
        pipeline,
        input: Box::new(Delayed {
            polls: 0,
            timing: None,
        }),
        follower: Box::new(KinematicCell::new(model, home()).expect("cell")),
        haptics: Box::new(NoHaptics),
    }
}

fn run(seconds: f64) -> (LoopReport, u64) {
    let mut session = session();
    let (summary, report) = session
        .run(
            SessionOptions {
                realtime: false,
                duration_s: Some(seconds),
            },
            &mut [],
            &mut |_| {},
        )
        .expect("session");
    (report, summary.ticks)
}

#[test]
fn a_session_measures_the_injected_delays_and_times_every_step_stage() {
    let (report, ticks) = run(2.0);
    assert_eq!(ticks, 500);
    let l = report.latency_ns;
    let fresh = (0..ticks).filter(|&k| fresh_on(k)).count() as u64;
    assert!(fresh > 200);
    assert_eq!(l.device_to_server.count, fresh);
    assert_eq!(l.sample_age.count, fresh);
    // HDR values: 3 significant digits.
    for q in [l.device_to_server.p50, l.device_to_server.max] {
        assert!(q.abs_diff(TRANSIT_NS) <= TRANSIT_NS / 1000, "{l:?}");
    }
    for q in [l.sample_age.p50, l.sample_age.p99] {
        assert!(q.abs_diff(WAIT_NS) <= WAIT_NS / 1000, "{l:?}");
    }
    assert_eq!(l.clock_offset_uncertainty, Some(40_000));
    // The step's stages: timed on one tick in STAGE_TIMING_EVERY, each a plausible time.
    let timed = ticks.div_ceil(STAGE_TIMING_EVERY);
    for (name, q) in [
        ("preprocess", l.preprocess),
        ("kinematics", l.kinematics),
        ("retarget", l.retarget),
        ("control", l.control),
        ("safety", l.safety),
    ] {
        assert_eq!(q.count, timed, "{name}: {q:?}");
        assert!(q.p50 > 0 && q.p50 < 1_000_000, "{name}: {q:?}");
        assert!(q.p50 <= q.p99 && q.p99 <= q.max, "{name}: {q:?}");
    }
    assert_eq!(l.step.count, ticks);
    // The stages are parts of the step (medians of different ticks, so only roughly).
    let parts = l.preprocess.p50 + l.kinematics.p50 + l.retarget.p50 + l.control.p50 + l.safety.p50;
    assert!(parts <= 2 * l.step.p99, "{l:?}");
    // No follower here reports its command bytes.
    assert_eq!(l.command_out.count, 0);
    assert_eq!(report.stages.step.len(), ticks);
}

#[test]
fn recording_the_stages_allocates_nothing() {
    let mut h = StageHistograms::new();
    let s = StageTimes {
        device_to_server_ns: 3_000_000,
        sample_age_ns: 1_000_000,
        preprocess_ns: 90,
        kinematics_ns: 400,
        retarget_ns: 80,
        control_ns: 700,
        safety_ns: 120,
        step_timed: true,
        glass_to_wire_ns: 4_200_000,
    };
    let ((), n) = unibidex_testalloc::count(|| {
        for k in 0..100_000u64 {
            h.record_tick(&s, k % 3 == 0, 1_400 + k % 500);
            h.record_command_out(20_000 + k);
        }
    });
    assert_eq!(n, 0, "{n} allocations");
    assert_eq!(h.report().step.count, 100_000);
}

/// Counts the allocations the control thread made between two ticks' records.
struct TickAllocs {
    last: Option<u64>,
    ticks: u64,
    allocating_ticks: u64,
}

impl CycleObserver for TickAllocs {
    fn on_cycle(&mut self, _rec: &CycleRecord) {
        let now = unibidex_testalloc::this_thread();
        // The first ticks warm up lazily initialised state.
        if let Some(last) = self.last
            && self.ticks > 10
            && now != last
        {
            self.allocating_ticks += 1;
        }
        self.ticks += 1;
        self.last = Some(unibidex_testalloc::this_thread());
    }
}

#[test]
fn the_session_ticks_allocate_nothing() {
    let mut session = session();
    let mut obs = TickAllocs {
        last: None,
        ticks: 0,
        allocating_ticks: 0,
    };
    session
        .run(
            SessionOptions {
                realtime: false,
                duration_s: Some(4.0),
            },
            &mut [&mut obs],
            &mut |_| {},
        )
        .expect("session");
    assert_eq!(obs.ticks, 1000);
    assert_eq!(obs.allocating_ticks, 0);
}
