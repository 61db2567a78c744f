//! A planar two-wheeled Segway (wheel plus rod) and its two-mode state-feedback controller, as FMUs for FMI 2.0
//! and FMI 3.0, Co-Simulation and Model Exchange, from one binary.
//!
//! The crate is a cdylib (the FMU binary, exporting the `fmi2*` and `fmi3*` C APIs) and an rlib (for the tests, the
//! benchmarks and the command line). The domain ([`segway`], [`integrate`]) names no standard; the FMU core
//! ([`core`]) neither; the two fronts ([`fmi2`], [`fmi3`]) are peers over it; each model ([`fmus`]) is a variable
//! table over the domain, served through both fronts by the [`registry`]. All of the library's `unsafe` code lives
//! in the C boundary: the core's [`core::boundary`] and the fronts' C types and exports ([`fmi2::exports`],
//! [`fmi3::exports`]); everything else is safe Rust. (The command line's small
//! FMI master, which loads a packed FMU as any master would, is the importer side of the same boundary and the
//! only other place with `unsafe`.)
#![deny(unsafe_code)]

pub mod integrate;
pub mod segway;
pub mod core;
pub mod fmi2;
pub mod fmi3;
pub mod fmus;
pub mod registry;
pub mod documentation;
pub mod package;
pub mod cross_check;
pub mod provenance;
