//! The control thread's side of the recorder never allocates.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};
use unibidex_record::synth::record;
use unibidex_record::{CycleSink, EpisodeCmd, Recorder, RecorderConfig};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static WATCH: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if WATCH.with(Cell::get) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn push_and_episode_commands_do_not_allocate() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = RecorderConfig::new(dir.path());
    cfg.queue_capacity = 64;
    let rec = Recorder::start(cfg).unwrap();
    let task = rec.intern_task("pick");
    let mut sink = rec.sink();
    let records: Vec<_> = (0..5000).map(record).collect();
    WATCH.with(|w| w.set(true));
    sink.episode(EpisodeCmd::Start(task));
    for (i, r) in records.iter().enumerate() {
        sink.push(r);
        if i % 1000 == 999 {
            sink.episode(EpisodeCmd::Stop);
            sink.episode(EpisodeCmd::Start(task));
        }
    }
    sink.episode(EpisodeCmd::Discard);
    WATCH.with(|w| w.set(false));
    assert_eq!(ALLOCS.load(Ordering::Relaxed), 0);
    drop(sink);
    let st = rec.finish().unwrap();
    // With a 64-slot queue and no pacing some records are dropped and counted, never blocked on.
    assert_eq!(st.pushed + st.dropped, 5000);
}
