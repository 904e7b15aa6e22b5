//! The status against a real-time session's own summary: a 2 s session of the scripted operator
//! on the kinematic cell with the status observer; every tick reaches the status, its stage
//! counts equal the summary's, and its tick lateness (measured from the ticks' stamps) matches
//! the loop's own to within a few microseconds.

use unibidex_core::{Bimanual, JointVec, Modality};
use unibidex_model::{Model, Xarm7Options};
use unibidex_pipeline::{CellGeometry, Pipeline, PipelineConfig, QRefSet};
use unibidex_runtime::kinematic::KinematicCell;
use unibidex_runtime::scripted::{ScriptedConfig, ScriptedOperator};
use unibidex_runtime::{CycleObserver, Session, SessionOptions};
use unibidex_view::StatusBoard;

fn home() -> Bimanual<JointVec> {
    Bimanual::splat(JointVec::from([0.0, -0.2, 0.0, 0.8, 0.0, 1.0, 0.0]))
}

#[test]
fn the_status_agrees_with_the_sessions_summary() {
    let model = Model::xarm7(&Xarm7Options::default());
    let m = Modality::Vr;
    let pipeline = Pipeline::new(
        &PipelineConfig::default(),
        model.clone(),
        QRefSet::default_xarm7(),
        &CellGeometry::default(),
        m,
    )
    .expect("pipeline");
    let qref = QRefSet::default_xarm7();
    let op = ScriptedOperator::new(
        ScriptedConfig {
            modality: m,
            rate_hz: 90.0,
            device_to_robot: unibidex_pipeline::preprocess::Preprocessor::new(
                &Default::default(),
                m,
            )
            .device_to_robot(),
            noise_m: 0.0,
            seed: 1,
            repeats: 1,
        },
        model.clone(),
        &qref.named_pairs(),
        home(),
    )
    .expect("operator");
    let dt = pipeline.config().dt();
    let mut session = Session {
        pipeline,
        input: Box::new(op),
        follower: Box::new(KinematicCell::new(model, home()).expect("cell")),
        haptics: Box::new(unibidex_hal::NoHaptics),
    };
    let board = StatusBoard::default();
    let mut obs = board.observer(true, dt);
    let mut observers: Vec<&mut dyn CycleObserver> = vec![&mut obs];
    let (summary, report) = session
        .run(
            SessionOptions {
                realtime: true,
                duration_s: Some(2.0),
            },
            &mut observers,
            &mut |_| {},
        )
        .expect("session");
    let s = board.status(Vec::new(), 0);
    assert_eq!(s.dropped_ticks, 0);
    assert_eq!(s.ticks, summary.ticks);
    let (a, b) = (s.latency_ns, report.latency_ns);
    for (name, x, y) in [
        ("sample_age", a.sample_age, b.sample_age),
        ("preprocess", a.preprocess, b.preprocess),
        ("control", a.control, b.control),
        ("step", a.step, b.step),
    ] {
        assert_eq!(x, y, "{name}: the same accounting over the same ticks");
    }
    let (l, r) = (s.tick_lateness_ns, report.tick_lateness_ns);
    eprintln!("status lateness {l:?}\nloop lateness   {r:?}");
    assert!(
        l.ticks + 1 >= r.ticks && l.ticks <= r.ticks + 1,
        "{l:?} vs {r:?}"
    );
    // The stamp is taken just after the loop's wake-up: a little above, never far off.
    assert!((l.p50 - r.p50).abs() < 5_000.0, "{l:?} vs {r:?}");
    assert!(
        (l.p99 - r.p99).abs() < 20_000.0 + 0.05 * r.p99,
        "{l:?} vs {r:?}"
    );
    assert!(
        (l.max - r.max).abs() < 20_000.0 + 0.05 * r.max,
        "{l:?} vs {r:?}"
    );
    assert_eq!(s.overruns, report.overruns);
}
