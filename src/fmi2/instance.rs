//! One FMU instance: the generic half of every FMI call. [`Instance<M>`] enforces the state machine, checks
//! arguments, keeps the time, applies start values and reads and writes the variable table; the model `M` only
//! initializes and steps. [`Component`] is its object-safe face, which the C exports call.

use std::any::Any;
use std::panic::{catch_unwind, AssertUnwindSafe};

use super::logging::{LogCategory, Logger};
use super::model::{self, number_of_states, unsupported, Context, EventUpdate, InputPolynomial, Model};
use super::serialize::{self, refused, Reader, Writer};
use super::state::{Function, Interface, State};
use super::status::{Fault, FmiResult, Status};
use super::variables::{kept_rows, BaseType, Causality, Kept, Value, Variability, Variable};

/// `fmi2StatusKind`
pub const DO_STEP_STATUS: i32 = 0;
pub const PENDING_STATUS: i32 = 1;
pub const LAST_SUCCESSFUL_TIME: i32 = 2;
pub const TERMINATED: i32 = 3;

/// How far a master's communication point may lie from the instance's time and still be taken as the same
/// point: masters accumulate their clock by float addition, so drift of a few ulps per step is normal.
fn time_tolerance(t: f64) -> f64 {
    1e-9 * t.abs().max(1.0)
}

/// The FMI standard an instance was made through (`fmi2Instantiate` or one of the `fmi3Instantiate*`): the same
/// core serves both, and the standard decides which functions may call it and where an FMU state may go.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Standard {
    Fmi2,
    Fmi3,
}

impl Standard {
    pub fn name(self) -> &'static str {
        match self {
            Standard::Fmi2 => "FMI 2.0",
            Standard::Fmi3 => "FMI 3.0",
        }
    }
}

/// Everything of an instance that an FMU state captures: all but the logger and the resource location.
#[derive(Clone)]
struct Snapshot<M> {
    model: M,
    /// The standard the instance was made through: a state restores only into an instance of the same one.
    standard: Standard,
    /// The interface the instance was made for: a state restores only into an instance of the same one.
    interface: Interface,
    state: State,
    /// Whether `fmi2ExitInitializationMode` succeeded since the instance was made or reset: the model's
    /// parameters are then checked and what derives from them fixed. The state tells it but in `Error`, which
    /// an instance can reach before or after.
    initialized: bool,
    time: f64,
    last_successful_time: f64,
    start_time: f64,
    stop_time: Option<f64>,
    tolerance: Option<f64>,
    dirty: bool,
    /// The inputs the master gave derivatives (`fmi2SetRealInputDerivatives`), at most one entry per input. The
    /// value and the derivatives given at one communication point, in either order, make one polynomial; it
    /// stays in force over the following steps until the master sets that input's value or derivatives at a
    /// later point. The model's own copy of the input follows the polynomial from step to step; `fmi2GetReal`
    /// reads back the polynomial's `value`, which is what the master set.
    input_polynomials: Vec<InputPolynomial>,
    /// FMI 2.0 Model Exchange: the discrete inputs the master changed in Continuous-Time Mode, (value reference,
    /// value), at most one entry per input, which take effect when the next event begins (`fmi2EnterEventMode`);
    /// `fmi2CompletedIntegratorStep` asks for that event. See [`Instance::discrete_in_continuous_time`].
    pending_discrete: Vec<(u32, i32)>,
    /// Model Exchange: bit j is whether event indicator j was ≥ 0 where the integration last (re)started. The
    /// indicators are handed out shifted away from zero to that side by [`INDICATOR_SHIFT`], so that a restart
    /// never sits on a zero (FMI 2.0, 3.2.2: "The FMU must guarantee that at an event restart z_j ≠ 0, for
    /// example, by shifting z_j with a small value"): a hysteresis of 2·[`INDICATOR_SHIFT`] about each zero.
    indicator_sides: u32,
}

/// How far the event indicators are shifted from zero, to the side they were on at the last restart (see
/// `Snapshot::indicator_sides`): small beside the indicators' scale (of order one: radians, newton-metres) and
/// beside any solver's tolerance on the time of a crossing, which it moves by this over the indicator's rate.
pub const INDICATOR_SHIFT: f64 = 1e-9;

const PENDING: &str = "pending_discrete";
const PENDING_INPUT: &str = "pending_discrete.vr";
const PENDING_VALUE: &str = "pending_discrete.value";

/// The names of the fields of the input polynomials in a serialized state.
const POLYNOMIALS: &str = "input_polynomials";
const POLYNOMIAL_INPUT: &str = "input_polynomials.vr";
const POLYNOMIAL_FROM: &str = "input_polynomials.from";
const POLYNOMIAL_VALUE: &str = "input_polynomials.value";
const POLYNOMIAL_DERIVATIVES: &str = "input_polynomials.derivatives";
const POLYNOMIAL_ORDER: &str = "input_polynomials.order";
const POLYNOMIAL_DERIVATIVE: &str = "input_polynomials.derivative";

impl<M: Model> Snapshot<M> {
    fn context<'a>(&'a self, logger: &'a Logger) -> Context<'a> {
        Context {
            tolerance: self.tolerance,
            start_time: self.start_time,
            time: self.time,
            logger,
            input_polynomials: &self.input_polynomials,
        }
    }

    /// The serialized snapshot: the instance's fields, then the model's.
    fn save(&self, out: &mut Writer) -> FmiResult {
        out.bool(self.interface == Interface::ModelExchange);
        out.u32(self.state as u32);
        out.bool(self.initialized);
        out.f64s(&[self.time, self.last_successful_time, self.start_time]);
        out.option_f64(self.stop_time);
        out.option_f64(self.tolerance);
        out.bool(self.dirty);
        out.u32(self.input_polynomials.len() as u32);
        for p in &self.input_polynomials {
            out.u32(p.vr);
            out.f64s(&[p.from, p.value]);
            out.u32(p.derivatives.len() as u32);
            for &(order, d) in &p.derivatives {
                out.u32(order);
                out.f64(d);
            }
        }
        out.u32(self.pending_discrete.len() as u32);
        for &(vr, value) in &self.pending_discrete {
            out.u32(vr);
            out.i32(value);
        }
        out.u32(self.indicator_sides);
        self.model.save(out)
    }

    /// Read a snapshot back; it is checked with [`Snapshot::validate`] before it is used. The frame it came in
    /// named the model and the GUID or instantiation token of `standard`, so it was taken through that standard.
    fn load(input: &mut Reader, logger: &Logger, standard: Standard) -> FmiResult<Self> {
        let interface = if input.bool("interface")? { Interface::ModelExchange } else { Interface::CoSimulation };
        let bits = input.u32("state")?;
        // FMI 3.0's Co-Simulation has an Event Mode too.
        let event_mode_of_cs = |s: &State| *s == State::EventMode && standard == Standard::Fmi3;
        let state = State::from_bits(bits).filter(|s| s.belongs_to(interface) || event_mode_of_cs(s)).ok_or_else(|| {
            refused("state", format_args!("holds {bits}, which is no state an FMU state can be taken in"))
        })?;
        let initialized = input.bool("initialized")?;
        let [time, last_successful_time, start_time] = input.f64s(["time", "last_successful_time", "start_time"])?;
        let stop_time = input.option_f64("stop_time")?;
        let tolerance = input.option_f64("tolerance")?;
        let dirty = input.bool("dirty")?;
        let count = input.u32(POLYNOMIALS)?;
        let inputs = M::VARIABLES.iter().filter(|v| Instance::<M>::derivative_input(v).is_ok()).count();
        if count as usize > inputs {
            return Err(refused(
                POLYNOMIALS,
                format_args!("counts {count} entries, more than the {inputs} continuous-time Real inputs"),
            ));
        }
        let mut input_polynomials = Vec::new();
        for _ in 0..count {
            // Read one by one: a count that the bytes cannot back ends in an error, not in a huge allocation.
            let vr = input.u32(POLYNOMIAL_INPUT)?;
            let [from, value] = input.f64s([POLYNOMIAL_FROM, POLYNOMIAL_VALUE])?;
            let mut derivatives = Vec::new();
            let n = input.u32(POLYNOMIAL_DERIVATIVES)?;
            if n as usize > input.remaining() / 12 {
                return Err(refused(POLYNOMIAL_DERIVATIVES, format_args!("counts {n}, more than the bytes left hold")));
            }
            for _ in 0..n {
                derivatives.push((input.u32(POLYNOMIAL_ORDER)?, input.f64(POLYNOMIAL_DERIVATIVE)?));
            }
            input_polynomials.push(InputPolynomial { vr, from, value, derivatives });
        }
        let count = input.u32(PENDING)?;
        let discrete_inputs = M::VARIABLES.iter().filter(|v| Instance::<M>::discrete_input(v).is_ok()).count();
        if count as usize > discrete_inputs {
            return Err(refused(PENDING, format_args!("counts {count} entries, more than the {discrete_inputs} discrete inputs")));
        }
        let mut pending_discrete = Vec::new();
        for _ in 0..count {
            pending_discrete.push((input.u32(PENDING_INPUT)?, input.i32(PENDING_VALUE)?));
        }
        let indicator_sides = input.u32("indicator_sides")?;
        let mut snapshot = Snapshot {
            model: M::new(),
            standard,
            interface,
            state,
            initialized,
            time,
            last_successful_time,
            start_time,
            stop_time,
            tolerance,
            dirty,
            input_polynomials,
            pending_discrete,
            indicator_sides,
        };
        // The instance's fields first: what the model reads and derives depends on them (whether it was
        // initialized, the tolerance, the time).
        snapshot.validate_instance()?;
        let mut model = M::new();
        model.load(input, &snapshot.context(logger), initialized)?;
        snapshot.model = model;
        Ok(snapshot)
    }

    /// Check a snapshot from outside as a whole: the instance's fields, every Real variable that `fmi2SetReal`
    /// keeps finite, then the model's own checks ([`Model::validate`]).
    fn validate(&self, logger: &Logger) -> FmiResult {
        self.validate_instance()?;
        for var in M::VARIABLES {
            if let Value::Real { get, set: Some(_), .. } = var.value {
                finite(get(&self.model)).map_err(|why| refused(var.name, why))?;
            }
        }
        self.model.validate(&self.context(logger), self.initialized)
    }

