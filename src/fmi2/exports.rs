//! The FMI 2.0 C API (Co-Simulation and Model Exchange): its C types and callback structures as the standard's
//! headers declare them, the master's logger behind them (the core's `LogSink`, calling the master's printf-like
//! callback with a `"%s"` format), and the exports; with the core's shared boundary
//! ([`crate::core::boundary`]), the only `unsafe` of the FMI 2.0 front.
//!
//! Every export is a few lines that hand the call to [`guard`]: a NULL check of the instance, the state
//! machine's check (FMI 2.0's table, [`super::state`]), `catch_unwind` (a panic becomes `fmi2Fatal`, never an
//! unwind into the master), and the conversion of `Result` into `fmi2Status` with a log message on failure.
//! Pointers from the master become slices and strings only through the core's helpers, which return typed errors
//! (`n == 0` is an empty slice whatever the pointer; NULL with `n > 0` is an error).
//!
//! The three calls a stepping master makes at every communication point, `fmi2SetReal`, `fmi2GetReal` and
//! `fmi2DoStep`, check their pointers here (`plain`) and make one virtual call (`set_inputs_or`,
//! `get_outputs_or`, `step_or` of the core's instance), which does the state check, `catch_unwind` and
//! conclusion inside the instance; an argument the hot path does not take goes to the full path through
//! [`guard`], which names it.
//!
//! # Safety
//!
//! Every export has the contract the FMI 2.0 standard gives its C function: `c` is NULL or an instance this
//! binary returned and has not freed, called from one thread at a time; array arguments are NULL or point to as
//! many elements as their length argument says; strings are NULL or NUL-terminated. Within that contract no
//! argument, however wrong its value, makes an export misbehave: it answers with a status and a log message.
#![allow(unsafe_code, non_snake_case, non_camel_case_types, non_upper_case_globals)]
// The contract of every export is the standard's, stated once above rather than on each of the 34 functions.
#![allow(clippy::missing_safety_doc)]

use std::ffi::{c_char, c_int, c_uint, c_void, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::core::boundary::{
    c_string, component, component_made_through, free_instance, free_state, input, into_component, load_state, output,
    plain, plain_slice, plain_slice_mut, run_call, store_state, text, texts,
};
use crate::core::instance::Product;
use crate::core::instance::call::{panic_text, GetCall, HotCall, SetCall, StepCall};
use crate::core::{Component, Fault, FmiResult, Interface, LogCategory, LogSink, Logger, Standard, Status};

use super::state::{admit, attempt_admitted, Function};
use super::status_kinds;

pub type fmi2Component = *mut c_void;
pub type fmi2ComponentEnvironment = *mut c_void;
pub type fmi2FMUstate = *mut c_void;
pub type fmi2ValueReference = c_uint;
pub type fmi2Real = f64;
pub type fmi2Integer = c_int;
pub type fmi2Boolean = c_int;
pub type fmi2Char = c_char;
pub type fmi2String = *const fmi2Char;
pub type fmi2Byte = c_char;
pub type fmi2Status = c_int;
pub type fmi2Type = c_int;
pub type fmi2StatusKind = c_int;

pub const fmi2ModelExchange: fmi2Type = 0;
pub const fmi2CoSimulation: fmi2Type = 1;

pub type fmi2CallbackLogger = unsafe extern "C" fn(
    fmi2ComponentEnvironment,
    fmi2String,
    fmi2Status,
    fmi2String,
    fmi2String,
    ...
);

/// A logger callback as a master written in stable Rust can define it (stable Rust cannot define a C-variadic
/// function): the five fixed arguments and the first variadic one. Every FMU of this crate calls its logger as
/// `logger(env, name, status, category, "%s", message)`, so this is all such a master needs.
pub type LoggerWithOneArgument =
    unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, fmi2String);

