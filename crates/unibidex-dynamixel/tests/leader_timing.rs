//! Device → server of leader samples: each fresh sample carries its bus read's start and
//! completion. On the emulated 4 Mbps buses (real wire timing) a Sync Read of 8 servos × 10
//! bytes moves about 190 bytes, about 0.47 ms on the wire, so no read can take less than
//! that, and a healthy one takes little more.

use std::time::{Duration, Instant};
use unibidex_core::{Nanos, Sample};
use unibidex_dynamixel::LeaderInput;
use unibidex_hal::{InputDevice, Poll};

#[test]
fn leader_samples_carry_their_bus_read_time() {
    let mut li = LeaderInput::emulated(5).expect("builds");
    assert_eq!(li.sample_timing(), None);
    let mut s = Sample::default();
    let mut reads = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(400) {
        if li.poll(Nanos::ZERO, &mut s) == Poll::Fresh {
            let t = li.sample_timing().expect("a fresh sample's timing");
            assert_eq!(t.arrival, s.stamp, "the arrival is the read's completion");
            assert!(t.origin <= t.arrival);
            reads.push(t.arrival.saturating_sub(t.origin).0);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(reads.len() >= 50, "{} fresh samples", reads.len());
    reads.sort_unstable();
    let p50 = reads[reads.len() / 2];
    println!(
        "leader bus read: p50 {:.3} ms, max {:.3} ms ({} samples)",
        p50 as f64 / 1e6,
        reads[reads.len() - 1] as f64 / 1e6,
        reads.len()
    );
    // The wire time is a floor (a little under it for rounding in the byte count).
    assert!(reads[0] >= 400_000, "fastest read {} ns", reads[0]);
    assert!(p50 < 5_000_000, "median read {p50} ns");
}
