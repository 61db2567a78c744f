//! Model Exchange: Event Mode and Continuous-Time Mode, the event iteration, the continuous states and their
//! derivatives, the event indicators (shifted away from zero at each restart), and the discrete inputs a master
//! sets between events.

use super::super::model::{self, number_of_states, EventUpdate, Model};
use super::super::state::{Standard, State};
use super::super::status::{Fault, FmiResult};
use super::super::variables::{BaseType, Causality, Value, Variable};
use super::{time_tolerance, Instance};


/// How far the event indicators are shifted from zero, to the side they were on at the last restart (see
/// `Snapshot::indicator_sides`): small beside the indicators' scale (of order one: radians, newton-metres) and
/// beside any solver's tolerance on the time of a crossing, which it moves by this over the indicator's rate.
pub const INDICATOR_SHIFT: f64 = 1e-9;

/// Whether a master must call `fmi2CompletedIntegratorStep` / `fmi3CompletedIntegratorStep` after each completed
/// integrator step: the call refuses an integration past the stop time (FMI 2.0, 2.1.6; FMI 3.0, 2.3.2) in every
/// model, and asks for the event that takes a discrete input set in Continuous-Time Mode in a model that has one
/// (the plant's `hold`, [`Instance::discrete_in_continuous_time`]). FMI 3.0, 3.4, of `needsCompletedIntegratorStep`:
/// "If `false` and the function is called anyway, it has no effect", which this call does not meet. FMI 2.0's
/// `completedIntegratorStepNotNeeded` is the negation; both descriptions and the documentation page take it from here.
pub const COMPLETED_INTEGRATOR_STEP_NEEDED: bool = true;

/// The calls of Model Exchange (of both standards).
pub trait Events {
    fn number_of_continuous_states(&self) -> usize;
    fn number_of_event_indicators(&self) -> usize;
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
    /// `fmi2SetInteger`/`fmi2SetBoolean` (and FMI 3.0's) in Continuous-Time Mode, where the standards' tables set
    /// no discrete input: "All discrete-time variables are fixed during this phase" (FMI 3.0, 3.2). Two masters
    /// set them anyway:
    ///
    /// - fmpy's CVode sets every input at every evaluation, also past an input's step while it closes in on it,
    ///   and sets it again in the Event Mode that follows: a value equal to the one in force changes nothing and
    ///   is taken, in both standards;
    /// - the FMU Compliance Checker sets a Boolean input from its input file at every step of its Euler loop,
    ///   between events; and fmpy's CVode, past an input's step while it closes in on it, sets the new value.
    ///   FMI 2.0 leaves such a call undefined ("The behavior of an FMU is undefined for such a calling sequence",
    ///   3.2.3). FMI 3.0 says that a call its state machine does not allow "must return fmi3Error" (2.2.4), and
    ///   fmpy's FMI 3.0 Model Exchange run would then fail at the rider's release. In both standards this FMU
    ///   takes the new value as set at the event that follows, and asks for that event at once (`enterEventMode`
    ///   of `fmi2CompletedIntegratorStep` / `fmi3CompletedIntegratorStep`), with a warning saying so: the value
    ///   is kept frozen until then, so the derivatives the solver sees stay those of the value in force, and the
    ///   result is the one of the value set at that event. A documented leniency (docs/fmi3.md), for fmpy.
    pub(super) fn discrete_in_continuous_time(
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
                var.check_settable(self.now.state, self.now.standard, M::VARIABLES).map_err(Fault::error)?;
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
        for (&r, &v) in vr.iter().zip(values) {
            let var = &M::VARIABLES[r as usize];
            let v = if ty == BaseType::Boolean { (v != 0) as i32 } else { v };
            let pending = &mut self.now.pending_discrete;
            pending.retain(|(p, _)| *p != r);
            if !same(&var.value, &self.now.model, v) {
                pending.push((r, v));
            }
        }
        let (standard, fmi) = (self.now.standard.name(), self.now.standard.prefix());
        Err(Fault::warning(format!(
            "the new value of '{name}' takes effect at the next event, which {fmi}CompletedIntegratorStep asks for \
             at once (enterEventMode = {fmi}True): {standard} sets a discrete input in Event Mode, and this FMU \
             takes one set in Continuous-Time Mode as set at the event that follows (until then the value in force \
             stays)"
        )))
    }

