//! The FMUs of this crate, one small file each: its variable table and how it maps onto the domain. The
//! registry below is how one binary serves every model: `fmi2Instantiate` picks the model by its GUID.

use crate::fmi2::description::{guid, model_description};
use crate::fmi2::logging::Logger;
use std::sync::OnceLock;

use crate::fmi2::serialize::{refused, Field};
use crate::fmi2::Fault;
use crate::segway::ScenarioError;
use crate::fmi2::variables::BaseType;
use crate::fmi2::{Causality, Component, FmiResult, Instance, Interface, Model, Standard};

pub mod closed_loop;
pub mod controller;
pub mod plant;

pub use plant::Plant;

/// A new instance of one model: (standard, interface, logger, loggingOn, resource location, GUID or token).
type Instantiate = fn(Standard, Interface, Logger, bool, Option<String>, &'static str) -> Box<dyn Component>;

/// What the packager and `fmi2Instantiate` need to know of one model.
pub struct ModelEntry {
    pub identifier: &'static str,
    /// The GUID, made on first use. It is a pure function of the compiled-in description (rendering it costs
    /// about 80 µs), so it is worked out once per process rather than at every `fmi2Instantiate` and every
    /// serialized state; the cell is written once and only ever read after, so no instance can see another
    /// through it.
    guid: OnceLock<String>,
    make_guid: fn() -> String,
    /// The FMI 3.0 instantiation token, made on first use as the GUID is.
    token: OnceLock<String>,
    make_token: fn() -> String,
    pub description: fn() -> String,
    /// The FMI 3.0 `modelDescription.xml`.
    pub description3: fn() -> String,
    /// The documentation page's body: the model's text and the table of its variables.
    pub documentation: fn() -> String,
    /// The exporter's reference result of a cross-check case of this model.
    pub cross_check_reference: fn(&crate::cross_check::Case, Interface) -> FmiResult<crate::cross_check::Reference>,
    instantiate: Instantiate,
    payload_fields: fn(&[u8], &str) -> FmiResult<Vec<Field>>,
    /// The value references of the Real outputs, for masters and fuzzers that read every one of them.
    pub real_outputs: fn() -> Vec<u32>,
    /// The Model Exchange sizes: continuous states (`nx`) and event indicators (`ni`).
    pub continuous_states: fn() -> usize,
    pub event_indicators: usize,
}

impl ModelEntry {
    const fn of<M: Model>() -> ModelEntry {
        ModelEntry {
            identifier: M::INFO.identifier,
            guid: OnceLock::new(),
            make_guid: guid::<M>,
            token: OnceLock::new(),
            make_token: crate::fmi3::description::instantiation_token::<M>,
            description: model_description::<M>,
            description3: crate::fmi3::description::model_description::<M>,
            documentation: crate::package::documentation::<M>,
            cross_check_reference: crate::cross_check::reference::<M>,
            instantiate: |standard, interface, logger, logging_on, resources, guid| {
                Box::new(Instance::<M>::new(standard, interface, logger, logging_on, resources, guid))
            },
            payload_fields: Instance::<M>::payload_fields,
            real_outputs: || {
                let outputs = M::VARIABLES.iter().enumerate().filter(|(_, v)| v.causality == Causality::Output);
                outputs.filter(|(_, v)| v.base_type() == BaseType::Real).map(|(vr, _)| vr as u32).collect()
            },
            continuous_states: crate::fmi2::model::number_of_states::<M>,
            event_indicators: M::EVENT_INDICATORS,
        }
    }

    /// The fields of a serialized FMU state of this model, each at its offset in `frame` (see
    /// [`Instance::payload_fields`]).
    pub fn payload_fields(&'static self, frame: &[u8]) -> FmiResult<Vec<Field>> {
        (self.payload_fields)(frame, self.guid())
    }

    /// The model's GUID, as its description states it.
    pub fn guid(&'static self) -> &'static str {
        self.guid.get_or_init(self.make_guid)
    }

    /// The model's FMI 3.0 instantiation token, as its FMI 3.0 description states it.
    pub fn instantiation_token(&'static self) -> &'static str {
        self.token.get_or_init(self.make_token)
    }

    /// What instantiating through `standard` must be given: the GUID or the instantiation token.
    fn key(&'static self, standard: Standard) -> &'static str {
        match standard {
            Standard::Fmi2 => self.guid(),
            Standard::Fmi3 => self.instantiation_token(),
        }
    }
}

static ENTRIES: [ModelEntry; 3] =
    [ModelEntry::of::<Plant>(), ModelEntry::of::<controller::Controller>(), ModelEntry::of::<closed_loop::Segway>()];

/// Every model this binary implements.
pub static MODELS: &[ModelEntry] = &ENTRIES;

/// A new FMI 2.0 instance of the model whose GUID is `guid`, or `None` if no model has that GUID.
pub fn instantiate(
    guid: &str,
    interface: Interface,
    logger: Logger,
    logging_on: bool,
    resources: Option<String>,
) -> Option<Box<dyn Component>> {
    instantiate_through(Standard::Fmi2, guid, interface, logger, logging_on, resources)
}

/// A new instance made through `standard` of the model whose GUID (FMI 2.0) or instantiation token (FMI 3.0) is
/// `key`, or `None` if no model has it.
pub fn instantiate_through(
    standard: Standard,
    key: &str,
    interface: Interface,
    logger: Logger,
    logging_on: bool,
    resources: Option<String>,
) -> Option<Box<dyn Component>> {
    let entry = MODELS.iter().find(|m| m.key(standard) == key)?;
    // No model reads resources, so a location that names no folder is only worth a word in the log. FMI 2.0 gives
    // a file URI, FMI 3.0 a native path that ends in a separator.
    let resources_at = match (standard, resources.as_deref()) {
        (_, None) => "no resource location given".to_string(),
        (Standard::Fmi2, Some(uri)) => match crate::fmi2::uri::file_uri_to_path(uri) {
            Ok(folder) => format!("resources in {}", folder.display()),
            Err(why) => format!("the resource location names no folder here ({why}); no model reads resources"),
        },
        (Standard::Fmi3, Some(path)) if path.ends_with(std::path::MAIN_SEPARATOR) => format!("resources in {path}"),
        (Standard::Fmi3, Some(path)) => {
            format!("resources in {path} (a resourcePath should end in a separator; no model reads resources)")
        }
    };
    let (what, name) = match standard {
        Standard::Fmi2 => ("GUID", "FMI 2.0"),
        Standard::Fmi3 => ("instantiation token", "FMI 3.0"),
    };
    logger.event(&format!(
        "instantiated {} for {name} {} ({what} {key}); {resources_at}",
        entry.identifier,
        interface.name()
    ));
    Some((entry.instantiate)(standard, interface, logger, logging_on, resources, entry.key(standard)))
}

/// The models and GUIDs this binary knows, for the message that refuses an unknown GUID.
pub fn known() -> String {
    known_through(Standard::Fmi2)
}

/// The models and their GUIDs (FMI 2.0) or instantiation tokens (FMI 3.0), for the message that refuses an
/// unknown one.
pub fn known_through(standard: Standard) -> String {
    MODELS.iter().map(|m| format!("{} {}", m.identifier, m.key(standard))).collect::<Vec<_>>().join(", ")
}

pub fn entry(identifier: &str) -> Option<&'static ModelEntry> {
    MODELS.iter().find(|m| m.identifier == identifier)
}

/// A restored FMU state whose parameters fail the checks of `fmi2ExitInitializationMode` (the same functions),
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
    use crate::fmi2::{Causality, Value};
    use crate::segway::Params;

    /// The rows declared in a model's arrays of inputs and outputs are those arrays, element for element: what the
    /// hot calls write and read there is what the table's accessors give.
    fn kept_rows_are_the_arrays<M: Model>() {
        use crate::fmi2::variables::{kept_rows, Kept, Value};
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
        assert_eq!(crate::fmi2::variables::kept_rows::<Plant>(crate::fmi2::variables::Kept::Outputs).1, 4);
    }

    #[test]
    fn guids_are_distinct_and_stable() {
        for (i, a) in MODELS.iter().enumerate() {
            assert_eq!(a.guid(), (a.make_guid)(), "the cached GUID is the one the description states");
            assert_eq!(a.instantiation_token(), (a.make_token)(), "the cached token is the one the description states");
            assert_ne!(a.guid(), a.instantiation_token(), "an FMI 2.0 GUID instantiates nothing through FMI 3.0");
            for b in &MODELS[i + 1..] {
                assert_ne!(a.guid(), b.guid());
                assert_ne!(a.instantiation_token(), b.instantiation_token());
            }
        }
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
