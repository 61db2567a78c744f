//! Helpers for the integration tests that drive the FMI 3.0 C ABI in process, through the crate's exports
//! (`segway_fmu::fmi3::exports`), as a master calls them after loading the binary: [`Fmu3`], one instance of a
//! model of either interface with a logger written here, brought into any state with [`Fmu3::in_state`].
#![allow(dead_code)] // each test binary uses its own part of these helpers

use std::ffi::{c_char, c_void, CStr};
use std::ptr::null;
use std::sync::Mutex;

use segway_fmu::core::serialize::FieldKind;
use segway_fmu::core::State;
use segway_fmu::fmi3::exports::*;

pub const OK: fmi3Status = 0;
pub const WARNING: fmi3Status = 1;
pub const DISCARD: fmi3Status = 2;
pub const ERROR: fmi3Status = 3;

/// The messages an instance logged: (status, category, message).
pub type Log = Mutex<Vec<(fmi3Status, String, String)>>;

pub unsafe extern "C" fn collect(env: fmi3InstanceEnvironment, status: fmi3Status, category: fmi3String, message: fmi3String) {
    let log = &*(env as *const Log);
    let text = |p: *const c_char| CStr::from_ptr(p).to_string_lossy().into_owned();
    log.lock().unwrap().push((status, text(category), text(message)));
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Kind {
    CoSimulation,
    /// Co-Simulation instantiated with eventModeUsed.
    CoSimulationWithEvents,
    ModelExchange,
}

pub struct Fmu3 {
    pub instance: fmi3Instance,
    pub identifier: &'static str,
    pub log: Box<Log>,
}

impl Drop for Fmu3 {
    fn drop(&mut self) {
        unsafe { fmi3FreeInstance(self.instance) };
    }
}

pub fn reference(identifier: &str, name: &str) -> u32 {
    let description = (segway_fmu::registry::entry(identifier).unwrap().description3)();
    let at = description.find(&format!("name=\"{name}\"")).unwrap_or_else(|| panic!("{identifier} has no {name}"));
    let rest = &description[at..];
    let vr = &rest[rest.find("valueReference=\"").unwrap() + 16..];
    vr[..vr.find('"').unwrap()].parse().unwrap()
}

/// Set the parameters and inputs of a fresh instance for a step that can only be computed in part (as tests/common's
/// `discarding`), and return that step's size from 0.
pub fn discarding(fmu: &Fmu3) -> f64 {
    match fmu.identifier {
        "SegwayPlant" => {
            fmu.set("v", 1e308);
            fmu.set("theta", 0.0);
            2.0
        }
        _ => {
            fmu.set("t_hold", 0.01);
            fmu.set("stop_factor", 1e300);
            0.02
        }
    }
}

/// The value references of `identifier`'s Float64 variables of `causality`, in the order of the description.
pub fn float64s(identifier: &str, causality: &str) -> Vec<u32> {
    let description = (segway_fmu::registry::entry(identifier).unwrap().description3)();
    let number = |line: &str| {
        let vr = &line[line.find("valueReference=\"").unwrap() + 16..];
        vr[..vr.find('"').unwrap()].parse().unwrap()
    };
    let wanted = format!("causality=\"{causality}\"");
    description.lines().filter(|l| l.trim_start().starts_with("<Float64 ") && l.contains(&wanted)).map(number).collect()
}

impl Fmu3 {
    pub fn new(identifier: &'static str, kind: Kind) -> Fmu3 {
        Fmu3::with_logging(identifier, kind, true)
    }

    /// With `logging` off no call is logged, and fmi3SetFloat64 and fmi3GetFloat64 take their tight pass.
    pub fn with_logging(identifier: &'static str, kind: Kind, logging: bool) -> Fmu3 {
        let entry = segway_fmu::registry::entry(identifier).unwrap();
        let token = std::ffi::CString::new(entry.instantiation_token()).unwrap();
        let log: Box<Log> = Box::default();
        let env = &*log as *const Log as *mut c_void;
        let instance = unsafe {
            match kind {
                Kind::CoSimulation | Kind::CoSimulationWithEvents => fmi3InstantiateCoSimulation(
                    c"matrix".as_ptr(), token.as_ptr(), c"/tmp/resources/".as_ptr(), 0, logging as u8,
                    (kind == Kind::CoSimulationWithEvents) as u8, 0, null(), 0, env, Some(collect), None,
                ),
                Kind::ModelExchange => fmi3InstantiateModelExchange(
                    c"matrix".as_ptr(), token.as_ptr(), c"/tmp/resources/".as_ptr(), 0, logging as u8, env, Some(collect),
                ),
            }
        };
        assert!(!instance.is_null(), "{:?}", log.lock().unwrap());
        Fmu3 { instance, identifier, log }
    }

    pub fn ok(&self, status: fmi3Status, what: &str) {
        assert_eq!(status, OK, "{} {what}: {:#?}", self.identifier, self.log.lock().unwrap());
    }

    /// Assert that `call` returns `want` (fmi3Error or fmi3Discard, as the standard says for it), that a message
    /// containing every needle was logged during it, and that nothing the call could have touched changed: every
    /// field of the instance's FMU state (the variables it keeps, the time, the experiment) reads as before but
    /// the state word, which an error moves to the error state, and the derivative cache. A discarded FMI 3.0
    /// step leaves the FMU "in the same state as before the call" (4.2.1), so it is checked as a whole too. Both
    /// states must be readable: a call whose instance has none to give says why with [`Fmu3::refused_unread`].
    pub fn refused(&self, call: impl FnOnce() -> fmi3Status, want: fmi3Status, needles: &[&str]) -> String {
        self.refused_checking(call, want, needles, None)
    }

    /// [`Fmu3::refused`] for a call after which, or before which, the instance has no FMU state to read:
    /// `unread` says why, and nothing is compared.
    pub fn refused_unread(&self, call: impl FnOnce() -> fmi3Status, want: fmi3Status, needles: &[&str], unread: &str) -> String {
        self.refused_checking(call, want, needles, Some(unread))
    }

    fn refused_checking(&self, call: impl FnOnce() -> fmi3Status, want: fmi3Status, needles: &[&str], unread: Option<&str>) -> String {
        let before = self.state_fields();
        let count = self.log.lock().unwrap().len();
        let got = call();
        let logged: Vec<String> = self.log.lock().unwrap()[count..].iter().map(|m| m.2.clone()).collect();
        assert_eq!(got, want, "{}: expected {want}, got {got}; logged {logged:#?}", self.identifier);
        let message = logged.iter().find(|m| needles.iter().all(|n| m.contains(n)));
        let message = message.unwrap_or_else(|| panic!("{}: no message names {needles:?}: {logged:#?}", self.identifier)).clone();
        let after = self.state_fields();
        // Captured with the test's output; `--nocapture` shows one line per refusal, to count them.
        eprintln!("refusal fmi3_common: {}", unread.map_or("compared".to_string(), |why| format!("not compared ({why})")));
        let (before, after) = match (before, after, unread) {
            (_, _, Some(_)) => return message,
            (Some(before), Some(after), None) => (before, after),
            (before, after, None) => panic!(
                "{}: no FMU state to compare (before: {}, after: {}): {message}",
                self.identifier,
                before.is_some(),
                after.is_some()
            ),
        };
        let changed: std::collections::BTreeSet<&str> = before
            .iter()
            .chain(&after)
            .filter(|(name, _)| name != "state" && name != "dirty")
            .filter(|(name, _)| before.iter().find(|f| &f.0 == name) != after.iter().find(|f| &f.0 == name))
            .map(|(name, _)| name.as_str())
            .collect();
        assert!(changed.is_empty(), "{}: the refused call changed {changed:?}: {message}", self.identifier);
        message
    }

    /// The fields of the instance's FMU state as it is now, by name (`fmi3GetFMUState`, serialized, read by the
    /// model's own layout), what the taking logged dropped; None where no state can be taken or read.
    pub fn state_fields(&self) -> Option<Vec<(String, Vec<u8>)>> {
        let count = self.log.lock().unwrap().len();
        let fields = unsafe {
            let mut state: fmi3FMUState = std::ptr::null_mut();
            let mut bytes = None;
            if fmi3GetFMUState(self.instance, &mut state) == OK {
                let mut size = 0;
                if fmi3SerializedFMUStateSize(self.instance, state, &mut size) == OK {
                    let mut buffer = vec![0u8; size];
                    if fmi3SerializeFMUState(self.instance, state, buffer.as_mut_ptr(), size) == OK {
                        bytes = Some(buffer);
                    }
                }
                fmi3FreeFMUState(self.instance, &mut state);
            }
            bytes.and_then(|bytes| {
                let entry = segway_fmu::registry::entry(self.identifier)?;
                let fields = entry.payload_fields(&bytes).ok()?;
                let size = |kind: &FieldKind| match kind {
                    FieldKind::Real => 8,
                    FieldKind::Word => 4,
                    FieldKind::Boolean => 1,
                };
                Some(fields.iter().map(|f| (f.name.clone(), bytes[f.offset..f.offset + size(&f.kind)].to_vec())).collect())
            })
        };
        self.log.lock().unwrap().truncate(count);
        fields
    }

    pub fn set(&self, name: &str, value: f64) {
        let vr = reference(self.identifier, name);
        self.ok(unsafe { fmi3SetFloat64(self.instance, &vr, 1, &value, 1) }, name);
    }

    pub fn time(&self) -> f64 {
        let vr = reference(self.identifier, "time");
        let mut t = f64::NAN;
        unsafe { fmi3GetFloat64(self.instance, &vr, 1, &mut t, 1) };
        t
    }

    pub fn step(&self, t: f64, h: f64) -> fmi3Status {
        let (mut event, mut terminate, mut early, mut last) = (true, true, true, f64::NAN);
        unsafe { fmi3DoStep(self.instance, t, h, 0, &mut event, &mut terminate, &mut early, &mut last) }
    }

    pub fn initialize(&self) {
        self.ok(unsafe { fmi3EnterInitializationMode(self.instance, 0, 0.0, 0.0, 0, 0.0) }, "enter initialization");
        self.ok(unsafe { fmi3ExitInitializationMode(self.instance) }, "exit initialization");
    }

    /// An instance of `identifier` in `state`, with its log emptied.
    pub fn in_state(identifier: &'static str, kind: Kind, state: State) -> Fmu3 {
        Fmu3::in_state_logging(identifier, kind, state, true)
    }

    pub fn in_state_logging(identifier: &'static str, kind: Kind, state: State, logging: bool) -> Fmu3 {
        let fmu = Fmu3::with_logging(identifier, kind, logging);
        match state {
            State::Instantiated => {}
            State::InitializationMode => {
                fmu.ok(unsafe { fmi3EnterInitializationMode(fmu.instance, 0, 0.0, 0.0, 0, 0.0) }, "enter");
            }
            State::StepComplete if kind == Kind::CoSimulationWithEvents => {
                fmu.initialize();
                fmu.ok(unsafe { fmi3EnterStepMode(fmu.instance) }, "enter step mode");
            }
            State::StepComplete | State::EventMode => fmu.initialize(),
            State::ContinuousTimeMode => {
                fmu.initialize();
                fmu.ok(unsafe { fmi3EnterContinuousTimeMode(fmu.instance) }, "enter continuous-time mode");
            }
            State::StepFailed => {
                let h = discarding(&fmu);
                fmu.initialize();
                assert_eq!(fmu.step(0.0, h), DISCARD, "{:#?}", fmu.log.lock().unwrap());
            }
            State::Terminated => {
                fmu.initialize();
                fmu.ok(unsafe { fmi3Terminate(fmu.instance) }, "terminate");
            }
            State::Error => {
                let (vr, value) = (100_000, 1.0);
                assert_eq!(unsafe { fmi3SetFloat64(fmu.instance, &vr, 1, &value, 1) }, ERROR);
            }
            State::Fatal => unreachable!("no call of these tests ends in fmi3Fatal"),
        }
        fmu.log.lock().unwrap().clear();
        fmu
    }
}

