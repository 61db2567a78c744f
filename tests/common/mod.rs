//! Helpers for the integration tests that drive the FMI 2.0 C ABI in process, through the crate's exports
//! (`segway_fmu::fmi2::exports::fmi2DoStep` and the rest), exactly as a master calls them after `dlopen`.
//!
//! - [`Log`]: the master's logger callback, collecting every message of one instance (its address is the
//!   instance's `componentEnvironment`, so each instance has its own log and tests running in parallel do not
//!   see each other's messages).
//! - [`Slave`]: one instance of a model chosen by identifier, instantiated with the model's GUID, with get/set by
//!   variable name (names are looked up in the model's generated description, read back with the `fmi` crate's
//!   parser), stepping, status queries, and [`Slave::in_state`] to bring it into any state of the standard's
//!   state machine.
//! - [`every_function`]: each exported function that takes an instance, with harmless arguments: the rows of a
//!   call-sequence matrix.
//! - [`open_loop_reference`]: the plant's equations written out again from docs/model.md and integrated with
//!   classical Runge-Kutta at a tiny step, independent of the crate's dynamics and stepper.
#![allow(dead_code)] // each test binary uses its own part of these helpers
#![allow(clippy::missing_safety_doc)]

use std::ptr::{null, null_mut};
use std::str::FromStr;

use fmi::fmi2::schema::{Fmi2ModelDescription, ScalarVariableElement};
use segway_fmu::fmi2::exports::*;
use segway_fmu::core::serialize::FieldKind;
use segway_fmu::core::State;

#[path = "../harness/guest.rs"]
mod guest;
pub use guest::*;

/// The generated description of `identifier`, parsed by the `fmi` crate.
pub fn description(identifier: &str) -> Fmi2ModelDescription {
    let entry = segway_fmu::registry::entry(identifier).unwrap_or_else(|| panic!("no model {identifier}"));
    Fmi2ModelDescription::from_str(&(entry.description)()).expect("the generated description parses")
}

/// One instance of a model, freed when dropped: a [`Guest`] (whose fields `c`, `log` and `identifier` it shows)
/// with the model's description, for get and set by name.
pub struct Slave {
    guest: Guest,
    description: Fmi2ModelDescription,
}

impl std::ops::Deref for Slave {
    type Target = Guest;
    fn deref(&self) -> &Guest {
        &self.guest
    }
}

impl Slave {
    /// An instance of `identifier` named after it, with logging off (errors are still reported).
    pub fn new(identifier: &'static str) -> Slave {
        Slave::with_logging(identifier, false)
    }

    pub fn with_logging(identifier: &'static str, logging_on: bool) -> Slave {
        Slave { guest: Guest::with_logging(identifier, logging_on), description: description(identifier) }
    }

    /// Take ownership of a Co-Simulation instance made with [`instantiate_raw`] and `log`.
    pub fn adopt(identifier: &'static str, c: fmi2Component, log: Box<Log>) -> Slave {
        Slave { guest: Guest { c, log, identifier, fmu_type: fmi2CoSimulation }, description: description(identifier) }
    }

    /// A Model Exchange instance of `identifier`, with logging off.
    pub fn model_exchange(identifier: &'static str) -> Slave {
        Slave { guest: Guest::instantiate(identifier, fmi2ModelExchange, false), description: description(identifier) }
    }