    /// The instance's fields, as the calls that set them would have left them.
    fn validate_instance(&self) -> FmiResult {
        let (state, initialized) = (self.state, self.initialized);
        let expected = match state {
            State::Instantiated | State::InitializationMode => Some(false),
            State::Error => None,
            _ => Some(true),
        };
        if expected.is_some_and(|e| e != initialized) {
            return Err(refused(
                "initialized",
                format_args!("is {initialized} in state {}, where it is {}", state.name(), !initialized),
            ));
        }
        if let Some((field, why)) = experiment_error(self.start_time, self.stop_time) {
            return Err(refused(field, why));
        }
        let (time, start) = (self.time, self.start_time);
        finite(time).map_err(|why| refused("time", why))?;
        // Before initialization the time is 0 until fmi2EnterInitializationMode sets it to the start time (an
        // error may come in either); from then on it runs from the start time to the stop time, if there is one.
        let before_initialization = match state {
            State::Instantiated => Some(time == 0.0),
            State::InitializationMode => Some(time == start),
            State::Error if !initialized => Some(time == 0.0 || time == start),
            _ => None,
        };
        match before_initialization {
            Some(false) => {
                return Err(refused(
                    "time",
                    format_args!("= {time} in state {} before initialization, where it is 0 or the start time {start}", state.name()),
                ))
            }
            Some(true) => {}
            None if time < start => {
                return Err(refused("time", format_args!("= {time} is before the start time {start}")));
            }
            // In Model Exchange fmi2SetTime may look past the stop time (`refuse_past_the_stop_time`): a state
            // taken there restores.
            None if self.interface == Interface::ModelExchange => {}
            None => {
                if let Some(stop) = self.stop_time.filter(|&stop| time > stop + time_tolerance(stop)) {
                    return Err(refused("time", format_args!("= {time} is past the stop time {stop}")));
                }
            }
        }
        // Every step that succeeds moves both; one that fails moves neither.
        if self.last_successful_time.to_bits() != time.to_bits() {
            return Err(refused(
                "last_successful_time",
                format_args!("= {} is not the time {time}, which the last successful step reached", self.last_successful_time),
            ));
        }
        if let Some(tol) = self.tolerance.filter(|tol| !(tol.is_finite() && *tol > 0.0)) {
            // fmi2SetupExperiment keeps only a tolerance that can be one.
            return Err(refused("tolerance", format_args!("= {tol} is not a positive finite number")));
        }
        for (i, &(vr, value)) in self.pending_discrete.iter().enumerate() {
            let var = M::VARIABLES.get(vr as usize).ok_or_else(|| refused(PENDING_INPUT, format_args!("names {vr}, which is no value reference")))?;
            Instance::<M>::discrete_input(var).map_err(|fault| refused(PENDING_INPUT, fault.message))?;
            if self.pending_discrete[..i].iter().any(|e| e.0 == vr) {
                return Err(refused(PENDING_INPUT, format_args!("names '{}' twice", var.name)));
            }
            let fits = match var.value {
                Value::Boolean { .. } => value == 0 || value == 1,
                _ => Instance::<M>::integer_range(var).contains(&value),
            };
            if !fits {
                return Err(refused(PENDING_VALUE, format_args!("of '{}' = {value} is no value it can take", var.name)));
            }
        }
        if M::EVENT_INDICATORS < 32 && self.indicator_sides >> M::EVENT_INDICATORS != 0 {
            return Err(refused(
                "indicator_sides",
                format_args!("= {:#b} has bits beyond the {} event indicators", self.indicator_sides, M::EVENT_INDICATORS),
            ));
        }
        for (i, p) in self.input_polynomials.iter().enumerate() {
            let var = Instance::<M>::variable_of(p.vr, BaseType::Real)
                .and_then(|var| Instance::<M>::derivative_input(var).map(|()| var))
                .map_err(|fault| refused(POLYNOMIAL_INPUT, fault.message))?;
            if self.input_polynomials[..i].iter().any(|e| e.vr == p.vr) {
                return Err(refused(POLYNOMIAL_INPUT, format_args!("names '{}' twice", var.name)));
            }
            // Given at a communication point the instance has been at: not after its time, not before the start
            // once initialization began (before it, at the time 0 of Instantiated).
            let from = p.from;
            if !(from <= time && (from >= start || from == 0.0 && time == 0.0)) {
                return Err(refused(
                    POLYNOMIAL_FROM,
                    format_args!("of '{}' = {from} is no communication point between the start {start} and the time {time}", var.name),
                ));
            }
            finite(p.value).map_err(|why| refused(POLYNOMIAL_VALUE, format_args!("of '{}' {why}", var.name)))?;
            let mut previous = 0;
            for &(order, d) in &p.derivatives {
                if order <= previous {
                    return Err(refused(
                        POLYNOMIAL_ORDER,
                        format_args!("{order} of '{}' follows order {previous}: the orders are 1, 2, 3, … ascending, each once", var.name),
                    ));
                }
                previous = order;
                finite(d).map_err(|why| refused(POLYNOMIAL_DERIVATIVE, format_args!("{order} of '{}' {why}", var.name)))?;
            }
        }
        Ok(())
    }
}

/// Why a real is refused where only finite ones are allowed (`fmi2SetReal`, input derivatives, FMU states).
fn finite(value: f64) -> Result<(), String> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(format!("= {value} is not a finite number"))
    }
}

/// The argument of `fmi2SetupExperiment` that is refused, and why; the same for a restored FMU state.
fn experiment_error(start: f64, stop: Option<f64>) -> Option<(&'static str, String)> {
    match stop {
        _ if !start.is_finite() => Some(("start_time", format!("startTime = {start} must be finite"))),
        Some(stop) if !(stop.is_finite() && stop >= start) => {
            Some(("stop_time", format!("stopTime = {stop} must be finite and not before startTime = {start}")))
        }
        _ => None,
    }
}

/// An FMU instance of model `M`.
pub struct Instance<M: Model> {
    logger: Logger,
    logging_on: bool,
    resource_location: Option<String>,
    /// FMI 3.0 Co-Simulation with `eventModeUsed`: initialization ends in Event Mode, and a step that changes a
    /// discrete variable asks the master for Event Mode (`eventHandlingNeeded`).
    event_mode_used: bool,
    /// The model's GUID, which serialized states carry.
    guid: &'static str,
    now: Snapshot<M>,
    /// Per state (indexed by [`state_index`]), the model's inputs ([`Model::inputs`]) `fmi2SetReal` may set then,
    /// bit k for the input at index k: what `Variable::check_settable` answers, worked out once at instantiation
    /// so that the usual set call checks a value with one bit test (the rule stays the variable's own; see
    /// `set_real`).
    settable_inputs: [u64; STATES],
    /// The Real rows' getters by value reference (`None` for the rows of other types), copied out of the table at
    /// instantiation: the hot get call indexes these rather than match each row's `Value`.
    real_getters: Box<[Option<fn(&M) -> f64>]>,
}

/// An export's hot set or get, as it tells the instance ([`Component::set_inputs_or`], [`Component::get_outputs_or`]):
/// one static per export, so that the call passes one pointer for all of it.
pub struct HotCall<Otherwise: 'static> {
    /// The standard whose function it is: an instance made through the other takes the full path, which refuses.
    pub standard: Standard,
    /// The function's state mask (its `Function::allowed`).
    pub allowed: u32,
    /// The function's C name, for messages.
    pub name: &'static str,
    /// The export's full path, given the instance and the arrays the usual call was given.
    pub otherwise: Otherwise,
}

pub type SetCall = HotCall<fn(&mut dyn Component, &[u32], &[f64]) -> Status>;
pub type GetCall = HotCall<fn(&mut dyn Component, &[u32], &mut [f64]) -> Status>;

/// The number of [`State`]s, for per-state tables.
const STATES: usize = 9;

/// The position of `state` in per-state tables.
#[inline]
fn state_index(state: State) -> usize {
    (state as u32).trailing_zeros() as usize
}

/// Refuse the FMI 2.0 function `f` unless an instance made through FMI 2.0 for `interface` has it and the
/// standard allows it in `state`. Inlined into every export, where `f` is a constant and its mask with it; the
/// refusal is made out of line.
#[inline(always)]
pub fn admit(f: Function, (standard, interface, state): (Standard, Interface, State)) -> FmiResult {
    if standard == Standard::Fmi2 && f.belongs_to(interface) && f.is_allowed_in(state) {
        Ok(())
    } else {
        Err(refusal(f, standard, interface, state))
    }
}

/// The status of a call of either standard from what its body came to under `catch_unwind`: a failure is logged
/// as the call `name` (a communication step if `stepping`) and moves the instance to the state its status leads
/// to; a panic is a fatal internal error.
#[inline(always)]
pub(crate) fn conclude(
    instance: &mut dyn Component,
    name: &str,
    stepping: bool,
    outcome: std::thread::Result<FmiResult>,
) -> Status {
    match outcome {
        Ok(Ok(())) => Status::Ok,
        failed => conclude_failure(instance, name, stepping, failed),
    }
}

/// [`conclude`] where the call failed or panicked. Out of line: the usual call succeeds.
#[cold]
#[inline(never)]
fn conclude_failure(
    instance: &mut dyn Component,
    name: &str,
    stepping: bool,
    outcome: std::thread::Result<FmiResult>,
) -> Status {
    let fault = match outcome {
        Ok(Ok(())) => return Status::Ok,
        Ok(Err(fault)) => fault,
        Err(payload) => Fault::fatal(format!("internal error: {}", panic_text(payload.as_ref()))),
    };
    // Reporting must not unwind either; if it panics too, the status is still returned.
    catch_unwind(AssertUnwindSafe(|| instance.fail_call(name, stepping, &fault))).unwrap_or(Status::Fatal)
}

/// A call of either standard on `instance`: `begin` (the standard's state-machine check), then `body`, under
/// `catch_unwind`, concluded (`conclude`). The path of every call: the exports' `run_call` and the hot calls' full
/// path.
#[inline(always)]
pub(crate) fn attempt(
    instance: &mut dyn Component,
    name: &str,
    stepping: bool,
    begin: impl FnOnce(&mut dyn Component) -> FmiResult,
    body: impl FnOnce(&mut dyn Component) -> FmiResult,
) -> Status {
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        begin(&mut *instance)?;
        body(&mut *instance)
    }));
    conclude(instance, name, stepping, outcome)
}

/// [`attempt`] with FMI 2.0's state-machine check for `f` (`admit`): the path every FMI 2.0 export takes (through
/// `run_call`), and the full path its hot calls fall back to. Out of line: the usual hot call never comes here.
#[cold]
#[inline(never)]
pub(crate) fn attempt_admitted(
    instance: &mut dyn Component,
    f: Function,
    body: impl FnOnce(&mut dyn Component) -> FmiResult,
) -> Status {
    attempt(instance, f.name(), f == Function::DoStep, |i| admit(f, i.mode()), body)
}

/// The message of a panic's payload.
pub(crate) fn panic_text(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}

#[cold]
#[inline(never)]
fn refusal(f: Function, standard: Standard, interface: Interface, state: State) -> Fault {
    if standard != Standard::Fmi2 {
        Fault::error(format!(
            "an FMI 2.0 function, and this instance was made through {} (its instantiate function)",
            standard.name()
        ))
    } else if !f.belongs_to(interface) {
        let other = match interface {
            Interface::CoSimulation => Interface::ModelExchange,
            Interface::ModelExchange => Interface::CoSimulation,
        };
        Fault::error(format!(
            "a {} function, and this instance was made for {} (fmuType of fmi2Instantiate)",
            other.name(),
            interface.name()
        ))
    } else if f.is_never_allowed() {
        Fault::error(
            "only allowed while an asynchronous step is in progress, and these FMUs never run one \
             (canRunAsynchronuously = false)",
        )
    } else {
        Fault::error(format!("not allowed in state {}", state.name()))
    }
}

/// The FMI calls of an instance, whatever its model: what the C exports see.
pub trait Component: Send {
    fn identifier(&self) -> &'static str;
    fn standard(&self) -> Standard;
    fn interface(&self) -> Interface;
    fn state(&self) -> State;
    /// All three at once: the guard's one question before every call.
    fn mode(&self) -> (Standard, Interface, State) {
        (self.standard(), self.interface(), self.state())
    }
    fn logger(&self) -> &Logger;
    fn resource_location(&self) -> Option<&str>;
    /// The instance's time: the independent variable.
    fn time(&self) -> f64;
    /// Whether `vr` is an enumeration (an Integer in FMI 2.0, an Int64 in FMI 3.0); false for any other or none.
    fn is_enumeration(&self, vr: u32) -> bool;
    /// The number of rows of the model's variable table (its value references are 0 to this, exclusive).
    fn number_of_variables(&self) -> usize;
    fn number_of_continuous_states(&self) -> usize;
    fn number_of_event_indicators(&self) -> usize;
    /// Co-Simulation with Event Mode (FMI 3.0's `eventModeUsed`), chosen once, right after instantiation.
    fn use_event_mode(&mut self);
    fn event_mode_used(&self) -> bool;
    /// Leave Co-Simulation's Event Mode for Step Mode (`fmi3EnterStepMode`).
    fn enter_step_mode(&mut self) -> FmiResult;
    /// The values of every discrete variable that is not a parameter (Integers, enumerations, Booleans), brought
    /// up to date: a step that changes one had an event in it.
    fn discrete_values(&mut self) -> Vec<i32>;

    /// Log a failed FMI 2.0 call and move to the state the standard prescribes for its status; returns that status.
    fn fail(&mut self, f: Function, fault: &Fault) -> Status {
        self.fail_call(f.name(), f == Function::DoStep, fault)
    }

    /// Log the failed call `name` (a communication step if `stepping`) and move to the state its status leads
    /// to: a discarded step to `StepFailed`, an error to `Error`, a fatal error to `Fatal`; returns the status.
    fn fail_call(&mut self, name: &str, stepping: bool, fault: &Fault) -> Status;

