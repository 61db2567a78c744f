//! The FMI 3.0 state machine of Co-Simulation and Model Exchange (sections 3.2 and 4.2 of the standard, and the
//! common states of section 2.3), in the same one-mask-per-function form as FMI 2.0's table, over the same core
//! states: FMI 3.0's Step Mode is the core's `StepComplete`; a step that returned `fmi3Discard` leaves the instance
//! where it was, in Step Mode (the core's `StepFailed` is FMI 2.0's and never entered through FMI 3.0; its column
//! stays in the masks for an FMU state of an older build). Configuration Mode
//! and Reconfiguration Mode are never entered (these FMUs have no structural parameters), and Scheduled Execution
//! is not declared: their functions are allowed in no state, and each says why.

use crate::core::state::bits::*;
use crate::core::state::{functions, Interface, Standard, State};
use crate::core::{Fault, FmiResult};

/// Which interface a function belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    Common,
    Only(Interface),
    /// Scheduled Execution, which no FMU of this binary declares: no instance ever has these functions.
    ScheduledExecution,
}

const CS: Scope = Scope::Only(Interface::CoSimulation);
const ME: Scope = Scope::Only(Interface::ModelExchange);
const SE: Scope = Scope::ScheduledExecution;

/// FMI 3.0's names for the core's Co-Simulation states.
const STEP: u32 = STEP_COMPLETE;
const STEP_DISCARDED: u32 = STEP_FAILED;
/// Where values can be read: from Initialization Mode on (in the error state for debugging only).
const READABLE: u32 = INIT | EVENT | STEP | STEP_DISCARDED | CONTINUOUS | TERMINATED | ERROR;
/// Where inputs and parameters can be set; which one in which state is the variable's own rule.
const SETTABLE: u32 = INSTANTIATED | INIT | EVENT | STEP | CONTINUOUS;

