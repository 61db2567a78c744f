//! An FMU instance driven through the crate's exported C functions, in process: the same calls a master makes
//! through `dlsym`, without the dynamic loading. The only unsafe code of the benchmark lives here.
#![allow(unsafe_code)]

use std::ffi::{c_char, c_int, c_void, CString};

use segway_fmu::fmi2::exports::{
    as_variadic_logger, fmi2CallbackFunctions, fmi2CoSimulation, fmi2Component, fmi2DoStep,
    fmi2EnterInitializationMode, fmi2ExitInitializationMode, fmi2FreeInstance, fmi2GetReal, fmi2Instantiate,
    fmi2Reset, fmi2SetReal, fmi2SetupExperiment,
};
use segway_fmu::fmi2::Model;

/// The master's logger: drops every message. The benchmark runs with logging off, so it is only called on errors,
/// which the status codes report anyway.
unsafe extern "C" fn ignore_message(
    _: *mut c_void,
    _: *const c_char,
    _: c_int,
    _: *const c_char,
    _: *const c_char,
    _: *const c_char,
) {
}

fn callbacks() -> fmi2CallbackFunctions {
    fmi2CallbackFunctions {
        logger: Some(as_variadic_logger(ignore_message)),
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: std::ptr::null_mut(),
    }
}

/// The value reference of variable `name` of model `M`: its row in the model's table.
pub fn value_reference<M: Model>(name: &str) -> u32 {
    let row = M::VARIABLES.iter().position(|v| v.name == name);
    row.unwrap_or_else(|| panic!("{} has no variable {name}", M::INFO.identifier)) as u32
}

/// One instance of a model of this crate, created with `fmi2Instantiate` and freed on drop.
pub struct CInstance {
    component: fmi2Component,
}

// SAFETY: an instance owns nothing tied to the thread that created it; FMI asks only that one thread at a time
// calls it, which `&mut self` on every call guarantees.
unsafe impl Send for CInstance {}

fn check(status: c_int, what: &str) {
    assert_eq!(status, 0, "{what} returned status {status}");
}

impl CInstance {
    /// Instantiates the model `identifier` (logging off, no stop time) and initializes it at t = 0.
    pub fn new(identifier: &str) -> CInstance {
        let entry = segway_fmu::fmus::entry(identifier).unwrap_or_else(|| panic!("no model {identifier}"));
        let guid = CString::new(entry.guid()).expect("a GUID has no NUL");
        let name = CString::new(format!("bench-{identifier}")).expect("no NUL");
        let functions = callbacks();
        // SAFETY: valid NUL-terminated strings and a callback struct that lives through the call.
        let component = unsafe {
            fmi2Instantiate(name.as_ptr(), fmi2CoSimulation, guid.as_ptr(), std::ptr::null(), &functions, 0, 0)
        };
        assert!(!component.is_null(), "fmi2Instantiate refused {identifier}");
        let mut instance = CInstance { component };
        instance.initialize();
        instance
    }

    fn initialize(&mut self) {
        // SAFETY: `component` is a live instance.
        unsafe {
            check(fmi2SetupExperiment(self.component, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
            check(fmi2EnterInitializationMode(self.component), "fmi2EnterInitializationMode");
            check(fmi2ExitInitializationMode(self.component), "fmi2ExitInitializationMode");
        }
    }

    /// Back to the start values at t = 0 (`fmi2Reset` and initialization again).
    pub fn restart(&mut self) {
        // SAFETY: `component` is a live instance.
        check(unsafe { fmi2Reset(self.component) }, "fmi2Reset");
        self.initialize();
    }

    #[inline]
    pub fn set_real(&mut self, vr: &[u32], values: &[f64]) {
        // SAFETY: both arrays hold vr.len() values.
        check(unsafe { fmi2SetReal(self.component, vr.as_ptr(), vr.len(), values.as_ptr()) }, "fmi2SetReal");
    }

    #[inline]
    pub fn get_real(&mut self, vr: &[u32], values: &mut [f64]) {
        assert_eq!(vr.len(), values.len());
        // SAFETY: both arrays hold vr.len() values.
        check(unsafe { fmi2GetReal(self.component, vr.as_ptr(), vr.len(), values.as_mut_ptr()) }, "fmi2GetReal");
    }

    #[inline]
    pub fn do_step(&mut self, t: f64, h: f64) {
        // SAFETY: `component` is a live instance.
        check(unsafe { fmi2DoStep(self.component, t, h, 1) }, "fmi2DoStep");
    }
}

impl Drop for CInstance {
    fn drop(&mut self) {
        // SAFETY: `component` came from fmi2Instantiate and is freed once.
        unsafe { fmi2FreeInstance(self.component) }
    }
}
