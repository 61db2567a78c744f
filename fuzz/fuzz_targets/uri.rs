//! The resource-location URI: core::uri and fmi2Instantiate, which reads it (tests/harness/mod.rs).
#![no_main]

#[path = "../../tests/harness/mod.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::uri(data));
