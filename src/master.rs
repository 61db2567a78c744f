//! A minimal FMI 2.0 Co-Simulation master: it unpacks a `.fmu`, reads the GUID, the model identifier and the
//! variables from its `modelDescription.xml`, loads the binary for this platform and drives one instance through
//! the standard C functions, as any master would. It is the other side of the C boundary whose FMU side is
//! `segway_fmu::fmi2::exports`; the command line uses it to simulate the packed Segway FMU, and `runs.rs` (the
//! study tool's native engine) to run studies of it.
//!
//! Errors are typed ([`MasterError`]); every `fmi2Status` other than `fmi2OK` is an error here, because the FMUs
//! this master runs never warn, and the messages the FMU logged are kept in the error.

// Loading a shared library and calling C functions through pointers taken from it cannot be written in safe
// Rust. Every unsafe block below is one such call (or the symbol lookup), with why it is sound beside it.
#![allow(unsafe_code)]

use std::cell::RefCell;
use std::collections::HashMap;
use std::ffi::{c_char, CStr, CString};
use std::fmt;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use libloading::Library;
use quick_xml::events::Event;
use quick_xml::Reader;

use segway_fmu::fmi2::exports::{
    self as fmu_side, fmi2Boolean, fmi2CallbackFunctions, fmi2CoSimulation, fmi2Component,
    fmi2ComponentEnvironment, fmi2Integer, fmi2Real, fmi2Status, fmi2String, fmi2Type, fmi2ValueReference,
};
use segway_fmu::core::uri::path_to_file_uri;
use segway_fmu::core::Status;
use segway_fmu::package::{binary_name, PLATFORM};

/// Why the master could not do what it was asked.
#[derive(Debug)]
pub enum MasterError {
    Io { path: PathBuf, error: io::Error },
    Archive { path: PathBuf, message: String },
    Description(String),
    Library { path: PathBuf, message: String },
    /// An FMI call returned a status other than fmi2OK; `log` holds what the FMU logged meanwhile.
    Call { function: &'static str, status: fmi2Status, log: Vec<Logged> },
    UnknownVariable(String),
}

impl fmt::Display for MasterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MasterError::Io { path, error } => write!(f, "{}: {error}", path.display()),
            MasterError::Archive { path, message } => write!(f, "{} is not a readable FMU: {message}", path.display()),
            MasterError::Description(message) => write!(f, "modelDescription.xml: {message}"),
            MasterError::Library { path, message } => write!(f, "cannot load {}: {message}", path.display()),
            MasterError::Call { function, status, log } => {
                let name = status_name(*status);
                write!(f, "{function} returned {name}")?;
                if !log.is_empty() {
                    let lines: Vec<String> =
                        log.iter().map(|l| format!("[{} {}] {}", status_name(l.status), l.category, l.message)).collect();
                    write!(f, "; the FMU logged: {}", lines.join(" | "))?;
                }
                Ok(())
            }
            MasterError::UnknownVariable(name) => write!(f, "the FMU has no variable named '{name}'"),
        }
    }
}

impl std::error::Error for MasterError {}

/// One message the FMU logged through the master's logger.
#[derive(Clone, Debug, PartialEq)]
pub struct Logged {
    pub status: fmi2Status,
    pub category: String,
    pub message: String,
}

fn status_name(status: fmi2Status) -> String {
    let known = [Status::Ok, Status::Warning, Status::Discard, Status::Error, Status::Fatal, Status::Pending];
    match known.iter().find(|s| **s as fmi2Status == status) {
        Some(s) => s.name().to_string(),
        None => format!("status {status} (not an fmi2Status)"),
    }
}

/// The C type of a variable, as the description declares it (an Enumeration is an Integer at the C interface).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VariableType {
    Real,
    Integer,
    Boolean,
    String,
}

