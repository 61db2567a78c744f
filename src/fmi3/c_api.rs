//! FMI 3.0's C types and callback signatures, as the standard's headers declare them, and the master's logger
//! behind them (the core's [`LogSink`]; FMI 3.0's callback is not variadic, the message goes as it is). Part of
//! the FMI 3.0 C boundary: its `unsafe` is the callback's call.
#![allow(unsafe_code, non_snake_case, non_camel_case_types, non_upper_case_globals)]

use std::ffi::{c_char, c_int, c_void};

use crate::core::boundary::c_string;
use crate::core::{LogSink, Status};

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
pub(super) struct MasterLogger {
    pub(super) log_message: Option<fmi3LogMessageCallback>,
    pub(super) environment: fmi3InstanceEnvironment,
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
