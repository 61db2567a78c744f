//! Thousands of instances created, initialized, stepped, given an FMU state (serialized and read back) and freed,
//! in a loop: the heap holds exactly as many bytes after as before, counted by this binary's allocator, and the
//! resident memory of the process does not grow. One test in its own binary, so that no other test allocates
//! meanwhile.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::ptr::null_mut;
use std::sync::atomic::{AtomicIsize, Ordering};

use common::*;
use segway_fmu::fmi2::exports::*;
use segway_fmu::registry::MODELS;

/// The system allocator, counting the bytes it holds: every allocation of this binary (the FMU's code runs in
/// process) goes through it, so a leak of a single byte per instance life shows.
struct Counting;

static LIVE_BYTES: AtomicIsize = AtomicIsize::new(0);

// SAFETY: every call is passed to the system allocator unchanged; only the count is added.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            LIVE_BYTES.fetch_add(layout.size() as isize, Ordering::SeqCst);
        }
        p
    }

    unsafe fn dealloc(&self, p: *mut u8, layout: Layout) {
        unsafe { System.dealloc(p, layout) };
        LIVE_BYTES.fetch_sub(layout.size() as isize, Ordering::SeqCst);
    }

    unsafe fn realloc(&self, p: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let q = unsafe { System.realloc(p, layout, new_size) };
        if !q.is_null() {
            LIVE_BYTES.fetch_add(new_size as isize - layout.size() as isize, Ordering::SeqCst);
        }
        q
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Resident set size of this process in bytes (second field of /proc/self/statm, in pages).
fn resident_bytes() -> usize {
    let statm = std::fs::read_to_string("/proc/self/statm").expect("/proc/self/statm (Linux)");
    let pages: usize = statm.split_whitespace().nth(1).expect("resident field").parse().expect("a number");
    pages * 4096
}

/// One full life of an instance of each model: instantiate, initialize, step, take a state, serialize it, read
/// it back, restore it, free all.
fn lives(n: usize) {
    for _ in 0..n {
        for model in MODELS {
            let slave = Slave::new(model.identifier);
            slave.initialize(None);
            slave.ok(slave.step(0.0, 0.01), "fmi2DoStep");
            let mut state = null_mut();
            slave.ok(unsafe { fmi2GetFMUstate(slave.c, &mut state) }, "fmi2GetFMUstate");
            let mut size = 0;
            slave.ok(unsafe { fmi2SerializedFMUstateSize(slave.c, state, &mut size) }, "size");
            let mut bytes = vec![0u8; size];
            let serialize = unsafe { fmi2SerializeFMUstate(slave.c, state, bytes.as_mut_ptr().cast(), size) };
            slave.ok(serialize, "fmi2SerializeFMUstate");
            let mut copy = null_mut();
            let read = unsafe { fmi2DeSerializeFMUstate(slave.c, bytes.as_ptr().cast(), size, &mut copy) };
            slave.ok(read, "fmi2DeSerializeFMUstate");
            slave.ok(unsafe { fmi2SetFMUstate(slave.c, copy) }, "fmi2SetFMUstate");
            slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut copy) }, "fmi2FreeFMUstate(copy)");
            slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut state) }, "fmi2FreeFMUstate");
        }
    }
}

#[test]
fn creating_and_freeing_thousands_of_instances_leaks_not_a_byte() {
    // Warm up: what is made once per process (the GUIDs, the allocator's arenas) is made here.
    lives(300);
    let (heap_before, before) = (LIVE_BYTES.load(Ordering::SeqCst), resident_bytes());
    let n = 2000;
    lives(n);
    let (heap_after, after) = (LIVE_BYTES.load(Ordering::SeqCst), resident_bytes());
    let heap_growth = heap_after - heap_before;
    let growth = after as i64 - before as i64;
    println!(
        "{} lives of each of {} models: heap {heap_growth:+} bytes; resident memory {} KiB before, {} KiB after ({:+} KiB)",
        n,
        MODELS.len(),
        before / 1024,
        after / 1024,
        growth / 1024
    );
    // Exact: a leak of one byte per life would show as 6000 bytes.
    assert_eq!(heap_growth, 0, "the heap grew by {heap_growth} bytes over {} instance lives", n * MODELS.len());
    // And the process as the system sees it: a leak of 16 bytes per life is 94 KiB.
    assert!(growth < 64 * 1024, "resident memory grew by {growth} bytes");
}