    // The three calls a stepping master makes at every communication point, for the exports of both standards
    // (fmi2SetReal, fmi3SetFloat64; fmi2GetReal, fmi3GetFloat64; fmi2DoStep, fmi3DoStep), each in one virtual call:
    // where the instance was made through the call's standard, the function's state mask has its state and no
    // call is logged, the call's tight pass (the values written to the model's inputs, read from its outputs or
    // through the table, the usual step); otherwise the export's own full path. A failure is concluded as
    // `conclude` concludes every call.
    fn set_inputs_or(&mut self, call: &'static SetCall, vr: &[u32], values: &[f64]) -> Status;
    fn get_outputs_or(&mut self, call: &'static GetCall, vr: &[u32], values: &mut [f64]) -> Status;
    /// fmi2DoStep: the usual step (`step_plainly`) or its full path, ending in the master's `stepFinished`
    /// callback with the status returned.
    fn hot_do_step(&mut self, t: f64, h: f64) -> Status;
    /// The usual communication step of either standard (fmi2DoStep, fmi3DoStep, `name` in messages), with
    /// `standard` and `allowed` as above, for an instance made for Co-Simulation without Event Mode and a step its
    /// checks would pass as they are: the step made and its outcome concluded as every call's is, with the time
    /// the instance is at after it. `None`, with nothing done, where the step is for the full path.
    fn step_plainly(&mut self, standard: Standard, allowed: u32, name: &str, t: f64, h: f64) -> Option<(Status, f64)>;

    fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> FmiResult;
    fn setup_experiment(&mut self, tolerance: Option<f64>, start: f64, stop: Option<f64>) -> FmiResult;
    fn enter_initialization_mode(&mut self) -> FmiResult;
    fn exit_initialization_mode(&mut self) -> FmiResult;
    fn terminate(&mut self) -> FmiResult;
    fn reset(&mut self) -> FmiResult;

    fn get_real(&mut self, vr: &[u32], values: &mut [f64]) -> FmiResult;
    fn get_integer(&mut self, vr: &[u32], values: &mut [i32]) -> FmiResult;
    fn get_boolean(&mut self, vr: &[u32], values: &mut [i32]) -> FmiResult;
    fn get_string(&mut self, vr: &[u32]) -> FmiResult;
    fn set_real(&mut self, vr: &[u32], values: &[f64]) -> FmiResult;
    fn set_integer(&mut self, vr: &[u32], values: &[i32]) -> FmiResult;
    fn set_boolean(&mut self, vr: &[u32], values: &[i32]) -> FmiResult;
    fn set_string(&mut self, vr: &[u32], values: &[&str]) -> FmiResult;

    fn get_fmu_state(&mut self) -> FmiResult<Box<dyn Any + Send>>;
    fn set_fmu_state(&mut self, state: &(dyn Any + Send)) -> FmiResult;
    fn serialize_fmu_state(&mut self, state: &(dyn Any + Send)) -> FmiResult<Vec<u8>>;
    fn deserialize_fmu_state(&mut self, bytes: &[u8]) -> FmiResult<Box<dyn Any + Send>>;

    fn get_directional_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> FmiResult;
    /// The transposed product of `get_directional_derivative`: `seed` holds one value per unknown, `sensitivity`
    /// one per known (`fmi3GetAdjointDerivative`).
    fn get_adjoint_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> FmiResult;
    /// The knowns the unknown `vr` depends on at a communication point (or in Initialization Mode, in `initial`),
    /// as value references, in the order of the table: what the model structure declares
    /// (`fmi3GetVariableDependencies`). `None` if `vr` is no unknown there.
    fn dependencies(&self, vr: u32, initial: bool) -> Option<Vec<u32>>;
    fn set_real_input_derivatives(&mut self, vr: &[u32], order: &[i32], values: &[f64]) -> FmiResult;
    fn get_real_output_derivatives(&mut self, vr: &[u32], order: &[i32], values: &mut [f64]) -> FmiResult;

    fn do_step(&mut self, t: f64, h: f64) -> FmiResult;
    fn cancel_step(&mut self) -> FmiResult;
    fn get_status(&mut self, kind: i32) -> FmiResult<Status>;
    fn get_real_status(&mut self, kind: i32) -> FmiResult<f64>;
    fn get_integer_status(&mut self, kind: i32) -> FmiResult<i32>;
    fn get_boolean_status(&mut self, kind: i32) -> FmiResult<bool>;
    fn get_string_status(&mut self, kind: i32) -> FmiResult;

    // Model Exchange
    fn enter_event_mode(&mut self) -> FmiResult;
    fn new_discrete_states(&mut self) -> FmiResult<EventUpdate>;
    fn enter_continuous_time_mode(&mut self) -> FmiResult;
    /// Returns (enterEventMode, terminateSimulation).
    fn completed_integrator_step(&mut self) -> FmiResult<(bool, bool)>;
    fn set_time(&mut self, time: f64) -> FmiResult;
    fn set_continuous_states(&mut self, x: &[f64]) -> FmiResult;
    fn get_continuous_states(&mut self, x: &mut [f64]) -> FmiResult;
    fn get_derivatives(&mut self, dx: &mut [f64]) -> FmiResult;
    fn get_event_indicators(&mut self, z: &mut [f64]) -> FmiResult;
    fn get_nominals_of_continuous_states(&mut self, nominals: &mut [f64]) -> FmiResult;
}

impl<M: Model> Instance<M> {
    /// Where the rows of the model's inputs and outputs are ([`kept_rows`]).
    const INPUTS: (u32, u32) = kept_rows::<M>(Kept::Inputs);
    const OUTPUTS: (u32, u32) = kept_rows::<M>(Kept::Outputs);
    /// The sides of the event indicators are bits of a u32 (`Snapshot::indicator_sides`): the build fails for a
    /// model with more.
    const FEW_INDICATORS: () = assert!(M::EVENT_INDICATORS <= 32, "at most 32 event indicators");

    /// `guid` is the model's GUID (the registry works it out once); serialized states carry it.
    pub fn new(
        standard: Standard,
        interface: Interface,
        logger: Logger,
        logging_on: bool,
        resource_location: Option<String>,
        guid: &'static str,
    ) -> Self {
        let () = Self::FEW_INDICATORS;
        Instance {
            logger,
            logging_on,
            resource_location,
            event_mode_used: false,
            guid,
            now: Self::fresh(standard, interface),
            settable_inputs: Self::settable_inputs(),
            real_getters: M::VARIABLES.iter().map(|v| if let Value::Real { get, .. } = v.value { Some(get) } else { None }).collect(),
        }
    }

    /// See [`Instance::settable_inputs`].
    fn settable_inputs() -> [u64; STATES] {
        let (first, count) = Self::INPUTS;
        let mut masks = [0; STATES];
        for state in State::RESTORABLE.into_iter().chain([State::Fatal]) {
            for (k, var) in M::VARIABLES.iter().skip(first as usize).take(count as usize).enumerate() {
                if var.settable_in(state, M::VARIABLES) {
                    masks[state_index(state)] |= 1 << k;
                }
            }
        }
        masks
    }

    /// The instance as `fmi2Instantiate` leaves it, and `fmi2Reset` again.
    fn fresh(standard: Standard, interface: Interface) -> Snapshot<M> {
        Snapshot {
            model: Self::model_with_start_values(),
            standard,
            interface,
            state: State::Instantiated,
            initialized: false,
            time: 0.0,
            last_successful_time: 0.0,
            start_time: 0.0,
            stop_time: None,
            tolerance: None,
            dirty: true,
            input_polynomials: Vec::new(),
            pending_discrete: Vec::new(),
            indicator_sides: 0,
        }
    }

    fn model_with_start_values() -> M {
        let mut model = M::new();
        for var in M::VARIABLES {
            match var.value {
                Value::Real { start: Some(s), set: Some(set), .. } => set(&mut model, s),
                Value::Integer { start: Some(s), set: Some(set), .. }
                | Value::Enumeration { start: Some(s), set: Some(set), .. } => set(&mut model, s),
                Value::Boolean { start: Some(s), set: Some(set), .. } => set(&mut model, s),
                _ => {}
            }
        }
        model
    }

    /// The fields of the payload of `frame`, a serialized FMU state of this model with `guid`, each at its offset
    /// in `frame`, as deserializing reads them (nothing is checked beyond the frame): what a tool that edits a
    /// state sees, and how the tests alter real states field by field.
    pub fn payload_fields(frame: &[u8], guid: &str) -> FmiResult<Vec<serialize::Field>> {
        let payload = serialize::open(frame, M::INFO.identifier, guid)?;
        let header = frame.len() - 4 - payload.len();
        let logger = Logger::new(Box::new(super::logging::NoSink), String::new(), false);
        let mut input = Reader::new(payload);
        Snapshot::<M>::load(&mut input, &logger, Standard::Fmi2)?;
        let mut fields = input.finish()?;
        for field in &mut fields {
            field.offset += header;
        }
        Ok(fields)
    }

    /// The model, as the instance holds it (read-only: tests and benchmarks look at it).
    pub fn model(&self) -> &M {
        &self.now.model
    }

    pub fn time(&self) -> f64 {
        self.now.time
    }

    fn context(&self) -> Context<'_> {
        self.now.context(&self.logger)
    }

    /// Refuse a call whose capability the model does not declare.
    fn require(declared: bool, what: &str) -> FmiResult {
        if declared {
            Ok(())
        } else {
            Err(unsupported(what, M::INFO.identifier))
        }
    }

    /// Refuse an FMU state of the other interface: its instance state and the time it stands at mean something
    /// else there.
    fn same_interface(&self, snapshot: &Snapshot<M>) -> FmiResult {
        if snapshot.standard != self.now.standard {
            Err(Fault::error(format!(
                "the FMU state was taken through {} and this instance was made through {}",
                snapshot.standard.name(),
                self.now.standard.name()
            )))
        } else if snapshot.interface == self.now.interface {
            Ok(())
        } else {
            Err(Fault::error(format!(
                "the FMU state was taken from a {} instance and this one is {}",
                snapshot.interface.name(),
                self.now.interface.name()
            )))
        }
    }

    /// The frame's "model GUID" is the GUID of FMI 2.0 or the instantiation token of FMI 3.0: the standard the
    /// state was taken through. A frame that `fault` refused and that the other standard's key opens says so.
    #[cold]
    fn other_standard(&self, bytes: &[u8], fault: Fault) -> Fault {
        let (other, key) = match self.now.standard {
            Standard::Fmi2 => (Standard::Fmi3, crate::fmi3::description::instantiation_token::<M>()),
            Standard::Fmi3 => (Standard::Fmi2, super::description::guid::<M>()),
        };
        if serialize::open(bytes, M::INFO.identifier, &key).is_ok() {
            Fault::error(format!(
                "the serialized FMU state was taken through {} and this instance was made through {}: a state \
                 restores only through the standard it was taken through",
                other.name(),
                self.now.standard.name()
            ))
        } else {
            fault
        }
    }

    fn snapshot<'s>(&self, state: &'s (dyn Any + Send)) -> FmiResult<&'s Snapshot<M>> {
        state.downcast_ref::<Snapshot<M>>().ok_or_else(|| {
            Fault::error(format!("the FMU state was not made by a {} instance", M::INFO.identifier))
        })
    }

    /// The name of the mode whose unknowns and knowns `fmi2GetDirectionalDerivative` uses, for messages.
    fn mode_name(initializing: bool) -> &'static str {
        if initializing {
            "Initialization Mode"
        } else {
            "a communication point"
        }
    }

    /// Log a call and its arguments in the `logCalls` category; the text is only made when someone listens.
    /// The calls are traced by their FMI 2.0 names; an FMI 3.0 instance says which operation of the core its call
    /// came to instead (its own function is named in the messages of a failure).
    #[inline(always)]
    fn trace(&self, call: impl FnOnce() -> String) {
        if self.logger.is_enabled(LogCategory::Calls) {
            self.log_call(call);
        }
    }

    /// Out of line, so that the hot calls do not carry the formatting when no one listens.
    #[cold]
    #[inline(never)]
    fn log_call(&self, call: impl FnOnce() -> String) {
        let call = call();
        match self.now.standard {
            Standard::Fmi2 => self.logger.log(Status::Ok, LogCategory::Calls, &call),
            Standard::Fmi3 => {
                let core = format!("core operation {}", call.trim_start_matches("fmi2"));
                self.logger.log(Status::Ok, LogCategory::Calls, &core)
            }
        }
    }

    /// The row of value reference `vr`, which must be of type `expected`. Inlined for the hot path of every get
    /// and set; the messages are made out of line, only when the reference is wrong.
    #[inline]
    fn variable(&self, vr: u32, expected: BaseType) -> FmiResult<&'static Variable<M>> {
        Self::variable_of(vr, expected)
    }

    /// The variable `vr` of the table, which must be of type `expected`.
    fn variable_of(vr: u32, expected: BaseType) -> FmiResult<&'static Variable<M>> {
        let table: &'static [Variable<M>] = M::VARIABLES;
        match table.get(vr as usize) {
            Some(var) if var.base_type() == expected => Ok(var),
            _ => Err(Self::wrong_reference(vr, expected)),
        }
    }

    #[cold]
    #[inline(never)]
    fn outside_the_domain(vr: u32, value: f64, time: f64) -> Fault {
        let name = M::VARIABLES.get(vr as usize).map_or("?", |v| v.name);
        Fault::discard(format!(
            "'{name}' (value reference {vr}) is {value} at t = {time}: the states and inputs set are outside what \
             the model can evaluate"
        ))
    }

    #[cold]
    #[inline(never)]
    fn wrong_reference(vr: u32, expected: BaseType) -> Fault {
        let table: &'static [Variable<M>] = M::VARIABLES;
        let Some(var) = table.get(vr as usize) else {
            return Fault::error(format!(
                "unknown value reference {vr} ({} has value references 0 to {})",
                M::INFO.identifier,
                table.len().saturating_sub(1)
            ));
        };
        Fault::error(format!(
            "value reference {vr} is the {} variable '{}', not {} {}",
            var.base_type().name(),
            var.name,
            if expected == BaseType::Integer { "an" } else { "a" },
            expected.name()
        ))
    }

    /// `fmi2SetInteger`/`fmi2SetBoolean` (and FMI 3.0's) in Continuous-Time Mode, where the standards' tables set
    /// no discrete input: "All discrete-time variables are fixed during this phase" (FMI 3.0, 3.2). Two masters
    /// set them anyway:
    ///
    /// - fmpy's CVode sets every input at every evaluation, also past an input's step while it closes in on it,
    ///   and sets it again in the Event Mode that follows: a value equal to the one in force changes nothing and
    ///   is taken, in both standards;
    /// - the FMU Compliance Checker sets a Boolean input from its input file at every step of its Euler loop,
    ///   between events. FMI 2.0 leaves such a call undefined ("The behavior of an FMU is undefined for such a
    ///   calling sequence", 3.2.3), so this FMU takes the new value as set at the event that follows, and asks
    ///   for that event at once (`enterEventMode` of `fmi2CompletedIntegratorStep`), with fmi2Warning saying so:
    ///   the value is kept frozen until then, and the result is the one of the value set at that event. FMI 3.0
    ///   says that a call the state machine does not allow "must return fmi3Error" (2.2.4): there it is one,
    ///   and nothing changes.
    fn discrete_in_continuous_time(
        &mut self,
        vr: &[u32],
        values: &[i32],
        ty: BaseType,
        same: impl Fn(&Value<M>, &M, i32) -> bool,
    ) -> FmiResult {
        Self::check_lengths(vr, values.len())?;
        let mut changed = None;
        for (&r, &v) in vr.iter().zip(values) {
            let var = self.variable(r, ty)?;
            if var.causality != Causality::Input {
                // Parameters are not set in Continuous-Time Mode at all.
                var.check_settable(self.now.state, M::VARIABLES).map_err(Fault::error)?;
            }
            if ty == BaseType::Integer && !Self::integer_range(var).contains(&v) {
                return Err(Fault::error(format!("variable '{}': {v} is out of range", var.name)));
            }
            if changed.is_none() && !same(&var.value, &self.now.model, v) {
                changed = Some(var.name);
            }
        }
        let Some(name) = changed else {
            // The value in force set again: any change set before in this phase is undone.
            if !self.now.pending_discrete.is_empty() {
                self.now.pending_discrete.retain(|(p, _)| !vr.contains(p));
            }
            return Ok(());
        };
        if self.now.standard == Standard::Fmi3 {
            return Err(Fault::error(format!(
                "'{name}' is a discrete input: FMI 3.0 lets a master change it in Event Mode (fmi3EnterEventMode), \
                 not in Continuous-Time Mode, where discrete-time variables are fixed; nothing was set (the value in \
                 force may be set again)"
            )));
        }
        for (&r, &v) in vr.iter().zip(values) {
            let var = &M::VARIABLES[r as usize];
            let v = if ty == BaseType::Boolean { (v != 0) as i32 } else { v };
            let pending = &mut self.now.pending_discrete;
            pending.retain(|(p, _)| *p != r);
            if !same(&var.value, &self.now.model, v) {
                pending.push((r, v));
            }
        }
        Err(Fault::warning(format!(
            "the new value of '{name}' takes effect at the next event, which fmi2CompletedIntegratorStep asks for \
             at once (enterEventMode = fmi2True): FMI 2.0 sets a discrete input in Event Mode, and this FMU takes \
             one set in Continuous-Time Mode as set at the event that follows (until then the value in force stays)"
        )))
    }

    /// Whether `var` is a discrete input (an Integer, enumeration or Boolean input), which
    /// [`Instance::discrete_in_continuous_time`] may keep until the next event.
    fn discrete_input(var: &Variable<M>) -> FmiResult {
        if var.causality == Causality::Input && var.base_type() != BaseType::Real {
            Ok(())
        } else {
            Err(Fault::error(format!("'{}' is not a discrete input", var.name)))
        }
    }

    /// The values an Integer or enumeration variable can take.
    fn integer_range(var: &Variable<M>) -> std::ops::RangeInclusive<i32> {
        match var.value {
            Value::Integer { min, max, .. } => min.unwrap_or(i32::MIN)..=max.unwrap_or(i32::MAX),
            Value::Enumeration { type_name, .. } => {
                let n = M::INFO.types.iter().find(|t| t.name == type_name).map_or(0, |t| t.items.len());
                1..=n as i32
            }
            _ => i32::MIN..=i32::MAX,
        }
    }

    /// The discrete inputs the master changed in Continuous-Time Mode, set now that the event has begun.
    fn take_pending_discrete(&mut self) {
        for (vr, value) in std::mem::take(&mut self.now.pending_discrete) {
            match M::VARIABLES[vr as usize].value {
                Value::Boolean { set: Some(set), .. } => set(&mut self.now.model, value != 0),
                Value::Integer { set: Some(set), .. } | Value::Enumeration { set: Some(set), .. } => {
                    set(&mut self.now.model, value)
                }
                _ => {}
            }
        }
        self.now.dirty = true;
    }

    /// The event indicators as the master reads them: the model's, shifted away from zero to the side each was on
    /// at the last restart (`Snapshot::indicator_sides`). Outside Continuous-Time Mode the restart is still to
    /// come: the sides are taken from the indicators read now, which is where `fmi2EnterContinuousTimeMode`
    /// restarts unless the master changes something first (then that call takes them again).
    fn shifted_indicators(&mut self, z: &mut [f64]) {
        self.refresh();
        self.now.model.event_indicators(&self.context(), z);
        if self.now.state != State::ContinuousTimeMode {
            self.now.indicator_sides = Self::sides_of(z);
        }
        let sides = self.now.indicator_sides;
        for (j, zj) in z.iter_mut().enumerate() {
            *zj += if sides >> j & 1 != 0 { INDICATOR_SHIFT } else { -INDICATOR_SHIFT };
        }
    }

    /// Bit j set where `z[j]` ≥ 0.
    fn sides_of(z: &[f64]) -> u32 {
        z.iter().enumerate().fold(0, |bits, (j, &zj)| bits | ((zj >= 0.0) as u32) << j)
    }

    /// Whether the master may set `var` now: the variable's own rule, and in FMI 3.0's Event Mode of Model
    /// Exchange the continuous-time states the model does not reset (FMI 3.0, 2.3.5: fmi3Set{VariableType} "can
    /// be called for variables with causality = input, causality = parameter and variability = tunable, and
    /// continuous-time states with reinit = false").
    fn check_settable(&self, var: &Variable<M>) -> FmiResult {
        let fmi3_event_mode = self.now.standard == Standard::Fmi3
            && self.now.interface == Interface::ModelExchange
            && self.now.state == State::EventMode;
        if fmi3_event_mode && var.is_state(M::VARIABLES) {
            return if var.reinit {
                Err(Fault::error(format!(
                    "'{}' is a continuous-time state with reinit = true (the FMU resets it at events): FMI 3.0 lets a \
                     master set only the states with reinit = false in Event Mode",
                    var.name
                )))
            } else {
                Ok(())
            };
        }
        var.check_settable(self.now.state, M::VARIABLES).map_err(Fault::error)
    }

    /// FMI 2.0, 2.1.6 (FMI 3.0, 2.3.2 alike): "if the environment tries to compute past stopTime the FMU has to
    /// return fmi2Error". In Model Exchange the environment computes where an integrator step completes and where
    /// an event is handled; `fmi2SetTime` alone may be a solver's look-ahead. Within the tolerance of a
    /// communication point, for the master's rounding.
    fn refuse_past_the_stop_time(&self, what: &str) -> FmiResult {
        let time = self.now.time;
        match self.now.stop_time.filter(|&stop| time > stop + time_tolerance(stop)) {
            Some(stop) => Err(Fault::error(format!(
                "{what} at t = {time}, past the stop time {stop} given at the start of the experiment: the FMU \
                 computes no further"
            ))),
            None => Ok(()),
        }
    }

    /// The length `nx` of a state vector must be the model's number of continuous states.
    fn check_states(nx: usize) -> FmiResult {
        let n = number_of_states::<M>();
        if nx == n {
            Ok(())
        } else {
            Err(Fault::error(format!("nx = {nx} but {} has {n} continuous states", M::INFO.identifier)))
        }
    }

    /// Refuse a variable that has no input derivatives to set: only continuous-time Real inputs have.
    fn derivative_input(var: &Variable<M>) -> FmiResult {
        if var.base_type() == BaseType::Real && var.causality == Causality::Input && var.variability == Variability::Continuous {
            Ok(())
        } else {
            Err(Fault::error(format!(
                "'{}' is not a continuous-time Real input: only those have derivatives to set",
                var.name
            )))
        }
    }

    /// The rows of the unknowns and the knowns of a directional or adjoint derivative, each checked to be one of
    /// the current mode (FMI 2.0, section 2.1.9; FMI 3.0, section 2.2.11): Initialization Mode, or a
    /// communication point / Event or Continuous-Time Mode.
    #[allow(clippy::type_complexity)]
    fn jacobian_rows(
        &self,
        unknowns: &[u32],
        knowns: &[u32],
    ) -> FmiResult<(Vec<&'static Variable<M>>, Vec<&'static Variable<M>>)> {
        let table = M::VARIABLES;
        let initializing = self.now.state == State::InitializationMode;
        let mode = Self::mode_name(initializing);
        let mut unknown_vars = Vec::with_capacity(unknowns.len());
        for &u in unknowns {
            let var = self.variable(u, BaseType::Real)?;
            let is_unknown = if initializing { var.is_initial_unknown(table) } else { var.is_step_unknown() };
            if !is_unknown {
                return Err(Fault::error(format!(
                    "'{}' (value reference {u}) is not an unknown at {mode}: the unknowns are {}",
                    var.name,
                    if initializing { "the <InitialUnknowns>" } else { "the outputs and the state derivatives" }
                )));
            }
            unknown_vars.push(var);
        }
        let mut known_vars = Vec::with_capacity(knowns.len());
        for &k in knowns {
            let var = self.variable(k, BaseType::Real)?;
            let is_known = if initializing { var.is_initial_known() } else { var.is_step_known(table) };
            if !is_known {
                return Err(Fault::error(format!(
                    "'{}' (value reference {k}) is not a known at {mode}: the knowns are {}",
                    var.name,
                    if initializing {
                        "the inputs and the variables with initial = exact"
                    } else {
                        "the inputs and the continuous-time states"
                    }
                )));
            }
            known_vars.push(var);
        }
        Ok((unknown_vars, known_vars))
    }

    fn check_lengths(vr: &[u32], n: usize) -> FmiResult {
        if vr.len() == n {
            Ok(())
        } else {
            Err(Fault::error(format!("{} value references but {n} values", vr.len())))
        }
    }

    /// [`Component::step_plainly`], instantiated once for each caller (`COPY`: fmi2DoStep's hot call, and the
    /// method fmi3DoStep calls), so that each has the step inlined: with one copy for two callers the compiler
    /// makes the step, under `catch_unwind`, a call of its own, with its context in memory.
    #[inline(always)]
    fn plain_step<const COPY: u8>(&mut self, standard: Standard, allowed: u32, name: &str, t: f64, h: f64) -> Option<Status> {
        let usual = self.now.interface == Interface::CoSimulation
            && !self.event_mode_used
            && self.quiet_in(standard, allowed)
            && self.usual_step(t, h);
        if !usual {
            return None;
        }
        let outcome = catch_unwind(AssertUnwindSafe(|| self.step(t, h)));
        Some(conclude(self, name, true, outcome))
    }

    /// The usual set of Real values of either standard's set function (fmi2SetReal, fmi3SetFloat64): where
    /// `standard` made the instance, the function's state mask `allowed` (its `Function::allowed`) has the
    /// instance's state, no call is logged and no input follows a polynomial, the values written to the model's
    /// inputs, calling nothing. `false`, with nothing changed, where the call is for the paths that check
    /// everything.
    #[inline(always)]
    fn set_inputs_plainly(&mut self, standard: Standard, allowed: u32, vr: &[u32], values: &[f64]) -> bool {
        if self.quiet_in(standard, allowed) && self.now.input_polynomials.is_empty() && self.write_inputs(vr, values) {
            self.now.dirty = true;
            return true;
        }
        false
    }

    /// The usual get of Real values, as [`Instance::set_inputs_plainly`]: outputs that are up to date, read from
    /// the model's outputs; `false` otherwise, with nothing changed but output values.
    #[inline(always)]
    fn get_outputs_plainly(&mut self, standard: Standard, allowed: u32, vr: &[u32], values: &mut [f64]) -> bool {
        self.quiet_in(standard, allowed) && !self.now.dirty && self.read_outputs(vr, values)
    }

    /// Whether a function of `standard` allowed in the states of the mask `allowed` may take its tight pass now:
    /// the instance made through `standard`, in one of those states, and no call logging (which the full path
    /// does).
    #[inline(always)]
    fn quiet_in(&self, standard: Standard, allowed: u32) -> bool {
        self.now.standard == standard && allowed & self.now.state as u32 != 0 && !self.logger.is_enabled(LogCategory::Calls)
    }

    /// A get where [`Instance::get_outputs_plainly`] declined: with the outputs brought up to date and through the
    /// table (the closed loop keeps no outputs; a master may read after setting inputs), under `catch_unwind`
    /// since the model's code runs, where the call may take a tight pass at all; else the export's full path.
    /// Out of line.
    #[inline(never)]
    fn get_reals_quietly_or(&mut self, call: &'static GetCall, vr: &[u32], values: &mut [f64]) -> Status {
        if self.quiet_in(call.standard, call.allowed) {
            // The tight pass may have written some values before declining; the full path writes them all again.
            match catch_unwind(AssertUnwindSafe(|| self.get_reals_plainly(vr, values))) {
                Ok(true) => return Status::Ok,
                Ok(false) => {}
                Err(payload) => return conclude(self, call.name, false, Err(payload)),
            }
        }
        (call.otherwise)(self, vr, values)
    }

    /// `fmi2SetReal`'s tight pass: every value reference one of the model's inputs ([`Model::inputs`]) that the
    /// state lets the master set (the per-state mask of `settable_inputs`), every value finite, checked with one
    /// subtraction, one bit test and one comparison each; then all written to the model's inputs. `false` with
    /// nothing set otherwise; then `set_real` sets them through the table or finds and names the problem.
    #[inline(always)]
    fn set_reals_plainly(&mut self, vr: &[u32], values: &[f64]) -> bool {
        if !self.write_inputs(vr, values) {
            return false;
        }
        self.wrote_reals(vr, values);
        true
    }

    /// The part of [`Instance::set_reals_plainly`] that calls nothing: the checks, and the values written to the
    /// model's inputs (or, `false`, none written).
    #[inline(always)]
    fn write_inputs(&mut self, vr: &[u32], values: &[f64]) -> bool {
        let first = Self::INPUTS.0;
        let settable = self.settable_inputs[state_index(self.now.state)];
        if vr.len() != values.len() {
            return false;
        }
        let inputs = self.now.model.inputs_mut();
        // The usual call sets every input, in order: checked, then copied as a whole (in wide stores, which the
        // model's wide loads of its inputs can take their values from at once).
        if vr.len() == inputs.len() && vr.iter().enumerate().all(|(k, &r)| r == first + k as u32) {
            // The mask with a bit for every input.
            let every = u64::MAX.checked_shr(64 - Self::INPUTS.1).unwrap_or(0);
            if settable == every && values.iter().fold(true, |finite, v| finite & v.is_finite()) {
                inputs.copy_from_slice(values);
                return true;
            }
        }
        // Each value written as it is checked, the inputs as they were kept to put back where one fails, so that
        // a refused call changes nothing: one pass over the values, for a copy of a few inputs.
        let mut kept = [0.0; 64];
        let kept = &mut kept[..inputs.len().min(64)];
        kept.copy_from_slice(&inputs[..kept.len()]);
        for (&r, &value) in vr.iter().zip(values) {
            let k = r.wrapping_sub(first);
            match inputs.get_mut(k as usize) {
                Some(input) if value.is_finite() && settable.checked_shr(k).is_some_and(|bits| bits & 1 != 0) => {
                    *input = value
                }
                _ => {
                    inputs[..kept.len()].copy_from_slice(kept);
                    return false;
                }
            }
        }
        true
    }

    /// Set Real values that passed the checks, through the table's setters.
    fn write_reals(&mut self, vr: &[u32], values: &[f64]) {
        for (&r, &value) in vr.iter().zip(values) {
            if let Some(Value::Real { set: Some(set), .. }) = M::VARIABLES.get(r as usize).map(|v| &v.value) {
                set(&mut self.now.model, value);
            }
        }
        self.wrote_reals(vr, values);
    }

    /// What follows from setting Real values: the outputs are out of date, and an input set at the communication
    /// point its polynomial starts from moves the polynomial with it.
    #[inline(always)]
    fn wrote_reals(&mut self, vr: &[u32], values: &[f64]) {
        if !self.now.input_polynomials.is_empty() {
            self.set_polynomial_values(vr, values);
        }
        self.now.dirty = true;
    }

    /// `fmi2GetReal`'s tight pass: the outputs brought up to date and each value reference's value read, as
    /// `get_real` reads them, from the model's array of outputs ([`Model::outputs`]) where each is there, or else
    /// through the table. `false` where a value reference is not a Real, the lengths differ, or (once
    /// initialized) a value is not finite; some values may have been written then, and `get_real` says why.
    #[inline(always)]
    fn get_reals_plainly(&mut self, vr: &[u32], values: &mut [f64]) -> bool {
        self.refresh();
        self.read_outputs(vr, values) || self.get_reals_through_table(vr, values)
    }

    /// Every value reference one of the model's outputs ([`Model::outputs`]), read from there, the lengths equal,
    /// and (once initialized) every value finite. Calls nothing: with up-to-date outputs the hot `fmi2GetReal` is
    /// this alone.
    #[inline(always)]
    fn read_outputs(&self, vr: &[u32], values: &mut [f64]) -> bool {
        if vr.len() != values.len() {
            return false;
        }
        let first = Self::OUTPUTS.0;
        let outputs = self.now.model.outputs();
        let mut finite = true;
        for (&r, out) in vr.iter().zip(values.iter_mut()) {
            match outputs.get(r.wrapping_sub(first) as usize) {
                Some(&value) => {
                    *out = value;
                    finite &= value.is_finite();
                }
                None => return false,
            }
        }
        finite || !self.now.initialized
    }

    /// [`Instance::get_reals_plainly`] where a value reference is not one of the model's outputs: each value read
    /// through the table. Out of line, so that reading outputs calls nothing.
    #[inline(never)]
    fn get_reals_through_table(&self, vr: &[u32], values: &mut [f64]) -> bool {
        if vr.len() != values.len() {
            return false;
        }
        let (getters, model) = (&*self.real_getters, &self.now.model);
        for (&r, out) in vr.iter().zip(values.iter_mut()) {
            match getters.get(r as usize) {
                Some(Some(get)) => *out = get(model),
                _ => return false,
            }
        }
        if !self.now.input_polynomials.is_empty() {
            self.read_back_inputs(vr, values);
        }
        !(self.now.initialized && values.iter().any(|v| !v.is_finite()))
    }

    /// An input is the master's: one that follows a polynomial reads back as the master set it, not as where the
    /// polynomial has taken the model's copy since.
    fn read_back_inputs(&self, vr: &[u32], values: &mut [f64]) {
        for p in &self.now.input_polynomials {
            for (_, out) in vr.iter().zip(values.iter_mut()).filter(|(&r, _)| r == p.vr) {
                *out = p.value;
            }
        }
    }

    /// Whether a step from `t` by `h` is the usual one: a finite, positive `h` from the instance's time (within
    /// `time_tolerance`), ending after it and within the stop time. Otherwise `check_step` says what is wrong, or
    /// lets the step be.
    #[inline(always)]
    fn usual_step(&self, t: f64, h: f64) -> bool {
        let (now, end) = (self.now.time, t + h);
        // With `t` finite (within the tolerance of the instance's time), `end > t` holds exactly where `h` is
        // positive and moves the clock (not for a NaN), and a finite `end` where `h` is finite.
        (t - now).abs() <= time_tolerance(now)
            && end > t
            && end > now
            && end < f64::INFINITY
            && self.now.stop_time.is_none_or(|stop| end <= stop + time_tolerance(stop))
    }

    /// A step from `t` by `h` that passed the checks: the model's, then the instance at `t + h`, or as far as the
    /// model could go if it discarded the step.
    #[inline(always)]
    fn step(&mut self, t: f64, h: f64) -> FmiResult {
        self.now.model.check_inputs()?;
        let fault = match self.advance(t, h) {
            Ok(()) => {
                self.arrive(t + h);
                return Ok(());
            }
            Err(fault) if fault.status == Status::Discard => fault,
            Err(fault) => return Err(fault),
        };
        self.discarded(t, h, fault)
    }

    /// After the model discarded the whole step from `t` by `h` with `fault` (and stayed at `t`, as
    /// [`Model::do_step`] promises), each standard's rule. FMI 2.0 computes what it can of the step
    /// ([`Instance::finish_in_part`]). FMI 3.0, 2.2.4: fmi3Discard means "The call was not successful and the FMU
    /// is in the same state as before the call", and 4.2.1 offers it for a step "if the FMU is in the same state
    /// as before the call, i.e. the output argument values are undefined, but the computation may continue": the
    /// instance stays at `t` in Step Mode, and may step again from there with a smaller step.
    #[cold]
    #[inline(never)]
    fn discarded(&mut self, t: f64, h: f64, fault: Fault) -> FmiResult {
        match self.now.standard {
            Standard::Fmi2 => self.finish_in_part(t, h, fault),
            Standard::Fmi3 => Err(Fault::discard(format!(
                "{}; the step was not taken: the FMU is as it was before the call, at t = {t}, and may step again \
                 from there with a smaller step",
                fault.message
            ))),
        }
    }

    #[inline(always)]
    fn refresh(&mut self) {
        if self.now.dirty {
            self.recalculate();
        }
    }

    /// The outputs brought up to date after inputs changed. Out of line: after a step they are.
    #[inline(never)]
    fn recalculate(&mut self) {
        self.now.model.calculate();
        self.now.dirty = false;
    }

    /// `fmi2SetReal`'s checks of every value, with the message of the first that fails: out of line, since the
    /// usual call passes `set_real`'s one tight pass.
    #[cold]
    #[inline(never)]
    fn check_real_values(&self, vr: &[u32], values: &[f64]) -> FmiResult {
        let _ = self.check_all(vr, values, BaseType::Real, |_, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(format!("{v} is not a finite number"))
            }
        })?;
        Ok(())
    }

    /// The directional derivative (`sensitivity` = J·`seed`, one seed per known) or, `adjoint`, its transpose
    /// (`sensitivity` = Jᵀ·`seed`, one seed per unknown), through the same partial derivatives and checks; `call`
    /// names the function in the messages.
    fn jacobian_product(
        &mut self,
        call: &str,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
        adjoint: bool,
    ) -> FmiResult {
        Self::require(M::INFO.capabilities.provides_directional_derivative, call)?;
        let (seeded, answered) = if adjoint { (unknowns, knowns) } else { (knowns, unknowns) };
        Self::check_lengths(seeded, seed.len())?;
        Self::check_lengths(answered, sensitivity.len())?;
        let (unknown_vars, known_vars) = self.jacobian_rows(unknowns, knowns)?;
        let seeded_vars = if adjoint { &unknown_vars } else { &known_vars };
        if let Some((d, var)) = seed.iter().zip(seeded_vars).find(|(d, _)| !d.is_finite()) {
            return Err(Fault::error(format!("the seed of '{}' is {d}, not a finite number", var.name)));
        }
        let jacobian = self.jacobian(unknowns, knowns, &unknown_vars, &known_vars)?;
        let partial = |u: usize, k: usize| jacobian[u * knowns.len() + k];
        for (i, out) in sensitivity.iter_mut().enumerate() {
            *out = seed.iter().enumerate().fold(0.0, |sum, (j, d)| {
                sum + if adjoint { d * partial(j, i) } else { partial(i, j) * d }
            });
        }
        Ok(())
    }

    /// The partial derivatives of `unknowns` by `knowns`, row by row (0 where the model structure says an unknown
    /// does not depend on a known, in Initialization Mode by its initial dependencies): what the directional
    /// derivative multiplies by its seed and the adjoint derivative by its transposed one.
    fn jacobian(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        unknown_vars: &[&'static Variable<M>],
        known_vars: &[&'static Variable<M>],
    ) -> FmiResult<Vec<f64>> {
        let initializing = self.now.state == State::InitializationMode;
        self.refresh();
        let ctx = self.context();
        let mut jacobian = Vec::with_capacity(unknowns.len() * knowns.len());
        for (&u, var) in unknowns.iter().zip(unknown_vars) {
            let deps = if initializing { var.initial_depends_on } else { var.depends_on };
            for (&k, known) in knowns.iter().zip(known_vars) {
                let depends = Variable::<M>::may_depend_on(deps, known.name);
                jacobian.push(if depends { self.now.model.partial_derivative(&ctx, u, k)? } else { 0.0 });
            }
        }
        Ok(jacobian)
    }

    /// `fmi2DoStep`'s checks of its arguments in order, with the message of the first that fails: out of line,
    /// since the usual step passes `do_step`'s one condition.
    #[cold]
    #[inline(never)]
    fn check_step(&self, t: f64, h: f64) -> FmiResult {
        if !(h.is_finite() && h > 0.0) {
            return Err(Fault::error(format!("communication step size h = {h} must be positive and finite")));
        }
        let now = self.now.time;
        if !t.is_finite() || (t - now).abs() > time_tolerance(now) {
            return Err(Fault::error(format!("communication point t = {t} is not the instance's time {now}")));
        }
        if t + h == t || t + h <= now {
            // The model would integrate over h while the clock stood still, or ran back behind the instance's time
            // (a point before it by more than h): refuse rather than drift.
            return Err(Fault::error(format!(
                "communication step size h = {h} is too small to advance the time t = {t} past the instance's time {now}"
            )));
        }
        if let Some(stop) = self.now.stop_time {
            if t + h > stop + time_tolerance(stop) {
                return Err(Fault::error(format!("a step from t = {t} by h = {h} passes the stop time {stop}")));
            }
        }
        Ok(())
    }

    /// After the model discarded the whole step from `t` by `h` with `fault`: compute what can be computed of it.
    /// FMI 2.0, 4.2.2: fmi2Discard "if the slave computed successfully only a subinterval of the communication
    /// step", fmi2Error if "the communication step could not be carried out at all".
    #[cold]
    #[inline(never)]
    fn finish_in_part(&mut self, t: f64, h: f64, fault: Fault) -> FmiResult {
        let reached = self.longest_prefix(t, h);
        if reached == t {
            return Err(Fault::error(format!(
                "{}; no part of the step could be computed, the instance stays at t = {t}",
                fault.message
            )));
        }
        self.arrive(reached);
        if reached < t + h {
            return Err(Fault::discard(format!(
                "{}; the step was computed until t = {reached} only (fmi2LastSuccessfulTime), the state there is kept",
                fault.message
            )));
        }
        Ok(())
    }

    /// Check every value of a set call before any is written, so that a refused call changes nothing.
    fn check_all<'v, T: Copy>(
        &self,
        vr: &'v [u32],
        values: &[T],
        ty: BaseType,
        check: impl Fn(&Variable<M>, T) -> Result<(), String>,
    ) -> FmiResult<impl Iterator<Item = &'static Variable<M>> + 'v> {
        Self::check_lengths(vr, values.len())?;
        for (&r, &value) in vr.iter().zip(values) {
            let var = self.variable(r, ty)?;
            self.check_settable(var)?;
            check(var, value).map_err(|why| Fault::error(format!("variable '{}': {why}", var.name)))?;
        }
        // Every reference is known now; handing the rows out again costs no allocation on this hot path.
        let table: &'static [Variable<M>] = M::VARIABLES;
        Ok(vr.iter().map(move |&r| &table[r as usize]))
    }
}

