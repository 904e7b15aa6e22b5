//! The leader arms' command-out stage (`haptic_out`): a tick's contact torque handed to the
//! reader threads, to the goal-current Sync Write that carries it handed to the port (the
//! instruction has no status packet, so its bytes leave while the thread goes on). The reader
//! thread writes goal currents once per bus cycle, after its read, so a command waits for the
//! next write: with readers paced to one cycle per `P`, the wait is spread over about `P`, which
//! the stage must show.

use std::time::{Duration, Instant};
use unibidex_core::{Bimanual, HapticCue};
use unibidex_dynamixel::{HapticMode, LeaderInput, LeaderOptions};
use unibidex_hal::{HapticOutput, StageSource};

/// The stage's values: count, min, median, max (ns).
struct Dist {
    len: u64,
    min: u64,
    p50: u64,
    max: u64,
}

/// Hands `n` zero-torque cues to both arms, one every `every`, and returns the stage's
/// distribution.
fn stage_after(period: Duration, every: Duration, n: usize) -> Dist {
    let li = LeaderInput::emulated_with(
        3,
        LeaderOptions {
            min_period: Some(period),
            ..LeaderOptions::default()
        },
    )
    .expect("emulated leaders");
    let mut haptics = li.haptics(HapticMode::Current);
    let stage = haptics
        .stage()
        .expect("leader haptics measure their output");
    match stage.haptic_out() {
        StageSource::NotMeasured(why) => assert!(!why.is_empty()),
        StageSource::Measured(h) => panic!("{} values before any command", h.len()),
    }
    let cue = Bimanual::splat(HapticCue::default());
    // The first command switches the servos to current mode (a slower write): let it pass.
    haptics.render(&cue);
    std::thread::sleep(Duration::from_millis(100));
    let t0 = Instant::now();
    for k in 0..n {
        haptics.render(&cue);
        let next = every * (k as u32 + 1);
        if let Some(wait) = next.checked_sub(t0.elapsed()) {
            std::thread::sleep(wait);
        }
    }
    std::thread::sleep(period * 3);
    haptics.silence();
    match stage.haptic_out() {
        StageSource::Measured(h) => Dist {
            len: h.len(),
            min: h.min(),
            p50: h.value_at_quantile(0.5),
            max: h.max(),
        },
        StageSource::NotMeasured(why) => panic!("nothing measured: {why}"),
    }
}

fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

#[test]
fn a_command_waits_for_the_readers_next_write() {
    // Readers paced to 10 ms, a command every 23 ms: each command is written, after a wait
    // spread over the 10 ms cycle.
    let slow = stage_after(Duration::from_millis(10), Duration::from_millis(23), 40);
    println!(
        "haptic_out, 10 ms cycle: p50 {:.2} ms, min {:.2}, max {:.2} ({} values)",
        ms(slow.p50),
        ms(slow.min),
        ms(slow.max),
        slow.len
    );
    // Both arms, one value per command and arm (a command in flight at the end may be missed).
    assert!(slow.len >= 2 * 40 - 4, "{} values", slow.len);
    // Never much more than one cycle and the write.
    assert!(slow.max < 25_000_000, "max {} ns", slow.max);
    let p50 = slow.p50;
    assert!((2_000_000..8_500_000).contains(&p50), "p50 {p50} ns");

    // Free-running readers (one cycle per millisecond at most): the wait shrinks with the cycle.
    let fast = stage_after(Duration::from_millis(1), Duration::from_millis(7), 40);
    let p50_fast = fast.p50;
    println!(
        "haptic_out, 1 ms cycle: p50 {:.2} ms, min {:.2}, max {:.2} ({} values)",
        ms(p50_fast),
        ms(fast.min),
        ms(fast.max),
        fast.len
    );
    assert!(p50_fast < 2_000_000, "p50 {p50_fast} ns");
    assert!(
        p50_fast * 2 < p50,
        "1 ms cycle {p50_fast} ns, 10 ms cycle {p50} ns"
    );
}
