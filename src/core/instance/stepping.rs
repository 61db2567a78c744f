//! The communication step of Co-Simulation (of both standards): its checks, the usual step inlined into each
//! front's hot call, what each standard does with a step the model discarded, and the input polynomials a master
//! gives with input derivatives, which the model's inputs follow from step to step.

use std::panic::{catch_unwind, AssertUnwindSafe};

use super::call::conclude;
use super::super::state::bits::STEP_COMPLETE;
use super::super::model::{unsupported, Context, InputPolynomial, Model};
use super::super::state::{Interface, Standard};
use super::super::status::{Fault, FmiResult, Status};
use super::super::variables::{BaseType, Causality, Value, Variability, Variable};
use super::snapshot::finite;
use super::{time_tolerance, Instance};


/// After a model discarded a whole step, the instance computes what it can of it in pieces that halve after each
/// failure: at most this many halvings (a resolution of 2⁻²⁰ of the step) …
const PIECE_HALVINGS: u32 = 20;
/// … and at most this many pieces tried, whatever made the model fail.
const PIECE_ATTEMPTS: u32 = 64;

/// Stepping and input derivatives.
pub trait Stepping {
    /// The communication step of the front that made the instance, through the step call it gave
    /// ([`super::Lifecycle::use_step_call`]; the export checks that the instance is its own): the usual step from
    /// Step Mode (`StepComplete`, where both standards allow a step), or the call's full path where the step is
    /// not the usual one; either ends in the logger's report of a finished step (FMI 2.0's `stepFinished`, where
    /// the master gave that callback) with the status returned. One virtual call for the whole step, which carries
    /// nothing but the step.
    fn step_or(&mut self, t: f64, h: f64) -> Status;
    /// The usual communication step of either standard (fmi2DoStep, fmi3DoStep, `name` in messages), with
    /// `standard` and `allowed` as above, for an instance made for Co-Simulation without Event Mode and a step its
    /// checks would pass as they are: the step made and its outcome concluded as every call's is, with the time
    /// the instance is at after it. `None`, with nothing done, where the step is for the full path.
    fn step_plainly(&mut self, standard: Standard, allowed: u32, name: &str, t: f64, h: f64) -> Option<(Status, f64)>;
    /// The communication step from `t` by `h`, every argument checked.
    fn do_step(&mut self, t: f64, h: f64) -> FmiResult;
    /// Input derivatives of the orders `order` for the continuous-time Real inputs `vr`, given at the current
    /// communication point: the inputs follow their polynomials over the steps that follow.
    fn set_real_input_derivatives(&mut self, vr: &[u32], order: &[i32], values: &[f64]) -> FmiResult;
}

impl<M: Model> Instance<M> {
    /// Refuse a variable that has no input derivatives to set: only continuous-time Real inputs have.
    pub(super) fn derivative_input(var: &Variable<M>) -> FmiResult {
        if var.base_type() == BaseType::Real && var.causality == Causality::Input && var.variability == Variability::Continuous {
            Ok(())
        } else {
            Err(Fault::error(format!(
                "'{}' is not a continuous-time Real input: only those have derivatives to set",
                var.name
            )))
        }
    }

    /// [`Stepping::step_plainly`], instantiated once for each caller (`COPY`: [`Stepping::step_or`], which
    /// fmi2DoStep calls, and `step_plainly`, which fmi3DoStep calls), so that each has the step inlined: with one copy for two callers the compiler
    /// makes the step, under `catch_unwind`, a call of its own, with its context in memory.
    #[inline(always)]
    pub(super) fn plain_step<const COPY: u8>(&mut self, standard: Standard, allowed: u32, name: Option<&str>, t: f64, h: f64) -> Option<Status> {
        let usual = self.now.interface == Interface::CoSimulation
            && !self.event_mode_used
            && self.quiet_in(standard, allowed)
            && self.usual_step(t, h);
        if !usual {
            return None;
        }
        let outcome = catch_unwind(AssertUnwindSafe(|| self.step(t, h)));
        Some(match name {
            Some(name) => conclude(self, name, true, outcome),
            // The step call's name is read only where the step failed: the usual step does not carry it.
            None => match outcome {
                Ok(Ok(())) => Status::Ok,
                failed => self.own_step_failed(failed),
            },
        })
    }

    /// A usual step of [`Stepping::step_or`] that failed, concluded under the step call's name. Out of line.
    #[cold]
    #[inline(never)]
    fn own_step_failed(&mut self, outcome: std::thread::Result<FmiResult>) -> Status {
        let name = self.step_call.map_or("DoStep", |call| call.name);
        conclude(self, name, true, outcome)
    }