/// After a model discarded a whole step, the instance computes what it can of it in pieces that halve after each
/// failure: at most this many halvings (a resolution of 2⁻²⁰ of the step) …
const PIECE_HALVINGS: u32 = 20;
/// … and at most this many pieces tried, whatever made the model fail.
const PIECE_ATTEMPTS: u32 = 64;

impl<M: Model> Instance<M> {
    /// `fmi2GetString` and `fmi2SetString`: every value reference must be a String variable. No model has one,
    /// so any reference is refused; the message names each wrong one (the first ten), not only the first.
    fn check_strings(&self, vr: &[u32]) -> FmiResult {
        let wrong: Vec<String> =
            vr.iter().filter_map(|&r| self.variable(r, BaseType::String).err()).map(|f| f.message).collect();
        match wrong.len() {
            0 => Ok(()),
            n if n <= 10 => Err(Fault::error(wrong.join("; "))),
            n => Err(Fault::error(format!("{}; and {} more", wrong[..10].join("; "), n - 10))),
        }
    }

    /// The current value of the Real variable `vr` (checked by the caller) in the model.
    fn real_value(&self, vr: u32) -> f64 {
        match M::VARIABLES[vr as usize].value {
            Value::Real { get, .. } => get(&self.now.model),
            _ => f64::NAN,
        }
    }

