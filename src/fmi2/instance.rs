//! One FMU instance: the generic half of every FMI call. [`Instance<M>`] enforces the state machine, checks
//! arguments, keeps the time, applies start values and reads and writes the variable table; the model `M` only
//! initializes and steps. [`Component`] is its object-safe face, which the C exports call.

use std::any::Any;

use super::logging::{LogCategory, Logger};
use super::model::{unsupported, Context, InputDerivatives, Model, MAX_INPUT_DERIVATIVE_ORDER};
use super::serialize::{self, Reader, Writer};
use super::state::{Function, State};
use super::status::{Fault, FmiResult, Status};
use super::variables::{BaseType, Causality, Value, Variability, Variable};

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

/// Everything of an instance that an FMU state captures: all but the logger and the resource location.
#[derive(Clone)]
struct Snapshot<M> {
    model: M,
    state: State,
    time: f64,
    last_successful_time: f64,
    start_time: f64,
    stop_time: Option<f64>,
    tolerance: Option<f64>,
    dirty: bool,
    /// What `fmi2SetRealInputDerivatives` set for the next step: at most one entry per input. Setting the input
    /// itself clears its entry (a new value without derivatives is held); a completed step moves the input to the
    /// value its polynomial reached and clears them all, so that each set of derivatives serves one step.
    input_derivatives: Vec<InputDerivatives>,
}

impl<M: Model> Snapshot<M> {
    /// The serialized snapshot: the instance's fields, then the model's.
    fn save(&self, out: &mut Writer) -> FmiResult {
        out.u32(self.state as u32);
        out.f64s(&[self.time, self.last_successful_time, self.start_time]);
        out.option_f64(self.stop_time);
        out.option_f64(self.tolerance);
        out.bool(self.dirty);
        out.u32(self.input_derivatives.len() as u32);
        for d in &self.input_derivatives {
            out.u32(d.vr);
            out.f64s(&d.orders);
        }
        self.model.save(out)
    }

    fn load(input: &mut Reader) -> FmiResult<Self> {
        let bits = input.u32()?;
        let state = State::from_bits(bits)
            .ok_or_else(|| Fault::error(format!("the serialized FMU state has no valid instance state ({bits})")))?;
        let [time, last_successful_time, start_time] = input.f64s()?;
        let stop_time = input.option_f64()?;
        let tolerance = input.option_f64()?;
        let dirty = input.bool()?;
        let count = input.u32()?;
        let mut input_derivatives = Vec::new();
        for _ in 0..count {
            // Read one by one: a count that the bytes cannot back ends in an error, not in a huge allocation.
            input_derivatives.push(InputDerivatives { vr: input.u32()?, orders: input.f64s()? });
        }
        let mut model = M::new();
        model.load(input)?;
        Ok(Snapshot {
            model,
            state,
            time,
            last_successful_time,
            start_time,
            stop_time,
            tolerance,
            dirty,
            input_derivatives,
        })
    }
}

/// An FMU instance of model `M`.
pub struct Instance<M: Model> {
    logger: Logger,
    logging_on: bool,
    resource_location: Option<String>,
    /// The model's GUID, which serialized states carry.
    guid: &'static str,
    now: Snapshot<M>,
}

/// The FMI calls of an instance, whatever its model: what the C exports see.
pub trait Component: Send {
    fn identifier(&self) -> &'static str;
    fn state(&self) -> State;
    fn logger(&self) -> &Logger;
    fn resource_location(&self) -> Option<&str>;

    /// Refuse `f` unless the standard allows it in the current state.
    fn begin(&mut self, f: Function) -> FmiResult {
        if f.is_allowed_in(self.state()) {
            Ok(())
        } else if f.is_never_allowed() {
            Err(Fault::error(
                "only allowed while an asynchronous step is in progress, and these FMUs never run one \
                 (canRunAsynchronuously = false)",
            ))
        } else {
            Err(Fault::error(format!("not allowed in state {}", self.state().name())))
        }
    }

    /// Log a failed call and move to the state the standard prescribes for its status; returns that status.
    fn fail(&mut self, f: Function, fault: &Fault) -> Status;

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
    fn set_real_input_derivatives(&mut self, vr: &[u32], order: &[i32], values: &[f64]) -> FmiResult;
    fn get_real_output_derivatives(&mut self, vr: &[u32], order: &[i32], values: &mut [f64]) -> FmiResult;

