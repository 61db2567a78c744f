//! The FMUs of this crate, one small file each: its variable table and how it maps onto the domain. A model file
//! imports the core ([`crate::core`]) and the domain ([`crate::segway`]) only; which standard serves it is the
//! registry's business ([`crate::registry`]).

use crate::core::serialize::refused;
use crate::core::{Fault, Terminal};
use crate::segway::ScenarioError;

pub mod closed_loop;
pub mod controller;
pub mod plant;

pub use plant::Plant;

/// The terminal kind of the Segway's measured state: the plant's outputs, the controller's inputs.
pub const STATE_TERMINAL_KIND: &str = "segway-fmu.state";
/// The terminal kind of what drives the plant: the controller's outputs, the plant's inputs.
pub const ACTUATION_TERMINAL_KIND: &str = "segway-fmu.actuation";

/// The terminal of the Segway's state [x, v, θ, ω], `description` saying which way it points.
pub(crate) const fn state_terminal(description: &'static str) -> Terminal {
    Terminal { name: "state", kind: STATE_TERMINAL_KIND, description, members: &["x", "v", "theta", "omega"] }
}

/// The terminal of the wheel torque and the rider's hold, `description` saying which way it points.
pub(crate) const fn actuation_terminal(description: &'static str) -> Terminal {
    Terminal { name: "actuation", kind: ACTUATION_TERMINAL_KIND, description, members: &["torque", "hold"] }
}

/// A restored FMU state whose parameters fail the checks at the end of initialization (the same functions),
/// naming the parameter.
pub(crate) fn refused_parameters(e: ScenarioError) -> Fault {
    match e {
        ScenarioError::Params(p) => refused(p.name, format_args!("= {} is not allowed: {}", p.value, p.reason)),
        ScenarioError::DesignParams(p) => {
            refused(&format!("design_{}", p.name), format_args!("= {} is not allowed: {}", p.value, p.reason))
        }
        other => refused("parameters", format_args!("give no controller: {other}")),
    }
}

/// A variable table that starts with the eight physical parameters of the Segway, for every model that carries
/// a `params: Params` field, so that the plant and the controller name and describe them alike. Start values are
/// the paper's; a unit test checks them against `Params::default()`.
///
/// `with_physical_parameters![Model as FIELD "PREFIX" "WHAT", ...; rows]` writes the eight for each `Params` field
/// listed, named with the prefix and described after WHAT (the Segway's plant and the plant its controller is
/// designed for: `params "" "", design "design_" "..."`).
macro_rules! with_physical_parameters {
    ($model:ty; $($row:expr),* $(,)?) => { $crate::fmus::with_physical_parameters![$model as params "" ""; $($row),*] };
    ($model:ty as $($field:ident $prefix:literal $what:literal),+; $($row:expr),* $(,)?) => { [
        $(
            $crate::fmus::with_physical_parameters!(@row $model, $field, $prefix, $what, wheel_mass, "M: mass of the wheel and base (positive)", "kg", 3.5),
            $crate::fmus::with_physical_parameters!(@row $model, $field, $prefix, $what, rod_mass, "m: mass of the rod (positive)", "kg", 2.0),
            $crate::fmus::with_physical_parameters!(@row $model, $field, $prefix, $what, wheel_radius, "R: wheel radius (positive)", "m", 0.05),
            $crate::fmus::with_physical_parameters!(@row $model, $field, $prefix, $what, wheel_inertia, "I_w: moment of inertia of the wheel (positive)", "kg.m2", 0.004375),
            $crate::fmus::with_physical_parameters!(@row $model, $field, $prefix, $what, rod_inertia, "I_r: moment of inertia of the rod about its centre of mass (positive)", "kg.m2", 0.02667),
            $crate::fmus::with_physical_parameters!(@row $model, $field, $prefix, $what, rod_length, "l: distance from the axle to the rod's centre of mass (positive)", "m", 2.0),
            $crate::fmus::with_physical_parameters!(@row $model, $field, $prefix, $what, gravity, "g: gravitational acceleration (not negative)", "m/s2", 9.81),
            Variable::real(concat!($prefix, "torque_ratio"), concat!($what, "K: the rod receives -K*T when the wheel receives the torque T"),
                Causality::Parameter, |m: &$model| m.$field.torque_ratio)
                .unit("1")
                .start_real(6.0, |m: &mut $model, v| m.$field.torque_ratio = v),
        )+
        $($row),*
    ] };
    (@row $model:ty, $params:ident, $prefix:literal, $what:literal, $field:ident, $description:literal, $unit:literal, $start:literal) => {
        Variable::real(concat!($prefix, stringify!($field)), concat!($what, $description), Causality::Parameter,
            |m: &$model| m.$params.$field)
            .unit($unit)
            .min(0.0)
            .start_real($start, |m: &mut $model, v| m.$params.$field = v)
    };
}
pub(crate) use with_physical_parameters;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::{Causality, Model, Value};
    use crate::segway::Params;

    /// The rows declared in a model's arrays of inputs and outputs are those arrays, element for element: what the
    /// hot calls write and read there is what the table's accessors give.
    fn kept_rows_are_the_arrays<M: Model>() {
        use crate::core::kept::kept_rows;
        use crate::core::variables::Kept;
        let mut model = M::new();
        for kept in [Kept::Inputs, Kept::Outputs] {
            let (first, count) = kept_rows::<M>(kept);
            let length = |m: &M| if kept == Kept::Inputs { m.inputs().len() } else { m.outputs().len() };
            assert_eq!(length(&model), count as usize, "{} {kept:?}", M::INFO.identifier);
            for k in 0..count as usize {
                let row = &M::VARIABLES[first as usize + k];
                let Value::Real { get, set, .. } = row.value else { panic!("{} is not a Real", row.name) };
                let marker = 1000.0 + k as f64;
                match (kept, set) {
                    (Kept::Inputs, _) => model.inputs_mut()[k] = marker,
                    (Kept::Outputs, Some(set)) => set(&mut model, marker),
                    // A calculated output: its getter must still read the array.
                    (Kept::Outputs, None) => {
                        assert_eq!(get(&model).to_bits(), model.outputs()[k].to_bits(), "{}", row.name);
                        continue;
                    }
                }
                assert_eq!(get(&model), marker, "{}: the getter does not read element {k}", row.name);
                let array = if kept == Kept::Inputs { model.inputs() } else { model.outputs() };
                assert_eq!(array[k], marker, "{}: element {k} is not the variable", row.name);
            }
        }
    }

    #[test]
    fn every_models_kept_rows_are_its_arrays() {
        kept_rows_are_the_arrays::<Plant>();
        kept_rows_are_the_arrays::<controller::Controller>();
        kept_rows_are_the_arrays::<closed_loop::Segway>();
        assert_eq!(crate::core::kept::kept_rows::<Plant>(crate::core::variables::Kept::Outputs).1, 4);
    }

    #[test]
    fn plant_parameter_starts_are_the_domain_defaults() {
        let nan = f64::NAN;
        let mut plant = Plant::new();
        plant.params = Params {
            wheel_mass: nan, rod_mass: nan, wheel_radius: nan, wheel_inertia: nan,
            rod_inertia: nan, rod_length: nan, gravity: nan, torque_ratio: nan,
        };
        for var in Plant::VARIABLES.iter().filter(|v| v.causality == Causality::Parameter) {
            if let Value::Real { start: Some(s), set: Some(set), .. } = var.value {
                set(&mut plant, s);
            }
        }
        assert_eq!(plant.params, Params::default());
    }
}
