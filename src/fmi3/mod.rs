//! The FMI 3.0 front: Co-Simulation and Model Exchange over the crate's core ([`crate::core`]: the
//! [`Instance`](crate::core::Instance) of every model, its states, logging, FMU states and derivatives), a peer
//! of the FMI 2.0 front. What is FMI 3.0's own lives here: its C types and C API ([`exports`], with the core's
//! boundary the front's only `unsafe`), its state table ([`state`]), its description
//! ([`description`]), the mapping of its typed variable access onto the core's ([`access`]), and below, the
//! capabilities it offers.

pub mod access;
pub mod description;
pub mod exports;
pub mod state;
pub mod terminals;

use crate::core::model::unsupported;
use crate::core::FmiResult;

/// Which of the core's optional capabilities the FMI 3.0 front offers (and declares, where the model's own flag
/// is set too).
pub struct Fmi3Capabilities {
    pub fmu_state: bool,
    pub directional_derivatives: bool,
    pub adjoint_derivatives: bool,
    pub output_derivatives: bool,
    /// `hasEventMode`: Co-Simulation with `eventModeUsed`.
    pub co_simulation_event_mode: bool,
}

pub const CAPABILITIES: Fmi3Capabilities = Fmi3Capabilities {
    fmu_state: true,
    directional_derivatives: true,
    adjoint_derivatives: true,
    output_derivatives: true,
    co_simulation_event_mode: true,
};

/// Refuse a capability the FMI 3.0 front does not offer.
pub(crate) fn require(offered: bool, what: &str, identifier: &str) -> FmiResult {
    if offered {
        Ok(())
    } else {
        Err(unsupported(what, identifier))
    }
}
