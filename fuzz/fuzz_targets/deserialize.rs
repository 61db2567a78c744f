//! Serialized FMU states through fmi2DeSerializeFMUstate, fmi2SetFMUstate and a step (tests/harness/mod.rs).
#![no_main]

#[path = "../../tests/harness/mod.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::deserialize(data));