    /// A Model Exchange instance of `identifier` in `state` by the shortest legal path, its log emptied.
    pub fn model_exchange_in_state(identifier: &'static str, state: State) -> Slave {
        let me = Slave::model_exchange(identifier);
        unsafe {
            match state {
                State::Instantiated => {}
                State::InitializationMode => {
                    me.ok(me.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
                    me.enter_initialization();
                }
                State::EventMode | State::ContinuousTimeMode | State::Terminated => {
                    me.initialize(None);
                    let mut info = no_event_info();
                    me.ok(fmi2NewDiscreteStates(me.c, &mut info), "fmi2NewDiscreteStates");
                    if state == State::ContinuousTimeMode {
                        me.ok(fmi2EnterContinuousTimeMode(me.c), "fmi2EnterContinuousTimeMode");
                    }
                    if state == State::Terminated {
                        me.ok(fmi2Terminate(me.c), "fmi2Terminate");
                    }
                }
                State::Error => {
                    me.initialize(None);
                    assert_eq!(fmi2SetTime(me.c, 1.0), ERROR, "fmi2SetTime is not allowed in Event Mode");
                }
                _ => panic!("{state:?} is not a Model Exchange state"),
            }
        }
        me.log.take();
        me
    }

    /// An instance initialized with the default experiment (start 0, no stop time, no tolerance).
    pub fn initialized(identifier: &'static str) -> Slave {
        let slave = Slave::new(identifier);
        slave.initialize(None);
        slave
    }

    /// `fmi2SetupExperiment(start 0, stop)`, `fmi2EnterInitializationMode`, `fmi2ExitInitializationMode`, all OK.
    pub fn initialize(&self, stop: Option<f64>) {
        self.ok(self.setup_experiment(None, 0.0, stop), "fmi2SetupExperiment");
        self.enter_initialization();
        self.exit_initialization();
    }

    pub fn setup_experiment(&self, tolerance: Option<f64>, start: f64, stop: Option<f64>) -> fmi2Status {
        let (tol_defined, tol) = (tolerance.is_some() as fmi2Boolean, tolerance.unwrap_or(0.0));
        let (stop_defined, stop) = (stop.is_some() as fmi2Boolean, stop.unwrap_or(0.0));
        unsafe { fmi2SetupExperiment(self.c, tol_defined, tol, start, stop_defined, stop) }
    }

    pub fn enter_initialization(&self) {
        self.ok(unsafe { fmi2EnterInitializationMode(self.c) }, "fmi2EnterInitializationMode");
    }

    pub fn exit_initialization(&self) {
        self.ok(unsafe { fmi2ExitInitializationMode(self.c) }, "fmi2ExitInitializationMode");
    }

    /// An instance brought into `state` by the shortest legal path (for `Error`: an illegal call).
    /// `Fatal` is refused: only a panic inside the FMU leads there.
    pub fn in_state(identifier: &'static str, state: State) -> Slave {
        let slave = Slave::new(identifier);
        match state {
            State::Instantiated => {}
            State::InitializationMode => {
                slave.ok(slave.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
                slave.enter_initialization();
            }
            State::StepComplete => slave.initialize(None),
            State::StepFailed => {
                let (slave, t, h) = discarding(identifier).unwrap_or_else(|| panic!("{identifier} never discards a step"));
                assert_eq!(slave.step(t, h), DISCARD, "{:#?}", slave.log.messages());
                slave.log.take();
                return slave;
            }
            State::Terminated => {
                slave.initialize(None);
                slave.ok(unsafe { fmi2Terminate(slave.c) }, "fmi2Terminate");
            }
            State::Error => {
                slave.initialize(None);
                assert_eq!(slave.step(0.0, -1.0), ERROR);
            }
            State::Fatal => panic!("no legal call sequence leads to the Fatal state"),
            State::EventMode | State::ContinuousTimeMode => {
                panic!("{state:?} is a Model Exchange state; this is a Co-Simulation instance (tests/model_exchange.rs)")
            }
        }
        slave.log.take();
        slave
    }

    /// Panic unless `status` is fmi2OK, showing the log.
    pub fn ok(&self, status: fmi2Status, what: &str) {
        assert_eq!(status, OK, "{what} returned {}: {:#?}", status_name(status), self.log.messages());
    }

    /// Assert that `call` returns `want` (fmi2Error or fmi2Discard, as the standard says for it; fmi2Warning for a
    /// call that did what it says and warns), that a message
    /// with that status containing every needle arrived, and that nothing the call could have touched changed:
    /// every field of the instance's FMU state (the variables it keeps, the time, the experiment, the input
    /// polynomials) reads as before but the state word, which an error moves to Error. A step that returned
    /// fmi2Discard keeps the part it computed (FMI 2.0, 4.2.2: the FMU "computed until" its last successful time),
    /// so only there may the fields differ.
    ///
    /// Both states must be readable: a call whose instance has none to give says why with
    /// [`Slave::refused_unread`].
    pub fn refused(&self, call: impl FnOnce() -> fmi2Status, want: fmi2Status, needles: &[&str]) -> Message {
        self.refused_checking(call, want, needles, None)
    }

    /// [`Slave::refused`] for a call after which, or before which, the instance has no FMU state to read:
    /// `unread` says why, and nothing is compared.
    pub fn refused_unread(&self, call: impl FnOnce() -> fmi2Status, want: fmi2Status, needles: &[&str], unread: &str) -> Message {
        self.refused_checking(call, want, needles, Some(unread))
    }

    fn refused_checking(&self, call: impl FnOnce() -> fmi2Status, want: fmi2Status, needles: &[&str], unread: Option<&str>) -> Message {
        let before = self.state_fields();
        let got = call();
        let message = self.refused_status(got, want, needles);
        let after = self.state_fields();
        let partial_step = want == DISCARD && after.as_ref().is_some_and(|fields| {
            fields.iter().any(|(name, value)| name == "state" && value[..] == (State::StepFailed as u32).to_le_bytes())
        });
        // Captured with the test's output; `--nocapture` shows one line per refusal, to count them.
        let skipped = match (unread, partial_step, want == WARNING) {
            (Some(why), ..) => Some(format!("not compared ({why})")),
            (None, true, _) => Some("the part of the discarded step that was computed is kept (FMI 2.0, 4.2.2)".into()),
            // A warning is no refusal: the call did what it says (a discrete input kept for the next event).
            (None, _, true) => Some("a warning: the call did what it says".into()),
            _ => None,
        };
        eprintln!("refusal common: {}", skipped.as_deref().unwrap_or("compared"));
        if skipped.is_some() {
            return message;
        }
        let (Some(before), Some(after)) = (&before, &after) else {
            panic!("no FMU state to compare (before: {}, after: {}): {}", before.is_some(), after.is_some(), message.text);
        };
        {
            let changed: Vec<&str> = before
                .iter()
                .chain(after)
                // The state word, and whether what derives from the states must be evaluated again (a cache
                // that a read fills), are no values the call could have changed.
                .filter(|(name, _)| name != "state" && name != "dirty")
                .filter(|(name, _)| before.iter().find(|f| &f.0 == name) != after.iter().find(|f| &f.0 == name))
                .map(|(name, _)| name.as_str())
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect();
            assert!(changed.is_empty(), "the refused call changed {changed:?}: {}", message.text);
        }
        message
    }

    /// The fields of the instance's FMU state as it is now, by name (`fmi2GetFMUstate`, serialized, read by the
    /// model's own layout); None where no state can be taken (after fmi2Fatal) or the layout differs.
    pub fn state_fields(&self) -> Option<Vec<(String, Vec<u8>)>> {
        let mut state: fmi2FMUstate = std::ptr::null_mut();
        if unsafe { fmi2GetFMUstate(self.c, &mut state) } != OK {
            self.log.take();
            return None;
        }
        let bytes = unsafe { self.serialize(state) };
        unsafe { fmi2FreeFMUstate(self.c, &mut state) };
        let bytes = bytes.ok()?;
        let fields = segway_fmu::registry::entry(self.identifier)?.payload_fields(&bytes).ok()?;
        let size = |kind: &FieldKind| match kind {
            FieldKind::Real => 8,
            FieldKind::Word => 4,
            FieldKind::Boolean => 1,
        };
        Some(fields.iter().map(|f| (f.name.clone(), bytes[f.offset..f.offset + size(&f.kind)].to_vec())).collect())
    }

    /// Assert the call, already made, returned `want` and that a message with that status containing every
    /// needle arrived: for the tests that make the call by itself (its arguments built around it) and check what
    /// it left themselves; the others go through [`Slave::refused`].
    pub fn refused_status(&self, got: fmi2Status, want: fmi2Status, needles: &[&str]) -> Message {
        assert_eq!(
            got,
            want,
            "expected {} but got {}; log: {:#?}",
            status_name(want),
            status_name(got),
            self.log.messages()
        );
        self.log.expect(want, needles)
    }

    /// The value reference of the variable `name`, from the description.
    pub fn vr(&self, name: &str) -> fmi2ValueReference {
        self.variable(name).value_reference
    }

    pub fn variable(&self, name: &str) -> &fmi::fmi2::schema::ScalarVariable {
        self.description
            .model_variable_by_name(name)
            .unwrap_or_else(|_| panic!("{} has no variable {name}", self.identifier))
    }

    /// Whether `name` is a Real (as opposed to Integer, Enumeration, Boolean, String).
    pub fn is_real(&self, name: &str) -> bool {
        matches!(self.variable(name).elem, ScalarVariableElement::Real { .. })
    }

    pub fn get_reals(&self, names: &[&str]) -> (fmi2Status, Vec<f64>) {
        let vr: Vec<_> = names.iter().map(|n| self.vr(n)).collect();
        let mut values = vec![f64::NAN; vr.len()];
        let status = unsafe { fmi2GetReal(self.c, vr.as_ptr(), vr.len(), values.as_mut_ptr()) };
        (status, values)
    }

    pub fn get_real(&self, name: &str) -> f64 {
        let (status, values) = self.get_reals(&[name]);
        self.ok(status, &format!("fmi2GetReal({name})"));
        values[0]
    }

    pub fn set_reals(&self, values: &[(&str, f64)]) -> fmi2Status {
        let vr: Vec<_> = values.iter().map(|(n, _)| self.vr(n)).collect();
        let v: Vec<_> = values.iter().map(|&(_, x)| x).collect();
        unsafe { fmi2SetReal(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }

    pub fn set_real(&self, name: &str, value: f64) -> fmi2Status {
        self.set_reals(&[(name, value)])
    }

    pub fn get_integer(&self, name: &str) -> i32 {
        let vr = self.vr(name);
        let mut value = 0;
        self.ok(unsafe { fmi2GetInteger(self.c, &vr, 1, &mut value) }, &format!("fmi2GetInteger({name})"));
        value
    }

    pub fn set_integer(&self, name: &str, value: i32) -> fmi2Status {
        let vr = self.vr(name);
        unsafe { fmi2SetInteger(self.c, &vr, 1, &value) }
    }

    pub fn get_boolean(&self, name: &str) -> bool {
        let vr = self.vr(name);
        let mut value = 0;
        self.ok(unsafe { fmi2GetBoolean(self.c, &vr, 1, &mut value) }, &format!("fmi2GetBoolean({name})"));
        value != 0
    }

    pub fn set_boolean(&self, name: &str, value: bool) -> fmi2Status {
        let vr = self.vr(name);
        let value = value as fmi2Boolean;
        unsafe { fmi2SetBoolean(self.c, &vr, 1, &value) }
    }

    /// `fmi2DoStep(t, h)` with `noSetFMUStatePriorToCurrentPoint = true`.
    pub fn step(&self, t: f64, h: f64) -> fmi2Status {
        unsafe { fmi2DoStep(self.c, t, h, 1) }
    }

    /// Step from `t` to `t_end` by `h` with the clock a master keeps: accumulated by float addition. Returns the
    /// master's final time.
    pub fn step_to(&self, mut t: f64, t_end: f64, h: f64) -> f64 {
        while t < t_end - h / 2.0 {
            self.ok(self.step(t, h), &format!("fmi2DoStep(t = {t}, h = {h})"));
            t += h;
        }
        t
    }

    /// `fmi2GetRealOutputDerivatives` of the named outputs, all of order `order`; panics unless fmi2OK.
    pub fn output_derivatives(&self, names: &[&str], order: i32) -> Vec<f64> {
        let vr: Vec<_> = names.iter().map(|n| self.vr(n)).collect();
        let orders = vec![order; vr.len()];
        let mut values = vec![f64::NAN; vr.len()];
        let status =
            unsafe { fmi2GetRealOutputDerivatives(self.c, vr.as_ptr(), vr.len(), orders.as_ptr(), values.as_mut_ptr()) };
        self.ok(status, &format!("fmi2GetRealOutputDerivatives(order {order})"));
        values
    }

    pub fn last_successful_time(&self) -> f64 {
        let mut time = f64::NAN;
        self.ok(unsafe { fmi2GetRealStatus(self.c, LAST_SUCCESSFUL_TIME, &mut time) }, "fmi2GetRealStatus");
        time
    }

    /// The Real outputs and inputs of the model, in description order, bit for bit (for comparing runs).
    pub fn real_values(&self) -> Vec<u64> {
        let names: Vec<&str> =
            self.description.model_variables.variables.iter().filter(|v| self.is_real(&v.name)).map(|v| v.name.as_str()).collect();
        let (status, values) = self.get_reals(&names);
        self.ok(status, "fmi2GetReal(all Reals)");
        values.iter().map(|v| v.to_bits()).collect()
    }
}

/// An initialized instance at time `t` whose next step, by `h`, can be computed only in part (the state overflows
/// within it), with valid arguments throughout; `None` for the controller, which integrates nothing and so never
/// computes only a part of a step. Logging is on, so that the discard is reported.
///
/// - SegwayPlant upright at rest but for v = 1e308: x = 1e308·t overflows at t = f64::MAX/1e308 ≈ 1.797 s, within
///   a step of 2 s;
/// - Segway released at t_hold = 10 ms with a stop target 1e300 times the velocity ahead: the first 10 ms of a
///   step of 20 ms are computed, then the torque that chases the target overflows the state.
pub fn discarding(identifier: &'static str) -> Option<(Slave, f64, f64)> {
    let slave = Slave::with_logging(identifier, true);
    let (t, h) = match identifier {
        "SegwayPlant" => {
            slave.ok(slave.set_reals(&[("v", 1e308), ("theta", 0.0)]), "fmi2SetReal(v, theta)");
            (0.0, 2.0)
        }
        "Segway" => {
            slave.ok(slave.set_reals(&[("t_hold", 0.01), ("stop_factor", 1e300)]), "fmi2SetReal(t_hold, stop_factor)");
            (0.0, 0.02)
        }
        _ => return None,
    };
    slave.initialize(None);
    slave.log.take();
    Some((slave, t, h))
}

/// An exported function that takes an instance, called with harmless arguments.
pub struct Call {
    pub name: &'static str,
    pub call: Box<dyn Fn(fmi2Component) -> fmi2Status>,
}

/// Every exported function that takes an instance and returns a status (all but fmi2FreeInstance), each called
/// with arguments that are valid for a model with a Real input `real`, an Integer (or Enumeration) parameter
/// `integer` and a Boolean input `boolean`. Where an argument cannot be valid without more context (an FMU state
/// to restore, serialized bytes, a pending asynchronous step) it is the simplest one the standard allows.
pub fn every_function(real: fmi2ValueReference, integer: fmi2ValueReference, boolean: fmi2ValueReference) -> Vec<Call> {
    fn call(name: &'static str, f: impl Fn(fmi2Component) -> fmi2Status + 'static) -> Call {
        Call { name, call: Box::new(f) }
    }
    // SAFETY (for every closure below): the arguments are valid for the duration of the call; the component is
    // NULL or a live instance, which is what is being tested.
    unsafe {
        vec![
            call("fmi2SetDebugLogging", |c| fmi2SetDebugLogging(c, 1, 0, null())),
            call("fmi2SetupExperiment", |c| fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0)),
            call("fmi2EnterInitializationMode", |c| fmi2EnterInitializationMode(c)),
            call("fmi2ExitInitializationMode", |c| fmi2ExitInitializationMode(c)),
            call("fmi2Terminate", |c| fmi2Terminate(c)),
            call("fmi2Reset", |c| fmi2Reset(c)),
            call("fmi2GetReal", move |c| fmi2GetReal(c, &real, 1, &mut 0.0)),
            call("fmi2GetInteger", move |c| fmi2GetInteger(c, &integer, 1, &mut 0)),
            call("fmi2GetBoolean", move |c| fmi2GetBoolean(c, &boolean, 1, &mut 0)),
            call("fmi2GetString", |c| fmi2GetString(c, null(), 0, null_mut())),
            call("fmi2SetReal", move |c| fmi2SetReal(c, &real, 1, &0.0)),
            call("fmi2SetInteger", move |c| fmi2SetInteger(c, &integer, 1, &1)),
            call("fmi2SetBoolean", move |c| fmi2SetBoolean(c, &boolean, 1, &0)),
            call("fmi2SetString", |c| fmi2SetString(c, null(), 0, null())),
            call("fmi2GetFMUstate", |c| {
                let mut state: fmi2FMUstate = null_mut();
                let status = fmi2GetFMUstate(c, &mut state);
                if !state.is_null() {
                    fmi2FreeFMUstate(c, &mut state);
                }
                status
            }),
            call("fmi2SetFMUstate", |c| fmi2SetFMUstate(c, null_mut())),
            call("fmi2FreeFMUstate", |c| fmi2FreeFMUstate(c, &mut null_mut())),
            call("fmi2SerializedFMUstateSize", |c| fmi2SerializedFMUstateSize(c, null_mut(), &mut 0)),
            call("fmi2SerializeFMUstate", |c| fmi2SerializeFMUstate(c, null_mut(), null_mut(), 0)),
            call("fmi2DeSerializeFMUstate", |c| fmi2DeSerializeFMUstate(c, null(), 0, &mut null_mut())),
            call("fmi2GetDirectionalDerivative", |c| {
                fmi2GetDirectionalDerivative(c, null(), 0, null(), 0, null(), null_mut())
            }),
            call("fmi2SetRealInputDerivatives", move |c| fmi2SetRealInputDerivatives(c, &real, 1, &1, &0.0)),
            call("fmi2GetRealOutputDerivatives", |c| fmi2GetRealOutputDerivatives(c, null(), 0, null(), null_mut())),
            call("fmi2DoStep", |c| fmi2DoStep(c, 0.0, 1e-3, 1)),
            call("fmi2CancelStep", |c| fmi2CancelStep(c)),
            call("fmi2GetStatus", |c| fmi2GetStatus(c, DO_STEP_STATUS, &mut 0)),
            call("fmi2GetRealStatus", |c| fmi2GetRealStatus(c, LAST_SUCCESSFUL_TIME, &mut 0.0)),
            call("fmi2GetIntegerStatus", |c| fmi2GetIntegerStatus(c, DO_STEP_STATUS, &mut 0)),
            call("fmi2GetBooleanStatus", |c| fmi2GetBooleanStatus(c, TERMINATED, &mut 0)),
            call("fmi2GetStringStatus", |c| fmi2GetStringStatus(c, PENDING_STATUS, &mut null())),
        ]
    }
}

/// The plant's open-loop state `[x, v, θ, ω]` at `t_end` from `[0, 0, θ0, 0]` under the constant torque `torque`,
/// with the paper's parameters: docs/model.md's equations written out here again (not the crate's), integrated by
/// classical fourth-order Runge-Kutta with `steps` equal steps.
pub fn open_loop_reference(theta0: f64, torque: f64, t_end: f64, steps: usize) -> [f64; 4] {
    open_loop_reference_from([0.0, 0.0, theta0, 0.0], |_| torque, t_end, steps)
}

/// As [`open_loop_reference`], from the state `start` at t = 0 under the torque `torque_at(t)`.
pub fn open_loop_reference_from(start: [f64; 4], torque_at: impl Fn(f64) -> f64, t_end: f64, steps: usize) -> [f64; 4] {
    let (big_m, m, r, i_w, i_r, l, g, k) = (3.5, 2.0, 0.05, 0.004375, 0.02667, 2.0, 9.81, 6.0);
    let k1 = (big_m + m) * r + i_w / r;
    let (k2, k3, k4, k5, k6) = (m * l * r, m * l, i_r + m * l * l, m * g * l, big_m * l * r);
    let f = |t: f64, s: [f64; 4]| -> [f64; 4] {
        let torque = torque_at(t);
        let (sin, cos, w2) = (s[2].sin(), s[2].cos(), s[3] * s[3]);
        let d = k1 * k4 - k2 * k3 * cos * cos;
        let v_dot = ((k4 + k * k2 * cos) * torque + k4 * k6 * sin * w2 - k2 * k5 * sin * cos) / d;
        let w_dot = (k1 * k5 * sin - (k * k1 + k3 * cos) * torque - k3 * k6 * cos * sin * w2) / d;
        [s[1], v_dot, s[3], w_dot]
    };
    let axpy = |a: [f64; 4], h: f64, b: [f64; 4]| -> [f64; 4] { std::array::from_fn(|i| a[i] + h * b[i]) };
    let h = t_end / steps as f64;
    let mut s = start;
    for n in 0..steps {
        let t = n as f64 * h;
        let a = f(t, s);
        let b = f(t + h / 2.0, axpy(s, h / 2.0, a));
        let c = f(t + h / 2.0, axpy(s, h / 2.0, b));
        let d = f(t + h, axpy(s, h, c));
        s = std::array::from_fn(|i| s[i] + h / 6.0 * (a[i] + 2.0 * b[i] + 2.0 * c[i] + d[i]));
    }
    s
}

/// Whether `got` agrees with `want` to `rtol` relative plus `atol` absolute in every component.
pub fn close(got: &[f64], want: &[f64], rtol: f64, atol: f64) -> bool {
    got.len() == want.len() && got.iter().zip(want).all(|(g, w)| (g - w).abs() <= atol + rtol * w.abs())
}

/// The FMU state of `slave`, serialized (size query, then into a buffer of exactly that size).
pub fn serialized(slave: &Slave) -> Vec<u8> {
    let mut state: fmi2FMUstate = null_mut();
    slave.ok(unsafe { fmi2GetFMUstate(slave.c, &mut state) }, "fmi2GetFMUstate");
    let mut size = 0;
    slave.ok(unsafe { fmi2SerializedFMUstateSize(slave.c, state, &mut size) }, "fmi2SerializedFMUstateSize");
    let mut bytes = vec![0u8; size];
    let status = unsafe { fmi2SerializeFMUstate(slave.c, state, bytes.as_mut_ptr() as *mut fmi2Byte, size) };
    slave.ok(status, "fmi2SerializeFMUstate");
    slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut state) }, "fmi2FreeFMUstate");
    bytes
}