/// Whether a callee of type [`LoggerWithOneArgument`], called through the variadic pointer type, finds the first
/// variadic argument where it looks for its sixth: true where the C ABI passes variadic pointer arguments like
/// fixed ones (x86-64 System V and Windows, AArch64 other than Apple's, which puts variadic arguments on the
/// stack). Where it is false, the callee must not read its sixth argument.
pub const MESSAGE_ARGUMENT_IS_READABLE: bool = cfg!(any(
    all(target_arch = "x86_64", any(unix, windows)),
    all(target_arch = "aarch64", not(target_vendor = "apple"))
));

/// `logger` as the standard's variadic `fmi2CallbackLogger`, for the masters written in Rust that drive these
/// FMUs (the command line's and the tests').
pub fn as_variadic_logger(logger: LoggerWithOneArgument) -> fmi2CallbackLogger {
    // SAFETY: both are `extern "C"` function pointers; a call through the variadic type passes the five fixed
    // arguments as the fixed-arity callee expects them, and the sixth as `MESSAGE_ARGUMENT_IS_READABLE` says.
    unsafe { std::mem::transmute::<LoggerWithOneArgument, fmi2CallbackLogger>(logger) }
}

/// `fmi2CallbackFunctions`, laid out as the standard's header declares it.
#[repr(C)]
pub struct fmi2CallbackFunctions {
    pub logger: Option<fmi2CallbackLogger>,
    pub allocateMemory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    pub freeMemory: Option<unsafe extern "C" fn(*mut c_void)>,
    pub stepFinished: Option<unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2Status)>,
    pub componentEnvironment: fmi2ComponentEnvironment,
}

/// The master's logger and `stepFinished` callbacks and its environment pointer, copied out of
/// `fmi2CallbackFunctions` at instantiation (the standard does not promise the struct outlives the call).
struct MasterLogger {
    logger: fmi2CallbackLogger,
    step_finished: Option<unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2Status)>,
    environment: fmi2ComponentEnvironment,
}

// SAFETY: the environment pointer is only ever handed back to the master's own callback; the standard makes the
// master responsible for calling an instance from one thread at a time.
unsafe impl Send for MasterLogger {}


impl LogSink for MasterLogger {
    fn log(&self, instance_name: &str, status: Status, category: &str, message: &str) {
        let (name, category, message) = (c_string(instance_name), c_string(category), c_string(message));
        // SAFETY: the callback is the master's, called with valid NUL-terminated strings. The message always
        // goes through a "%s" format: the logger is printf-like and a '%' in a message must not be read as one.
        unsafe {
            (self.logger)(
                self.environment,
                name.as_ptr(),
                status as fmi2Status,
                category.as_ptr(),
                c"%s".as_ptr(),
                message.as_ptr(),
            )
        }
    }

    fn step_finished(&self, status: Status) {
        if let Some(step_finished) = self.step_finished {
            // SAFETY: the master's own callback, with the environment pointer it gave.
            unsafe { step_finished(self.environment, status as fmi2Status) }
        }
    }

    fn reports_steps(&self) -> bool {
        self.step_finished.is_some()
    }
}


/// `fmi2EventInfo`, laid out as the standard's header declares it.
#[repr(C)]
pub struct fmi2EventInfo {
    pub newDiscreteStatesNeeded: fmi2Boolean,
    pub terminateSimulation: fmi2Boolean,
    pub nominalsOfContinuousStatesChanged: fmi2Boolean,
    pub valuesOfContinuousStatesChanged: fmi2Boolean,
    pub nextEventTimeDefined: fmi2Boolean,
    pub nextEventTime: fmi2Real,
}

fn to_bool(b: fmi2Boolean) -> bool {
    b != 0
}

/// Run `body` for the instance behind `c` as FMI function `f`: the path every export takes (the hot calls where
/// an argument is not one they take as it is).
#[inline(always)]
fn guard(c: fmi2Component, f: Function, body: impl FnOnce(&mut dyn Component) -> FmiResult) -> fmi2Status {
    run_call(c, f.name(), f == Function::DoStep, |i| admit(f, i.mode()), body) as fmi2Status
}

