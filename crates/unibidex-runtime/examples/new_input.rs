//! A new front end in one file: an input device is one [`InputDevice`] implementation, and one
//! line selects it; everything else (the leader start gate, the pipeline, the one loop body, the
//! last-line limiter, the statistics) is the library's.
//!
//! The device here is a "metronome" leader: both leader arms swing joint 2 around the followers'
//! start pose at 0.5 Hz, sampled at 500 Hz. A new follower is the same: one
//! [`unibidex_hal::BimanualFollower`] implementation in its own file, selected where
//! `follower` is built below.
//!
//! Run: `cargo run --release -p unibidex-runtime --example new_input`.

use unibidex_core::{Arm, Bimanual, JointVec, Modality, Nanos, Sample};
use unibidex_hal::{CommandLimiter, InputDevice, NoHaptics, Poll};
use unibidex_model::{Model, Xarm7Options};
use unibidex_pipeline::{CellGeometry, Pipeline, PipelineConfig, QRefSet};
use unibidex_runtime::gate::GatedLeader;
use unibidex_runtime::kinematic::KinematicCell;
use unibidex_runtime::{Session, SessionOptions};

/// The new input device: leader joints that swing joint 2 by ±0.3 rad at 0.5 Hz.
struct Metronome {
    home: JointVec,
    period: Nanos,
    next: Nanos,
    seq: u64,
}

impl InputDevice for Metronome {
    fn modality(&self) -> Modality {
        Modality::Lf
    }

    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
        if now < self.next {
            return Poll::Stale;
        }
        self.next = now + self.period;
        self.seq += 1;
        let t = now.as_secs_f64();
        out.stamp = now;
        out.seq = self.seq;
        for arm in Arm::BOTH {
            let mut q = self.home;
            q[1] += 0.3 * (std::f64::consts::PI * t).sin();
            let a = &mut out.arms[arm];
            a.joints = Some(q);
            a.engaged = true;
            a.tracked = true;
        }
        Poll::Fresh
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let home = JointVec::from([0.0, -0.2, 0.0, 0.8, 0.0, 1.0, 0.0]);
    let model = || Model::xarm7(&Xarm7Options::default());
    let pipeline = Pipeline::new(
        &PipelineConfig::default(),
        model(),
        QRefSet::default_xarm7(),
        &CellGeometry::default(),
        Modality::Lf,
    )?;
    // The selection line: this front end's input, behind the same start gate as the GELLO arms.
    let input = GatedLeader::new(
        Metronome {
            home,
            period: Nanos(2_000_000),
            next: Nanos(0),
            seq: 0,
        },
        0.2,
    );
    let limits = unibidex_runtime::tick::follower_limits(&pipeline)?;
    let follower = CommandLimiter::new(KinematicCell::new(model(), Bimanual::splat(home))?, limits);
    let held = follower.counts();
    let mut session = Session {
        pipeline,
        input: Box::new(input),
        follower: Box::new(follower),
        haptics: Box::new(NoHaptics),
    };
    let (summary, _) = session.run(
        SessionOptions {
            realtime: false,
            duration_s: Some(6.0),
        },
        &mut [],
        &mut |_| {},
    )?;
    println!(
        "{} ticks · tracking error p95 {:.2} mm · limiter held {} commands",
        summary.ticks,
        summary.tracking_error_m.p95 * 1e3,
        held.report().held()
    );
    Ok(())
}
