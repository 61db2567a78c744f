//! The FMU core, which names no standard: what every FMU of the crate shares, whichever standard (FMI 2.0 or
//! FMI 3.0) and interface (Co-Simulation or Model Exchange) a master reaches it through.
//!
//! A model states its identity, its variable table, its physics and how it steps ([`Model`], [`Variable`]); the
//! core does the rest: the instance and its state machine ([`instance`], over the states of [`state`]), argument
//! checks, time bookkeeping, logging ([`logging`]), status and faults ([`status`]), FMU states and their
//! serialized frames ([`serialize`]), the resource URI ([`uri`]), what both description writers share ([`xml`]) and the C-boundary helpers both fronts call
//! through ([`boundary`], the core's only `unsafe`). The fronts, `crate::fmi2` and `crate::fmi3`,
//! each add their standard's C API, state table and description writer.

pub mod boundary;
pub mod instance;
pub mod kept;
pub mod logging;
pub mod model;
pub mod serialize;
pub mod state;
pub mod status;
pub mod uri;
pub mod variables;
pub mod xml;

pub use instance::{Component, Instance};
pub use logging::{LogCategory, LogSink, Logger};
pub use model::{Capabilities, Context, DefaultExperiment, EnumerationType, EventUpdate, InputPolynomial, Model, ModelInfo, Terminal};
pub use serialize::{Reader, Writer};
pub use state::{Interface, Standard, State};
pub use status::{Fault, FmiResult, Status};
pub use variables::{Causality, Initial, Value, Variability, Variable};