    /// After `fmi2SetReal` of inputs that follow a polynomial. FMI 2.0, 4.2.1: "Inputs and their derivatives are
    /// set with respect to the beginning of a communication time step", in no prescribed order: a value set at
    /// the point its derivatives were set for joins them; one set at a later point ends the old polynomial, and
    /// the input holds the new value.
    #[inline(never)]
    fn set_polynomial_values(&mut self, vr: &[u32], values: &[f64]) {
        let time = self.now.time;
        for (&r, &value) in vr.iter().zip(values) {
            let polynomials = &mut self.now.input_polynomials;
            if let Some(i) = polynomials.iter().position(|p| p.vr == r) {
                if polynomials[i].from == time {
                    polynomials[i].value = value;
                } else {
                    polynomials.remove(i);
                }
            }
        }
    }

    /// Run the model from `t` by `h`, then move the model's copy of every interpolated input to where its
    /// polynomial is at `t + h`. On `Err` the model is as it was at `t` (what [`Model::do_step`] promises).
    /// Inlined into the step, which is most of its callers' work.
    #[inline(always)]
    fn advance(&mut self, t: f64, h: f64) -> FmiResult {
        let now = &mut self.now;
        let ctx = Context {
            tolerance: now.tolerance,
            start_time: now.start_time,
            time: t,
            logger: &self.logger,
            input_polynomials: &now.input_polynomials,
        };
        now.model.do_step(&ctx, t, h)?;
        if !now.input_polynomials.is_empty() {
            self.move_interpolated_inputs(t + h);
        }
        Ok(())
    }

