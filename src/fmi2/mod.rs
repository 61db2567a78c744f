//! The generic FMI 2.0 Co-Simulation layer, shared by every FMU of the crate.
//!
//! A model states its identity, its variable table, its physics and how it steps ([`Model`]); this layer does the
//! rest: the state machine ([`state`]), argument checks, time bookkeeping and logging ([`instance`]), FMU states,
//! and the model description ([`description`]). [`exports`] is the one module with `unsafe` code: the C functions.

pub mod description;
pub mod exports;
pub mod instance;
pub mod logging;
pub mod model;
pub mod serialize;
pub mod state;
pub mod status;
pub mod uri;
pub mod variables;

pub use instance::{Component, Instance, Standard};
pub use logging::{LogCategory, LogSink, Logger};
pub use model::{Capabilities, Context, DefaultExperiment, EnumerationType, EventUpdate, InputPolynomial, Model, ModelInfo};
pub use state::Interface;
pub use serialize::{Reader, Writer};
pub use status::{Fault, FmiResult, Status};
pub use variables::{Causality, Initial, Value, Variability, Variable};
