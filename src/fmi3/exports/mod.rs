//! The FMI 3.0 C API: beside the FMI 2.0 one in the same binary (the names do not collide), and with the core's
//! shared boundary ([`crate::core::boundary`]) the only `unsafe` of its front. Here: its C types and callback
//! signatures as the standard's headers declare them, the master's logger behind them (the core's `LogSink`;
//! FMI 3.0's callback is not variadic, the message goes as it is), instantiation, the life of an instance and
//! getting and setting variables; in [`modes`], dependencies, FMU states, partial derivatives, Model Exchange
//! and Co-Simulation. Every export hands its call to [`guard`]: the FMI 3.0 state table's check
//! ([`Function::check`]), then the core, through the core's panic-catching path and pointer helpers.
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

use std::ffi::{c_char, c_int, c_void, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::core::boundary::{
    c_string, component, free_instance, input, into_component, output, plain, plain_slice, plain_slice_mut, run_call, text,
    texts,
};
use crate::core::instance::call::{attempt, panic_text, GetCall, HotCall, SetCall};
use crate::core::{Component, Fault, FmiResult, Interface, LogCategory, LogSink, Logger, Standard, Status};

use super::access;
use super::state::Function;

pub mod modes;

pub use modes::*;

pub type fmi3Instance = *mut c_void;
pub type fmi3InstanceEnvironment = *mut c_void;
pub type fmi3FMUState = *mut c_void;
pub type fmi3ValueReference = u32;
pub type fmi3Float32 = f32;
pub type fmi3Float64 = f64;
pub type fmi3Int8 = i8;
pub type fmi3UInt8 = u8;
pub type fmi3Int16 = i16;
pub type fmi3UInt16 = u16;
pub type fmi3Int32 = i32;
pub type fmi3UInt32 = u32;
pub type fmi3Int64 = i64;
pub type fmi3UInt64 = u64;
/// C `bool`, as the FMU writes it. What the master passes in is read as [`fmi3BooleanIn`].
pub type fmi3Boolean = bool;
/// A C `bool` the master passes: its byte, so that no value it holds is undefined behaviour here.
pub type fmi3BooleanIn = u8;
pub type fmi3Char = c_char;
pub type fmi3String = *const fmi3Char;
pub type fmi3Byte = u8;
pub type fmi3Binary = *const fmi3Byte;
pub type fmi3Clock = bool;
pub type fmi3Status = c_int;
pub type fmi3DependencyKind = c_int;
/// The dependency kind that makes no claim about how an unknown depends on a known.
pub const fmi3Dependent: fmi3DependencyKind = 5;
pub type fmi3IntervalQualifier = c_int;

/// `fmi3LogMessageCallback`: not variadic, the message is the text itself.
pub type fmi3LogMessageCallback =
    unsafe extern "C" fn(fmi3InstanceEnvironment, fmi3Status, fmi3String, fmi3String);
pub type fmi3IntermediateUpdateCallback = unsafe extern "C" fn(
    fmi3InstanceEnvironment,
    fmi3Float64,
    fmi3Boolean,
    fmi3Boolean,
    fmi3Boolean,
    fmi3Boolean,
    *mut fmi3Boolean,
    *mut fmi3Float64,
);
pub type fmi3ClockUpdateCallback = unsafe extern "C" fn(fmi3InstanceEnvironment);
pub type fmi3LockPreemptionCallback = unsafe extern "C" fn();
pub type fmi3UnlockPreemptionCallback = unsafe extern "C" fn();

/// The master's log callback and its environment pointer (FMI 3.0 passes both to the instantiate functions
/// directly). A master may give no callback; its instance then logs nothing.
struct MasterLogger {
    log_message: Option<fmi3LogMessageCallback>,
    environment: fmi3InstanceEnvironment,
}

// SAFETY: the environment pointer is only ever handed back to the master's own callback; the standard makes the
// master responsible for calling an instance from one thread at a time.
unsafe impl Send for MasterLogger {}

impl LogSink for MasterLogger {
    fn log(&self, _instance_name: &str, status: Status, category: &str, message: &str) {
        let Some(log_message) = self.log_message else { return };
        let (category, message) = (c_string(category), c_string(message));
        // SAFETY: the master's callback, with valid NUL-terminated strings; FMI 3.0's logger is not printf-like,
        // so the message goes as it is.
        unsafe { log_message(self.environment, status as fmi3Status, category.as_ptr(), message.as_ptr()) }
    }
}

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

// ------------------------------------------------------------------------------------------------------------
// Getting and setting variable values
// ------------------------------------------------------------------------------------------------------------

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetFloat64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Float64,
    nValues: usize,
) -> fmi3Status {
    // The usual call, as fmi2GetReal's: outputs the model keeps, read in one virtual call (which takes the full
    // path where they are not).
    let n = nValueReferences;
    match component(instance) {
        Some(i) if n == nValues && plain(valueReferences, values, n) => {
            i.get_outputs_or(&GET_FLOAT64, plain_slice(valueReferences, n), plain_slice_mut(values, n)) as fmi3Status
        }
        _ => get_float64_otherwise(instance, valueReferences, nValueReferences, values, nValues),
    }
}

