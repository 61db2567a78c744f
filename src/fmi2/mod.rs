//! The FMI 2.0 front: Co-Simulation and Model Exchange over the crate's core ([`crate::core`]), a peer of the
//! FMI 3.0 front. What is FMI 2.0's own lives here: its C types and C API ([`exports`], with the core's boundary
//! the front's only `unsafe`), its state table and the admission of a call by it ([`state`]), its status queries
//! ([`status_kinds`]) and its `modelDescription.xml` ([`description`]).

pub mod description;
pub mod exports;
pub mod state;
pub mod status_kinds;
