//! An FMU instance driven through its exported C functions, in process: the crate's own (linked in) or those of
//! the benchmark's C programs (benches/c, loaded with `dlopen`), all called through function pointers as a master
//! calls them after `dlsym`. The only unsafe code of the benchmark lives here.
#![allow(unsafe_code)]

use std::ffi::{c_char, c_int, c_long, c_void, CString};
use std::path::Path;

use libloading::Library;
use segway_fmu::fmi2::exports::{
    as_variadic_logger, fmi2Boolean, fmi2CallbackFunctions, fmi2CoSimulation, fmi2Component, fmi2DoStep,
    fmi2EnterInitializationMode, fmi2ExitInitializationMode, fmi2FreeInstance, fmi2GetReal, fmi2Instantiate,
    fmi2Real, fmi2Reset, fmi2SetReal, fmi2SetupExperiment, fmi2Status, fmi2String, fmi2Type, fmi2ValueReference,
};
use segway_fmu::core::Model;
use segway_fmu::fmi3::exports::{
    fmi3DoStep, fmi3EnterInitializationMode, fmi3ExitInitializationMode, fmi3FreeInstance, fmi3GetFloat64,
    fmi3Instance, fmi3InstantiateCoSimulation, fmi3Reset, fmi3SetFloat64, fmi3Status,
};

/// The FMI functions the benchmark calls, as pointers.
#[derive(Clone, Copy)]
pub struct Api {
    instantiate: unsafe extern "C" fn(
        fmi2String,
        fmi2Type,
        fmi2String,
        fmi2String,
        *const fmi2CallbackFunctions,
        fmi2Boolean,
        fmi2Boolean,
    ) -> fmi2Component,
    free: unsafe extern "C" fn(fmi2Component),
    setup: unsafe extern "C" fn(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real) -> fmi2Status,
    enter: unsafe extern "C" fn(fmi2Component) -> fmi2Status,
    exit: unsafe extern "C" fn(fmi2Component) -> fmi2Status,
    reset: unsafe extern "C" fn(fmi2Component) -> fmi2Status,
    set_real: unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Real) -> fmi2Status,
    get_real: unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *mut fmi2Real) -> fmi2Status,
    do_step: unsafe extern "C" fn(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) -> fmi2Status,
}

impl Api {
    /// This crate's exports.
    pub const CRATE: Api = Api {
        instantiate: fmi2Instantiate,
        free: fmi2FreeInstance,
        setup: fmi2SetupExperiment,
        enter: fmi2EnterInitializationMode,
        exit: fmi2ExitInitializationMode,
        reset: fmi2Reset,
        set_real: fmi2SetReal,
        get_real: fmi2GetReal,
        do_step: fmi2DoStep,
    };

    /// The same functions of the shared library `lib` (kept loaded for the rest of the run).
    pub fn load(lib: &Path) -> Api {
        let lib = open(lib);
        macro_rules! symbol {
            ($name:literal) => {
                // SAFETY: the library is one of benches/c, which defines the symbol with the FMI 2.0 signature.
                *unsafe { lib.get($name) }.unwrap_or_else(|e| panic!("{}: {e}", String::from_utf8_lossy($name)))
            };
        }
        Api {
            instantiate: symbol!(b"fmi2Instantiate"),
            free: symbol!(b"fmi2FreeInstance"),
            setup: symbol!(b"fmi2SetupExperiment"),
            enter: symbol!(b"fmi2EnterInitializationMode"),
            exit: symbol!(b"fmi2ExitInitializationMode"),
            reset: symbol!(b"fmi2Reset"),
            set_real: symbol!(b"fmi2SetReal"),
            get_real: symbol!(b"fmi2GetReal"),
            do_step: symbol!(b"fmi2DoStep"),
        }
    }
}

/// Opens a shared library for the rest of the run.
fn open(path: &Path) -> &'static Library {
    // SAFETY: the benchmark's own C libraries run no initialisers.
    let lib = unsafe { Library::new(path) }.unwrap_or_else(|e| panic!("cannot load {}: {e}", path.display()));
    Box::leak(Box::new(lib))
}

/// `segway_rk4_run` of benches/c/segway_rk4.c.
pub struct Rk4Program {
    run: unsafe extern "C" fn(*const f64, *const f64, f64, c_long, *mut f64, *mut f64),
}

impl Rk4Program {
    pub fn load(lib: &Path) -> Rk4Program {
        let lib = open(lib);
        // SAFETY: the symbol has the signature of segway_rk4.c.
        let run = *unsafe { lib.get(b"segway_rk4_run") }.expect("segway_rk4_run is defined");
        Rk4Program { run }
    }