/// fmi3GetFloat64, for the instance's hot get; its full path for the arrays the usual call was given.
static GET_FLOAT64: GetCall = HotCall {
    standard: Standard::Fmi3,
    allowed: Function::GetFloat64.allowed(),
    name: Function::GetFloat64.name(),
    otherwise: |i, vr, values| fully(i, Function::GetFloat64, |i| access::get_float64(i, vr, values)),
};

/// `fmi3GetFloat64` with arguments the usual call does not take: the full path, which names what is wrong. Out of line.
#[inline(never)]
unsafe fn get_float64_otherwise(
    instance: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *mut fmi3Float64,
    n: usize,
) -> fmi3Status {
    guard(instance, Function::GetFloat64, |i| access::get_float64(i, input(vr, nvr, "valueReferences")?, output(values, n, "values")?))
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetFloat64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Float64,
    nValues: usize,
) -> fmi3Status {
    // The usual call, as fmi2SetReal's: inputs the model keeps, written in one virtual call (which takes the
    // full path where they are not).
    let n = nValueReferences;
    match component(instance) {
        Some(i) if n == nValues && plain(valueReferences, values, n) => {
            i.set_inputs_or(&SET_FLOAT64, plain_slice(valueReferences, n), plain_slice(values, n)) as fmi3Status
        }
        _ => set_float64_otherwise(instance, valueReferences, nValueReferences, values, nValues),
    }
}

/// fmi3SetFloat64, for the instance's hot set (as [`GET_FLOAT64`]).
static SET_FLOAT64: SetCall = HotCall {
    standard: Standard::Fmi3,
    allowed: Function::SetFloat64.allowed(),
    name: Function::SetFloat64.name(),
    otherwise: |i, vr, values| fully(i, Function::SetFloat64, |i| access::set_float64(i, vr, values)),
};

