//! A planar two-wheeled Segway (wheel plus rod) and its two-mode state-feedback controller, as FMI 2.0
//! Co-Simulation FMUs.
//!
//! The crate is a cdylib (the FMU binary, exporting the `fmi2*` C API) and an rlib (for the tests, the
//! benchmarks and the command line). All `unsafe` code lives in [`fmi2::exports`]; everything else is safe Rust.
#![deny(unsafe_code)]

pub mod integrate;
pub mod segway;
pub mod fmi2;
pub mod fmus;
pub mod package;
