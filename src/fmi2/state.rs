//! The FMI 2.0 state machines of Co-Simulation and Model Exchange: the functions a master can call and which
//! function is allowed in which state (the standard's two tables, sections 3.2.3 and 4.2.4, as one bit mask per
//! function over the core's states of both interfaces, and the interface a function belongs to), and the admission
//! of a call by it.

use crate::core::instance::call::attempt;
use crate::core::state::bits::*;
use crate::core::state::{functions, Interface, Standard, State};
use crate::core::{Component, Fault, FmiResult, Status};

/// Where values can be read: from Initialization Mode on, in both interfaces (in Error for debugging only).
const READABLE: u32 = INIT | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR | EVENT | CONTINUOUS;
/// The standard allows the status queries in stepComplete, stepInProgress, stepFailed and terminated (not in
/// error): after a failed step the master asks where it failed.
const STATUS: u32 = STEP_COMPLETE | STEP_FAILED | TERMINATED;

/// Which interface a function belongs to: both, or only one (the standard's tables mark those of one only).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    Common,
    Only(Interface),
}

const CS: Scope = Scope::Only(Interface::CoSimulation);
const ME: Scope = Scope::Only(Interface::ModelExchange);

// Common functions carry the states of both tables; a state of one interface never occurs in an instance of the
// other, so one mask serves both.
functions! {
    SetDebugLogging = "fmi2SetDebugLogging", Scope::Common, ANY_BUT_FATAL;
    FreeInstance = "fmi2FreeInstance", Scope::Common, ANY_BUT_FATAL | FATAL;
    SetupExperiment = "fmi2SetupExperiment", Scope::Common, INSTANTIATED;
    EnterInitializationMode = "fmi2EnterInitializationMode", Scope::Common, INSTANTIATED;
    ExitInitializationMode = "fmi2ExitInitializationMode", Scope::Common, INIT;
    Terminate = "fmi2Terminate", Scope::Common, STEP_COMPLETE | STEP_FAILED | EVENT | CONTINUOUS;
    Reset = "fmi2Reset", Scope::Common, ANY_BUT_FATAL;
    GetReal = "fmi2GetReal", Scope::Common, READABLE;
    GetInteger = "fmi2GetInteger", Scope::Common, READABLE;
    GetBoolean = "fmi2GetBoolean", Scope::Common, READABLE;
    GetString = "fmi2GetString", Scope::Common, READABLE;
    // Which variable may be set in which of these states is the variable's own rule (`Variable::check_settable`).
    SetReal = "fmi2SetReal", Scope::Common, INSTANTIATED | INIT | STEP_COMPLETE | EVENT | CONTINUOUS;
    // In Continuous-Time Mode a leniency for masters that set discrete inputs there: a value equal to the one in
    // force is taken, a changed one waits for the next event (`Instance::discrete_in_continuous_time`).
    SetInteger = "fmi2SetInteger", Scope::Common, INSTANTIATED | INIT | STEP_COMPLETE | EVENT | CONTINUOUS;
    SetBoolean = "fmi2SetBoolean", Scope::Common, INSTANTIATED | INIT | STEP_COMPLETE | EVENT | CONTINUOUS;
    SetString = "fmi2SetString", Scope::Common, INSTANTIATED | INIT | STEP_COMPLETE | EVENT;
    GetFmuState = "fmi2GetFMUstate", Scope::Common, ANY_BUT_FATAL;
    SetFmuState = "fmi2SetFMUstate", Scope::Common, ANY_BUT_FATAL;
    FreeFmuState = "fmi2FreeFMUstate", Scope::Common, ANY_BUT_FATAL;
    SerializedFmuStateSize = "fmi2SerializedFMUstateSize", Scope::Common, ANY_BUT_FATAL;
    SerializeFmuState = "fmi2SerializeFMUstate", Scope::Common, ANY_BUT_FATAL;
    DeSerializeFmuState = "fmi2DeSerializeFMUstate", Scope::Common, ANY_BUT_FATAL;
    GetDirectionalDerivative = "fmi2GetDirectionalDerivative", Scope::Common, READABLE;
    SetRealInputDerivatives = "fmi2SetRealInputDerivatives", CS, INSTANTIATED | INIT | STEP_COMPLETE;
    GetRealOutputDerivatives = "fmi2GetRealOutputDerivatives", CS, STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR;
    DoStep = "fmi2DoStep", CS, STEP_COMPLETE;
    // Only allowed in stepInProgress, which these FMUs never enter.
    CancelStep = "fmi2CancelStep", CS, NEVER;
    GetStatus = "fmi2GetStatus", CS, STATUS;
    GetRealStatus = "fmi2GetRealStatus", CS, STATUS;
    GetIntegerStatus = "fmi2GetIntegerStatus", CS, STATUS;
    GetBooleanStatus = "fmi2GetBooleanStatus", CS, STATUS;
    GetStringStatus = "fmi2GetStringStatus", CS, STATUS;
    EnterEventMode = "fmi2EnterEventMode", ME, EVENT | CONTINUOUS;
    NewDiscreteStates = "fmi2NewDiscreteStates", ME, EVENT;
    EnterContinuousTimeMode = "fmi2EnterContinuousTimeMode", ME, EVENT;
    CompletedIntegratorStep = "fmi2CompletedIntegratorStep", ME, CONTINUOUS;
    // In Event Mode only for a pure discrete-time FMU (condition 8 of the table); these FMUs have continuous time.
    SetTime = "fmi2SetTime", ME, CONTINUOUS;
    SetContinuousStates = "fmi2SetContinuousStates", ME, CONTINUOUS;
    GetEventIndicators = "fmi2GetEventIndicators", ME, ME_READABLE;
    GetContinuousStates = "fmi2GetContinuousStates", ME, ME_READABLE;
    GetDerivatives = "fmi2GetDerivatives", ME, ME_READABLE;
    GetNominalsOfContinuousStates = "fmi2GetNominalsOfContinuousStates", ME, INSTANTIATED | ME_READABLE;
}