/// `fmi3SetFloat64` with arguments the usual call does not take: the full path, which names what is wrong. Out of line.
#[inline(never)]
unsafe fn set_float64_otherwise(
    instance: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *const fmi3Float64,
    n: usize,
) -> fmi3Status {
    guard(instance, Function::SetFloat64, |i| access::set_float64(i, input(vr, nvr, "valueReferences")?, input(values, n, "values")?))
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetInt32(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Int32,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::GetInt32, |i| {
        access::get_int32(i, input(valueReferences, nValueReferences, "valueReferences")?, output(values, nValues, "values")?)
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetInt32(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Int32,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::SetInt32, |i| {
        access::set_int32(i, input(valueReferences, nValueReferences, "valueReferences")?, input(values, nValues, "values")?)
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetInt64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Int64,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::GetInt64, |i| {
        access::get_int64(i, input(valueReferences, nValueReferences, "valueReferences")?, output(values, nValues, "values")?)
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetInt64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Int64,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::SetInt64, |i| {
        access::set_int64(i, input(valueReferences, nValueReferences, "valueReferences")?, input(values, nValues, "values")?)
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetBoolean(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Boolean,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::GetBoolean, |i| {
        // Written as bytes, read back by the master as C bool: 0 or 1 only.
        let out = output(values as *mut u8, nValues, "values")?;
        let mut answers = vec![false; out.len()];
        access::get_boolean(i, input(valueReferences, nValueReferences, "valueReferences")?, &mut answers)?;
        for (o, a) in out.iter_mut().zip(answers) {
            *o = a as u8;
        }
        Ok(())
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetBoolean(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3BooleanIn,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::SetBoolean, |i| {
        access::set_boolean(i, input(valueReferences, nValueReferences, "valueReferences")?, input(values, nValues, "values")?)
    })
}

/// The typed get and set functions of the types no variable of these FMUs has: each checks its arrays and
/// refuses any value reference, naming the type.
macro_rules! absent_type {
    ($($get:ident, $get_row:ident, $set:ident, $set_row:ident, $ty:ty, $name:literal;)*) => {$(
        /// SAFETY: arrays of the given lengths, as the standard describes.
        #[no_mangle]
        pub unsafe extern "C" fn $get(
            instance: fmi3Instance,
            valueReferences: *const fmi3ValueReference,
            nValueReferences: usize,
            values: *mut $ty,
            nValues: usize,
        ) -> fmi3Status {
            guard(instance, Function::$get_row, |i| {
                output(values, nValues, "values")?;
                access::no_variables_of(i, $name, input(valueReferences, nValueReferences, "valueReferences")?, nValues)
            })
        }

        /// SAFETY: arrays of the given lengths, as the standard describes.
        #[no_mangle]
        pub unsafe extern "C" fn $set(
            instance: fmi3Instance,
            valueReferences: *const fmi3ValueReference,
            nValueReferences: usize,
            values: *const $ty,
            nValues: usize,
        ) -> fmi3Status {
            guard(instance, Function::$set_row, |i| {
                input(values, nValues, "values")?;
                access::no_variables_of(i, $name, input(valueReferences, nValueReferences, "valueReferences")?, nValues)
            })
        }
    )*};
}

absent_type! {
    fmi3GetFloat32, GetFloat32, fmi3SetFloat32, SetFloat32, fmi3Float32, "Float32";
    fmi3GetInt8, GetInt8, fmi3SetInt8, SetInt8, fmi3Int8, "Int8";
    fmi3GetUInt8, GetUInt8, fmi3SetUInt8, SetUInt8, fmi3UInt8, "UInt8";
    fmi3GetInt16, GetInt16, fmi3SetInt16, SetInt16, fmi3Int16, "Int16";
    fmi3GetUInt16, GetUInt16, fmi3SetUInt16, SetUInt16, fmi3UInt16, "UInt16";
    fmi3GetUInt32, GetUInt32, fmi3SetUInt32, SetUInt32, fmi3UInt32, "UInt32";
    fmi3GetUInt64, GetUInt64, fmi3SetUInt64, SetUInt64, fmi3UInt64, "UInt64";
    fmi3GetString, GetString, fmi3SetString, SetString, fmi3String, "String";
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetBinary(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    valueSizes: *mut usize,
    values: *mut fmi3Binary,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::GetBinary, |i| {
        output(valueSizes, nValues, "valueSizes")?;
        output(values, nValues, "values")?;
        access::no_variables_of(i, "Binary", input(valueReferences, nValueReferences, "valueReferences")?, nValues)
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetBinary(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    valueSizes: *const usize,
    values: *const fmi3Binary,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::SetBinary, |i| {
        input(valueSizes, nValues, "valueSizes")?;
        input(values, nValues, "values")?;
        access::no_variables_of(i, "Binary", input(valueReferences, nValueReferences, "valueReferences")?, nValues)
    })
}

/// The clock functions: these FMUs declare no clocks, so the state table allows none of them anywhere and each
/// answers with fmi3Error and the reason, whatever its arguments.
macro_rules! no_clocks {
    ($($name:ident, $row:ident, ($($arg:ident: $ty:ty),*);)*) => {$(
        /// SAFETY: `instance` as for every export; no other argument is read.
        #[no_mangle]
        pub unsafe extern "C" fn $name(instance: fmi3Instance, $($arg: $ty),*) -> fmi3Status {
            let _ = ($($arg),*);
            guard(instance, Function::$row, |_| Ok(()))
        }
    )*};
}

no_clocks! {
    fmi3GetClock, GetClock, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, values: *mut fmi3Clock);
    fmi3SetClock, SetClock, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, values: *const fmi3Clock);
    fmi3GetIntervalDecimal, GetIntervalDecimal, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, intervals: *mut fmi3Float64, qualifiers: *mut fmi3IntervalQualifier);
    fmi3GetIntervalFraction, GetIntervalFraction, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, counters: *mut fmi3UInt64, resolutions: *mut fmi3UInt64, qualifiers: *mut fmi3IntervalQualifier);
    fmi3GetShiftDecimal, GetShiftDecimal, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, shifts: *mut fmi3Float64);
    fmi3GetShiftFraction, GetShiftFraction, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, counters: *mut fmi3UInt64, resolutions: *mut fmi3UInt64);
    fmi3SetIntervalDecimal, SetIntervalDecimal, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, intervals: *const fmi3Float64);
    fmi3SetIntervalFraction, SetIntervalFraction, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, counters: *const fmi3UInt64, resolutions: *const fmi3UInt64);
    fmi3SetShiftDecimal, SetShiftDecimal, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, shifts: *const fmi3Float64);
    fmi3SetShiftFraction, SetShiftFraction, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, counters: *const fmi3UInt64, resolutions: *const fmi3UInt64);
    fmi3ActivateModelPartition, ActivateModelPartition, (clockReference: fmi3ValueReference, activationTime: fmi3Float64);
}

