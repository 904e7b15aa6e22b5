//! Measures how fast the simulated cell runs a 30 s bimanual session at 250 Hz (7500 ticks of
//! 4 ms, 2 ms physics substeps) with both arms moving and a few objects on the table.
//!
//! `cargo run --release -p unibidex-sim --example throughput`

use std::time::Instant;

use nalgebra::Isometry3;
use unibidex_core::{Arm, Bimanual, FollowerState, JointCommand, JointVec};
use unibidex_hal::BimanualFollower;
use unibidex_sim::{ObjectSpec, Shape, SimCell, SimConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cfg = SimConfig::default();
    // Optional overrides: `throughput [substep_s] [solver_iterations]`.
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some(v) = args.first() {
        cfg.physics.substep = v.parse()?;
    }
    if let Some(v) = args.get(1) {
        cfg.physics.solver_iterations = v.parse()?;
    }
    let mut cell = SimCell::new(cfg)?;
    for (i, (x, y)) in [(0.45, 0.3), (0.5, 0.0), (0.45, -0.3), (0.6, 0.15)]
        .into_iter()
        .enumerate()
    {
        let spec = if i % 2 == 0 {
            ObjectSpec::cuboid("box", [0.02; 3], Isometry3::translation(x, y, 0.0205), 0.1)
        } else {
            ObjectSpec::item(
                "can",
                Shape::Cylinder {
                    radius: 0.03,
                    half_height: 0.05,
                },
                Isometry3::translation(x, y, 0.0505),
                0.2,
                0.8,
            )
        };
        cell.add_object(spec)?;
    }
    let ticks = 7500;
    let mut state = Bimanual::<FollowerState>::default();
    let mut cmd = Bimanual::splat(JointCommand::default());
    let amp = JointVec::from_column_slice(&[0.3, 0.2, 0.3, 0.3, 0.5, 0.5, 0.8]);
    let start = Instant::now();
    for k in 0..ticks {
        let t = k as f64 * 0.004;
        for arm in Arm::BOTH {
            let phase = if arm == Arm::Left { 0.0 } else { 1.0 };
            cmd[arm].velocity = amp * (0.7 * t + phase).sin() * 0.8;
            cmd[arm].gripper = if (t as u64) % 4 < 2 { 0.0 } else { 1.0 };
        }
        cell.command(&cmd)?;
        cell.advance(0.004);
        cell.read(&mut state)?;
    }
    let secs = start.elapsed().as_secs_f64();
    let c = cell.counters();
    println!(
        "substep {} s x {} solver iterations: {ticks} ticks ({:.1} s simulated) in {secs:.3} s: {:.0} ticks/s, {:.0} substeps/s, {:.1}x real time",
        cfg.physics.substep,
        cfg.physics.solver_iterations,
        cell.time(),
        ticks as f64 / secs,
        c.substeps as f64 / secs,
        cell.time() / secs
    );
    Ok(())
}
