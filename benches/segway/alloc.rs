//! A global allocator that counts: the live heap bytes and the number of allocations, so that the benchmark can
//! state the heap memory per FMU instance and check that a step allocates nothing. It forwards to the system
//! allocator; the counters are relaxed atomics (the figures are read between phases, not during them).
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering::Relaxed};

pub struct Counting {
    live_bytes: AtomicUsize,
    allocations: AtomicU64,
}

impl Counting {
    pub const fn new() -> Counting {
        Counting { live_bytes: AtomicUsize::new(0), allocations: AtomicU64::new(0) }
    }

    /// Heap bytes allocated and not yet freed.
    pub fn live_bytes(&self) -> usize {
        self.live_bytes.load(Relaxed)
    }

    /// Allocations (including reallocations) so far.
    pub fn allocations(&self) -> u64 {
        self.allocations.load(Relaxed)
    }
}

// SAFETY: every call is forwarded to `System` with the caller's arguments; the counters do not touch memory.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = System.alloc(layout);
        if !p.is_null() {
            self.live_bytes.fetch_add(layout.size(), Relaxed);
            self.allocations.fetch_add(1, Relaxed);
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = System.alloc_zeroed(layout);
        if !p.is_null() {
            self.live_bytes.fetch_add(layout.size(), Relaxed);
            self.allocations.fetch_add(1, Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        System.dealloc(p, layout);
        self.live_bytes.fetch_sub(layout.size(), Relaxed);
    }

    unsafe fn realloc(&self, p: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let q = System.realloc(p, layout, new_size);
        if !q.is_null() {
            self.live_bytes.fetch_sub(layout.size(), Relaxed);
            self.live_bytes.fetch_add(new_size, Relaxed);
            self.allocations.fetch_add(1, Relaxed);
        }
        q
    }
}
