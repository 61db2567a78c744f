//! Call sequences decoded from the input, through the C exports (tests/harness/calls.rs).
#![no_main]

#[path = "../../tests/harness/mod.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::calls(data));