    /// Advances `state` by `steps` RK4 steps of `h` under T = −gain·s; with `trajectory`, it receives every state.
    pub fn run(
        &self,
        coefficients: &[f64; 7],
        gain: &[f64; 4],
        h: f64,
        steps: usize,
        state: &mut [f64; 4],
        trajectory: Option<&mut Vec<[f64; 4]>>,
    ) {
        let out = trajectory.map_or(std::ptr::null_mut(), |t| {
            t.clear();
            t.resize(steps, [0.0; 4]);
            t.as_mut_ptr() as *mut f64
        });
        // SAFETY: fixed-size arrays as the C function reads them; `out` is NULL or holds 4·steps values.
        unsafe { (self.run)(coefficients.as_ptr(), gain.as_ptr(), h, steps as c_long, state.as_mut_ptr(), out) }
    }
}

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

/// One FMU instance, created with `fmi2Instantiate` and freed on drop.
pub struct CInstance {
    api: Api,
    component: fmi2Component,
    /// Real parameters set at every initialization (value references, values).
    parameters: (Vec<u32>, Vec<f64>),
}

// SAFETY: an instance owns nothing tied to the thread that created it; FMI asks only that one thread at a time
// calls it, which `&mut self` on every call guarantees.
unsafe impl Send for CInstance {}

fn check(status: c_int, what: &str) {
    assert_eq!(status, 0, "{what} returned status {status}");
}

impl CInstance {
    /// Instantiates the model `identifier` of this crate (logging off, no stop time) and initializes it at t = 0.
    pub fn new(identifier: &str) -> CInstance {
        let entry = segway_fmu::registry::entry(identifier).unwrap_or_else(|| panic!("no model {identifier}"));
        CInstance::with(Api::CRATE, identifier, entry.guid(), (Vec::new(), Vec::new()))
    }

    /// Instantiates an FMU through `api`, sets `parameters` in initialization mode and initializes it at t = 0.
    pub fn with(api: Api, identifier: &str, guid: &str, parameters: (Vec<u32>, Vec<f64>)) -> CInstance {
        let guid = CString::new(guid).expect("a GUID has no NUL");
        let name = CString::new(format!("bench-{identifier}")).expect("no NUL");
        let functions = callbacks();
        // SAFETY: valid NUL-terminated strings and a callback struct that lives through the call.
        let component = unsafe {
            (api.instantiate)(name.as_ptr(), fmi2CoSimulation, guid.as_ptr(), std::ptr::null(), &functions, 0, 0)
        };
        assert!(!component.is_null(), "fmi2Instantiate refused {identifier}");
        let mut instance = CInstance { api, component, parameters };
        instance.initialize();
        instance
    }