/// What the master reads from `modelDescription.xml`.
#[derive(Clone, Debug)]
pub struct Description {
    pub guid: String,
    pub model_identifier: String,
    /// name → (value reference, type)
    pub variables: HashMap<String, (fmi2ValueReference, VariableType)>,
}

impl Description {
    pub fn parse(xml: &str) -> Result<Description, MasterError> {
        let mut reader = Reader::from_str(xml);
        let mut guid = None;
        let mut model_identifier = None;
        let mut variables = HashMap::new();
        // The ScalarVariable being read: its name and value reference, until its type element is seen.
        let mut open: Option<(String, fmi2ValueReference)> = None;
        loop {
            let event = reader.read_event().map_err(|e| MasterError::Description(e.to_string()))?;
            let element = match &event {
                Event::Start(e) | Event::Empty(e) => e,
                Event::Eof => break,
                _ => continue,
            };
            let attribute = |name: &str| -> Option<String> {
                element
                    .try_get_attribute(name)
                    .ok()
                    .flatten()
                    .and_then(|a| a.unescape_value().ok())
                    .map(|v| v.into_owned())
            };
            match element.name().as_ref() {
                b"fmiModelDescription" => guid = attribute("guid"),
                b"CoSimulation" => model_identifier = attribute("modelIdentifier"),
                b"ScalarVariable" => {
                    let name = attribute("name").ok_or_else(|| MasterError::Description("a variable has no name".into()))?;
                    let vr = attribute("valueReference")
                        .and_then(|v| v.parse().ok())
                        .ok_or_else(|| MasterError::Description(format!("variable '{name}' has no valid valueReference")))?;
                    open = Some((name, vr));
                }
                tag @ (b"Real" | b"Integer" | b"Enumeration" | b"Boolean" | b"String") => {
                    if let Some((name, vr)) = open.take() {
                        let ty = match tag {
                            b"Real" => VariableType::Real,
                            b"Integer" | b"Enumeration" => VariableType::Integer,
                            b"Boolean" => VariableType::Boolean,
                            _ => VariableType::String,
                        };
                        variables.insert(name, (vr, ty));
                    }
                }
                _ => {}
            }
        }
        Ok(Description {
            guid: guid.ok_or_else(|| MasterError::Description("no guid".into()))?,
            model_identifier: model_identifier
                .ok_or_else(|| MasterError::Description("no CoSimulation element: not a Co-Simulation FMU".into()))?,
            variables,
        })
    }

    /// The value reference of `name`, checked to be of type `ty`.
    pub fn reference(&self, name: &str, ty: VariableType) -> Result<fmi2ValueReference, MasterError> {
        match self.variables.get(name) {
            Some(&(vr, t)) if t == ty => Ok(vr),
            Some(&(_, t)) => Err(MasterError::Description(format!("variable '{name}' is {t:?}, not {ty:?}"))),
            None => Err(MasterError::UnknownVariable(name.to_string())),
        }
    }
}

/// A folder that is removed when dropped.
struct Unpacked(PathBuf);

impl Drop for Unpacked {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// Unpack `fmu` into a fresh folder under the system's temporary folder.
fn unpack(fmu: &Path) -> Result<Unpacked, MasterError> {
    let io_error = |path: &Path| {
        let path = path.to_path_buf();
        move |error| MasterError::Io { path, error }
    };
    let file = fs::File::open(fmu).map_err(io_error(fmu))?;
    let archive_error = |e: zip::result::ZipError| MasterError::Archive { path: fmu.to_path_buf(), message: e.to_string() };
    let mut archive = zip::ZipArchive::new(file).map_err(archive_error)?;
    let stem = fmu.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.subsec_nanos());
    let dir = std::env::temp_dir().join(format!("segway-fmu-{stem}-{}-{nanos}", std::process::id()));
    fs::create_dir(&dir).map_err(io_error(&dir))?;
    let unpacked = Unpacked(dir);
    archive.extract(&unpacked.0).map_err(archive_error)?;
    Ok(unpacked)
}

