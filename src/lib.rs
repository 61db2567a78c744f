//! A planar two-wheeled Segway (wheel plus rod) and its two-mode state-feedback controller, as FMI 2.0
//! Co-Simulation FMUs.
//!
//! The crate is a cdylib (the FMU binary, exporting the `fmi2*` C API) and an rlib (for the tests, the
//! benchmarks and the command line). All of the library's `unsafe` code lives in [`fmi2::exports`], the FMU side of
//! the C boundary; everything else is safe Rust. (The command line's small FMI master, which loads a packed FMU as
//! any master would, is the importer side of the same boundary and the only other place with `unsafe`.)
#![deny(unsafe_code)]

pub mod integrate;
pub mod segway;
pub mod fmi2;
pub mod fmi3;
pub mod fmus;
pub mod package;
pub mod cross_check;
