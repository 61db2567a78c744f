//! Thousands of instances created, initialized, stepped, given an FMU state and freed, in a loop: the resident
//! memory of the process does not grow. One test in its own binary, so that no other test allocates meanwhile.

mod common;

use std::ptr::null_mut;

use common::*;
use segway_fmu::fmi2::exports::*;
use segway_fmu::fmus::MODELS;

/// Resident set size of this process in bytes (second field of /proc/self/statm, in pages).
fn resident_bytes() -> usize {
    let statm = std::fs::read_to_string("/proc/self/statm").expect("/proc/self/statm (Linux)");
    let pages: usize = statm.split_whitespace().nth(1).expect("resident field").parse().expect("a number");
    pages * 4096
}

/// One full life of an instance of each model: instantiate, initialize, step, serialize a state, free all.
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
            slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut state) }, "fmi2FreeFMUstate");
        }
    }
}

#[test]
fn creating_and_freeing_thousands_of_instances_does_not_grow_memory() {
    // Warm up the allocator (its arenas and caches reach their steady size), then measure.
    lives(300);
    let before = resident_bytes();
    let n = 2000;
    lives(n);
    let after = resident_bytes();
    let growth = after as i64 - before as i64;
    println!(
        "{} instances of each of {} models created and freed: resident memory {} KiB before, {} KiB after ({:+} KiB)",
        n,
        MODELS.len(),
        before / 1024,
        after / 1024,
        growth / 1024
    );
    // A leak of even 64 bytes per life would show as 2000 × 3 × 64 B = 375 KiB.
    assert!(growth < 256 * 1024, "resident memory grew by {growth} bytes");
}