/// `fmi2DeSerializeFMUstate` then `fmi2SetFMUstate` on `slave`; the status of the first call that failed.
pub fn restore(slave: &Slave, bytes: &[u8]) -> fmi2Status {
    let mut state: fmi2FMUstate = null_mut();
    let status =
        unsafe { fmi2DeSerializeFMUstate(slave.c, bytes.as_ptr() as *const fmi2Byte, bytes.len(), &mut state) };
    if status != OK {
        return status;
    }
    let status = unsafe { fmi2SetFMUstate(slave.c, state) };
    slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut state) }, "fmi2FreeFMUstate");
    status
}

/// The Real values after each of `n` steps of `h` from `t`, bit for bit.
pub fn trajectory(slave: &Slave, mut t: f64, h: f64, n: usize) -> Vec<Vec<u64>> {
    (0..n)
        .map(|_| {
            slave.ok(slave.step(t, h), &format!("fmi2DoStep({t}, {h})"));
            t += h;
            slave.real_values()
        })
        .collect()
}

/// Call `function` (any of the FMI 2.0 functions that take an instance) on `me` with valid arguments: the first
/// Real output, the model's own state and indicator counts, no variables of the other types, FMU states and
/// serialized bytes taken from `donor()`, a fresh instance of the same model and interface. The rows of both
/// call-sequence matrices (tests/call_matrix.rs for Co-Simulation, tests/model_exchange.rs for Model Exchange).
pub unsafe fn call_with_valid_arguments(me: &Slave, function: &str, donor: &dyn Fn() -> Slave) -> fmi2Status {
    let c = me.c;
    let description = description(me.identifier);
    let nx = description.model_structure.derivatives.unknowns.len();
    let nz = description.number_of_event_indicators.unwrap_or(0) as usize;
    let output = first_real_output(me);
    let mut vector = vec![0.0; nx.max(nz).max(1)];
    let states = vec![0.1; nx];
    match function {
        "fmi2SetDebugLogging" => fmi2SetDebugLogging(c, 1, 0, null()),
        "fmi2SetupExperiment" => fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0),
        "fmi2EnterInitializationMode" => fmi2EnterInitializationMode(c),
        "fmi2ExitInitializationMode" => fmi2ExitInitializationMode(c),
        "fmi2Terminate" => fmi2Terminate(c),
        "fmi2Reset" => fmi2Reset(c),
        "fmi2GetReal" => fmi2GetReal(c, &output, 1, &mut 0.0),
        "fmi2GetInteger" => fmi2GetInteger(c, null(), 0, null_mut()),
        "fmi2GetBoolean" => fmi2GetBoolean(c, null(), 0, null_mut()),
        "fmi2GetString" => fmi2GetString(c, null(), 0, null_mut()),
        "fmi2SetReal" => fmi2SetReal(c, null(), 0, null()),
        "fmi2SetInteger" => fmi2SetInteger(c, null(), 0, null()),
        "fmi2SetBoolean" => fmi2SetBoolean(c, null(), 0, null()),
        "fmi2SetString" => fmi2SetString(c, null(), 0, null()),
        "fmi2GetFMUstate" => {
            let mut state = null_mut();
            let status = fmi2GetFMUstate(c, &mut state);
            fmi2FreeFMUstate(c, &mut state);
            status
        }
        "fmi2SetFMUstate" | "fmi2FreeFMUstate" | "fmi2SerializedFMUstateSize" | "fmi2SerializeFMUstate" => {
            let donor = donor();
            let mut state = null_mut();
            donor.ok(fmi2GetFMUstate(donor.c, &mut state), "fmi2GetFMUstate of a donor");
            let mut size = 0;
            let status = match function {
                "fmi2SetFMUstate" => fmi2SetFMUstate(c, state),
                "fmi2FreeFMUstate" => return fmi2FreeFMUstate(c, &mut state),
                "fmi2SerializedFMUstateSize" => fmi2SerializedFMUstateSize(c, state, &mut size),
                _ => {
                    donor.ok(fmi2SerializedFMUstateSize(donor.c, state, &mut size), "size");
                    let mut bytes = vec![0u8; size];
                    fmi2SerializeFMUstate(c, state, bytes.as_mut_ptr() as *mut fmi2Byte, size)
                }
            };
            fmi2FreeFMUstate(donor.c, &mut state);
            status
        }
        "fmi2DeSerializeFMUstate" => {
            let bytes = serialized_state(&donor());
            let mut copy = null_mut();
            let status = fmi2DeSerializeFMUstate(c, bytes.as_ptr() as *const fmi2Byte, bytes.len(), &mut copy);
            fmi2FreeFMUstate(c, &mut copy);
            status
        }
        "fmi2GetDirectionalDerivative" => fmi2GetDirectionalDerivative(c, null(), 0, null(), 0, null(), null_mut()),
        "fmi2EnterEventMode" => fmi2EnterEventMode(c),
        "fmi2NewDiscreteStates" => fmi2NewDiscreteStates(c, &mut no_event_info()),
        "fmi2EnterContinuousTimeMode" => fmi2EnterContinuousTimeMode(c),
        "fmi2CompletedIntegratorStep" => fmi2CompletedIntegratorStep(c, 1, &mut 0, &mut 0),
        "fmi2SetTime" => fmi2SetTime(c, 0.5),
        "fmi2SetContinuousStates" => fmi2SetContinuousStates(c, states.as_ptr(), nx),
        "fmi2GetEventIndicators" => fmi2GetEventIndicators(c, vector.as_mut_ptr(), nz),
        "fmi2GetContinuousStates" => fmi2GetContinuousStates(c, vector.as_mut_ptr(), nx),
        "fmi2GetDerivatives" => fmi2GetDerivatives(c, vector.as_mut_ptr(), nx),
        "fmi2GetNominalsOfContinuousStates" => fmi2GetNominalsOfContinuousStates(c, vector.as_mut_ptr(), nx),
        "fmi2SetRealInputDerivatives" => fmi2SetRealInputDerivatives(c, null(), 0, null(), null()),
        "fmi2GetRealOutputDerivatives" => fmi2GetRealOutputDerivatives(c, &output, 1, &1, &mut 0.0),
        "fmi2DoStep" => fmi2DoStep(c, 0.0, 1e-3, 0),
        "fmi2CancelStep" => fmi2CancelStep(c),
        "fmi2GetStatus" => fmi2GetStatus(c, DO_STEP_STATUS, &mut 0),
        "fmi2GetRealStatus" => fmi2GetRealStatus(c, LAST_SUCCESSFUL_TIME, &mut 0.0),
        "fmi2GetIntegerStatus" => fmi2GetIntegerStatus(c, DO_STEP_STATUS, &mut 0),
        "fmi2GetBooleanStatus" => fmi2GetBooleanStatus(c, TERMINATED, &mut 0),
        "fmi2GetStringStatus" => fmi2GetStringStatus(c, PENDING_STATUS, &mut null()),
        other => panic!("no call for {other}"),
    }
}

