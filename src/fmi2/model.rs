//! What a model tells the generic layer: its identity, its variable table, and how it initializes and steps.

use super::logging::Logger;
use super::status::{Fault, FmiResult};
use super::variables::Variable;

/// A named enumeration type of the description's `TypeDefinitions`: items are numbered from 1 in order.
pub struct EnumerationType {
    pub name: &'static str,
    pub description: &'static str,
    /// (item name, item description)
    pub items: &'static [(&'static str, &'static str)],
}

pub struct DefaultExperiment {
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
}

/// The optional capabilities of FMI 2.0 Co-Simulation, as the description declares them.
pub struct Capabilities {
    pub can_interpolate_inputs: bool,
    pub max_output_derivative_order: u32,
    pub can_get_and_set_fmu_state: bool,
    pub can_serialize_fmu_state: bool,
    pub provides_directional_derivative: bool,
}

/// The identity of a model: everything of its description that is not a variable.
pub struct ModelInfo {
    /// The model identifier: the name of the binary and of the `.fmu`.
    pub identifier: &'static str,
    pub description: &'static str,
    pub types: &'static [EnumerationType],
    pub default_experiment: DefaultExperiment,
    pub capabilities: Capabilities,
    /// The body of `documentation/index.html`: the model, its equations and its variables (HTML fragment).
    pub documentation: &'static str,
}

/// What a model may use while it initializes or steps: the experiment's settings and the instance's logger.
pub struct Context<'a> {
    /// The relative tolerance the master asked for in `fmi2SetupExperiment`, if any.
    pub tolerance: Option<f64>,
    pub logger: &'a Logger,
}

/// A model the generic layer can run. `Clone` is the FMU state: a copy of the model is a complete snapshot.
pub trait Model: Clone + Send + 'static {
    const INFO: ModelInfo;
    /// The variable table. The value reference of a variable is its position.
    const VARIABLES: &'static [Variable<Self>];

    /// The model before start values are applied; the generic layer then applies every start value of the table.
    fn new() -> Self;

    /// End of initialization: check the parameters (an impossible one is an `fmi2Error` naming it) and derive
    /// whatever stepping needs.
    fn exit_initialization(&mut self, ctx: &Context) -> FmiResult;

    /// Bring calculated outputs up to date after inputs changed (direct feed-through). Called lazily, before
    /// values are read.
    fn calculate(&mut self) {}

    /// Advance from `t` to `t + h`. On `Err` the model must be left as it was at `t` (a `Discard` keeps the last
    /// good state).
    fn do_step(&mut self, ctx: &Context, t: f64, h: f64) -> FmiResult;

    /// Where the model refuses to take a step of any size (a precondition on inputs), say why.
    fn check_inputs(&self) -> FmiResult {
        Ok(())
    }
}

/// The error for a capability this model does not have, with the reason logged.
pub fn unsupported(what: &str, identifier: &str) -> Fault {
    Fault::error(format!("{what} is not supported by {identifier} (its capability flag is false)"))
}