    fn initialize(&mut self) {
        let (vr, values) = &self.parameters;
        // SAFETY: `component` is a live instance; the parameter arrays have the same length.
        unsafe {
            check((self.api.setup)(self.component, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
            check((self.api.enter)(self.component), "fmi2EnterInitializationMode");
            check((self.api.set_real)(self.component, vr.as_ptr(), vr.len(), values.as_ptr()), "fmi2SetReal");
            check((self.api.exit)(self.component), "fmi2ExitInitializationMode");
        }
    }

    /// Back to the start values at t = 0 (`fmi2Reset` and initialization again).
    pub fn restart(&mut self) {
        // SAFETY: `component` is a live instance.
        check(unsafe { (self.api.reset)(self.component) }, "fmi2Reset");
        self.initialize();
    }

    #[inline]
    pub fn set_real(&mut self, vr: &[u32], values: &[f64]) {
        // SAFETY: both arrays hold vr.len() values.
        check(unsafe { (self.api.set_real)(self.component, vr.as_ptr(), vr.len(), values.as_ptr()) }, "fmi2SetReal");
    }

    #[inline]
    pub fn get_real(&mut self, vr: &[u32], values: &mut [f64]) {
        assert_eq!(vr.len(), values.len());
        // SAFETY: both arrays hold vr.len() values.
        check(
            unsafe { (self.api.get_real)(self.component, vr.as_ptr(), vr.len(), values.as_mut_ptr()) },
            "fmi2GetReal",
        );
    }

    #[inline]
    pub fn do_step(&mut self, t: f64, h: f64) {
        // SAFETY: `component` is a live instance.
        check(unsafe { (self.api.do_step)(self.component, t, h, 1) }, "fmi2DoStep");
    }
}

impl Drop for CInstance {
    fn drop(&mut self) {
        // SAFETY: `component` came from fmi2Instantiate and is freed once.
        unsafe { (self.api.free)(self.component) }
    }
}

/// The three calls a stepping master makes, on an FMU instance of either standard (generic, so that each run is
/// compiled for its own and pays no dispatch of its own).
pub trait Stepping {
    /// Back to the start values at t = 0, initialized again.
    fn restart(&mut self);
    fn set_real(&mut self, vr: &[u32], values: &[f64]);
    fn do_step(&mut self, t: f64, h: f64);
    fn get_real(&mut self, vr: &[u32], values: &mut [f64]);
}

impl Stepping for CInstance {
    fn restart(&mut self) {
        CInstance::restart(self)
    }

    #[inline]
    fn set_real(&mut self, vr: &[u32], values: &[f64]) {
        CInstance::set_real(self, vr, values)
    }

    #[inline]
    fn do_step(&mut self, t: f64, h: f64) {
        CInstance::do_step(self, t, h)
    }

    #[inline]
    fn get_real(&mut self, vr: &[u32], values: &mut [f64]) {
        CInstance::get_real(self, vr, values)
    }
}

fn check3(status: fmi3Status, what: &str) {
    assert_eq!(status, 0, "{what} returned status {status}");
}

/// One FMI 3.0 Co-Simulation instance of this crate (logging off, no Event Mode), through its exports; freed on
/// drop. The value references of the table's rows are their FMI 2.0 ones.
pub struct Fmi3Instance {
    instance: fmi3Instance,
}

// SAFETY: as for `CInstance`: one thread at a time, which `&mut self` on every call guarantees.
unsafe impl Send for Fmi3Instance {}

impl Fmi3Instance {
    /// Instantiates the model `identifier` of this crate and initializes it at t = 0.
    pub fn new(identifier: &str) -> Fmi3Instance {
        let entry = segway_fmu::registry::entry(identifier).unwrap_or_else(|| panic!("no model {identifier}"));
        let token = CString::new(entry.instantiation_token()).expect("a token has no NUL");
        let name = CString::new(format!("bench-{identifier}")).expect("no NUL");
        // SAFETY: valid NUL-terminated strings; no callbacks (logging is off), no intermediate variables.
        let instance = unsafe {
            fmi3InstantiateCoSimulation(
                name.as_ptr(), token.as_ptr(), std::ptr::null(), 0, 0, 0, 0, std::ptr::null(), 0,
                std::ptr::null_mut(), None, None,
            )
        };
        assert!(!instance.is_null(), "fmi3InstantiateCoSimulation refused {identifier}");
        let mut made = Fmi3Instance { instance };
        made.initialize();
        made
    }

    fn initialize(&mut self) {
        // SAFETY: `instance` is a live instance.
        unsafe {
            check3(fmi3EnterInitializationMode(self.instance, 0, 0.0, 0.0, 0, 0.0), "fmi3EnterInitializationMode");
            check3(fmi3ExitInitializationMode(self.instance), "fmi3ExitInitializationMode");
        }
    }
}

impl Stepping for Fmi3Instance {
    fn restart(&mut self) {
        // SAFETY: `instance` is a live instance.
        check3(unsafe { fmi3Reset(self.instance) }, "fmi3Reset");
        self.initialize();
    }

    #[inline]
    fn set_real(&mut self, vr: &[u32], values: &[f64]) {
        // SAFETY: both arrays hold vr.len() values.
        let status = unsafe { fmi3SetFloat64(self.instance, vr.as_ptr(), vr.len(), values.as_ptr(), values.len()) };
        check3(status, "fmi3SetFloat64");
    }

    #[inline]
    fn do_step(&mut self, t: f64, h: f64) {
        let (mut event, mut terminate, mut early, mut last) = (false, false, false, 0.0);
        // SAFETY: a live instance and four writable answers.
        let status =
            unsafe { fmi3DoStep(self.instance, t, h, 1, &mut event, &mut terminate, &mut early, &mut last) };
        check3(status, "fmi3DoStep");
    }

    #[inline]
    fn get_real(&mut self, vr: &[u32], values: &mut [f64]) {
        // SAFETY: both arrays hold vr.len() values.
        let status =
            unsafe { fmi3GetFloat64(self.instance, vr.as_ptr(), vr.len(), values.as_mut_ptr(), values.len()) };
        check3(status, "fmi3GetFloat64");
    }
}

impl Drop for Fmi3Instance {
    fn drop(&mut self) {
        // SAFETY: `instance` came from fmi3InstantiateCoSimulation and is freed once.
        unsafe { fmi3FreeInstance(self.instance) }
    }
}