/// The value reference of the model's first Real output.
pub fn first_real_output(me: &Slave) -> fmi2ValueReference {
    let description = description(me.identifier);
    let output = description
        .model_variables
        .variables
        .iter()
        .find(|v| matches!(v.causality, fmi::fmi2::schema::Causality::Output) && me.is_real(&v.name))
        .expect("a Real output");
    output.value_reference
}

/// The FMU state of `slave` now, serialized.
pub fn serialized_state(slave: &Slave) -> Vec<u8> {
    // SAFETY: a live instance, and buffers of the sizes the calls are given.
    unsafe {
        let mut state = null_mut();
        slave.ok(fmi2GetFMUstate(slave.c, &mut state), "fmi2GetFMUstate");
        let mut size = 0;
        slave.ok(fmi2SerializedFMUstateSize(slave.c, state, &mut size), "fmi2SerializedFMUstateSize");
        let mut bytes = vec![0u8; size];
        slave.ok(fmi2SerializeFMUstate(slave.c, state, bytes.as_mut_ptr() as *mut fmi2Byte, size), "fmi2SerializeFMUstate");
        fmi2FreeFMUstate(slave.c, &mut state);
        bytes
    }
}

/// Whether the standard's table `table` (a row per function: its name, then a cell per state of `states`, `.` for
/// not allowed) allows `function` in `state`.
pub fn table_allows(table: &str, states: &[State], function: &str, state: State) -> bool {
    let row = table
        .lines()
        .map(str::split_whitespace)
        .find_map(|mut cells| (cells.next() == Some(function)).then(|| cells.collect::<Vec<_>>()))
        .unwrap_or_else(|| panic!("{function} is not in the table"));
    row[states.iter().position(|&s| s == state).expect("a state of the table")] != "."
}

/// The functions of such a table, in its order.
pub fn table_functions(table: &'static str) -> Vec<&'static str> {
    table.lines().filter_map(|l| l.split_whitespace().next()).collect()
}

/// Write the archive `bytes` as `<identifier>.fmu` in the scratch folder `folder` of cargo's temporary directory
/// for integration tests, and return its path. The tests of one file run in parallel and pack the same archives:
/// each is written under a name of its own and moved into place, so that no importer reads a half-written one.
pub fn scratch_fmu(folder: &str, identifier: &str, bytes: &[u8]) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(folder);
    std::fs::create_dir_all(&dir).expect("creating the scratch directory");
    let path = dir.join(format!("{identifier}.fmu"));
    let partial = dir.join(format!("{identifier}.fmu.{:?}.partial", std::thread::current().id()));
    std::fs::write(&partial, bytes).expect("writing the .fmu");
    std::fs::rename(&partial, &path).expect("moving the .fmu into place");
    path
}