// ------------------------------------------------------------------------------------------------------------
// Inquire and instantiate
// ------------------------------------------------------------------------------------------------------------

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// Why an instantiation is refused, reported through the master's logger when there is one.
fn refuse(logger: &Logger, message: &str) -> fmi2Component {
    logger.log(Status::Error, LogCategory::Error, &format!("fmi2Instantiate: {message}"));
    std::ptr::null_mut()
}

/// SAFETY: the pointers must be NULL or valid as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    let _ = visible; // There is nothing to show: these FMUs have no user interface.
    let Some(functions) = functions.as_ref() else {
        return std::ptr::null_mut();
    };
    let Some(callback) = functions.logger else {
        return std::ptr::null_mut();
    };
    let sink = || {
        let (step_finished, environment) = (functions.stepFinished, functions.componentEnvironment);
        Box::new(MasterLogger { logger: callback, step_finished, environment })
    };
    let name = if instanceName.is_null() {
        None
    } else {
        // An instance name only labels log messages: take it whatever its encoding.
        Some(CStr::from_ptr(instanceName).to_string_lossy().into_owned())
    };
    let reporter = Logger::new(sink(), name.clone().unwrap_or_default(), true);
    let outcome = catch_unwind(AssertUnwindSafe(|| -> Result<fmi2Component, String> {
        let name = match name {
            Some(name) if !name.is_empty() => name,
            Some(_) => return Err("instanceName is empty".into()),
            None => return Err("instanceName is NULL".into()),
        };
        let interface = match fmuType {
            fmi2ModelExchange => Interface::ModelExchange,
            fmi2CoSimulation => Interface::CoSimulation,
            other => return Err(format!("fmuType = {other} is neither fmi2ModelExchange nor fmi2CoSimulation")),
        };
        let guid = text(fmuGUID, "fmuGUID").map_err(|f| f.message)?;
        let resources = if fmuResourceLocation.is_null() {
            None
        } else {
            // No model reads resources: take the location whatever its encoding, as for the instance name.
            Some(CStr::from_ptr(fmuResourceLocation).to_string_lossy().into_owned())
        };
        let logger = Logger::new(sink(), name, to_bool(loggingOn));
        let instance = crate::registry::instantiate(guid, interface, logger, to_bool(loggingOn), resources).ok_or_else(|| {
            format!("fmuGUID {guid} is not the GUID of any FMU this binary implements ({})", crate::registry::known())
        })?;
        let mut instance = instance;
        instance.use_step_call(&DO_STEP);
        Ok(into_component(instance))
    }));
    match outcome {
        Ok(Ok(c)) => c,
        Ok(Err(message)) => refuse(&reporter, &message),
        Err(payload) => refuse(&reporter, &format!("internal error: {}", panic_text(payload.as_ref()))),
    }
}

/// SAFETY: `c` must be NULL or an instance not yet freed.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    free_instance(c)
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    loggingOn: fmi2Boolean,
    nCategories: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    guard(c, Function::SetDebugLogging, |i| {
        let categories = texts(categories, nCategories, "categories")?;
        i.set_debug_logging(to_bool(loggingOn), &categories)
    })
}

// ------------------------------------------------------------------------------------------------------------
// Initialization, termination, reset
// ------------------------------------------------------------------------------------------------------------

/// SAFETY: `c` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    toleranceDefined: fmi2Boolean,
    tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) -> fmi2Status {
    let tolerance = to_bool(toleranceDefined).then_some(tolerance);
    let stop = to_bool(stopTimeDefined).then_some(stopTime);
    guard(c, Function::SetupExperiment, |i| i.setup_experiment(tolerance, startTime, stop))
}

/// SAFETY: `c` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    guard(c, Function::EnterInitializationMode, |i| i.enter_initialization_mode())
}