    /// Whether `var` is a discrete input (an Integer, enumeration or Boolean input), which
    /// [`Instance::discrete_in_continuous_time`] may keep until the next event.
    pub(super) fn discrete_input(var: &Variable<M>) -> FmiResult {
        if var.causality == Causality::Input && var.base_type() != BaseType::Real {
            Ok(())
        } else {
            Err(Fault::error(format!("'{}' is not a discrete input", var.name)))
        }
    }

    /// The discrete inputs the master changed in Continuous-Time Mode, set now that the event has begun.
    pub(super) fn take_pending_discrete(&mut self) {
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
    pub(super) fn shifted_indicators(&mut self, z: &mut [f64]) {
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
    pub(super) fn sides_of(z: &[f64]) -> u32 {
        z.iter().enumerate().fold(0, |bits, (j, &zj)| bits | ((zj >= 0.0) as u32) << j)
    }

    /// FMI 2.0, 2.1.6 (FMI 3.0, 2.3.2 alike): "if the environment tries to compute past stopTime the FMU has to
    /// return fmi2Error". In Model Exchange the environment computes where an integrator step completes and where
    /// an event is handled; `fmi2SetTime` alone may be a solver's look-ahead. Within the tolerance of a
    /// communication point, for the master's rounding.
    pub(super) fn refuse_past_the_stop_time(&self, what: &str) -> FmiResult {
        let time = self.now.time;
        match self.now.stop_time.filter(|&stop| time > stop + time_tolerance(stop)) {
            Some(stop) => Err(Fault::error(format!(
                "{what} at t = {time}, past the stop time {stop} given at the start of the experiment: the FMU \
                 computes no further"
            ))),
            None => Ok(()),
        }
    }

    /// The length of a state vector (FMI 2.0's `nx`, FMI 3.0's `nContinuousStates`) must be the model's number of
    /// continuous states.
    pub(super) fn check_states(&self, nx: usize) -> FmiResult {
        let n = number_of_states::<M>();
        let length = match self.now.standard {
            Standard::Fmi2 => "nx",
            Standard::Fmi3 => "nContinuousStates",
        };
        if nx == n {
            Ok(())
        } else {
            Err(Fault::error(format!("{length} = {nx} but {} has {n} continuous states", M::INFO.identifier)))
        }
    }
}

impl<M: Model> Events for Instance<M> {
    fn number_of_continuous_states(&self) -> usize {
        number_of_states::<M>()
    }

    fn number_of_event_indicators(&self) -> usize {
        M::EVENT_INDICATORS
    }

    fn enter_event_mode(&mut self) -> FmiResult {
        self.trace(|| "EnterEventMode()".into());
        self.refuse_past_the_stop_time("an event")?;
        self.now.state = State::EventMode;
        if !self.now.pending_discrete.is_empty() {
            self.take_pending_discrete();
        }
        Ok(())
    }

    fn new_discrete_states(&mut self) -> FmiResult<EventUpdate> {
        self.trace(|| format!("NewDiscreteStates() at t = {}", self.now.time));
        let mut model = self.now.model.clone();
        let update = model.update_discrete_states(&self.context())?;
        self.now.model = model;
        self.now.dirty = true;
        Ok(update)
    }

    fn enter_continuous_time_mode(&mut self) -> FmiResult {
        self.trace(|| "EnterContinuousTimeMode()".into());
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
        self.check_states(x.len())?;
        if let Some(i) = x.iter().position(|v| !v.is_finite()) {
            let name = model::state_rows::<M>().nth(i).map_or("?", |v| v.name);
            return Err(Fault::error(format!("state {i} ('{name}') = {} is not a finite number", x[i])));
        }
        self.now.model.set_continuous_states(x);
        self.now.dirty = true;
        Ok(())
    }

    fn get_continuous_states(&mut self, x: &mut [f64]) -> FmiResult {
        self.check_states(x.len())?;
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
        self.check_states(dx.len())?;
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
            // Each standard's name of the length and of what declares the number.
            let (length, declared) = match self.now.standard {
                Standard::Fmi2 => ("ni", "numberOfEventIndicators"),
                Standard::Fmi3 => ("nEventIndicators", "the <EventIndicator> elements of <ModelStructure>"),
            };
            return Err(Fault::error(format!(
                "{length} = {} but {} has {} event indicators ({declared})",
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
        self.check_states(nominals.len())?;
        // The states are of order one in SI units (metres, metres per second, radians): no scaling helps.
        nominals.fill(1.0);
        Ok(())
    }
}