// The C functions the master calls, typed as the standard declares them. The `const` items below make the compiler
// check each type against the FMU side's export of the same name, so the two sides cannot disagree.
type Instantiate = unsafe extern "C" fn(
    fmi2String,
    fmi2Type,
    fmi2String,
    fmi2String,
    *const fmi2CallbackFunctions,
    fmi2Boolean,
    fmi2Boolean,
) -> fmi2Component;
type FreeInstance = unsafe extern "C" fn(fmi2Component);
type SetupExperiment = unsafe extern "C" fn(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real) -> fmi2Status;
type Transition = unsafe extern "C" fn(fmi2Component) -> fmi2Status;
type GetReal = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *mut fmi2Real) -> fmi2Status;
type GetInteger = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *mut fmi2Integer) -> fmi2Status;
type SetReal = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Real) -> fmi2Status;
type SetInteger = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Integer) -> fmi2Status;
type SetBoolean = unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Boolean) -> fmi2Status;
type GetRealOutputDerivatives =
    unsafe extern "C" fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Integer, *mut fmi2Real) -> fmi2Status;
type DoStep = unsafe extern "C" fn(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) -> fmi2Status;

const _: Instantiate = fmu_side::fmi2Instantiate;
const _: FreeInstance = fmu_side::fmi2FreeInstance;
const _: SetupExperiment = fmu_side::fmi2SetupExperiment;
const _: Transition = fmu_side::fmi2EnterInitializationMode;
const _: GetReal = fmu_side::fmi2GetReal;
const _: GetInteger = fmu_side::fmi2GetInteger;
const _: SetReal = fmu_side::fmi2SetReal;
const _: SetInteger = fmu_side::fmi2SetInteger;
const _: SetBoolean = fmu_side::fmi2SetBoolean;
const _: GetRealOutputDerivatives = fmu_side::fmi2GetRealOutputDerivatives;
const _: Transition = fmu_side::fmi2Reset;
const _: DoStep = fmu_side::fmi2DoStep;

/// The functions of one loaded binary.
struct Functions {
    instantiate: Instantiate,
    free_instance: FreeInstance,
    setup_experiment: SetupExperiment,
    enter_initialization_mode: Transition,
    exit_initialization_mode: Transition,
    terminate: Transition,
    reset: Transition,
    get_real: GetReal,
    get_integer: GetInteger,
    set_real: SetReal,
    set_integer: SetInteger,
    set_boolean: SetBoolean,
    get_real_output_derivatives: GetRealOutputDerivatives,
    do_step: DoStep,
}

/// The function `name` of `library`, typed `T`.
///
/// SAFETY: `T` must be the type of the C function `name`, and the pointer must not be used after `library` is
/// unloaded. [`Fmu`] keeps both promises: its types are checked against this crate's exports, and it owns the
/// library beside the pointers.
unsafe fn symbol<T: Copy>(library: &Library, path: &Path, name: &str) -> Result<T, MasterError> {
    let c_name = CString::new(name).unwrap_or_default();
    match library.get::<T>(c_name.as_bytes_with_nul()) {
        Ok(f) => Ok(*f),
        Err(e) => Err(MasterError::Library { path: path.to_path_buf(), message: format!("{name} is missing: {e}") }),
    }
}

/// A loaded FMU: its unpacked folder, its description and its binary.
pub struct Fmu {
    pub description: Description,
    functions: Functions,
    // Declared after `functions` so that the pointers are gone before the library is unloaded.
    _library: Library,
    unpacked: Unpacked,
}

