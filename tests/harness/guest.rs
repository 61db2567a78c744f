//! The master's side of the C boundary that every in-process driver of the FMUs shares (the integration tests'
//! helpers in tests/common and the fuzz harnesses in tests/harness): status codes, the logger callback that
//! collects each instance's messages, and `fmi2Instantiate` with the crate's callbacks. It needs nothing but the
//! crate, so that the fuzz targets (fuzz/) build it too.
#![allow(dead_code)] // each user takes its own part
#![allow(clippy::missing_safety_doc)]

use std::ffi::{c_char, CStr, CString};
use std::ptr::null_mut;
use std::sync::Mutex;

use segway_fmu::fmi2::exports::*;
use segway_fmu::core::Status;

pub const OK: fmi2Status = Status::Ok as fmi2Status;
pub const WARNING: fmi2Status = Status::Warning as fmi2Status;
pub const DISCARD: fmi2Status = Status::Discard as fmi2Status;
pub const ERROR: fmi2Status = Status::Error as fmi2Status;
pub const FATAL: fmi2Status = Status::Fatal as fmi2Status;

/// `fmi2StatusKind` values, from the standard's header.
pub const DO_STEP_STATUS: fmi2StatusKind = 0;
pub const PENDING_STATUS: fmi2StatusKind = 1;
pub const LAST_SUCCESSFUL_TIME: fmi2StatusKind = 2;
pub const TERMINATED: fmi2StatusKind = 3;

/// The name of a status code, for assertion messages.
pub fn status_name(status: fmi2Status) -> &'static str {
    match status {
        OK => "fmi2OK",
        WARNING => "fmi2Warning",
        DISCARD => "fmi2Discard",
        ERROR => "fmi2Error",
        FATAL => "fmi2Fatal",
        5 => "fmi2Pending",
        _ => "not an fmi2Status",
    }
}

/// One call of the logger callback, as the master received it.
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    pub instance: String,
    pub status: fmi2Status,
    pub category: String,
    /// The printf format the FMU passed; the message itself arrives as its one argument.
    pub format: String,
    pub text: String,
}

/// The messages the logger received for one instance, and the statuses its `stepFinished` callback received.
#[derive(Default, Debug)]
pub struct Log {
    messages: Mutex<Vec<Message>>,
    steps_finished: Mutex<Vec<fmi2Status>>,
}

// The logger is C-variadic (`..., fmi2String message, ...)`) and stable Rust cannot define a variadic function.
// Every FMU of this crate calls it as `logger(env, name, status, category, "%s", text)`, so the callback below
// takes exactly those six arguments and is cast to the variadic pointer type. That is sound where a variadic
// call passes its pointer arguments where a non-variadic callee looks for them: x86-64 System V (six integer
// registers; `%al` only counts vector registers and is ignored by a non-variadic callee), Windows x64, and
// AAPCS64 on Linux. It is not on Apple's arm64, which passes variadic arguments on the stack.
#[cfg(all(target_vendor = "apple", target_arch = "aarch64"))]
compile_error!("the test logger relies on variadic and fixed pointer arguments being passed alike");

/// The one message argument as text: NULL and bytes that are not UTF-8 are shown, never a panic (a panic
/// here would abort: it cannot unwind through the FMU's C frame).
unsafe fn lossy(p: *const c_char) -> String {
    if p.is_null() {
        "<NULL>".to_string()
    } else {
        CStr::from_ptr(p).to_string_lossy().into_owned()
    }
}

unsafe extern "C" fn record(
    environment: fmi2ComponentEnvironment,
    instance_name: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    format: fmi2String,
    message: fmi2String,
) {
    let Some(log) = (environment as *const Log).as_ref() else { return };
    let message = Message {
        instance: lossy(instance_name),
        status,
        category: lossy(category),
        format: lossy(format),
        text: lossy(message),
    };
    if let Ok(mut messages) = log.messages.lock() {
        messages.push(message);
    }
}

unsafe extern "C" fn record_step_finished(environment: fmi2ComponentEnvironment, status: fmi2Status) {
    if let Some(log) = (environment as *const Log).as_ref() {
        if let Ok(mut statuses) = log.steps_finished.lock() {
            statuses.push(status);
        }
    }
}

/// [`record`] as the variadic `fmi2CallbackLogger` (see the comment above `record` for why this is sound).
pub fn logger() -> fmi2CallbackLogger {
    segway_fmu::fmi2::exports::as_variadic_logger(record)
}

impl Log {
    pub fn new() -> Box<Log> {
        Box::default()
    }

    /// Callbacks whose logger and `stepFinished` record into this log. The memory callbacks are NULL: these FMUs
    /// declare `canNotUseMemoryManagementFunctions`.
    pub fn callbacks(&self) -> fmi2CallbackFunctions {
        fmi2CallbackFunctions {
            logger: Some(logger()),
            allocateMemory: None,
            freeMemory: None,
            stepFinished: Some(record_step_finished),
            componentEnvironment: self as *const Log as fmi2ComponentEnvironment,
        }
    }

    /// The statuses `stepFinished` received so far, and forget them.
    pub fn take_steps_finished(&self) -> Vec<fmi2Status> {
        std::mem::take(&mut *self.steps_finished.lock().unwrap())
    }

