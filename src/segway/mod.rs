//! The domain: the Segway's parameters, dynamics, open-loop analysis and the two-mode controller.
//! Nothing here knows about FMI.

pub mod dynamics;
pub mod params;

pub use dynamics::{derivative, held_derivative, linearization, Dynamics, State};
pub use params::{Coefficients, ParamError, Params};