/// SAFETY: `c` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    guard(c, Function::ExitInitializationMode, |i| i.exit_initialization_mode())
}

/// SAFETY: `c` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    guard(c, Function::Terminate, |i| i.terminate())
}

/// SAFETY: `c` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    guard(c, Function::Reset, |i| i.reset())
}

// ------------------------------------------------------------------------------------------------------------
// Getting and setting variables
// ------------------------------------------------------------------------------------------------------------

/// SAFETY: arrays of `nvr` elements, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Real,
) -> fmi2Status {
    // The hot path: checks and a jump into the instance's one virtual call (`Access::get_outputs_or`).
    match component(c) {
        Some(i) if plain(vr, value, nvr) => i.get_outputs_or(&GET_REAL, plain_slice(vr, nvr), plain_slice_mut(value, nvr)) as fmi2Status,
        _ => get_real_otherwise(c, vr, nvr, value),
    }
}

/// fmi2GetReal, for the instance's hot get; its full path for the arrays the hot path was given.
static GET_REAL: GetCall = HotCall {
    standard: Standard::Fmi2,
    allowed: Function::GetReal.allowed(),
    name: Function::GetReal.name(),
    otherwise: |i, vr, values| attempt_admitted(i, Function::GetReal, |i| i.get_real(vr, values)),
};

/// `fmi2GetReal` with an argument the hot path does not take: the full path, which names it. Out of line.
#[cold]
#[inline(never)]
unsafe fn get_real_otherwise(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *mut fmi2Real) -> fmi2Status {
    guard(c, Function::GetReal, |i| i.get_real(input(vr, nvr, "vr")?, output(value, nvr, "value")?))
}

/// SAFETY: arrays of `nvr` elements, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Integer,
) -> fmi2Status {
    guard(c, Function::GetInteger, |i| i.get_integer(input(vr, nvr, "vr")?, output(value, nvr, "value")?))
}

/// SAFETY: arrays of `nvr` elements, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    guard(c, Function::GetBoolean, |i| i.get_boolean(input(vr, nvr, "vr")?, output(value, nvr, "value")?))
}

/// SAFETY: arrays of `nvr` elements, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *mut fmi2String,
) -> fmi2Status {
    guard(c, Function::GetString, |i| {
        output(value, nvr, "value")?;
        i.get_string(input(vr, nvr, "vr")?)
    })
}

/// SAFETY: arrays of `nvr` elements, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Real,
) -> fmi2Status {
    // The hot path: checks and a jump into the instance's one virtual call (`Access::set_inputs_or`).
    match component(c) {
        Some(i) if plain(vr, value, nvr) => i.set_inputs_or(&SET_REAL, plain_slice(vr, nvr), plain_slice(value, nvr)) as fmi2Status,
        _ => set_real_otherwise(c, vr, nvr, value),
    }
}

/// fmi2SetReal, for the instance's hot set (as [`GET_REAL`]).
static SET_REAL: SetCall = HotCall {
    standard: Standard::Fmi2,
    allowed: Function::SetReal.allowed(),
    name: Function::SetReal.name(),
    otherwise: |i, vr, values| attempt_admitted(i, Function::SetReal, |i| i.set_real(vr, values)),
};

/// `fmi2SetReal` with an argument the hot path does not take: the full path, which names it. Out of line.
#[cold]
#[inline(never)]
unsafe fn set_real_otherwise(c: fmi2Component, vr: *const fmi2ValueReference, nvr: usize, value: *const fmi2Real) -> fmi2Status {
    guard(c, Function::SetReal, |i| i.set_real(input(vr, nvr, "vr")?, input(value, nvr, "value")?))
}

/// SAFETY: arrays of `nvr` elements, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Integer,
) -> fmi2Status {
    guard(c, Function::SetInteger, |i| i.set_integer(input(vr, nvr, "vr")?, input(value, nvr, "value")?))
}