    pub fn messages(&self) -> Vec<Message> {
        self.messages.lock().unwrap().clone()
    }

    /// The messages so far, and forget them.
    pub fn take(&self) -> Vec<Message> {
        std::mem::take(&mut *self.messages.lock().unwrap())
    }

    /// Assert that a message with `status` whose text contains every one of `needles` arrived, and forget
    /// the messages. Returns that message.
    pub fn expect(&self, status: fmi2Status, needles: &[&str]) -> Message {
        let messages = self.take();
        messages
            .iter()
            .find(|m| m.status == status && needles.iter().all(|n| m.text.contains(n)))
            .cloned()
            .unwrap_or_else(|| {
                panic!("no {} message containing {needles:?}; the log has {messages:#?}", status_name(status))
            })
    }
}

/// The GUID of the model `identifier`, as a C string.
pub fn guid(identifier: &str) -> CString {
    let entry = segway_fmu::registry::entry(identifier).unwrap_or_else(|| panic!("no model {identifier}"));
    CString::new(entry.guid()).unwrap()
}

/// `fmi2Instantiate` with raw arguments (any of them may be NULL), the callbacks built from `log`, Co-Simulation
/// and `visible = false`.
pub unsafe fn instantiate_raw(
    log: &Log,
    name: *const c_char,
    fmu_type: fmi2Type,
    guid: *const c_char,
    resources: *const c_char,
    logging_on: bool,
) -> fmi2Component {
    let callbacks = log.callbacks();
    fmi2Instantiate(name, fmu_type, guid, resources, &callbacks, 0, logging_on as fmi2Boolean)
}

/// A resource location the tests pass where the location does not matter.
pub const RESOURCES: &CStr = c"file:///nonexistent/resources";


/// An `fmi2EventInfo` with every flag false, for `fmi2NewDiscreteStates` to fill.
pub fn no_event_info() -> fmi2EventInfo {
    fmi2EventInfo {
        newDiscreteStatesNeeded: 0,
        terminateSimulation: 0,
        nominalsOfContinuousStatesChanged: 0,
        valuesOfContinuousStatesChanged: 0,
        nextEventTimeDefined: 0,
        nextEventTime: 0.0,
    }
}

/// One instance of a model, instantiated with the model's GUID and its own log, freed when dropped.
pub struct Guest {
    pub c: fmi2Component,
    pub log: Box<Log>,
    pub identifier: &'static str,
    /// `fmi2CoSimulation` or `fmi2ModelExchange`.
    pub fmu_type: fmi2Type,
}

impl Guest {
    /// A Co-Simulation instance of `identifier` named after it, with logging off (errors are still reported).
    pub fn new(identifier: &'static str) -> Guest {
        Guest::with_logging(identifier, false)
    }

    pub fn with_logging(identifier: &'static str, logging_on: bool) -> Guest {
        Guest::instantiate(identifier, fmi2CoSimulation, logging_on)
    }

    /// An instance of `identifier` for the interface `fmu_type`.
    pub fn instantiate(identifier: &'static str, fmu_type: fmi2Type, logging_on: bool) -> Guest {
        let log = Log::new();
        let name = CString::new(identifier).unwrap();
        // SAFETY: valid strings and callbacks; `log` is boxed, so its address outlives the instance.
        let c = unsafe {
            instantiate_raw(&log, name.as_ptr(), fmu_type, guid(identifier).as_ptr(), RESOURCES.as_ptr(), logging_on)
        };
        assert!(!c.is_null(), "fmi2Instantiate({identifier}, {fmu_type}) returned NULL: {:#?}", log.messages());
        Guest { c, log, identifier, fmu_type }
    }

    /// Whether a message with `status` and some text arrived since the log was last taken.
    pub fn said(&self, status: fmi2Status) -> bool {
        self.log.messages().iter().any(|m| m.status == status && !m.text.is_empty())
    }

    /// The FMU state `state` of this instance, serialized (size query, then into a buffer of that size).
    pub unsafe fn serialize(&self, state: fmi2FMUstate) -> Result<Vec<u8>, fmi2Status> {
        let mut size = 0;
        let status = fmi2SerializedFMUstateSize(self.c, state, &mut size);
        if status != OK {
            return Err(status);
        }
        let mut bytes = vec![0u8; size];
        match fmi2SerializeFMUstate(self.c, state, bytes.as_mut_ptr() as *mut fmi2Byte, size) {
            OK => Ok(bytes),
            status => Err(status),
        }
    }

    /// `fmi2DeSerializeFMUstate` of `bytes` (NULL when there are none): the status and the new state.
    pub unsafe fn deserialize(&self, bytes: &[u8]) -> (fmi2Status, fmi2FMUstate) {
        let mut state = null_mut();
        let p = if bytes.is_empty() { std::ptr::null() } else { bytes.as_ptr() as *const fmi2Byte };
        let status = fmi2DeSerializeFMUstate(self.c, p, bytes.len(), &mut state);
        (status, state)
    }
}

impl Drop for Guest {
    fn drop(&mut self) {
        // SAFETY: `c` came from fmi2Instantiate and is freed once.
        unsafe { fmi2FreeInstance(self.c) }
    }
}
