//! What an instance is (its model, standard, interface, state, time, logger) and its life: the experiment's
//! setup, initialization, the mode after it, termination, reset, and the state a failed call leads to.

use super::super::logging::{LogCategory, Logger};
use super::super::model::Model;
use super::super::state::{Interface, Standard, State};
use super::super::status::{Fault, FmiResult, Status};
use super::snapshot::experiment_error;
use super::call::StepCall;
use super::Instance;

/// The instance's identity and life cycle.
pub trait Lifecycle: Send {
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
    /// The time the last successful step (or Model Exchange's last time set) reached.
    fn last_successful_time(&self) -> f64;
    /// Whether `fmi2ExitInitializationMode` / `fmi3ExitInitializationMode` succeeded since the instance was made
    /// or reset (the state does not tell it in the error state, which an instance reaches before or after).
    fn initialized(&self) -> bool;
    /// The front's hot step ([`super::Stepping::step_or`]), given once, right after instantiation.
    fn use_step_call(&mut self, call: &'static StepCall);
    /// Co-Simulation with Event Mode (FMI 3.0's `eventModeUsed`), chosen once, right after instantiation.
    fn use_event_mode(&mut self);
    fn event_mode_used(&self) -> bool;
    /// Leave Co-Simulation's Event Mode for Step Mode (`fmi3EnterStepMode`).
    fn enter_step_mode(&mut self) -> FmiResult;

    /// Log the failed call `name` (a communication step if `stepping`) and move to the state its status leads
    /// to: a discarded step to `StepFailed` (FMI 2.0), an error to `Error`, a fatal error to `Fatal`; returns the
    /// status.
    fn fail_call(&mut self, name: &str, stepping: bool, fault: &Fault) -> Status;

    fn set_debug_logging(&mut self, on: bool, categories: &[&str]) -> FmiResult;
    fn setup_experiment(&mut self, tolerance: Option<f64>, start: f64, stop: Option<f64>) -> FmiResult;
    fn enter_initialization_mode(&mut self) -> FmiResult;
    fn exit_initialization_mode(&mut self) -> FmiResult;
    fn terminate(&mut self) -> FmiResult;
    fn reset(&mut self) -> FmiResult;
}

impl<M: Model> Lifecycle for Instance<M> {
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

    fn last_successful_time(&self) -> f64 {
        self.now.last_successful_time
    }

    fn initialized(&self) -> bool {
        self.now.initialized
    }

    fn use_step_call(&mut self, call: &'static StepCall) {
        self.step_call = Some(call);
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
        self.trace(|| format!("SetupExperiment(tolerance = {tolerance:?}, start = {start}, stop = {stop:?})"));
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
        self.trace(|| "EnterInitializationMode()".into());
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
        self.trace(|| "ExitInitializationMode()".into());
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
        self.trace(|| "Terminate()".into());
        self.now.state = State::Terminated;
        Ok(())
    }

    fn reset(&mut self) -> FmiResult {
        self.trace(|| "Reset()".into());
        self.logger.reset(self.logging_on);
        self.now = Self::fresh(self.now.standard, self.now.interface);
        Ok(())
    }
}