    /// Move the model's copy of every interpolated input to where its polynomial is at `time`. Out of line: most
    /// masters give no input derivatives.
    #[inline(never)]
    fn move_interpolated_inputs(&mut self, time: f64) {
        let now = &mut self.now;
        for p in &now.input_polynomials {
            if let Value::Real { set: Some(set), .. } = M::VARIABLES[p.vr as usize].value {
                set(&mut now.model, p.value_at(time));
            }
        }
    }

    /// After the model discarded the whole step from `t` by `h`: compute as much of it as can be, in pieces from
    /// `t` that halve after each failure, and return the time reached (`t` if no piece could be computed).
    fn longest_prefix(&mut self, t: f64, h: f64) -> f64 {
        let end = t + h;
        let (mut reached, mut piece, mut halvings, mut attempts) = (t, h / 2.0, 1, 0);
        while reached < end && halvings <= PIECE_HALVINGS && attempts < PIECE_ATTEMPTS {
            attempts += 1;
            let to = if reached + piece >= end { end } else { reached + piece };
            match self.advance(reached, to - reached) {
                Ok(()) => reached = to,
                Err(_) => {
                    piece /= 2.0;
                    halvings += 1;
                }
            }
        }
        reached
    }

    /// The instance is at communication point `time` after a step that computed up to there.
    fn arrive(&mut self, time: f64) {
        self.now.time = time;
        self.now.last_successful_time = time;
        // A step leaves the model's outputs up to date (`Model::do_step`), unless inputs that follow polynomials
        // were moved after it.
        self.now.dirty = !self.now.input_polynomials.is_empty();
    }

    /// The shared body of the `fmi2Get*` calls: bring calculated outputs up to date, then read each value
    /// reference, which must be of type `ty` (`read` only sees rows of that type; its fallback is never used).
    fn read_all<T>(&mut self, vr: &[u32], values: &mut [T], ty: BaseType, read: impl Fn(&Value<M>, &M) -> T) -> FmiResult {
        Self::check_lengths(vr, values.len())?;
        self.refresh();
        for (&r, out) in vr.iter().zip(values.iter_mut()) {
            *out = read(&self.variable(r, ty)?.value, &self.now.model);
        }
        Ok(())
    }
}

