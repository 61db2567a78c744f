//! FMU states: the snapshot of an instance (everything but its logger and resource location), taken, restored,
//! serialized into the core's frame ([`crate::core::serialize`]) and read back; and the checks a snapshot from
//! outside passes as a whole before it is used.

use std::any::Any;

use super::super::logging::Logger;
use super::super::model::{Context, InputPolynomial, Model};
use super::super::serialize::{self, refused, Reader, Writer};
use super::super::state::{Interface, Standard, State};
use super::super::status::{Fault, FmiResult};
use super::super::variables::{BaseType, Value};
use super::{time_tolerance, Instance, Snapshot};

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

/// Taking and restoring FMU states.
pub trait Snapshots {
    fn get_fmu_state(&mut self) -> FmiResult<Box<dyn Any + Send>>;
    fn set_fmu_state(&mut self, state: &(dyn Any + Send)) -> FmiResult;
    fn serialize_fmu_state(&mut self, state: &(dyn Any + Send)) -> FmiResult<Vec<u8>>;
    fn deserialize_fmu_state(&mut self, bytes: &[u8]) -> FmiResult<Box<dyn Any + Send>>;
}

impl<M: Model> Snapshot<M> {
    pub(super) fn context<'a>(&'a self, logger: &'a Logger) -> Context<'a> {
        Context {
            tolerance: self.tolerance,
            start_time: self.start_time,
            time: self.time,
            logger,
            input_polynomials: &self.input_polynomials,
        }
    }

    /// The serialized snapshot: the instance's fields, then the model's.
    pub(super) fn save(&self, out: &mut Writer) -> FmiResult {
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
    pub(super) fn load(input: &mut Reader, logger: &Logger, standard: Standard) -> FmiResult<Self> {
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
    pub(super) fn validate(&self, logger: &Logger) -> FmiResult {
        self.validate_instance()?;
        for var in M::VARIABLES {
            if let Value::Real { get, set: Some(_), .. } = var.value {
                finite(get(&self.model)).map_err(|why| refused(var.name, why))?;
            }
        }
        self.model.validate(&self.context(logger), self.initialized)
    }

    /// The instance's fields, as the calls that set them would have left them.
    pub(super) fn validate_instance(&self) -> FmiResult {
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
            let var = Instance::<M>::variable_of(p.vr, BaseType::Real, self.standard)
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
pub(super) fn finite(value: f64) -> Result<(), String> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(format!("= {value} is not a finite number"))
    }
}

/// The argument of `fmi2SetupExperiment` that is refused, and why; the same for a restored FMU state.
pub(super) fn experiment_error(start: f64, stop: Option<f64>) -> Option<(&'static str, String)> {
    match stop {
        _ if !start.is_finite() => Some(("start_time", format!("startTime = {start} must be finite"))),
        Some(stop) if !(stop.is_finite() && stop >= start) => {
            Some(("stop_time", format!("stopTime = {stop} must be finite and not before startTime = {start}")))
        }
        _ => None,
    }
}

impl<M: Model> Instance<M> {
    /// The fields of the payload of `frame`, a serialized FMU state of this model with `guid`, each at its offset
    /// in `frame`, as deserializing reads them (nothing is checked beyond the frame): what a tool that edits a
    /// state sees, and how the tests alter real states field by field.
    pub fn payload_fields(frame: &[u8], key: &str, standard: Standard) -> FmiResult<Vec<serialize::Field>> {
        let payload = serialize::open(frame, M::INFO.identifier, key)?;
        let header = frame.len() - 4 - payload.len();
        let logger = Logger::new(Box::new(super::super::logging::NoSink), String::new(), false);
        let mut input = Reader::new(payload);
        Snapshot::<M>::load(&mut input, &logger, standard)?;
        let mut fields = input.finish()?;
        for field in &mut fields {
            field.offset += header;
        }
        Ok(fields)
    }

    /// Refuse an FMU state of the other interface: its instance state and the time it stands at mean something
    /// else there.
    pub(super) fn same_interface(&self, snapshot: &Snapshot<M>) -> FmiResult {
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
    pub(super) fn other_standard(&self, bytes: &[u8], fault: Fault) -> Fault {
        let other = match self.now.standard {
            Standard::Fmi2 => Standard::Fmi3,
            Standard::Fmi3 => Standard::Fmi2,
        };
        let key = (self.key_of)(other);
        if serialize::open(bytes, M::INFO.identifier, key).is_ok() {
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

    pub(super) fn snapshot<'s>(&self, state: &'s (dyn Any + Send)) -> FmiResult<&'s Snapshot<M>> {
        state.downcast_ref::<Snapshot<M>>().ok_or_else(|| {
            Fault::error(format!("the FMU state was not made by a {} instance", M::INFO.identifier))
        })
    }
}

impl<M: Model> Snapshots for Instance<M> {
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
        Ok(serialize::seal(M::INFO.identifier, (self.key_of)(self.now.standard), &payload.into_bytes()))
    }

    fn deserialize_fmu_state(&mut self, bytes: &[u8]) -> FmiResult<Box<dyn Any + Send>> {
        Self::require(M::INFO.capabilities.can_serialize_fmu_state, "deserializing an FMU state")?;
        let frame = serialize::open(bytes, M::INFO.identifier, (self.key_of)(self.now.standard)).map_err(|fault| self.other_standard(bytes, fault))?;
        let mut payload = Reader::new(frame);
        let snapshot = Snapshot::<M>::load(&mut payload, &self.logger, self.now.standard)?;
        payload.finish()?;
        self.same_interface(&snapshot)?;
        snapshot.validate(&self.logger)?;
        Ok(Box::new(snapshot))
    }
}
