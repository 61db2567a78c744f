//! FMI 2.0's C types and callback structures, laid out as the standard's headers declare them, and the master's
//! logger behind them (the core's [`LogSink`], calling the master's printf-like callback with a `"%s"` format).
//! Part of the FMI 2.0 C boundary: its `unsafe` is the callbacks' calls.
#![allow(unsafe_code, non_snake_case, non_camel_case_types, non_upper_case_globals)]

use std::ffi::{c_char, c_int, c_uint, c_void};

use crate::core::boundary::c_string;
use crate::core::{LogSink, Status};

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
pub(super) struct MasterLogger {
    pub(super) logger: fmi2CallbackLogger,
    pub(super) step_finished: Option<unsafe extern "C" fn(fmi2ComponentEnvironment, fmi2Status)>,
    pub(super) environment: fmi2ComponentEnvironment,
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

pub(super) fn to_bool(b: fmi2Boolean) -> bool {
    b != 0
}