    fn do_step(&mut self, t: f64, h: f64) -> FmiResult;
    fn cancel_step(&mut self) -> FmiResult;
    fn get_status(&mut self, kind: i32) -> FmiResult<Status>;
    fn get_real_status(&mut self, kind: i32) -> FmiResult<f64>;
    fn get_integer_status(&mut self, kind: i32) -> FmiResult<i32>;
    fn get_boolean_status(&mut self, kind: i32) -> FmiResult<bool>;
    fn get_string_status(&mut self, kind: i32) -> FmiResult;
}

impl<M: Model> Instance<M> {
    /// `guid` is the model's GUID (the registry works it out once); serialized states carry it.
    pub fn new(logger: Logger, logging_on: bool, resource_location: Option<String>, guid: &'static str) -> Self {
        Instance { logger, logging_on, resource_location, guid, now: Self::fresh() }
    }

    /// The instance as `fmi2Instantiate` leaves it, and `fmi2Reset` again.
    fn fresh() -> Snapshot<M> {
        Snapshot {
            model: Self::model_with_start_values(),
            state: State::Instantiated,
            time: 0.0,
            last_successful_time: 0.0,
            start_time: 0.0,
            stop_time: None,
            tolerance: None,
            dirty: true,
            input_derivatives: Vec::new(),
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

    /// The model, as the instance holds it (read-only: tests and benchmarks look at it).
    pub fn model(&self) -> &M {
        &self.now.model
    }

    pub fn time(&self) -> f64 {
        self.now.time
    }

    fn context(&self) -> Context<'_> {
        Context {
            tolerance: self.now.tolerance,
            start_time: self.now.start_time,
            logger: &self.logger,
            input_derivatives: &self.now.input_derivatives,
        }
    }

    /// Refuse a call whose capability the model does not declare.
    fn require(declared: bool, what: &str) -> FmiResult {
        if declared {
            Ok(())
        } else {
            Err(unsupported(what, M::INFO.identifier))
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
    fn trace(&self, call: impl FnOnce() -> String) {
        if self.logger.is_enabled(LogCategory::Calls) {
            self.logger.log(Status::Ok, LogCategory::Calls, &call());
        }
    }

    fn variable(&self, vr: u32, expected: BaseType) -> FmiResult<&'static Variable<M>> {
        let table: &'static [Variable<M>] = M::VARIABLES;
        let var = table.get(vr as usize).ok_or_else(|| {
            Fault::error(format!(
                "unknown value reference {vr} ({} has value references 0 to {})",
                M::INFO.identifier,
                table.len().saturating_sub(1)
            ))
        })?;
        if var.base_type() != expected {
            return Err(Fault::error(format!(
                "value reference {vr} is the {} variable '{}', not {} {}",
                var.base_type().name(),
                var.name,
                if expected == BaseType::Integer { "an" } else { "a" },
                expected.name()
            )));
        }
        Ok(var)
    }

    fn check_lengths(vr: &[u32], n: usize) -> FmiResult {
        if vr.len() == n {
            Ok(())
        } else {
            Err(Fault::error(format!("{} value references but {n} values", vr.len())))
        }
    }

    fn refresh(&mut self) {
        if self.now.dirty {
            self.now.model.calculate();
            self.now.dirty = false;
        }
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
            var.check_settable(self.now.state).map_err(Fault::error)?;
            check(var, value).map_err(|why| Fault::error(format!("variable '{}': {why}", var.name)))?;
        }
        // Every reference is known now; handing the rows out again costs no allocation on this hot path.
        let table: &'static [Variable<M>] = M::VARIABLES;
        Ok(vr.iter().map(move |&r| &table[r as usize]))
    }
}

impl<M: Model> Instance<M> {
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

    fn state(&self) -> State {
        self.now.state
    }

    fn logger(&self) -> &Logger {
        &self.logger
    }

    fn resource_location(&self) -> Option<&str> {
        self.resource_location.as_deref()
    }

