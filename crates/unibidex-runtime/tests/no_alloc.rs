//! The control step allocates nothing: a counting global allocator around whole ticks of every
//! controller, in both modalities, including spikes, NaNs and dropouts.

use unibidex_core::{Bimanual, CycleRecord, JointVec, Modality, Nanos};
use unibidex_model::{Model, Xarm7Options};
use unibidex_pipeline::{CellGeometry, ControllerKind, Pipeline, PipelineConfig, QRefSet};
use unibidex_runtime::bench::record_ticks;
use unibidex_runtime::kinematic::KinematicCell;
use unibidex_runtime::scripted::{ScriptedConfig, ScriptedOperator};

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

fn home() -> Bimanual<JointVec> {
    Bimanual::splat(JointVec::from([0.0, -0.2, 0.0, 0.8, 0.0, 1.0, 0.0]))
}

fn pipeline(kind: ControllerKind, m: Modality) -> Pipeline {
    let cfg = PipelineConfig {
        controller: kind,
        ..PipelineConfig::default()
    };
    Pipeline::new(
        &cfg,
        Model::xarm7(&Xarm7Options::default()),
        QRefSet::default_xarm7(),
        &CellGeometry::default(),
        m,
    )
    .unwrap()
}

#[test]
fn the_control_step_does_not_allocate() {
    let qref = QRefSet::default_xarm7();
    let named = qref.named_pairs();
    for m in [Modality::Vr, Modality::Lf] {
        let op = ScriptedOperator::new(
            ScriptedConfig {
                modality: m,
                rate_hz: 90.0,
                device_to_robot: unibidex_pipeline::preprocess::Preprocessor::new(
                    &Default::default(),
                    m,
                )
                .device_to_robot(),
                noise_m: 0.001,
                seed: 1,
                repeats: 1,
            },
            Model::xarm7(&Xarm7Options::default()),
            &named,
            home(),
        )
        .unwrap();
        let cell = KinematicCell::new(Model::xarm7(&Xarm7Options::default()), home()).unwrap();
        let mut ticks = record_ticks(
            pipeline(ControllerKind::Unibidex, m),
            Box::new(op),
            cell,
            3000,
        );
        // Bad input in the middle: NaN pose, a 10 m spike, a dropout.
        ticks[1000].sample.arms.left.pose.translation.x = f64::NAN;
        ticks[1000].fresh = true;
        ticks[1100].sample.arms.right.pose.translation.x += 10.0;
        ticks[1100].fresh = true;
        for t in &mut ticks[1200..1500] {
            t.fresh = false;
        }
        for kind in ControllerKind::ALL {
            let mut p = pipeline(kind, m);
            let mut rec = CycleRecord::default();
            // Warm-up outside the measurement (lazy statics in logging and the like).
            for t in &ticks[..50] {
                p.step(t.now, &t.sample, t.fresh, &t.state, &mut rec);
            }
            let before = unibidex_testalloc::this_thread();
            for t in &ticks[50..] {
                let c = p.step(t.now, &t.sample, t.fresh, &t.state, &mut rec);
                std::hint::black_box(c);
                std::hint::black_box(p.haptics_step(&mut rec));
            }
            let after = unibidex_testalloc::this_thread();
            assert_eq!(
                after - before,
                0,
                "{kind} / {m:?} allocated {} times",
                after - before
            );
            let _ = Nanos::ZERO;
        }
    }
}

/// The whole loop body ([`unibidex_runtime::tick`]) allocates nothing either: the scripted
/// operator, the step, the last-line limiter in front of the kinematic cell, the haptics and an
/// observer, every controller in both modalities (counted on this thread: the other test runs
/// beside it).
#[test]
fn the_loop_body_does_not_allocate() {
    struct Count(u64);
    impl unibidex_runtime::CycleObserver for Count {
        fn on_cycle(&mut self, rec: &CycleRecord) {
            self.0 += rec.tick;
        }
    }
    let qref = QRefSet::default_xarm7();
    let named = qref.named_pairs();
    for m in [Modality::Vr, Modality::Lf] {
        for kind in ControllerKind::ALL {
            if kind == ControllerKind::NaiveLf && m == Modality::Vr {
                continue;
            }
            let mut op = ScriptedOperator::new(
                ScriptedConfig {
                    modality: m,
                    rate_hz: 90.0,
                    device_to_robot: unibidex_pipeline::preprocess::Preprocessor::new(
                        &Default::default(),
                        m,
                    )
                    .device_to_robot(),
                    noise_m: 0.001,
                    seed: 1,
                    repeats: 1,
                },
                Model::xarm7(&Xarm7Options::default()),
                &named,
                home(),
            )
            .unwrap();
            let mut p = pipeline(kind, m);
            let limits = unibidex_runtime::tick::follower_limits(&p).unwrap();
            let cell = KinematicCell::new(Model::xarm7(&Xarm7Options::default()), home()).unwrap();
            let mut f = unibidex_hal::CommandLimiter::new(cell, limits);
            let mut st = unibidex_runtime::TickState::new(false);
            let mut seen = Count(0);
            let dt = p.config().dt();
            let mut run = |range: std::ops::Range<u64>, seen: &mut Count| {
                for k in range {
                    let out = unibidex_runtime::tick(
                        &mut st,
                        Nanos((k as f64 * dt * 1e9).round() as u64),
                        &mut p,
                        &mut op,
                        &mut f,
                        &mut unibidex_hal::NoHaptics,
                        &mut [seen],
                    );
                    assert_eq!(out.end, unibidex_runtime::TickEnd::Ran);
                }
            };
            run(0..50, &mut seen);
            let before = unibidex_testalloc::this_thread();
            run(50..3000, &mut seen);
            let after = unibidex_testalloc::this_thread();
            assert_eq!(after - before, 0, "{kind} / {m:?} allocated");
            assert!(seen.0 > 0);
        }
    }
}