functions! {
    SetDebugLogging = "fmi3SetDebugLogging", Scope::Common, ANY_BUT_FATAL;
    FreeInstance = "fmi3FreeInstance", Scope::Common, ANY_BUT_FATAL | FATAL;
    EnterInitializationMode = "fmi3EnterInitializationMode", Scope::Common, INSTANTIATED;
    ExitInitializationMode = "fmi3ExitInitializationMode", Scope::Common, INIT;
    // From Continuous-Time Mode in Model Exchange; from Step Mode in Co-Simulation only with eventModeUsed (the
    // export refuses it without, saying so): a Model Exchange instance is never in Step Mode, a Co-Simulation
    // one never in Continuous-Time Mode.
    EnterEventMode = "fmi3EnterEventMode", Scope::Common, CONTINUOUS | STEP;
    Terminate = "fmi3Terminate", Scope::Common, EVENT | STEP | STEP_DISCARDED | CONTINUOUS;
    Reset = "fmi3Reset", Scope::Common, ANY_BUT_FATAL;
    GetFloat32 = "fmi3GetFloat32", Scope::Common, READABLE;
    GetFloat64 = "fmi3GetFloat64", Scope::Common, READABLE;
    GetInt8 = "fmi3GetInt8", Scope::Common, READABLE;
    GetUInt8 = "fmi3GetUInt8", Scope::Common, READABLE;
    GetInt16 = "fmi3GetInt16", Scope::Common, READABLE;
    GetUInt16 = "fmi3GetUInt16", Scope::Common, READABLE;
    GetInt32 = "fmi3GetInt32", Scope::Common, READABLE;
    GetUInt32 = "fmi3GetUInt32", Scope::Common, READABLE;
    GetInt64 = "fmi3GetInt64", Scope::Common, READABLE;
    GetUInt64 = "fmi3GetUInt64", Scope::Common, READABLE;
    GetBoolean = "fmi3GetBoolean", Scope::Common, READABLE;
    GetString = "fmi3GetString", Scope::Common, READABLE;
    GetBinary = "fmi3GetBinary", Scope::Common, READABLE;
    GetClock = "fmi3GetClock", Scope::Common, NEVER;
    SetFloat32 = "fmi3SetFloat32", Scope::Common, SETTABLE;
    SetFloat64 = "fmi3SetFloat64", Scope::Common, SETTABLE;
    SetInt8 = "fmi3SetInt8", Scope::Common, SETTABLE;
    SetUInt8 = "fmi3SetUInt8", Scope::Common, SETTABLE;
    SetInt16 = "fmi3SetInt16", Scope::Common, SETTABLE;
    SetUInt16 = "fmi3SetUInt16", Scope::Common, SETTABLE;
    SetInt32 = "fmi3SetInt32", Scope::Common, SETTABLE;
    SetUInt32 = "fmi3SetUInt32", Scope::Common, SETTABLE;
    SetInt64 = "fmi3SetInt64", Scope::Common, SETTABLE;
    SetUInt64 = "fmi3SetUInt64", Scope::Common, SETTABLE;
    SetBoolean = "fmi3SetBoolean", Scope::Common, SETTABLE;
    SetString = "fmi3SetString", Scope::Common, SETTABLE;
    SetBinary = "fmi3SetBinary", Scope::Common, SETTABLE;
    SetClock = "fmi3SetClock", Scope::Common, NEVER;
    GetNumberOfVariableDependencies = "fmi3GetNumberOfVariableDependencies", Scope::Common, ANY_BUT_FATAL;
    GetVariableDependencies = "fmi3GetVariableDependencies", Scope::Common, ANY_BUT_FATAL;
    GetFmuState = "fmi3GetFMUState", Scope::Common, ANY_BUT_FATAL;
    SetFmuState = "fmi3SetFMUState", Scope::Common, ANY_BUT_FATAL;
    FreeFmuState = "fmi3FreeFMUState", Scope::Common, ANY_BUT_FATAL;
    SerializedFmuStateSize = "fmi3SerializedFMUStateSize", Scope::Common, ANY_BUT_FATAL;
    SerializeFmuState = "fmi3SerializeFMUState", Scope::Common, ANY_BUT_FATAL;
    DeserializeFmuState = "fmi3DeserializeFMUState", Scope::Common, ANY_BUT_FATAL;
    GetDirectionalDerivative = "fmi3GetDirectionalDerivative", Scope::Common, READABLE;
    GetAdjointDerivative = "fmi3GetAdjointDerivative", Scope::Common, READABLE;
    EnterConfigurationMode = "fmi3EnterConfigurationMode", Scope::Common, NEVER;
    ExitConfigurationMode = "fmi3ExitConfigurationMode", Scope::Common, NEVER;
    GetIntervalDecimal = "fmi3GetIntervalDecimal", Scope::Common, NEVER;
    GetIntervalFraction = "fmi3GetIntervalFraction", Scope::Common, NEVER;
    GetShiftDecimal = "fmi3GetShiftDecimal", Scope::Common, NEVER;
    GetShiftFraction = "fmi3GetShiftFraction", Scope::Common, NEVER;
    SetIntervalDecimal = "fmi3SetIntervalDecimal", Scope::Common, NEVER;
    SetIntervalFraction = "fmi3SetIntervalFraction", Scope::Common, NEVER;
    SetShiftDecimal = "fmi3SetShiftDecimal", Scope::Common, NEVER;
    SetShiftFraction = "fmi3SetShiftFraction", Scope::Common, NEVER;
    EvaluateDiscreteStates = "fmi3EvaluateDiscreteStates", Scope::Common, NEVER;
    UpdateDiscreteStates = "fmi3UpdateDiscreteStates", Scope::Common, EVENT;
    EnterContinuousTimeMode = "fmi3EnterContinuousTimeMode", ME, EVENT;
    CompletedIntegratorStep = "fmi3CompletedIntegratorStep", ME, CONTINUOUS;
    SetTime = "fmi3SetTime", ME, CONTINUOUS;
    SetContinuousStates = "fmi3SetContinuousStates", ME, CONTINUOUS;
    GetContinuousStateDerivatives = "fmi3GetContinuousStateDerivatives", ME, ME_READABLE;
    GetEventIndicators = "fmi3GetEventIndicators", ME, ME_READABLE;
    GetContinuousStates = "fmi3GetContinuousStates", ME, ME_READABLE;
    // FMI 3.0 lists it in Initialization Mode and the Initialized super state (2.3.3, 2.3.4), not in Instantiated,
    // where FMI 2.0's table had it.
    GetNominalsOfContinuousStates = "fmi3GetNominalsOfContinuousStates", ME, ME_READABLE;
    GetNumberOfEventIndicators = "fmi3GetNumberOfEventIndicators", ME, ANY_BUT_FATAL;
    GetNumberOfContinuousStates = "fmi3GetNumberOfContinuousStates", ME, ANY_BUT_FATAL;
    // Step Mode is entered from Event Mode with eventModeUsed; without it, fmi3ExitInitializationMode goes there
    // directly and a Co-Simulation instance is never in Event Mode.
    EnterStepMode = "fmi3EnterStepMode", CS, EVENT;
    GetOutputDerivatives = "fmi3GetOutputDerivatives", CS, STEP | STEP_DISCARDED | TERMINATED | ERROR;
    DoStep = "fmi3DoStep", CS, STEP;
    ActivateModelPartition = "fmi3ActivateModelPartition", SE, NEVER;
}