    fn fail(&mut self, f: Function, fault: &Fault) -> Status {
        let message = format!("{}: {}", f.name(), fault.message);
        self.logger.log(fault.status, LogCategory::for_status(fault.status), &message);
        match fault.status {
            Status::Discard if f == Function::DoStep => self.now.state = State::StepFailed,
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
        if let Some(tol) = tolerance {
            if !(tol.is_finite() && tol > 0.0) {
                return Err(Fault::error(format!("tolerance = {tol} must be positive and finite")));
            }
        }
        if !start.is_finite() {
            return Err(Fault::error(format!("startTime = {start} must be finite")));
        }
        if let Some(stop) = stop {
            if !(stop.is_finite() && stop >= start) {
                return Err(Fault::error(format!("stopTime = {stop} must be finite and not before startTime = {start}")));
            }
        }
        self.now.tolerance = tolerance;
        self.now.start_time = start;
        self.now.stop_time = stop;
        Ok(())
    }

    fn enter_initialization_mode(&mut self) -> FmiResult {
        self.trace(|| "fmi2EnterInitializationMode()".into());
        self.now.time = self.now.start_time;
        self.now.last_successful_time = self.now.start_time;
        self.now.state = State::InitializationMode;
        self.now.dirty = true;
        Ok(())
    }

    fn exit_initialization_mode(&mut self) -> FmiResult {
        self.trace(|| "fmi2ExitInitializationMode()".into());
        let mut model = self.now.model.clone();
        model.exit_initialization(&self.context())?;
        self.now.model = model;
        self.now.state = State::StepComplete;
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
        self.now = Self::fresh();
        Ok(())
    }

    fn get_real(&mut self, vr: &[u32], values: &mut [f64]) -> FmiResult {
        self.read_all(vr, values, BaseType::Real, |value, model| match value {
            Value::Real { get, .. } => get(model),
            _ => f64::NAN,
        })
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
        match vr.first() {
            None => Ok(()),
            Some(&r) => self.variable(r, BaseType::String).map(|_| ()),
        }
    }

    fn set_real(&mut self, vr: &[u32], values: &[f64]) -> FmiResult {
        self.trace(|| format!("fmi2SetReal(vr = {vr:?}, values = {values:?})"));
        let vars = self.check_all(vr, values, BaseType::Real, |_, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(format!("{v} is not a finite number"))
            }
        })?;
        for (var, &value) in vars.zip(values) {
            if let Value::Real { set: Some(set), .. } = var.value {
                set(&mut self.now.model, value);
            }
        }
        self.now.input_derivatives.retain(|d| !vr.contains(&d.vr));
        self.now.dirty = true;
        Ok(())
    }