impl Fmu {
    /// Unpack `path`, read its description and load its binary for this platform.
    pub fn load(path: &Path) -> Result<Fmu, MasterError> {
        let unpacked = unpack(path)?;
        let description_path = unpacked.0.join("modelDescription.xml");
        let xml = fs::read_to_string(&description_path).map_err(|error| MasterError::Io { path: description_path, error })?;
        let description = Description::parse(&xml)?;
        let binary = unpacked.0.join("binaries").join(PLATFORM).join(binary_name(&description.model_identifier));
        let library_error = |message: String| MasterError::Library { path: binary.clone(), message };
        // SAFETY: loading a library runs its initialisers; an FMU binary is made to be loaded by a master, and
        // this crate's has no initialisers at all.
        let library = unsafe { Library::new(&binary) }.map_err(|e| library_error(e.to_string()))?;
        // SAFETY: see `symbol`.
        let functions = unsafe { Functions {
            instantiate: symbol(&library, &binary, "fmi2Instantiate")?,
            free_instance: symbol(&library, &binary, "fmi2FreeInstance")?,
            setup_experiment: symbol(&library, &binary, "fmi2SetupExperiment")?,
            enter_initialization_mode: symbol(&library, &binary, "fmi2EnterInitializationMode")?,
            exit_initialization_mode: symbol(&library, &binary, "fmi2ExitInitializationMode")?,
            terminate: symbol(&library, &binary, "fmi2Terminate")?,
            reset: symbol(&library, &binary, "fmi2Reset")?,
            get_real: symbol(&library, &binary, "fmi2GetReal")?,
            get_integer: symbol(&library, &binary, "fmi2GetInteger")?,
            set_real: symbol(&library, &binary, "fmi2SetReal")?,
            set_integer: symbol(&library, &binary, "fmi2SetInteger")?,
            set_boolean: symbol(&library, &binary, "fmi2SetBoolean")?,
            get_real_output_derivatives: symbol(&library, &binary, "fmi2GetRealOutputDerivatives")?,
            do_step: symbol(&library, &binary, "fmi2DoStep")?,
        } };
        Ok(Fmu { description, functions, _library: library, unpacked })
    }

    /// A new Co-Simulation instance named `name`, logging off (the FMU still reports errors).
    pub fn instantiate(&self, name: &str) -> Result<Slave<'_>, MasterError> {
        let log = Box::new(RefCell::new(Vec::new()));
        let callbacks = Box::new(fmi2CallbackFunctions {
            logger: Some(fmu_side::as_variadic_logger(log_message)),
            allocateMemory: None,
            freeMemory: None,
            stepFinished: None,
            // The FMU hands this back to the logger: the message list of this instance.
            componentEnvironment: &*log as *const RefCell<Vec<Logged>> as fmi2ComponentEnvironment,
        });
        let c_name = CString::new(name).map_err(|_| MasterError::Description("an instance name has a NUL byte".into()))?;
        let guid = CString::new(self.description.guid.as_str())
            .map_err(|_| MasterError::Description("the GUID has a NUL byte".into()))?;
        let resources = CString::new(path_to_file_uri(&self.unpacked.0.join("resources"))).unwrap_or_default();
        // SAFETY: every pointer is valid for the call; `callbacks` and `log` are boxed and owned by the `Slave`,
        // so they outlive the instance, which `Slave::drop` frees first.
        let component = unsafe {
            (self.functions.instantiate)(
                c_name.as_ptr(),
                fmi2CoSimulation,
                guid.as_ptr(),
                resources.as_ptr(),
                &*callbacks,
                0,
                0,
            )
        };
        if component.is_null() {
            return Err(MasterError::Call { function: "fmi2Instantiate", status: Status::Error as fmi2Status, log: log.take() });
        }
        Ok(Slave { fmu: self, component, log, _callbacks: callbacks })
    }
}