impl Function {
    /// Why a function allowed in no state is never allowed here.
    pub fn never_reason(self) -> &'static str {
        match self {
            Function::EnterConfigurationMode | Function::ExitConfigurationMode => {
                "these FMUs have no structural parameters, so there is no Configuration Mode to enter or leave"
            }
            Function::EvaluateDiscreteStates => {
                "these FMUs have no discrete states to evaluate apart from an event (providesEvaluateDiscreteStates = false)"
            }
            Function::ActivateModelPartition => {
                "a Scheduled Execution function, and these FMUs do not declare Scheduled Execution"
            }
            _ => "these FMUs declare no clocks (no Clock variable, no model partitions)",
        }
    }

    /// Whether an instance of `interface` has this function.
    pub fn belongs_to(self, interface: Interface) -> bool {
        match self.scope() {
            Scope::Common => true,
            Scope::Only(only) => only == interface,
            Scope::ScheduledExecution => false,
        }
    }

    pub fn is_allowed_in(self, state: State) -> bool {
        self.allowed() & state as u32 != 0
    }

    /// Refuse the call unless an instance made through `standard` for `interface`, in `state`, may take it.
    pub fn check(self, standard: Standard, interface: Interface, state: State) -> FmiResult {
        if standard != Standard::Fmi3 {
            return Err(Fault::error(format!(
                "an FMI 3.0 function, and this instance was made through {} (fmi2Instantiate)",
                standard.name()
            )));
        }
        if self.allowed() == NEVER {
            return Err(Fault::error(self.never_reason()));
        }
        if !self.belongs_to(interface) {
            let other = match interface {
                Interface::CoSimulation => Interface::ModelExchange,
                Interface::ModelExchange => Interface::CoSimulation,
            };
            return Err(Fault::error(format!(
                "a {} function, and this instance was made for {} (fmi3Instantiate{})",
                other.name(),
                interface.name(),
                interface.name().replace([' ', '-'], "")
            )));
        }
        if self.is_allowed_in(state) {
            Ok(())
        } else {
            Err(Fault::error(format!("not allowed in {}", state_name(state))))
        }
    }
}

/// The name FMI 3.0 gives a core state.
pub fn state_name(state: State) -> &'static str {
    state.name_in(Standard::Fmi3)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn configuration_clocks_and_scheduled_execution_are_never_allowed_and_say_why() {
        for f in [Function::EnterConfigurationMode, Function::GetClock, Function::ActivateModelPartition] {
            for s in State::RESTORABLE {
                let err = f.check(Standard::Fmi3, Interface::CoSimulation, s).unwrap_err();
                assert_eq!(err.message, f.never_reason(), "{}", f.name());
            }
        }
    }

    #[test]
    fn an_fmi2_instance_is_refused_by_every_fmi3_function() {
        for &f in Function::ALL {
            let err = f.check(Standard::Fmi2, Interface::CoSimulation, State::StepComplete).unwrap_err();
            assert!(err.message.contains("FMI 2.0"), "{}: {}", f.name(), err.message);
        }
    }

    #[test]
    fn stepping_needs_step_mode() {
        let check = |s| Function::DoStep.check(Standard::Fmi3, Interface::CoSimulation, s);
        assert!(check(State::StepComplete).is_ok());
        for s in [State::Instantiated, State::InitializationMode, State::StepFailed, State::Terminated, State::Error] {
            assert!(check(s).is_err(), "{}", state_name(s));
        }
    }
}
