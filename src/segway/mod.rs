//! The domain: the Segway's parameters, dynamics, open-loop analysis and the two-mode controller.
//! Nothing here knows about FMI.

pub mod analysis;
pub mod control;
pub mod dynamics;
pub mod params;
pub mod real;
pub mod scenario;
pub mod sensitivity;

pub use control::{design_gains, ControllerParams, DesignError, Gains, Mode};
pub use dynamics::{affine_rate, derivative, held_affine_rate, held_derivative, linearization, AffineRate, Dynamics, RateMemo, State};
pub use params::{Coefficients, ParamError, Params};
pub use scenario::{ClosedLoop, ScenarioError};
