//! The paper's setting, as every part of the benchmark uses it.

use nalgebra::RowVector4;
use segway_fmu::segway::scenario::ClosedLoop;
use segway_fmu::segway::{ControllerParams, Dynamics, Params};

/// The 20 s closed-loop scenario of docs/model.md: θ_i = π/12, t_h = 3 s, nonlinear plant, from rest.
pub fn closed_loop() -> ClosedLoop {
    ClosedLoop::from_rest(Params::default(), Dynamics::Nonlinear, ControllerParams::default())
        .expect("the paper's closed loop exists")
}

/// The end of the scenario, s.
pub const SCENARIO_END: f64 = 20.0;

/// Mode 2's balancing gain. Where the plant is timed alone it is stepped under `T = −K2·s`, so that the rod stays
/// up and the torque changes every step, as it does under a master with a controller.
pub fn balancing_gain() -> RowVector4<f64> {
    closed_loop().gains.mode2
}

/// `−K2·y`.
pub fn balancing_torque(gain: &RowVector4<f64>, y: &[f64; 4]) -> f64 {
    -(gain[0] * y[0] + gain[1] * y[1] + gain[2] * y[2] + gain[3] * y[3])
}
