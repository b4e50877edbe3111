//! The counting global allocator shared by the allocation tests (`no_alloc`, `locate_alloc`,
//! `engine_no_alloc`). Including this module installs it as the test binary's allocator; it
//! forwards every call unchanged to `System` and only counts while a window is open.
#![allow(
    unsafe_code,
    reason = "a GlobalAlloc wrapper around System needs `unsafe impl`"
)]
#![allow(dead_code, reason = "each test binary uses one of the two windows")]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

pub struct Counting;

static ALL_THREADS: AtomicBool = AtomicBool::new(false);
static ALL_ALLOCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Per thread, so that tests running in parallel do not count each other.
    static THIS_THREAD: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    if ALL_THREADS.load(Ordering::Relaxed) {
        ALL_ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
    // `try_with`: the allocator also runs while a thread's locals are being torn down.
    if THIS_THREAD.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCS.try_with(|a| a.set(a.get() + 1));
    }
}

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` was allocated by `System` with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Run `f` and count the allocations it makes on this thread.
pub fn counting<R>(f: impl FnOnce() -> R) -> (R, u64) {
    ALLOCS.with(|a| a.set(0));
    THIS_THREAD.with(|c| c.set(true));
    let r = f();
    THIS_THREAD.with(|c| c.set(false));
    (r, ALLOCS.with(Cell::get))
}

/// Run `f` and count the allocations made meanwhile on every thread (e.g. the engine's).
pub fn counting_all_threads<R>(f: impl FnOnce() -> R) -> (R, u64) {
    ALL_ALLOCS.store(0, Ordering::SeqCst);
    ALL_THREADS.store(true, Ordering::SeqCst);
    let r = f();
    ALL_THREADS.store(false, Ordering::SeqCst);
    (r, ALL_ALLOCS.load(Ordering::SeqCst))
}