    fn set_integer(&mut self, vr: &[u32], values: &[i32]) -> FmiResult {
        self.trace(|| format!("fmi2SetInteger(vr = {vr:?}, values = {values:?})"));
        let vars = self.check_all(vr, values, BaseType::Integer, |var, v: i32| {
            let (lo, hi) = match var.value {
                Value::Integer { min, max, .. } => (min.unwrap_or(i32::MIN), max.unwrap_or(i32::MAX)),
                Value::Enumeration { type_name, .. } => {
                    let n = M::INFO.types.iter().find(|t| t.name == type_name).map_or(0, |t| t.items.len());
                    (1, n as i32)
                }
                _ => (i32::MIN, i32::MAX),
            };
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(format!("{v} is out of range [{lo}, {hi}]"))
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
        match vr.first() {
            None => Ok(()),
            Some(&r) => self.variable(r, BaseType::String).map(|_| ()),
        }
    }

    fn get_fmu_state(&mut self) -> FmiResult<Box<dyn Any + Send>> {
        Self::require(M::INFO.capabilities.can_get_and_set_fmu_state, "fmi2GetFMUstate")?;
        Ok(Box::new(self.now.clone()))
    }

    fn set_fmu_state(&mut self, state: &(dyn Any + Send)) -> FmiResult {
        Self::require(M::INFO.capabilities.can_get_and_set_fmu_state, "fmi2SetFMUstate")?;
        self.now = self.snapshot(state)?.clone();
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
        let mut payload = Reader::new(serialize::open(bytes, M::INFO.identifier, self.guid)?);
        let snapshot = Snapshot::<M>::load(&mut payload)?;
        payload.finish()?;
        Ok(Box::new(snapshot))
    }

    fn get_directional_derivative(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> FmiResult {
        Self::require(M::INFO.capabilities.provides_directional_derivative, "fmi2GetDirectionalDerivative")?;
        Self::check_lengths(knowns, seed.len())?;
        Self::check_lengths(unknowns, sensitivity.len())?;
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
        for (&k, &dk) in knowns.iter().zip(seed) {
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
            if !dk.is_finite() {
                return Err(Fault::error(format!("the seed of '{}' is {dk}, not a finite number", var.name)));
            }
            known_vars.push(var);
        }
        self.refresh();
        let ctx = self.context();
        for ((&u, var), out) in unknowns.iter().zip(&unknown_vars).zip(sensitivity.iter_mut()) {
            let deps = if initializing { var.initial_depends_on } else { var.depends_on };
            let mut sum = 0.0;
            for ((&k, known), &dk) in knowns.iter().zip(&known_vars).zip(seed) {
                if Variable::<M>::may_depend_on(deps, known.name) {
                    sum += self.now.model.partial_derivative(&ctx, u, k)? * dk;
                }
            }
            *out = sum;
        }
        Ok(())
    }

    fn set_real_input_derivatives(&mut self, vr: &[u32], order: &[i32], values: &[f64]) -> FmiResult {
        self.trace(|| format!("fmi2SetRealInputDerivatives(vr = {vr:?}, order = {order:?}, values = {values:?})"));
        Self::require(M::INFO.capabilities.can_interpolate_inputs, "input interpolation (fmi2SetRealInputDerivatives)")?;
        Self::check_lengths(vr, order.len())?;
        Self::check_lengths(vr, values.len())?;
        for ((&r, &o), &value) in vr.iter().zip(order).zip(values) {
            let var = self.variable(r, BaseType::Real)?;
            if var.causality != Causality::Input || var.variability != Variability::Continuous {
                return Err(Fault::error(format!(
                    "'{}' (value reference {r}) is not a continuous-time Real input: only those have derivatives to set",
                    var.name
                )));
            }
            if !(1..=MAX_INPUT_DERIVATIVE_ORDER as i32).contains(&o) {
                return Err(Fault::error(format!(
                    "order {o} for '{}': the orders are 1 to {MAX_INPUT_DERIVATIVE_ORDER}",
                    var.name
                )));
            }
            if !value.is_finite() {
                return Err(Fault::error(format!("derivative {o} of '{}' = {value} is not a finite number", var.name)));
            }
        }
        for ((&r, &o), &value) in vr.iter().zip(order).zip(values) {
            let entries = &mut self.now.input_derivatives;
            let index = match entries.iter().position(|d| d.vr == r) {
                Some(i) => i,
                None => {
                    entries.push(InputDerivatives { vr: r, orders: [0.0; MAX_INPUT_DERIVATIVE_ORDER] });
                    entries.len() - 1
                }
            };
            entries[index].orders[o as usize - 1] = value;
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
        if !(h.is_finite() && h > 0.0) {
            return Err(Fault::error(format!("communication step size h = {h} must be positive and finite")));
        }
        let now = self.now.time;
        if !t.is_finite() || (t - now).abs() > time_tolerance(now) {
            return Err(Fault::error(format!("communication point t = {t} is not the instance's time {now}")));
        }
        if t + h == t {
            // The model would integrate over h while the clock stood still: refuse rather than drift.
            return Err(Fault::error(format!("communication step size h = {h} is too small to advance the time t = {t}")));
        }
        if let Some(stop) = self.now.stop_time {
            if t + h > stop + time_tolerance(stop) {
                return Err(Fault::error(format!("a step from t = {t} by h = {h} passes the stop time {stop}")));
            }
        }
        self.now.model.check_inputs()?;
        let now = &mut self.now;
        let ctx = Context {
            tolerance: now.tolerance,
            start_time: now.start_time,
            logger: &self.logger,
            input_derivatives: &now.input_derivatives,
        };
        now.model.do_step(&ctx, t, h)?;
        // The interpolated inputs end where their polynomials took them; their derivatives served this step.
        for d in std::mem::take(&mut now.input_derivatives) {
            if let Value::Real { get, set: Some(set), .. } = M::VARIABLES[d.vr as usize].value {
                let [first, second] = d.orders;
                let start = get(&now.model);
                set(&mut now.model, start + h * (first + 0.5 * h * second));
            }
        }
        self.now.time = t + h;
        self.now.last_successful_time = self.now.time;
        self.now.dirty = true;
        Ok(())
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
