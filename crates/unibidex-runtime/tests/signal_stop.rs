//! A stop signal ends a real-time session through its normal stop path: the followers are told
//! to hold, the haptics go silent, every observer is finished, and the summary says which signal
//! ended it. Its own test binary: the stop flag is process-wide.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use unibidex_core::{Bimanual, CycleRecord, FollowerState, HapticCue, JointCommand, JointVec};
use unibidex_core::{Modality, Nanos, Sample};
use unibidex_hal::{BimanualFollower, DeviceError, HapticOutput, InputDevice, Poll};
use unibidex_model::{Model, Xarm7Options};
use unibidex_pipeline::{CellGeometry, ControllerKind, Pipeline, PipelineConfig, QRefSet};
use unibidex_runtime::kinematic::KinematicCell;
use unibidex_runtime::{CycleObserver, RuntimeError, Session, SessionOptions};

fn model() -> Model {
    Model::xarm7(&Xarm7Options::default())
}

fn home() -> Bimanual<JointVec> {
    Bimanual::splat(JointVec::from([0.0, -0.2, 0.0, 0.8, 0.0, 1.0, 0.0]))
}

/// Counts the calls that matter at a stop.
#[derive(Default)]
struct Calls {
    holds: AtomicU64,
    commands_after_hold: AtomicU64,
    silenced: AtomicU64,
    finished: AtomicU64,
    cycles: AtomicU64,
}

struct Follower {
    inner: KinematicCell,
    calls: Arc<Calls>,
}

impl BimanualFollower for Follower {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        self.inner.read(out)
    }
    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        if self.calls.holds.load(Ordering::SeqCst) > 0 {
            self.calls
                .commands_after_hold
                .fetch_add(1, Ordering::SeqCst);
        }
        self.inner.command(cmd)
    }
    fn advance(&mut self, dt: f64) {
        self.inner.advance(dt);
    }
    fn hold(&mut self) {
        self.calls.holds.fetch_add(1, Ordering::SeqCst);
        self.inner.hold();
    }
}

struct Haptics(Arc<Calls>);

impl HapticOutput for Haptics {
    fn render(&mut self, _cue: &Bimanual<HapticCue>) {}
    fn silence(&mut self) {
        self.0.silenced.fetch_add(1, Ordering::SeqCst);
    }
}

/// A live device that never ends: only a stop ends the session.
struct Endless;

impl InputDevice for Endless {
    fn modality(&self) -> Modality {
        Modality::Vr
    }
    fn poll(&mut self, _now: Nanos, out: &mut Sample) -> Poll {
        *out = Sample::default();
        Poll::Stale
    }
}

struct Observer(Arc<Calls>);

impl CycleObserver for Observer {
    fn on_cycle(&mut self, _rec: &CycleRecord) {
        self.0.cycles.fetch_add(1, Ordering::SeqCst);
    }
    fn finish(&mut self) -> Result<(), RuntimeError> {
        self.0.finished.fetch_add(1, Ordering::SeqCst);
        Ok(())
    }
}

#[test]
fn sigterm_ends_a_live_session_through_its_normal_stop_path() {
    unibidex_runtime::stop::install_signal_handlers().unwrap();
    let calls = Arc::new(Calls::default());
    let pipeline = Pipeline::new(
        &PipelineConfig {
            controller: ControllerKind::Unibidex,
            ..PipelineConfig::default()
        },
        model(),
        QRefSet::default_xarm7(),
        &CellGeometry::default(),
        Modality::Vr,
    )
    .unwrap();
    let mut session = Session {
        pipeline,
        input: Box::new(Endless),
        follower: Box::new(Follower {
            inner: KinematicCell::new(model(), home()).unwrap(),
            calls: calls.clone(),
        }),
        haptics: Box::new(Haptics(calls.clone())),
    };
    let c = calls.clone();
    let killer = std::thread::spawn(move || {
        while c.cycles.load(Ordering::SeqCst) < 50 {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        signal_hook::low_level::raise(signal_hook::consts::SIGTERM).unwrap();
    });
    let mut obs = Observer(calls.clone());
    let (summary, _report) = session
        .run(
            SessionOptions {
                realtime: true,
                duration_s: None,
            },
            &mut [&mut obs],
            &mut |_| {},
        )
        .unwrap();
    killer.join().unwrap();
    assert_eq!(summary.ended, "SIGTERM");
    assert!(summary.ticks >= 50, "{summary:?}");
    assert_eq!(calls.holds.load(Ordering::SeqCst), 1);
    assert_eq!(calls.commands_after_hold.load(Ordering::SeqCst), 0);
    assert_eq!(calls.silenced.load(Ordering::SeqCst), 1);
    assert_eq!(calls.finished.load(Ordering::SeqCst), 1);
    assert_eq!(
        unibidex_runtime::stop::stop_signal(),
        Some(signal_hook::consts::SIGTERM)
    );
    assert_eq!(unibidex_runtime::stop::exit_status(), 143);
    // Nothing engaged: the summary can tell.
    assert!(!summary.any_engaged());
    assert_eq!(summary.engaged_s, Bimanual::splat(0.0));
}