/// The master's logger: it appends each message to the instance's list (its `componentEnvironment`).
///
/// The standard's logger is variadic (`message` is a printf format). Rust cannot define a variadic function, so
/// this one takes the first variadic argument as a sixth fixed one: the FMUs of this crate always log with the
/// format "%s" and the text as that argument. Where `MESSAGE_ARGUMENT_IS_READABLE` says the first variadic
/// pointer argument arrives where a sixth fixed one would, it is read; elsewhere only the format is.
unsafe extern "C" fn log_message(
    environment: fmi2ComponentEnvironment,
    _instance_name: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    format: fmi2String,
    first_argument: *const c_char,
) {
    let text = |p: *const c_char| {
        if p.is_null() {
            return String::new();
        }
        // SAFETY: the FMU passes NUL-terminated strings.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    };
    let format = text(format);
    let message =
        if format == "%s" && fmu_side::MESSAGE_ARGUMENT_IS_READABLE { text(first_argument) } else { format };
    // SAFETY: `environment` is the `componentEnvironment` set in `Fmu::instantiate`: the instance's message
    // list, alive as long as the instance; the FMU calls the logger only from inside a call of this master.
    if let Some(log) = unsafe { (environment as *const RefCell<Vec<Logged>>).as_ref() } {
        if let Ok(mut log) = log.try_borrow_mut() {
            log.push(Logged { status, category: text(category), message });
        }
    }
}

/// One instance of a loaded FMU. Freed (`fmi2FreeInstance`) when dropped.
pub struct Slave<'a> {
    fmu: &'a Fmu,
    component: fmi2Component,
    log: Box<RefCell<Vec<Logged>>>,
    _callbacks: Box<fmi2CallbackFunctions>,
}

