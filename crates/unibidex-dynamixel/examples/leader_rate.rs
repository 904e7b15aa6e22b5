//! Prints the read rate of two emulated GELLO arms read concurrently (4 Mbps, Return Delay 0),
//! free-running, for a couple of seconds: `cargo run --release -p unibidex-dynamixel --example
//! leader_rate`.

use std::time::{Duration, Instant};
use unibidex_core::Arm;
use unibidex_dynamixel::{DxlError, LeaderInput, LeaderOptions};

fn main() -> Result<(), DxlError> {
    let li = LeaderInput::emulated_with(1, LeaderOptions::default())?;
    std::thread::sleep(Duration::from_millis(200));
    let c0 = li.cycles();
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs(2));
    let c1 = li.cycles();
    let dt = t0.elapsed().as_secs_f64();
    for arm in Arm::BOTH {
        let (r, _) = li.shared(arm).reading();
        println!(
            "{}: {:.0} Hz ({} reads, {} errors so far)",
            arm.name(),
            (c1[arm] - c0[arm]) as f64 / dt,
            r.reads,
            r.errors
        );
    }
    Ok(())
}
