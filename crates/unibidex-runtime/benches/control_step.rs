//! The full bimanual control step per controller (both arms), on inputs recorded from a
//! closed-loop run of the scripted operator on the kinematic cell.

use unibidex_core::{Bimanual, CycleRecord, JointVec, Modality};
use unibidex_model::{Model, Xarm7Options};
use unibidex_pipeline::{CellGeometry, ControllerKind, Pipeline, PipelineConfig, QRefSet};
use unibidex_runtime::bench::{Tick, record_ticks, time_steps};
use unibidex_runtime::kinematic::KinematicCell;
use unibidex_runtime::scripted::{ScriptedConfig, ScriptedOperator};

fn main() {
    divan::main();
}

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
    .expect("default pipeline")
}

fn ticks(kind: ControllerKind, m: Modality) -> Vec<Tick> {
    let qref = QRefSet::default_xarm7();
    let named = qref.named_pairs();
    let op = ScriptedOperator::new(
        ScriptedConfig {
            modality: m,
            rate_hz: 90.0,
            device_to_robot: unibidex_pipeline::preprocess::Preprocessor::new(
                &Default::default(),
                m,
            )
            .device_to_robot(),
            noise_m: 0.0005,
            seed: 1,
            repeats: 1,
        },
        Model::xarm7(&Xarm7Options::default()),
        &named,
        home(),
    )
    .expect("scripted operator");
    let cell = KinematicCell::new(Model::xarm7(&Xarm7Options::default()), home()).expect("cell");
    record_ticks(pipeline(kind, m), Box::new(op), cell, 4000)
}

fn bench_kind(b: divan::Bencher, kind: ControllerKind, m: Modality) {
    let ticks = ticks(kind, m);
    let fresh = pipeline(kind, m);
    let mut p = fresh.clone();
    let mut rec = CycleRecord::default();
    let mut i = 0;
    b.bench_local(|| {
        // Start the recorded session over from a fresh pipeline when it wraps around, so the
        // replay never sees the last tick's arms jump back to the first tick's.
        if i == ticks.len() {
            i = 0;
            p.clone_from(&fresh);
        }
        let t = &ticks[i];
        i += 1;
        divan::black_box(p.step(t.now, &t.sample, t.fresh, &t.state, &mut rec))
    });
}

/// The paper's controller on VR input (Eq. (1) without the joint term).
#[divan::bench(sample_count = 2000, sample_size = 20)]
fn unibidex_vr(b: divan::Bencher) {
    bench_kind(b, ControllerKind::Unibidex, Modality::Vr);
}

/// The paper's controller on leader input (Eq. (1) with the joint-matching term).
#[divan::bench(sample_count = 2000, sample_size = 20)]
fn unibidex_lf(b: divan::Bencher) {
    bench_kind(b, ControllerKind::Unibidex, Modality::Lf);
}

/// Baseline: DLS IK to the target.
#[divan::bench(sample_count = 2000, sample_size = 20)]
fn naive_vr(b: divan::Bencher) {
    bench_kind(b, ControllerKind::NaiveVr, Modality::Vr);
}

/// Baseline: 1:1 joint copy.
#[divan::bench(sample_count = 2000, sample_size = 20)]
fn naive_lf(b: divan::Bencher) {
    bench_kind(b, ControllerKind::NaiveLf, Modality::Lf);
}

/// Module 4 alone (both arms): `τ_ext = τ_meas − g(q)` with RNEA gravity, and the cues.
#[divan::bench(sample_count = 2000, sample_size = 20)]
fn haptics(b: divan::Bencher) {
    let ticks = ticks(ControllerKind::Unibidex, Modality::Vr);
    let mut p = pipeline(ControllerKind::Unibidex, Modality::Vr);
    let mut rec = CycleRecord::default();
    let t = &ticks[500];
    p.step(t.now, &t.sample, t.fresh, &t.state, &mut rec);
    b.bench_local(|| divan::black_box(p.haptics_step(&mut rec)));
}

/// The whole loop body ([`unibidex_runtime::tick`]: read, poll, step, last-line limiter, command,
/// haptics) on the paper's controller and VR input, replayed over the recorded ticks; the step's
/// share is what the benches above time.
#[divan::bench(sample_count = 20, sample_size = 1)]
fn tick_unibidex_vr(b: divan::Bencher) {
    let ticks = ticks(ControllerKind::Unibidex, Modality::Vr);
    let p = pipeline(ControllerKind::Unibidex, Modality::Vr);
    b.counter(divan::counter::ItemsCount::new(ticks.len()))
        .bench_local(|| divan::black_box(time_steps(&p, &ticks, 1)));
}