impl Slave<'_> {
    /// `Ok` for fmi2OK; otherwise the error with what the FMU logged since the last call.
    fn check(&self, function: &'static str, status: fmi2Status) -> Result<(), MasterError> {
        let log = self.log.take();
        if status == Status::Ok as fmi2Status {
            Ok(())
        } else {
            Err(MasterError::Call { function, status, log })
        }
    }

    fn reference(&self, name: &str, ty: VariableType) -> Result<fmi2ValueReference, MasterError> {
        self.fmu.description.reference(name, ty)
    }

    /// Value references of `names`, each checked to be of type `ty`.
    pub fn references(&self, names: &[&str], ty: VariableType) -> Result<Vec<fmi2ValueReference>, MasterError> {
        names.iter().map(|n| self.reference(n, ty)).collect()
    }

    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<(), MasterError> {
        let (defined, stop) = (stop.is_some() as fmi2Boolean, stop.unwrap_or(0.0));
        // SAFETY: `component` is a live instance of this library.
        let status = unsafe { (self.fmu.functions.setup_experiment)(self.component, 0, 0.0, start, defined, stop) };
        self.check("fmi2SetupExperiment", status)
    }

    /// A call of one of the functions that take the instance alone (`function`, of the binary, named `name`).
    fn transition(&mut self, name: &'static str, function: Transition) -> Result<(), MasterError> {
        // SAFETY: `component` is a live instance of this library, and `function` one of its symbols.
        let status = unsafe { function(self.component) };
        self.check(name, status)
    }

    pub fn enter_initialization_mode(&mut self) -> Result<(), MasterError> {
        self.transition("fmi2EnterInitializationMode", self.fmu.functions.enter_initialization_mode)
    }

    pub fn exit_initialization_mode(&mut self) -> Result<(), MasterError> {
        self.transition("fmi2ExitInitializationMode", self.fmu.functions.exit_initialization_mode)
    }

    pub fn terminate(&mut self) -> Result<(), MasterError> {
        self.transition("fmi2Terminate", self.fmu.functions.terminate)
    }

    pub fn set_real(&mut self, name: &str, value: f64) -> Result<(), MasterError> {
        let vr = self.reference(name, VariableType::Real)?;
        // SAFETY: one value reference and one value, both live for the call.
        let status = unsafe { (self.fmu.functions.set_real)(self.component, &vr, 1, &value) };
        self.check("fmi2SetReal", status)
    }

    /// Back to the state after instantiation, start values restored (`fmi2Reset`).
    pub fn reset(&mut self) -> Result<(), MasterError> {
        self.transition("fmi2Reset", self.fmu.functions.reset)
    }

    pub fn set_boolean(&mut self, name: &str, value: bool) -> Result<(), MasterError> {
        let vr = self.reference(name, VariableType::Boolean)?;
        let value = fmi2Boolean::from(value);
        // SAFETY: as in `set_real`.
        let status = unsafe { (self.fmu.functions.set_boolean)(self.component, &vr, 1, &value) };
        self.check("fmi2SetBoolean", status)
    }

    pub fn set_integer(&mut self, name: &str, value: i32) -> Result<(), MasterError> {
        let vr = self.reference(name, VariableType::Integer)?;
        // SAFETY: as in `set_real`.
        let status = unsafe { (self.fmu.functions.set_integer)(self.component, &vr, 1, &value) };
        self.check("fmi2SetInteger", status)
    }

    /// The values of the Real variables `vrs`, in order.
    pub fn get_reals(&mut self, vrs: &[fmi2ValueReference]) -> Result<Vec<f64>, MasterError> {
        let mut values = vec![0.0; vrs.len()];
        self.get_reals_into(vrs, &mut values).map(|()| values)
    }

    /// The values of the Real variables `vrs` into `values` (the first of each, as many as the shorter has): the hot path of a study's
    /// runs, which allocates nothing.
    pub fn get_reals_into(&mut self, vrs: &[fmi2ValueReference], values: &mut [f64]) -> Result<(), MasterError> {
        let n = vrs.len().min(values.len());
        // SAFETY: `vrs` and `values` hold at least `n` elements, passed as the count.
        let status = unsafe { (self.fmu.functions.get_real)(self.component, vrs.as_ptr(), n, values.as_mut_ptr()) };
        self.check("fmi2GetReal", status)
    }

    /// The derivative of order `order` of the Real output `vr` (`fmi2GetRealOutputDerivatives`).
    pub fn get_real_output_derivative(&mut self, vr: fmi2ValueReference, order: i32) -> Result<f64, MasterError> {
        let mut value = 0.0;
        // SAFETY: one value reference, one order and one value, all live for the call.
        let status = unsafe { (self.fmu.functions.get_real_output_derivatives)(self.component, &vr, 1, &order, &mut value) };
        self.check("fmi2GetRealOutputDerivatives", status).map(|()| value)
    }

    pub fn get_integers(&mut self, vrs: &[fmi2ValueReference]) -> Result<Vec<i32>, MasterError> {
        let mut values = vec![0; vrs.len()];
        // SAFETY: as in `get_reals`.
        let status = unsafe { (self.fmu.functions.get_integer)(self.component, vrs.as_ptr(), vrs.len(), values.as_mut_ptr()) };
        self.check("fmi2GetInteger", status).map(|()| values)
    }

    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), MasterError> {
        // SAFETY: as above.
        let status = unsafe { (self.fmu.functions.do_step)(self.component, t, h, 1) };
        self.check("fmi2DoStep", status)
    }
}

impl Drop for Slave<'_> {
    fn drop(&mut self) {
        // SAFETY: `component` came from this library's fmi2Instantiate and is freed once, here.
        unsafe { (self.fmu.functions.free_instance)(self.component) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn description_of_the_plant_is_read() {
        let description = Description::parse(&segway_fmu::fmi2::description::model_description::<segway_fmu::fmus::Plant>())
            .expect("the generated description parses");
        assert_eq!(description.model_identifier, "SegwayPlant");
        assert!(description.guid.starts_with('{'));
        assert_eq!(description.reference("hold", VariableType::Boolean).ok(), description.variables.get("hold").map(|v| v.0));
        assert_eq!(description.variables["dynamics"].1, VariableType::Integer);
        assert!(matches!(description.reference("nothing", VariableType::Real), Err(MasterError::UnknownVariable(_))));
        assert!(description.reference("hold", VariableType::Real).is_err());
    }
}
