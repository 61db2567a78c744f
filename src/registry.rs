//! The registry of models: how one binary serves every FMU of the crate through both standards. The instantiate
//! functions pick the model by the GUID (FMI 2.0) or instantiation token (FMI 3.0) they are given; the packager,
//! the cross-check writer and the command line find each model's descriptions and documentation here. It is the
//! one module that knows the models, the core and both fronts' description writers together.

use std::sync::OnceLock;

use crate::core::serialize::Field;
use crate::core::variables::BaseType;
use crate::core::{Causality, Component, Fault, FmiResult, Instance, Interface, Logger, Model, Standard};
use crate::fmus::{closed_loop, controller, Plant};
use crate::{documentation, fmi2, fmi3};

/// A new instance of one model: (standard, interface, logger, loggingOn, resource location).
type Instantiate = fn(Standard, Interface, Logger, bool, Option<String>) -> Box<dyn Component>;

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
    /// The FMI 3.0 `terminalsAndIcons.xml`, for a model that declares terminals.
    pub terminals3: fn() -> Option<String>,
    /// The documentation page's body: the model's text and the table of its variables.
    pub documentation: fn() -> String,
    instantiate: Instantiate,
    payload_fields: fn(&[u8], &str, Standard) -> FmiResult<Vec<Field>>,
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
            make_guid: fmi2::description::guid::<M>,
            token: OnceLock::new(),
            make_token: fmi3::description::instantiation_token::<M>,
            description: fmi2::description::model_description::<M>,
            description3: fmi3::description::model_description::<M>,
            terminals3: fmi3::terminals::terminals_and_icons::<M>,
            documentation: documentation::documentation::<M>,
            instantiate: |standard, interface, logger, logging_on, resources| {
                Box::new(Instance::<M>::new(standard, interface, logger, logging_on, resources, key_of::<M>))
            },
            payload_fields: Instance::<M>::payload_fields,
            real_outputs: || {
                let outputs = M::VARIABLES.iter().enumerate().filter(|(_, v)| v.causality == Causality::Output);
                outputs.filter(|(_, v)| v.base_type() == BaseType::Real).map(|(vr, _)| vr as u32).collect()
            },
            continuous_states: crate::core::model::number_of_states::<M>,
            event_indicators: M::EVENT_INDICATORS,
        }
    }

    /// The fields of a serialized FMU state of this model, each at its offset in `frame` (see
    /// [`Instance::payload_fields`]).
    pub fn payload_fields(&'static self, frame: &[u8]) -> FmiResult<Vec<Field>> {
        // The frame names the key of the standard it was taken through; its states are that standard's (FMI
        // 3.0's Co-Simulation has an Event Mode).
        (self.payload_fields)(frame, self.guid(), Standard::Fmi2).or_else(|fmi2| {
            (self.payload_fields)(frame, self.instantiation_token(), Standard::Fmi3).map_err(|fmi3| {
                Fault::error(format!("read as an FMI 2.0 state: {}; as an FMI 3.0 state: {}", fmi2.message, fmi3.message))
            })
        })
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

/// The GUID or instantiation token of model `M` by standard, for its instances' FMU states.
fn key_of<M: Model>(standard: Standard) -> &'static str {
    entry(M::INFO.identifier).expect("a model of this binary").key(standard)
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
        (Standard::Fmi2, Some(uri)) => match crate::core::uri::file_uri_to_path(uri) {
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
    Some((entry.instantiate)(standard, interface, logger, logging_on, resources))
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


#[cfg(test)]
mod tests {
    use super::*;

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
}
