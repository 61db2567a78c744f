//! The FMI 3.0 C API: beside the FMI 2.0 one in the same binary (the names do not collide), and with its C types
//! ([`super::c_api`]) and the core's shared boundary ([`crate::core::boundary`]) the only `unsafe` of its front.
//! Every export hands its call to [`guard`]: the FMI 3.0 state table's check ([`Function::check`]), then the core,
//! through the core's panic-catching path and pointer helpers. The exports are grouped as the standard groups
//! them: here, instantiation and the life of an instance; [`values`], getting and setting variables; [`states`],
//! dependencies, FMU states and partial derivatives; [`modes`], Model Exchange and Co-Simulation.
//!
//! The pitfalls of FMI 3.0 that differ from FMI 2.0: `fmi3Boolean` is C `bool` (one byte; arrays from the master
//! are read as bytes, so that a byte other than 0 or 1 is true rather than undefined behaviour), the logger is not
//! variadic (the message is passed as it is), `resourcePath` is a native path, and enumerations travel as Int64.
//!
//! # Safety
//!
//! Every export has the contract the FMI 3.0 standard gives its C function: `instance` is NULL or an instance
//! this binary returned and has not freed, called from one thread at a time; array arguments are NULL or point
//! to as many elements as their length argument says; strings are NULL or NUL-terminated. Within that contract
//! no argument, however wrong its value, makes an export misbehave: it answers with a status and a log message.
#![allow(unsafe_code, non_snake_case, non_camel_case_types, non_upper_case_globals)]
#![allow(clippy::missing_safety_doc, clippy::too_many_arguments)]

use std::ffi::{c_char, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::core::boundary::{component, free_instance, into_component, run_call, text, texts};
use crate::core::instance::call::{attempt, panic_text};
use crate::core::{Component, Fault, FmiResult, Interface, LogCategory, Logger, Standard, Status};

pub use super::c_api::*;
use super::access;
use super::state::Function;

pub mod modes;
pub mod states;
pub mod values;

pub use modes::*;
pub use states::*;
pub use values::*;

pub(super) fn guard(instance: fmi3Instance, f: Function, body: impl FnOnce(&mut dyn Component) -> FmiResult) -> fmi3Status {
    let begin = |i: &mut dyn Component| f.check(i.standard(), i.interface(), i.state());
    run_call(instance, f.name(), f == Function::DoStep, begin, body) as fmi3Status
}

/// [`guard`] for an instance in hand (the full path a usual call falls back to).
pub(super) fn fully(i: &mut dyn Component, f: Function, body: impl FnOnce(&mut dyn Component) -> FmiResult) -> Status {
    let begin = |i: &mut dyn Component| f.check(i.standard(), i.interface(), i.state());
    attempt(i, f.name(), f == Function::DoStep, begin, body)
}

/// A pointer the call writes its answer through: NULL is an error naming the argument.
///
/// SAFETY: where `p` is not NULL, it must point to a writable `T`.
pub(super) unsafe fn answer<'a, T>(p: *mut T, what: &str) -> FmiResult<&'a mut T> {
    p.as_mut().ok_or_else(|| Fault::error(format!("the {what} argument is NULL")))
}

// ------------------------------------------------------------------------------------------------------------
// Inquire, instantiate, free
// ------------------------------------------------------------------------------------------------------------

#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

/// What the three instantiate functions share: the name, the token, the resource path and the logger.
///
/// SAFETY: the strings must be NULL or NUL-terminated.
unsafe fn instantiate(
    function: &str,
    interface: Option<Interface>,
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    loggingOn: fmi3BooleanIn,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: Option<fmi3LogMessageCallback>,
    refusal: Option<String>,
) -> fmi3Instance {
    let sink = || Box::new(MasterLogger { log_message: logMessage, environment: instanceEnvironment });
    let name = (!instanceName.is_null()).then(|| CStr::from_ptr(instanceName).to_string_lossy().into_owned());
    // Respecting loggingOn from the first message on: with loggingOn = false not even a refusal is logged.
    let reporter = Logger::new(sink(), name.clone().unwrap_or_default(), loggingOn != 0).respecting_settings();
    let refuse = |message: &str| {
        reporter.log(Status::Error, LogCategory::Error, &format!("{function}: {message}"));
        std::ptr::null_mut()
    };
    let outcome = catch_unwind(AssertUnwindSafe(|| -> Result<fmi3Instance, String> {
        if let Some(refusal) = refusal {
            return Err(refusal);
        }
        let interface = interface.ok_or("these FMUs do not declare Scheduled Execution")?;
        let name = match name {
            Some(name) if !name.is_empty() => name,
            Some(_) => return Err("instanceName is empty".into()),
            None => return Err("instanceName is NULL".into()),
        };
        let token = text(instantiationToken, "instantiationToken").map_err(|f| f.message)?;
        // No model reads resources: take the path whatever its encoding, as for the instance name.
        let resources = (!resourcePath.is_null()).then(|| CStr::from_ptr(resourcePath).to_string_lossy().into_owned());
        let logger = Logger::new(sink(), name, loggingOn != 0).respecting_settings();
        crate::registry::instantiate_through(Standard::Fmi3, token, interface, logger, loggingOn != 0, resources)
            .map(into_component)
            .ok_or_else(|| {
                format!(
                    "instantiationToken {token} is not the token of any FMU this binary implements ({})",
                    crate::registry::known_through(Standard::Fmi3)
                )
            })
    }));
    match outcome {
        Ok(Ok(instance)) => instance,
        Ok(Err(message)) => refuse(&message),
        Err(payload) => refuse(&format!("internal error: {}", panic_text(payload.as_ref()))),
    }
}

/// SAFETY: the pointers must be NULL or valid as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    visible: fmi3BooleanIn,
    loggingOn: fmi3BooleanIn,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: Option<fmi3LogMessageCallback>,
) -> fmi3Instance {
    let _ = visible; // There is nothing to show: these FMUs have no user interface.
    instantiate(
        "fmi3InstantiateModelExchange",
        Some(Interface::ModelExchange),
        instanceName,
        instantiationToken,
        resourcePath,
        loggingOn,
        instanceEnvironment,
        logMessage,
        None,
    )
}