/// SAFETY: arrays of `nvr` elements, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2Boolean,
) -> fmi2Status {
    guard(c, Function::SetBoolean, |i| i.set_boolean(input(vr, nvr, "vr")?, input(value, nvr, "value")?))
}

/// SAFETY: arrays of `nvr` elements, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    value: *const fmi2String,
) -> fmi2Status {
    guard(c, Function::SetString, |i| i.set_string(input(vr, nvr, "vr")?, &texts(value, nvr, "value")?))
}

// ------------------------------------------------------------------------------------------------------------
// FMU states
// ------------------------------------------------------------------------------------------------------------

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    guard(c, Function::GetFmuState, |i| {
        let slot = FMUstate.as_mut().ok_or_else(|| Fault::error("the FMUstate argument is NULL"))?;
        let state = i.get_fmu_state()?;
        store_state(slot, state);
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, FMUstate: fmi2FMUstate) -> fmi2Status {
    guard(c, Function::SetFmuState, |i| i.set_fmu_state(load_state(FMUstate)?.as_ref()))
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: fmi2Component, FMUstate: *mut fmi2FMUstate) -> fmi2Status {
    guard(c, Function::FreeFmuState, |_| {
        // FMI 2.0, 2.1.8: "If a null pointer is provided, the call is ignored."
        free_state(FMUstate);
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    guard(c, Function::SerializedFmuStateSize, |i| {
        let size = size.as_mut().ok_or_else(|| Fault::error("the size argument is NULL"))?;
        *size = i.serialize_fmu_state(load_state(FMUstate)?.as_ref())?.len();
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    FMUstate: fmi2FMUstate,
    serializedState: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    guard(c, Function::SerializeFmuState, |i| {
        let bytes = i.serialize_fmu_state(load_state(FMUstate)?.as_ref())?;
        if size < bytes.len() {
            return Err(Fault::error(format!("the buffer has {size} bytes, the state needs {}", bytes.len())));
        }
        let out = output(serializedState as *mut u8, size, "serializedState")?;
        out[..bytes.len()].copy_from_slice(&bytes);
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    serializedState: *const fmi2Byte,
    size: usize,
    FMUstate: *mut fmi2FMUstate,
) -> fmi2Status {
    guard(c, Function::DeSerializeFmuState, |i| {
        let slot = FMUstate.as_mut().ok_or_else(|| Fault::error("the FMUstate argument is NULL"))?;
        let state = i.deserialize_fmu_state(input(serializedState as *const u8, size, "serializedState")?)?;
        store_state(slot, state);
        Ok(())
    })
}

/// SAFETY: arrays as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    vUnknown_ref: *const fmi2ValueReference,
    nUnknown: usize,
    vKnown_ref: *const fmi2ValueReference,
    nKnown: usize,
    dvKnown: *const fmi2Real,
    dvUnknown: *mut fmi2Real,
) -> fmi2Status {
    guard(c, Function::GetDirectionalDerivative, |i| {
        i.partial_derivatives(
            Product::Directional,
            input(vUnknown_ref, nUnknown, "vUnknown_ref")?,
            input(vKnown_ref, nKnown, "vKnown_ref")?,
            input(dvKnown, nKnown, "dvKnown")?,
            output(dvUnknown, nUnknown, "dvUnknown")?,
        )
    })
}

// ------------------------------------------------------------------------------------------------------------
// Co-Simulation
// ------------------------------------------------------------------------------------------------------------

/// SAFETY: arrays of `nvr` elements, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *const fmi2Real,
) -> fmi2Status {
    guard(c, Function::SetRealInputDerivatives, |i| {
        i.set_real_input_derivatives(input(vr, nvr, "vr")?, input(order, nvr, "order")?, input(value, nvr, "value")?)
    })
}

/// SAFETY: arrays of `nvr` elements, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    nvr: usize,
    order: *const fmi2Integer,
    value: *mut fmi2Real,
) -> fmi2Status {
    guard(c, Function::GetRealOutputDerivatives, |i| {
        i.get_real_output_derivatives(input(vr, nvr, "vr")?, input(order, nvr, "order")?, output(value, nvr, "value")?)
    })
}

/// SAFETY: `c` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    currentCommunicationPoint: fmi2Real,
    communicationStepSize: fmi2Real,
    noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    // Whether the master may still roll back changes nothing: a state is a copy, and none is kept here.
    let _ = noSetFMUStatePriorToCurrentPoint;
    // One virtual call for an instance of FMI 2.0, with the state check inside, ending in the master's
    // stepFinished callback (`Stepping::step_or`).
    match component_made_through(c, Standard::Fmi2) {
        Some(i) => i.step_or(currentCommunicationPoint, communicationStepSize) as fmi2Status,
        None => do_step_otherwise(c, currentCommunicationPoint, communicationStepSize),
    }
}

/// fmi2DoStep, as every instance made through `fmi2Instantiate` is given it for its hot step.
static DO_STEP: StepCall = StepCall {
    name: Function::DoStep.name(),
    otherwise: |i, t, h| attempt_admitted(i, Function::DoStep, move |i| i.do_step(t, h)),
};

/// `fmi2DoStep` of an instance made through another standard, which the state check refuses, or of NULL (an error
/// with no one to tell). Out of line.
#[cold]
#[inline(never)]
unsafe fn do_step_otherwise(c: fmi2Component, t: fmi2Real, h: fmi2Real) -> fmi2Status {
    let Some(i) = component(c) else { return Status::Error as fmi2Status };
    let status = (DO_STEP.otherwise)(i.as_mut(), t, h);
    // As every fmi2DoStep: one stepFinished with the status returned.
    i.logger().step_finished(status);
    status as fmi2Status
}

/// SAFETY: `c` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    guard(c, Function::CancelStep, |_| {
        Err(Fault::error("no step is in progress: fmi2DoStep always completes before it returns (canRunAsynchronuously is false)"))
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: fmi2Component, s: fmi2StatusKind, value: *mut fmi2Status) -> fmi2Status {
    guard(c, Function::GetStatus, |_| {
        let value = value.as_mut().ok_or_else(|| Fault::error("the value argument is NULL"))?;
        *value = status_kinds::status(s)? as fmi2Status;
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: fmi2Component, s: fmi2StatusKind, value: *mut fmi2Real) -> fmi2Status {
    guard(c, Function::GetRealStatus, |i| {
        let value = value.as_mut().ok_or_else(|| Fault::error("the value argument is NULL"))?;
        *value = status_kinds::real_status(i, s)?;
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Integer,
) -> fmi2Status {
    guard(c, Function::GetIntegerStatus, |_| {
        let value = value.as_mut().ok_or_else(|| Fault::error("the value argument is NULL"))?;
        *value = status_kinds::integer_status(s)?;
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    guard(c, Function::GetBooleanStatus, |_| {
        let value = value.as_mut().ok_or_else(|| Fault::error("the value argument is NULL"))?;
        *value = status_kinds::boolean_status(s)? as fmi2Boolean;
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2String,
) -> fmi2Status {
    guard(c, Function::GetStringStatus, |_| {
        value.as_mut().ok_or_else(|| Fault::error("the value argument is NULL"))?;
        status_kinds::string_status(s)
    })
}

// ------------------------------------------------------------------------------------------------------------
// Model Exchange
// ------------------------------------------------------------------------------------------------------------


/// SAFETY: `c` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterEventMode(c: fmi2Component) -> fmi2Status {
    guard(c, Function::EnterEventMode, |i| i.enter_event_mode())
}

/// SAFETY: `eventInfo` must be NULL or point to an `fmi2EventInfo`.
#[no_mangle]
pub unsafe extern "C" fn fmi2NewDiscreteStates(c: fmi2Component, eventInfo: *mut fmi2EventInfo) -> fmi2Status {
    guard(c, Function::NewDiscreteStates, |i| {
        let info = eventInfo.as_mut().ok_or_else(|| Fault::error("the eventInfo argument is NULL"))?;
        let update = i.new_discrete_states()?;
        // One update brings these models' discrete states to their fixed point: no second iteration is needed.
        *info = fmi2EventInfo {
            newDiscreteStatesNeeded: 0,
            terminateSimulation: 0,
            nominalsOfContinuousStatesChanged: 0,
            valuesOfContinuousStatesChanged: update.states_changed as fmi2Boolean,
            nextEventTimeDefined: update.next_time_event.is_some() as fmi2Boolean,
            nextEventTime: update.next_time_event.unwrap_or(0.0),
        };
        Ok(())
    })
}

/// SAFETY: `c` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterContinuousTimeMode(c: fmi2Component) -> fmi2Status {
    guard(c, Function::EnterContinuousTimeMode, |i| i.enter_continuous_time_mode())
}

/// SAFETY: the two output pointers must be NULL or point to an `fmi2Boolean` each.
#[no_mangle]
pub unsafe extern "C" fn fmi2CompletedIntegratorStep(
    c: fmi2Component,
    noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
    enterEventMode: *mut fmi2Boolean,
    terminateSimulation: *mut fmi2Boolean,
) -> fmi2Status {
    // No state is kept for a roll-back, so whether the master may still roll back changes nothing.
    let _ = noSetFMUStatePriorToCurrentPoint;
    guard(c, Function::CompletedIntegratorStep, |i| {
        let enter = enterEventMode.as_mut().ok_or_else(|| Fault::error("the enterEventMode argument is NULL"))?;
        let terminate =
            terminateSimulation.as_mut().ok_or_else(|| Fault::error("the terminateSimulation argument is NULL"))?;
        let (event, stop) = i.completed_integrator_step()?;
        (*enter, *terminate) = (event as fmi2Boolean, stop as fmi2Boolean);
        Ok(())
    })
}

/// SAFETY: `c` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetTime(c: fmi2Component, time: fmi2Real) -> fmi2Status {
    guard(c, Function::SetTime, |i| i.set_time(time))
}

/// SAFETY: `x` must be NULL or point to `nx` values.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetContinuousStates(c: fmi2Component, x: *const fmi2Real, nx: usize) -> fmi2Status {
    guard(c, Function::SetContinuousStates, |i| i.set_continuous_states(input(x, nx, "x")?))
}

/// SAFETY: `derivatives` must be NULL or point to `nx` writable values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDerivatives(c: fmi2Component, derivatives: *mut fmi2Real, nx: usize) -> fmi2Status {
    guard(c, Function::GetDerivatives, |i| i.get_derivatives(output(derivatives, nx, "derivatives")?))
}

/// SAFETY: `eventIndicators` must be NULL or point to `ni` writable values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetEventIndicators(
    c: fmi2Component,
    eventIndicators: *mut fmi2Real,
    ni: usize,
) -> fmi2Status {
    guard(c, Function::GetEventIndicators, |i| i.get_event_indicators(output(eventIndicators, ni, "eventIndicators")?))
}

/// SAFETY: `x` must be NULL or point to `nx` writable values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetContinuousStates(c: fmi2Component, x: *mut fmi2Real, nx: usize) -> fmi2Status {
    guard(c, Function::GetContinuousStates, |i| i.get_continuous_states(output(x, nx, "x")?))
}

/// SAFETY: `x_nominal` must be NULL or point to `nx` writable values.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetNominalsOfContinuousStates(
    c: fmi2Component,
    x_nominal: *mut fmi2Real,
    nx: usize,
) -> fmi2Status {
    guard(c, Function::GetNominalsOfContinuousStates, |i| {
        i.get_nominals_of_continuous_states(output(x_nominal, nx, "x_nominal")?)
    })
}
