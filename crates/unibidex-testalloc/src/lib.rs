//! A counting global allocator for the zero-allocation tests.
//!
//! A test binary installs it with
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;
//! ```
//!
//! and then measures with [`count`] (allocations of the calling thread while a closure runs),
//! [`this_thread`] or [`total`] (every thread). Every allocation and reallocation is counted
//! (`alloc_zeroed` goes through `alloc`); deallocations are not. The counting itself allocates
//! nothing: a const-initialised thread-local cell and a relaxed atomic.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

/// The counting allocator: the system allocator, with every allocation counted.
#[derive(Debug, Clone, Copy, Default)]
pub struct Counting;

static TOTAL: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static THREAD: Cell<u64> = const { Cell::new(0) };
}

fn counted() {
    TOTAL.fetch_add(1, Ordering::Relaxed);
    // During thread teardown the cell may be gone: that allocation is counted in the total only.
    let _ = THREAD.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        counted();
        // SAFETY: the caller's guarantees are those `System.alloc` needs.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `System` with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        counted();
        // SAFETY: `ptr` was allocated by `System` with `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Allocations by every thread so far (only meaningful with [`Counting`] installed).
pub fn total() -> u64 {
    TOTAL.load(Ordering::Relaxed)
}

/// Allocations by the calling thread so far.
pub fn this_thread() -> u64 {
    THREAD.try_with(Cell::get).unwrap_or(0)
}

/// Runs `f` and returns its result with the number of allocations the calling thread made while
/// it ran.
pub fn count<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let before = this_thread();
    let r = f();
    (r, this_thread() - before)
}
