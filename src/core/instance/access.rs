//! Getting and setting variables through the table: the full paths, which check everything and name what is
//! wrong, and the hot set and get of a stepping master (the usual call writes the model's inputs or reads its
//! outputs with a few comparisons and calls nothing), which fall back to the export's full path.

use std::panic::{catch_unwind, AssertUnwindSafe};

use super::call::{conclude, GetCall, SetCall};
use super::super::logging::LogCategory;
use super::super::model::Model;
use super::super::state::{Standard, State};
use super::super::status::{Fault, FmiResult, Status};
use super::super::variables::{BaseType, Value, Variability, Variable};
use super::{state_index, Instance};

/// Variable access: the typed get and set calls of the table, and the hot calls of both standards.
pub trait Access {
    /// Whether `vr` is an enumeration (an Integer in FMI 2.0, an Int64 in FMI 3.0); false for any other or none.
    fn is_enumeration(&self, vr: u32) -> bool;
    /// The number of rows of the model's variable table (its value references are 0 to this, exclusive).
    fn number_of_variables(&self) -> usize;
    /// The values of every discrete variable that is not a parameter (Integers, enumerations, Booleans), brought
    /// up to date: a step that changes one had an event in it.
    fn discrete_values(&mut self) -> Vec<i32>;

    // Two of the three calls a stepping master makes at every communication point, for the exports of both
    // standards (fmi2SetReal, fmi3SetFloat64; fmi2GetReal, fmi3GetFloat64), each in one virtual call: where the
    // instance was made through the call's standard, the function's state mask has its state and no call is
    // logged, the call's tight pass (the values written to the model's inputs, read from its outputs or through
    // the table); otherwise the export's own full path. A failure is concluded as `conclude` concludes every call.
    fn set_inputs_or(&mut self, call: &'static SetCall, vr: &[u32], values: &[f64]) -> Status;
    fn get_outputs_or(&mut self, call: &'static GetCall, vr: &[u32], values: &mut [f64]) -> Status;

    fn get_real(&mut self, vr: &[u32], values: &mut [f64]) -> FmiResult;
    fn get_integer(&mut self, vr: &[u32], values: &mut [i32]) -> FmiResult;
    /// Booleans as 0 and 1.
    fn get_boolean(&mut self, vr: &[u32], values: &mut [i32]) -> FmiResult;
    fn get_string(&mut self, vr: &[u32]) -> FmiResult;
    fn set_real(&mut self, vr: &[u32], values: &[f64]) -> FmiResult;
    fn set_integer(&mut self, vr: &[u32], values: &[i32]) -> FmiResult;
    /// Booleans as integers: any value but 0 is true.
    fn set_boolean(&mut self, vr: &[u32], values: &[i32]) -> FmiResult;
    fn set_string(&mut self, vr: &[u32], values: &[&str]) -> FmiResult;
}

impl<M: Model> Instance<M> {
    #[cold]
    #[inline(never)]
    pub(super) fn outside_the_domain(vr: u32, value: f64, time: f64) -> Fault {
        let name = M::VARIABLES.get(vr as usize).map_or("?", |v| v.name);
        Fault::discard(format!(
            "'{name}' (value reference {vr}) is {value} at t = {time}: the states and inputs set are outside what \
             the model can evaluate"
        ))
    }

    /// The usual set of Real values of either standard's set function (fmi2SetReal, fmi3SetFloat64): where
    /// `standard` made the instance, the function's state mask `allowed` (its `Function::allowed`) has the
    /// instance's state, no call is logged and no input follows a polynomial, the values written to the model's
    /// inputs, calling nothing. `false`, with nothing changed, where the call is for the paths that check
    /// everything.
    #[inline(always)]
    pub(super) fn set_inputs_plainly(&mut self, standard: Standard, allowed: u32, vr: &[u32], values: &[f64]) -> bool {
        if self.quiet_in(standard, allowed) && self.now.input_polynomials.is_empty() && self.write_inputs(vr, values) {
            self.now.dirty = true;
            return true;
        }
        false
    }

    /// The usual get of Real values, as [`Instance::set_inputs_plainly`]: outputs that are up to date, read from
    /// the model's outputs; `false` otherwise, with nothing changed but output values.
    #[inline(always)]
    pub(super) fn get_outputs_plainly(&mut self, standard: Standard, allowed: u32, vr: &[u32], values: &mut [f64]) -> bool {
        self.quiet_in(standard, allowed) && !self.now.dirty && self.read_outputs(vr, values)
    }

    /// Whether a function of `standard` allowed in the states of the mask `allowed` may take its tight pass now:
    /// the instance made through `standard`, in one of those states, and no call logging (which the full path
    /// does).
    #[inline(always)]
    pub(super) fn quiet_in(&self, standard: Standard, allowed: u32) -> bool {
        self.now.standard == standard && allowed & self.now.state as u32 != 0 && !self.logger.is_enabled(LogCategory::Calls)
    }

    /// A get where [`Instance::get_outputs_plainly`] declined: with the outputs brought up to date and through the
    /// table (the closed loop keeps no outputs; a master may read after setting inputs), under `catch_unwind`
    /// since the model's code runs, where the call may take a tight pass at all; else the export's full path.
    /// Out of line.
    #[inline(never)]
    pub(super) fn get_reals_quietly_or(&mut self, call: &'static GetCall, vr: &[u32], values: &mut [f64]) -> Status {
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
    pub(super) fn set_reals_plainly(&mut self, vr: &[u32], values: &[f64]) -> bool {
        if !self.write_inputs(vr, values) {
            return false;
        }
        self.wrote_reals(vr, values);
        true
    }

    /// The part of [`Instance::set_reals_plainly`] that calls nothing: the checks, and the values written to the
    /// model's inputs (or, `false`, none written).
    #[inline(always)]
    pub(super) fn write_inputs(&mut self, vr: &[u32], values: &[f64]) -> bool {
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
    pub(super) fn write_reals(&mut self, vr: &[u32], values: &[f64]) {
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
    pub(super) fn wrote_reals(&mut self, vr: &[u32], values: &[f64]) {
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
    pub(super) fn get_reals_plainly(&mut self, vr: &[u32], values: &mut [f64]) -> bool {
        self.refresh();
        self.read_outputs(vr, values) || self.get_reals_through_table(vr, values)
    }

    /// Every value reference one of the model's outputs ([`Model::outputs`]), read from there, the lengths equal,
    /// and (once initialized) every value finite. Calls nothing: with up-to-date outputs the hot `fmi2GetReal` is
    /// this alone.
    #[inline(always)]
    pub(super) fn read_outputs(&self, vr: &[u32], values: &mut [f64]) -> bool {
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
    pub(super) fn get_reals_through_table(&self, vr: &[u32], values: &mut [f64]) -> bool {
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
    pub(super) fn read_back_inputs(&self, vr: &[u32], values: &mut [f64]) {
        for p in &self.now.input_polynomials {
            for (_, out) in vr.iter().zip(values.iter_mut()).filter(|(&r, _)| r == p.vr) {
                *out = p.value;
            }
        }
    }

    /// `fmi2SetReal`'s checks of every value, with the message of the first that fails: out of line, since the
    /// usual call passes `set_real`'s one tight pass.
    #[cold]
    #[inline(never)]
    pub(super) fn check_real_values(&self, vr: &[u32], values: &[f64]) -> FmiResult {
        let _ = self.check_all(vr, values, BaseType::Real, |_, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(format!("{v} is not a finite number"))
            }
        })?;
        Ok(())
    }

    /// Check every value of a set call before any is written, so that a refused call changes nothing.
    pub(super) fn check_all<'v, T: Copy>(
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

    /// `fmi2GetString` and `fmi2SetString`: every value reference must be a String variable. No model has one,
    /// so any reference is refused; the message names each wrong one (the first ten), not only the first.
    pub(super) fn check_strings(&self, vr: &[u32]) -> FmiResult {
        let wrong: Vec<String> =
            vr.iter().filter_map(|&r| self.variable(r, BaseType::String).err()).map(|f| f.message).collect();
        match wrong.len() {
            0 => Ok(()),
            n if n <= 10 => Err(Fault::error(wrong.join("; "))),
            n => Err(Fault::error(format!("{}; and {} more", wrong[..10].join("; "), n - 10))),
        }
    }

    /// The shared body of the `fmi2Get*` calls: bring calculated outputs up to date, then read each value
    /// reference, which must be of type `ty` (`read` only sees rows of that type; its fallback is never used).
    pub(super) fn read_all<T>(&mut self, vr: &[u32], values: &mut [T], ty: BaseType, read: impl Fn(&Value<M>, &M) -> T) -> FmiResult {
        Self::check_lengths(vr, values.len())?;
        self.refresh();
        for (&r, out) in vr.iter().zip(values.iter_mut()) {
            *out = read(&self.variable(r, ty)?.value, &self.now.model);
        }
        Ok(())
    }
}

impl<M: Model> Access for Instance<M> {
    fn is_enumeration(&self, vr: u32) -> bool {
        M::VARIABLES.get(vr as usize).is_some_and(|v| matches!(v.value, Value::Enumeration { .. }))
    }

    fn number_of_variables(&self) -> usize {
        M::VARIABLES.len()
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

    fn get_real(&mut self, vr: &[u32], values: &mut [f64]) -> FmiResult {
        if self.get_reals_plainly(vr, values) {
            return Ok(());
        }
        // `read_all`'s loop, which names the wrong reference.
        Self::check_lengths(vr, values.len())?;
        for (&r, out) in vr.iter().zip(values.iter_mut()) {
            match self.real_getters.get(r as usize) {
                Some(Some(get)) => *out = get(&self.now.model),
                _ => return Err(Self::wrong_reference(r, BaseType::Real, self.now.standard)),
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
        self.trace(|| format!("SetReal(vr = {vr:?}, values = {values:?})"));
        // The usual call passes the tight pass; `check_real_values` finds and names the problem only when there is
        // one (the same checks, `check_all`'s).
        if !self.set_reals_plainly(vr, values) {
            self.check_real_values(vr, values)?;
            self.write_reals(vr, values);
        }
        Ok(())
    }

    fn set_integer(&mut self, vr: &[u32], values: &[i32]) -> FmiResult {
        self.trace(|| format!("SetInteger(vr = {vr:?}, values = {values:?})"));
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
        self.trace(|| format!("SetBoolean(vr = {vr:?}, values = {values:?})"));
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
}