/// SAFETY: the pointers must be NULL or valid as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    visible: fmi3BooleanIn,
    loggingOn: fmi3BooleanIn,
    eventModeUsed: fmi3BooleanIn,
    earlyReturnAllowed: fmi3BooleanIn,
    requiredIntermediateVariables: *const fmi3ValueReference,
    nRequiredIntermediateVariables: usize,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: Option<fmi3LogMessageCallback>,
    intermediateUpdate: Option<fmi3IntermediateUpdateCallback>,
) -> fmi3Instance {
    // A step always completes before fmi3DoStep returns, so whether it may return early changes nothing, and the
    // intermediate-update callback is never called.
    let _ = (visible, earlyReturnAllowed, requiredIntermediateVariables, intermediateUpdate);
    let refusal = if nRequiredIntermediateVariables > 0 {
        Some(format!(
            "nRequiredIntermediateVariables = {nRequiredIntermediateVariables}, and these FMUs provide no intermediate update (providesIntermediateUpdate = false)"
        ))
    } else {
        None
    };
    let instance = instantiate(
        "fmi3InstantiateCoSimulation",
        Some(Interface::CoSimulation),
        instanceName,
        instantiationToken,
        resourcePath,
        loggingOn,
        instanceEnvironment,
        logMessage,
        refusal,
    );
    if eventModeUsed != 0 {
        // SAFETY: NULL or the instance just made.
        if let Some(made) = component(instance) {
            made.use_event_mode();
        }
    }
    instance
}

/// SAFETY: the pointers must be NULL or valid as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    resourcePath: fmi3String,
    visible: fmi3BooleanIn,
    loggingOn: fmi3BooleanIn,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: Option<fmi3LogMessageCallback>,
    clockUpdate: Option<fmi3ClockUpdateCallback>,
    lockPreemption: Option<fmi3LockPreemptionCallback>,
    unlockPreemption: Option<fmi3UnlockPreemptionCallback>,
) -> fmi3Instance {
    let _ = (visible, clockUpdate, lockPreemption, unlockPreemption);
    instantiate(
        "fmi3InstantiateScheduledExecution",
        None,
        instanceName,
        instantiationToken,
        resourcePath,
        loggingOn,
        instanceEnvironment,
        logMessage,
        None,
    )
}