    /// [`Stepping::step_or`] without a step call to fall back to: no front made the instance for it.
    #[cold]
    #[inline(never)]
    fn no_step_call(&mut self) -> Status {
        let fault = Fault::error("this instance was given no step call by the front that made it");
        conclude(self, "DoStep", true, Ok(Err(fault)))
    }

    /// Whether a step from `t` by `h` is the usual one: a finite, positive `h` from the instance's time (within
    /// `time_tolerance`), ending after it and within the stop time. Otherwise `check_step` says what is wrong, or
    /// lets the step be.
    #[inline(always)]
    pub(super) fn usual_step(&self, t: f64, h: f64) -> bool {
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
    pub(super) fn step(&mut self, t: f64, h: f64) -> FmiResult {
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
    pub(super) fn discarded(&mut self, t: f64, h: f64, fault: Fault) -> FmiResult {
        match self.now.standard {
            Standard::Fmi2 => self.finish_in_part(t, h, fault),
            Standard::Fmi3 => Err(Fault::discard(format!(
                "{}; the step was not taken: the FMU is as it was before the call, at t = {t}, and may step again \
                 from there with a smaller step",
                fault.message
            ))),
        }
    }

    /// `fmi2DoStep`'s checks of its arguments in order, with the message of the first that fails: out of line,
    /// since the usual step passes `do_step`'s one condition.
    #[cold]
    #[inline(never)]
    pub(super) fn check_step(&self, t: f64, h: f64) -> FmiResult {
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
    pub(super) fn finish_in_part(&mut self, t: f64, h: f64, fault: Fault) -> FmiResult {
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

    /// The current value of the Real variable `vr` (checked by the caller) in the model.
    pub(super) fn real_value(&self, vr: u32) -> f64 {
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
    pub(super) fn set_polynomial_values(&mut self, vr: &[u32], values: &[f64]) {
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
    pub(super) fn advance(&mut self, t: f64, h: f64) -> FmiResult {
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
    pub(super) fn move_interpolated_inputs(&mut self, time: f64) {
        let now = &mut self.now;
        for p in &now.input_polynomials {
            if let Value::Real { set: Some(set), .. } = M::VARIABLES[p.vr as usize].value {
                set(&mut now.model, p.value_at(time));
            }
        }
    }

    /// After the model discarded the whole step from `t` by `h`: compute as much of it as can be, in pieces from
    /// `t` that halve after each failure, and return the time reached (`t` if no piece could be computed).
    pub(super) fn longest_prefix(&mut self, t: f64, h: f64) -> f64 {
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
    pub(super) fn arrive(&mut self, time: f64) {
        self.now.time = time;
        self.now.last_successful_time = time;
        // A step leaves the model's outputs up to date (`Model::do_step`), unless inputs that follow polynomials
        // were moved after it.
        self.now.dirty = !self.now.input_polynomials.is_empty();
    }
}

impl<M: Model> Stepping for Instance<M> {
    fn step_plainly(&mut self, standard: Standard, allowed: u32, name: &str, t: f64, h: f64) -> Option<(Status, f64)> {
        // Its own copy of the step: `step_or` inlines the other.
        let status = self.plain_step::<1>(standard, allowed, Some(name), t, h)?;
        Some((status, self.now.time))
    }

    fn step_or(&mut self, t: f64, h: f64) -> Status {
        // The export checked that its front made the instance.
        let status = match self.plain_step::<0>(self.now.standard, STEP_COMPLETE, None, t, h) {
            Some(status) => status,
            None => match self.step_call {
                Some(call) => (call.otherwise)(self, t, h),
                None => self.no_step_call(),
            },
        };
        // Every fmi2DoStep of an instance ends in one stepFinished with the status it returns, so that a master
        // that waits for the callback is never left waiting (a sink without the callback reports nothing).
        self.logger.step_finished(status);
        status
    }

    fn do_step(&mut self, t: f64, h: f64) -> FmiResult {
        self.trace(|| format!("DoStep(t = {t}, h = {h})"));
        if !self.usual_step(t, h) {
            self.check_step(t, h)?;
        }
        self.step(t, h)
    }

    fn set_real_input_derivatives(&mut self, vr: &[u32], order: &[i32], values: &[f64]) -> FmiResult {
        self.trace(|| format!("SetRealInputDerivatives(vr = {vr:?}, order = {order:?}, values = {values:?})"));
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
}
