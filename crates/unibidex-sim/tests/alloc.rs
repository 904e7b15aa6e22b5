//! `read` and `command` are called every control tick: they must not allocate.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use unibidex_core::{Bimanual, FollowerState, JointCommand, JointVec};
use unibidex_hal::BimanualFollower;
use unibidex_sim::{SimCell, SimConfig};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn read_and_command_do_not_allocate() {
    let mut cfg = SimConfig::default();
    cfg.noise.q = 1e-4;
    cfg.noise.tau = 0.05;
    let mut cell = SimCell::new(cfg).expect("cell");
    let mut state = Bimanual::<FollowerState>::default();
    let mut cmd = Bimanual::splat(JointCommand::default());
    cmd.left.velocity = JointVec::repeat(0.1);
    cell.advance(0.004);
    let before = ALLOCS.load(Ordering::Relaxed);
    for _ in 0..100 {
        cell.command(&cmd).expect("command");
        cell.read(&mut state).expect("read");
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "read/command allocated");
}
