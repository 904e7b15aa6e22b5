//! The control-thread side of `unibidex status` allocates nothing: a counting global allocator
//! around many ticks of the status observer, with the status drained on another thread
//! meanwhile, and with its queue full.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use unibidex_core::{CycleRecord, Nanos};
use unibidex_runtime::CycleObserver;
use unibidex_view::StatusBoard;

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

fn tick(obs: &mut dyn CycleObserver, rec: &mut CycleRecord, k: u64) {
    rec.tick = k;
    rec.stamp = Nanos(k * 4_000_000 + (k % 7) * 10_000);
    rec.input_fresh = k.is_multiple_of(3);
    rec.step_ns = 1_000 + k % 100;
    rec.stages.step_timed = k.is_multiple_of(8);
    rec.stages.kinematics_ns = 400;
    rec.arms.left.engaged = k.is_multiple_of(2);
    obs.on_cycle(rec);
}

#[test]
fn the_status_observer_does_not_allocate() {
    let board = Arc::new(StatusBoard::default());
    let mut obs = board.observer(true, 0.004);
    let mut rec = CycleRecord::default();
    // Drained on another thread while the control thread ticks, as the view server does.
    let stop = Arc::new(AtomicBool::new(false));
    let (b, s) = (board.clone(), stop.clone());
    let drainer = std::thread::spawn(move || {
        let mut n = 0;
        while !s.load(Ordering::Relaxed) {
            n += b.drain();
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        n + b.drain()
    });
    let ((), n) = unibidex_testalloc::count(|| {
        for k in 0..20_000 {
            tick(&mut obs, &mut rec, k);
        }
    });
    stop.store(true, Ordering::Relaxed);
    let drained = drainer.join().unwrap_or(0);
    assert_eq!(n, 0, "{n} allocations in 20 000 ticks");
    let st = board.status(Vec::new(), 0);
    assert_eq!(
        drained as u64 + st.dropped_ticks,
        20_000,
        "every tick drained or counted as dropped"
    );
    assert_eq!(st.ticks, drained as u64);
    assert!(st.latency_ns.step.count > 0);

    // Nobody drains: the queue fills, and the ticks past it are dropped without allocating.
    let board = StatusBoard::default();
    let mut obs = board.observer(true, 0.004);
    let ((), n) = unibidex_testalloc::count(|| {
        for k in 0..(unibidex_view::status::STATUS_QUEUE as u64 * 2) {
            tick(&mut obs, &mut rec, k);
        }
    });
    assert_eq!(n, 0, "{n} allocations with the queue full");
    assert_eq!(
        board.status(Vec::new(), 0).dropped_ticks,
        unibidex_view::status::STATUS_QUEUE as u64
    );
}