impl Function {
    /// Whether an instance of `interface` has this function at all.
    pub fn belongs_to(self, interface: Interface) -> bool {
        match self.scope() {
            Scope::Common => true,
            Scope::Only(only) => only == interface,
        }
    }

    pub fn is_allowed_in(self, state: State) -> bool {
        self.allowed() & state as u32 != 0
    }

    /// Whether the function is allowed in no state these FMUs can be in (fmi2CancelStep).
    pub fn is_never_allowed(self) -> bool {
        self.allowed() == NEVER
    }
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


/// [`attempt`] with FMI 2.0's state-machine check for `f` (`admit`): the path every FMI 2.0 export takes (through
/// `run_call`), and the full path its hot calls fall back to. Out of line: the usual hot call never comes here.
#[cold]
#[inline(never)]
pub fn attempt_admitted(
    instance: &mut dyn Component,
    f: Function,
    body: impl FnOnce(&mut dyn Component) -> FmiResult,
) -> Status {
    attempt(instance, f.name(), f == Function::DoStep, |i| admit(f, i.mode()), body)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_free_instance_is_allowed_after_a_fatal_error() {
        assert!(Function::FreeInstance.is_allowed_in(State::Fatal));
        for f in [Function::Reset, Function::GetReal, Function::DoStep, Function::SetFmuState] {
            assert!(!f.is_allowed_in(State::Fatal), "{}", f.name());
        }
    }

    #[test]
    fn cancel_step_is_never_allowed_and_status_queries_not_after_an_error() {
        let mut all = State::RESTORABLE.into_iter().chain([State::Fatal]);
        assert!(all.all(|s| !Function::CancelStep.is_allowed_in(s)));
        assert!(Function::CancelStep.is_never_allowed());
        for f in [Function::GetStatus, Function::GetRealStatus, Function::GetBooleanStatus] {
            assert!(f.is_allowed_in(State::StepFailed) && f.is_allowed_in(State::Terminated), "{}", f.name());
            assert!(!f.is_allowed_in(State::Error) && !f.is_allowed_in(State::InitializationMode), "{}", f.name());
        }
    }

    #[test]
    fn stepping_needs_a_completed_step() {
        assert!(Function::DoStep.is_allowed_in(State::StepComplete));
        for s in [State::Instantiated, State::InitializationMode, State::StepFailed, State::Terminated, State::Error] {
            assert!(!Function::DoStep.is_allowed_in(s), "{}", s.name());
        }
    }
}