impl<M: Model> Component for Instance<M> {
    fn identifier(&self) -> &'static str {
        M::INFO.identifier
    }

    fn interface(&self) -> Interface {
        self.now.interface
    }

    fn state(&self) -> State {
        self.now.state
    }

    fn mode(&self) -> (Standard, Interface, State) {
        (self.now.standard, self.now.interface, self.now.state)
    }

    fn logger(&self) -> &Logger {
        &self.logger
    }

    fn resource_location(&self) -> Option<&str> {
        self.resource_location.as_deref()
    }

    fn standard(&self) -> Standard {
        self.now.standard
    }

    fn time(&self) -> f64 {
        self.now.time
    }

    fn is_enumeration(&self, vr: u32) -> bool {
        M::VARIABLES.get(vr as usize).is_some_and(|v| matches!(v.value, Value::Enumeration { .. }))
    }

    fn number_of_variables(&self) -> usize {
        M::VARIABLES.len()
    }

    fn use_event_mode(&mut self) {
        self.event_mode_used = true;
    }

    fn event_mode_used(&self) -> bool {
        self.event_mode_used
    }

    fn enter_step_mode(&mut self) -> FmiResult {
        self.trace(|| "EnterStepMode()".into());
        self.now.state = State::StepComplete;
        Ok(())
    }

    fn discrete_values(&mut self) -> Vec<i32> {
        self.refresh();
        let model = &self.now.model;
        let discrete = M::VARIABLES.iter().filter(|v| v.variability == Variability::Discrete);
        discrete
            .filter_map(|v| match v.value {
                Value::Integer { get, .. } | Value::Enumeration { get, .. } => Some(get(model)),
                Value::Boolean { get, .. } => Some(get(model) as i32),
                Value::Real { .. } => None,
            })
            .collect()
    }

    fn dependencies(&self, vr: u32, initial: bool) -> Option<Vec<u32>> {
        let table = M::VARIABLES;
        let var = table.get(vr as usize)?;
        let (is_unknown, deps) = if initial {
            (var.is_initial_unknown(table), var.initial_depends_on)
        } else {
            (var.is_step_unknown(), var.depends_on)
        };
        if !is_unknown {
            return None;
        }
        let known = |v: &Variable<M>| if initial { v.is_initial_known() } else { v.is_step_known(table) };
        let rows = table.iter().enumerate().filter(|(_, v)| known(v) && Variable::<M>::may_depend_on(deps, v.name));
        Some(rows.map(|(r, _)| r as u32).collect())
    }

    fn number_of_continuous_states(&self) -> usize {
        number_of_states::<M>()
    }

    fn number_of_event_indicators(&self) -> usize {
        M::EVENT_INDICATORS
    }

    fn set_inputs_or(&mut self, call: &'static SetCall, vr: &[u32], values: &[f64]) -> Status {
        // The usual call calls nothing (no frame to build); the rest is a tail call.
        if self.set_inputs_plainly(call.standard, call.allowed, vr, values) {
            return Status::Ok;
        }
        (call.otherwise)(self, vr, values)
    }

    fn get_outputs_or(&mut self, call: &'static GetCall, vr: &[u32], values: &mut [f64]) -> Status {
        if self.get_outputs_plainly(call.standard, call.allowed, vr, values) {
            return Status::Ok;
        }
        self.get_reals_quietly_or(call, vr, values)
    }

    fn step_plainly(&mut self, standard: Standard, allowed: u32, name: &str, t: f64, h: f64) -> Option<(Status, f64)> {
        // Its own copy of the step: fmi2DoStep's hot call inlines the other.
        let status = self.plain_step::<1>(standard, allowed, name, t, h)?;
        Some((status, self.now.time))
    }

    fn hot_do_step(&mut self, t: f64, h: f64) -> Status {
        let f = Function::DoStep;
        let status = match self.plain_step::<0>(Standard::Fmi2, f.allowed(), f.name(), t, h) {
            Some(status) => status,
            None => attempt_admitted(self, f, move |i| i.do_step(t, h)),
        };
        // Every fmi2DoStep of an instance ends in one stepFinished with the status it returns, so that a master
        // that waits for the callback is never left waiting.
        self.logger.step_finished(status);
        status
    }

    fn fail_call(&mut self, name: &str, stepping: bool, fault: &Fault) -> Status {
        let message = format!("{name}: {}", fault.message);
        self.logger.log(fault.status, LogCategory::for_status(fault.status), &message);
        match fault.status {
            // FMI 3.0 leaves the instance where it was, in Step Mode (`discarded`).
            Status::Discard if stepping && self.now.standard == Standard::Fmi2 => self.now.state = State::StepFailed,
            Status::Error if self.now.state != State::Fatal => self.now.state = State::Error,
            Status::Fatal => self.now.state = State::Fatal,
            _ => {}
        }
        fault.status
    }

    fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> FmiResult {
        self.logger.set_debug_logging(on, categories)
    }

    fn setup_experiment(&mut self, tolerance: Option<f64>, start: f64, stop: Option<f64>) -> FmiResult {
        self.trace(|| format!("fmi2SetupExperiment(tolerance = {tolerance:?}, start = {start}, stop = {stop:?})"));
        if let Some((_, why)) = experiment_error(start, stop) {
            return Err(Fault::error(why));
        }
        self.now.start_time = start;
        self.now.stop_time = stop;
        // FMI 2.0, 2.1.6: "An FMU for Co-Simulation might ignore this argument." A tolerance that cannot be one is
        // ignored, not refused; the call says so with fmi2Warning (logged where the master enabled warnings).
        match tolerance {
            Some(tol) if !(tol.is_finite() && tol > 0.0) => {
                self.now.tolerance = None;
                Err(Fault::warning(format!(
                    "tolerance = {tol} is not a positive finite number: ignored, the FMU keeps its own accuracy"
                )))
            }
            _ => {
                self.now.tolerance = tolerance;
                Ok(())
            }
        }
    }

    fn enter_initialization_mode(&mut self) -> FmiResult {
        self.trace(|| "fmi2EnterInitializationMode()".into());
        self.now.time = self.now.start_time;
        self.now.last_successful_time = self.now.start_time;
        // Input derivatives set before this were set for the first step, which starts at the start time.
        for p in &mut self.now.input_polynomials {
            p.from = self.now.start_time;
        }
        self.now.state = State::InitializationMode;
        self.now.dirty = true;
        Ok(())
    }

    fn exit_initialization_mode(&mut self) -> FmiResult {
        self.trace(|| "fmi2ExitInitializationMode()".into());
        let mut model = self.now.model.clone();
        model.exit_initialization(&self.context())?;
        self.now.model = model;
        // Model Exchange goes on in Event Mode, where the master runs the first event iteration; so does
        // Co-Simulation with event mode (FMI 3.0).
        self.now.state = match self.now.interface {
            Interface::CoSimulation if !self.event_mode_used => State::StepComplete,
            _ => State::EventMode,
        };
        self.now.initialized = true;
        self.now.dirty = true;
        Ok(())
    }

    fn terminate(&mut self) -> FmiResult {
        self.trace(|| "fmi2Terminate()".into());
        self.now.state = State::Terminated;
        Ok(())
    }

    fn reset(&mut self) -> FmiResult {
        self.trace(|| "fmi2Reset()".into());
        self.logger.reset(self.logging_on);
        self.now = Self::fresh(self.now.standard, self.now.interface);
        Ok(())
    }

    fn get_real(&mut self, vr: &[u32], values: &mut [f64]) -> FmiResult {
        if self.get_reals_plainly(vr, values) {
            return Ok(());
        }
        // `read_all`'s loop, which names the wrong reference.
        Self::check_lengths(vr, values.len())?;
        for (&r, out) in vr.iter().zip(values.iter_mut()) {
            match self.real_getters.get(r as usize) {
                Some(Some(get)) => *out = get(&self.now.model),
                _ => return Err(Self::wrong_reference(r, BaseType::Real)),
            }
        }
        self.read_back_inputs(vr, values);
        // Once the parameters have passed their checks a value that is not finite means that the states or inputs
        // set are outside what the model can evaluate (gains of 1e300 on an ordinary state): say so, as
        // fmi2GetDerivatives does (FMI 2.0, 2.1.3: fmi2Discard, "a function is outside of its domain"), rather
        // than hand it out as fmi2OK. (In Initialization Mode parameters may be passing through invalid values.)
        if self.now.initialized {
            if let Some((&r, v)) = vr.iter().zip(values.iter()).find(|(_, v)| !v.is_finite()) {
                return Err(Self::outside_the_domain(r, *v, self.now.time));
            }
        }
        Ok(())
    }

    fn get_integer(&mut self, vr: &[u32], values: &mut [i32]) -> FmiResult {
        self.read_all(vr, values, BaseType::Integer, |value, model| match value {
            Value::Integer { get, .. } | Value::Enumeration { get, .. } => get(model),
            _ => 0,
        })
    }

    fn get_boolean(&mut self, vr: &[u32], values: &mut [i32]) -> FmiResult {
        self.read_all(vr, values, BaseType::Boolean, |value, model| match value {
            Value::Boolean { get, .. } => get(model) as i32,
            _ => 0,
        })
    }

    fn get_string(&mut self, vr: &[u32]) -> FmiResult {
        self.check_strings(vr)
    }

    fn set_real(&mut self, vr: &[u32], values: &[f64]) -> FmiResult {
        self.trace(|| format!("fmi2SetReal(vr = {vr:?}, values = {values:?})"));
        // The usual call passes the tight pass; `check_real_values` finds and names the problem only when there is
        // one (the same checks, `check_all`'s).
        if !self.set_reals_plainly(vr, values) {
            self.check_real_values(vr, values)?;
            self.write_reals(vr, values);
        }
        Ok(())
    }

    fn set_integer(&mut self, vr: &[u32], values: &[i32]) -> FmiResult {
        self.trace(|| format!("fmi2SetInteger(vr = {vr:?}, values = {values:?})"));
        if self.now.state == State::ContinuousTimeMode {
            return self.discrete_in_continuous_time(vr, values, BaseType::Integer, |value, model, v| match value {
                Value::Integer { get, .. } | Value::Enumeration { get, .. } => get(model) == v,
                _ => false,
            });
        }
        let vars = self.check_all(vr, values, BaseType::Integer, |var, v: i32| {
            let range = Self::integer_range(var);
            if range.contains(&v) {
                Ok(())
            } else {
                Err(format!("{v} is out of range [{}, {}]", range.start(), range.end()))
            }
        })?;
        for (var, &value) in vars.zip(values) {
            match var.value {
                Value::Integer { set: Some(set), .. } | Value::Enumeration { set: Some(set), .. } => {
                    set(&mut self.now.model, value)
                }
                _ => {}
            }
        }
        self.now.dirty = true;
        Ok(())
    }

    fn set_boolean(&mut self, vr: &[u32], values: &[i32]) -> FmiResult {
        self.trace(|| format!("fmi2SetBoolean(vr = {vr:?}, values = {values:?})"));
        if self.now.state == State::ContinuousTimeMode {
            return self.discrete_in_continuous_time(vr, values, BaseType::Boolean, |value, model, v| match value {
                Value::Boolean { get, .. } => get(model) == (v != 0),
                _ => false,
            });
        }
        let vars = self.check_all(vr, values, BaseType::Boolean, |_, _: i32| Ok(()))?;
        for (var, &value) in vars.zip(values) {
            if let Value::Boolean { set: Some(set), .. } = var.value {
                set(&mut self.now.model, value != 0);
            }
        }
        self.now.dirty = true;
        Ok(())
    }

    fn set_string(&mut self, vr: &[u32], values: &[&str]) -> FmiResult {
        Self::check_lengths(vr, values.len())?;
        self.check_strings(vr)
    }

    fn get_fmu_state(&mut self) -> FmiResult<Box<dyn Any + Send>> {
        Self::require(M::INFO.capabilities.can_get_and_set_fmu_state, "fmi2GetFMUstate")?;
        Ok(Box::new(self.now.clone()))
    }

    fn set_fmu_state(&mut self, state: &(dyn Any + Send)) -> FmiResult {
        Self::require(M::INFO.capabilities.can_get_and_set_fmu_state, "fmi2SetFMUstate")?;
        let snapshot = self.snapshot(state)?;
        self.same_interface(snapshot)?;
        snapshot.validate(&self.logger)?;
        self.now = snapshot.clone();
        Ok(())
    }

    fn serialize_fmu_state(&mut self, state: &(dyn Any + Send)) -> FmiResult<Vec<u8>> {
        Self::require(M::INFO.capabilities.can_serialize_fmu_state, "serializing an FMU state")?;
        let mut payload = Writer::default();
        self.snapshot(state)?.save(&mut payload)?;
        Ok(serialize::seal(M::INFO.identifier, self.guid, &payload.into_bytes()))
    }

    fn deserialize_fmu_state(&mut self, bytes: &[u8]) -> FmiResult<Box<dyn Any + Send>> {
        Self::require(M::INFO.capabilities.can_serialize_fmu_state, "deserializing an FMU state")?;
        let frame = serialize::open(bytes, M::INFO.identifier, self.guid).map_err(|fault| self.other_standard(bytes, fault))?;
        let mut payload = Reader::new(frame);
        let snapshot = Snapshot::<M>::load(&mut payload, &self.logger, self.now.standard)?;
        payload.finish()?;
        self.same_interface(&snapshot)?;
        snapshot.validate(&self.logger)?;
        Ok(Box::new(snapshot))
    }

    fn get_directional_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> FmiResult {
        self.jacobian_product("fmi2GetDirectionalDerivative", unknowns, knowns, seed, sensitivity, false)
    }

    fn get_adjoint_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> FmiResult {
        self.jacobian_product("fmi3GetAdjointDerivative", unknowns, knowns, seed, sensitivity, true)
    }

    fn set_real_input_derivatives(&mut self, vr: &[u32], order: &[i32], values: &[f64]) -> FmiResult {
        self.trace(|| format!("fmi2SetRealInputDerivatives(vr = {vr:?}, order = {order:?}, values = {values:?})"));
        if !M::INFO.capabilities.can_interpolate_inputs {
            let has_inputs = M::VARIABLES
                .iter()
                .any(|v| v.causality == Causality::Input && v.variability == Variability::Continuous);
            return Err(if has_inputs {
                unsupported("input interpolation (fmi2SetRealInputDerivatives)", M::INFO.identifier)
            } else {
                Fault::error(format!(
                    "{} has no continuous-time Real input whose derivatives could be set (canInterpolateInputs = false)",
                    M::INFO.identifier
                ))
            });
        }
        Self::check_lengths(vr, order.len())?;
        Self::check_lengths(vr, values.len())?;
        for ((&r, &o), &value) in vr.iter().zip(order).zip(values) {
            let var = self.variable(r, BaseType::Real)?;
            Self::derivative_input(var)?;
            // FMI 2.0, 4.2.1: "1 means the first derivative, 0 is not allowed"; no highest order is declared, so
            // every order from 1 up is taken.
            if o < 1 {
                return Err(Fault::error(format!("order {o} for '{}': the orders are 1, 2, 3, …", var.name)));
            }
            finite(value).map_err(|why| Fault::error(format!("derivative {o} of '{}' {why}", var.name)))?;
        }
        let time = self.now.time;
        for ((&r, &o), &value) in vr.iter().zip(order).zip(values) {
            let start = self.real_value(r);
            let polynomials = &mut self.now.input_polynomials;
            let fresh = InputPolynomial { vr: r, from: time, value: start, derivatives: Vec::new() };
            // Derivatives given at a new communication point start a new polynomial from the value the input has
            // there; given again at the same point, they join the ones given before.
            let i = match polynomials.iter().position(|p| p.vr == r) {
                Some(i) if polynomials[i].from == time => i,
                Some(i) => {
                    polynomials[i] = fresh;
                    i
                }
                None => {
                    polynomials.push(fresh);
                    polynomials.len() - 1
                }
            };
            let derivatives = &mut polynomials[i].derivatives;
            match derivatives.binary_search_by_key(&(o as u32), |&(n, _)| n) {
                Ok(k) => derivatives[k].1 = value,
                Err(k) => derivatives.insert(k, (o as u32, value)),
            }
        }
        Ok(())
    }

    fn get_real_output_derivatives(&mut self, vr: &[u32], order: &[i32], values: &mut [f64]) -> FmiResult {
        let max = M::INFO.capabilities.max_output_derivative_order;
        Self::require(max > 0, "output derivatives (fmi2GetRealOutputDerivatives)")?;
        Self::check_lengths(vr, order.len())?;
        Self::check_lengths(vr, values.len())?;
        for (&r, &o) in vr.iter().zip(order) {
            let var = self.variable(r, BaseType::Real)?;
            if var.causality != Causality::Output {
                return Err(Fault::error(format!("'{}' (value reference {r}) is not an output", var.name)));
            }
            if !(1..=max as i32).contains(&o) {
                return Err(Fault::error(format!(
                    "order {o} for '{}': the orders are 1 to maxOutputDerivativeOrder = {max}",
                    var.name
                )));
            }
        }
        self.refresh();
        let ctx = self.context();
        for ((&r, &o), out) in vr.iter().zip(order).zip(values.iter_mut()) {
            *out = self.now.model.output_derivative(&ctx, r, o as u32)?;
        }
        Ok(())
    }

    fn do_step(&mut self, t: f64, h: f64) -> FmiResult {
        self.trace(|| format!("fmi2DoStep(t = {t}, h = {h})"));
        if !self.usual_step(t, h) {
            self.check_step(t, h)?;
        }
        self.step(t, h)
    }

    fn cancel_step(&mut self) -> FmiResult {
        Err(Fault::error("no step is in progress: fmi2DoStep always completes before it returns (canRunAsynchronuously is false)"))
    }

    fn get_status(&mut self, kind: i32) -> FmiResult<Status> {
        Err(unavailable_status(kind, "fmi2Status"))
    }

    fn get_real_status(&mut self, kind: i32) -> FmiResult<f64> {
        match kind {
            LAST_SUCCESSFUL_TIME => Ok(self.now.last_successful_time),
            _ => Err(unavailable_status(kind, "fmi2Real")),
        }
    }

    fn get_integer_status(&mut self, kind: i32) -> FmiResult<i32> {
        Err(unavailable_status(kind, "fmi2Integer"))
    }

    fn get_boolean_status(&mut self, kind: i32) -> FmiResult<bool> {
        match kind {
            // These FMUs never ask the master to end the simulation.
            TERMINATED => Ok(false),
            _ => Err(unavailable_status(kind, "fmi2Boolean")),
        }
    }

    fn get_string_status(&mut self, kind: i32) -> FmiResult {
        Err(unavailable_status(kind, "fmi2String"))
    }

    fn enter_event_mode(&mut self) -> FmiResult {
        self.trace(|| "fmi2EnterEventMode()".into());
        self.refuse_past_the_stop_time("an event")?;
        self.now.state = State::EventMode;
        if !self.now.pending_discrete.is_empty() {
            self.take_pending_discrete();
        }
        Ok(())
    }

    fn new_discrete_states(&mut self) -> FmiResult<EventUpdate> {
        self.trace(|| format!("fmi2NewDiscreteStates() at t = {}", self.now.time));
        let mut model = self.now.model.clone();
        let update = model.update_discrete_states(&self.context())?;
        self.now.model = model;
        self.now.dirty = true;
        Ok(update)
    }

    fn enter_continuous_time_mode(&mut self) -> FmiResult {
        self.trace(|| "fmi2EnterContinuousTimeMode()".into());
        // The integration restarts here: each event indicator is shifted to the side it is on now.
        let mut z = [0.0; 32];
        let z = &mut z[..M::EVENT_INDICATORS];
        self.shifted_indicators(z);
        self.now.state = State::ContinuousTimeMode;
        Ok(())
    }

    fn completed_integrator_step(&mut self) -> FmiResult<(bool, bool)> {
        self.refuse_past_the_stop_time("an integrator step completed")?;
        // The models' own events are time events and zero crossings (the time reached is already recorded by
        // fmi2SetTime); the step event is the one that takes a discrete input the master changed in
        // Continuous-Time Mode (`discrete_in_continuous_time`). No reason to stop.
        Ok((!self.now.pending_discrete.is_empty(), false))
    }

    fn set_time(&mut self, time: f64) -> FmiResult {
        if !time.is_finite() {
            return Err(Fault::error(format!("time = {time} is not a finite number")));
        }
        if time < self.now.start_time - time_tolerance(self.now.start_time) {
            return Err(Fault::error(format!("time = {time} lies before the start time {}", self.now.start_time)));
        }
        // A time past the stop time is taken here: a solver may look ahead past it and interpolate back (fmpy's
        // CVode, which is given no stop time, does). The environment computes past it where it completes a step
        // or enters an event there (`refuse_past_the_stop_time`).
        // In Model Exchange the master's solver moves the clock; the instance has got there.
        self.now.time = time;
        self.now.last_successful_time = time;
        self.now.dirty = true;
        Ok(())
    }

    fn set_continuous_states(&mut self, x: &[f64]) -> FmiResult {
        Self::check_states(x.len())?;
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            let name = model::state_rows::<M>().nth(i).map_or("?", |v| v.name);
            return Err(Fault::error(format!("state {i} ('{name}') = {} is not a finite number", x[i])));
        }
        self.now.model.set_continuous_states(x);
        self.now.dirty = true;
        Ok(())
    }

    fn get_continuous_states(&mut self, x: &mut [f64]) -> FmiResult {
        Self::check_states(x.len())?;
        // In Initialization Mode the states may follow parameters just set (the closed loop's tilt from theta_i).
        self.refresh();
        self.now.model.continuous_states(x);
        // As the derivatives: a state that is not a number (before initialization, of parameters that make no
        // model, which fmi2ExitInitializationMode refuses) is not handed out as fmi2OK.
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            let name = model::state_rows::<M>().nth(i).map_or("?", |v| v.name);
            return Err(Fault::discard(format!(
                "state {i} ('{name}') is {}: the parameters set make no model to take states from",
                x[i]
            )));
        }
        Ok(())
    }

    fn get_derivatives(&mut self, dx: &mut [f64]) -> FmiResult {
        Self::check_states(dx.len())?;
        self.refresh();
        self.now.model.derivatives(&self.context(), dx);
        // FMI 2.0, 2.1.3: fmi2Discard in Model Exchange asks the solver for a smaller step, as when "a function is
        // outside of its domain"; a solver fed an infinite derivative would only carry it into the states.
        if let Some(i) = dx.iter().position(|v| !v.is_finite()) {
            let name = model::state_rows::<M>().nth(i).map_or("?", |v| v.name);
            return Err(Fault::discard(format!(
                "the derivative of state {i} ('{name}') is {} at t = {}: the states are outside what the model can \
                 evaluate",
                dx[i], self.now.time
            )));
        }
        Ok(())
    }

    fn get_event_indicators(&mut self, z: &mut [f64]) -> FmiResult {
        if z.len() != M::EVENT_INDICATORS {
            return Err(Fault::error(format!(
                "ni = {} but {} has {} event indicators (numberOfEventIndicators)",
                z.len(),
                M::INFO.identifier,
                M::EVENT_INDICATORS
            )));
        }
        self.shifted_indicators(z);
        if let Some(i) = z.iter().position(|v| !v.is_finite()) {
            return Err(Fault::discard(format!(
                "event indicator {i} is {} at t = {}: the states are outside what the model can evaluate",
                z[i], self.now.time
            )));
        }
        Ok(())
    }

    fn get_nominals_of_continuous_states(&mut self, nominals: &mut [f64]) -> FmiResult {
        Self::check_states(nominals.len())?;
        // The states are of order one in SI units (metres, metres per second, radians): no scaling helps.
        nominals.fill(1.0);
        Ok(())
    }
}

/// The answer to a status query the instance cannot give. The standard: "If a status is required which cannot be
/// retrieved by the slave it returns fmi2Discard"; a kind that is not an `fmi2StatusKind` at all is an error.
fn unavailable_status(kind: i32, ty: &str) -> Fault {
    let why = match kind {
        DO_STEP_STATUS | PENDING_STATUS => "no asynchronous step is pending (fmi2DoStep never returns fmi2Pending)",
        LAST_SUCCESSFUL_TIME => "fmi2LastSuccessfulTime is an fmi2Real (ask fmi2GetRealStatus)",
        TERMINATED => "fmi2Terminated is an fmi2Boolean (ask fmi2GetBooleanStatus)",
        _ => return Fault::error(format!("{kind} is not an fmi2StatusKind (0 to 3)")),
    };
    Fault::discard(format!("no {ty} status of kind {}: {why}", status_kind_name(kind)))
}

fn status_kind_name(kind: i32) -> &'static str {
    match kind {
        DO_STEP_STATUS => "fmi2DoStepStatus",
        PENDING_STATUS => "fmi2PendingStatus",
        LAST_SUCCESSFUL_TIME => "fmi2LastSuccessfulTime",
        _ => "fmi2Terminated",
    }
}