/// SAFETY: `instance` must be NULL or an instance not yet freed.
#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(instance: fmi3Instance) {
    free_instance(instance)
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    instance: fmi3Instance,
    loggingOn: fmi3BooleanIn,
    nCategories: usize,
    categories: *const fmi3String,
) -> fmi3Status {
    guard(instance, Function::SetDebugLogging, |i| {
        i.set_debug_logging(loggingOn != 0, &texts(categories, nCategories, "categories")?)
    })
}

// ------------------------------------------------------------------------------------------------------------
// Initialization, events, termination, reset
// ------------------------------------------------------------------------------------------------------------

/// SAFETY: `instance` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    instance: fmi3Instance,
    toleranceDefined: fmi3BooleanIn,
    tolerance: fmi3Float64,
    startTime: fmi3Float64,
    stopTimeDefined: fmi3BooleanIn,
    stopTime: fmi3Float64,
) -> fmi3Status {
    let tolerance = (toleranceDefined != 0).then_some(tolerance);
    let stop = (stopTimeDefined != 0).then_some(stopTime);
    guard(instance, Function::EnterInitializationMode, |i| access::enter_initialization_mode(i, tolerance, startTime, stop))
}

/// SAFETY: `instance` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi3ExitInitializationMode(instance: fmi3Instance) -> fmi3Status {
    guard(instance, Function::ExitInitializationMode, |i| i.exit_initialization_mode())
}

/// SAFETY: `instance` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterEventMode(instance: fmi3Instance) -> fmi3Status {
    guard(instance, Function::EnterEventMode, |i| {
        if i.interface() == Interface::CoSimulation && !i.event_mode_used() {
            return Err(Fault::error(
                "this Co-Simulation instance was made with eventModeUsed = false: it has no Event Mode",
            ));
        }
        i.enter_event_mode()
    })
}

/// SAFETY: `instance` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi3Terminate(instance: fmi3Instance) -> fmi3Status {
    guard(instance, Function::Terminate, |i| i.terminate())
}

/// SAFETY: `instance` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi3Reset(instance: fmi3Instance) -> fmi3Status {
    guard(instance, Function::Reset, |i| i.reset())
}

/// SAFETY: `instance` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterConfigurationMode(instance: fmi3Instance) -> fmi3Status {
    guard(instance, Function::EnterConfigurationMode, |_| Ok(()))
}

/// SAFETY: `instance` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi3ExitConfigurationMode(instance: fmi3Instance) -> fmi3Status {
    guard(instance, Function::ExitConfigurationMode, |_| Ok(()))
}

/// SAFETY: `instance` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi3EvaluateDiscreteStates(instance: fmi3Instance) -> fmi3Status {
    guard(instance, Function::EvaluateDiscreteStates, |_| Ok(()))
}

/// SAFETY: the output pointers must be NULL or point to one value each.
#[no_mangle]
pub unsafe extern "C" fn fmi3UpdateDiscreteStates(
    instance: fmi3Instance,
    discreteStatesNeedUpdate: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    nominalsOfContinuousStatesChanged: *mut fmi3Boolean,
    valuesOfContinuousStatesChanged: *mut fmi3Boolean,
    nextEventTimeDefined: *mut fmi3Boolean,
    nextEventTime: *mut fmi3Float64,
) -> fmi3Status {
    guard(instance, Function::UpdateDiscreteStates, |i| {
        let need_update = answer(discreteStatesNeedUpdate, "discreteStatesNeedUpdate")?;
        let terminate = answer(terminateSimulation, "terminateSimulation")?;
        let nominals = answer(nominalsOfContinuousStatesChanged, "nominalsOfContinuousStatesChanged")?;
        let values = answer(valuesOfContinuousStatesChanged, "valuesOfContinuousStatesChanged")?;
        let time_defined = answer(nextEventTimeDefined, "nextEventTimeDefined")?;
        let time = answer(nextEventTime, "nextEventTime")?;
        let update = i.new_discrete_states()?;
        // One update brings these models' discrete states to their fixed point: no second iteration is needed.
        (*need_update, *terminate, *nominals) = (false, false, false);
        *values = update.states_changed;
        *time_defined = update.next_time_event.is_some();
        *time = update.next_time_event.unwrap_or(0.0);
        Ok(())
    })
}

