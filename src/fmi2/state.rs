//! The FMI 2.0 Co-Simulation state machine: the states an instance can be in, the functions a master can call,
//! and which function is allowed in which state (the standard's table, one bit mask per function).

/// The states of an FMI 2.0 Co-Simulation slave (standard, section 4.2.4). `StepInProgress` and `StepCanceled`
/// are never entered: these FMUs step synchronously.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum State {
    Instantiated = 1 << 0,
    InitializationMode = 1 << 1,
    StepComplete = 1 << 2,
    StepFailed = 1 << 3,
    Terminated = 1 << 4,
    /// After a call returned `fmi2Error`: values can still be read, the instance can be reset, restored from an
    /// FMU state, or freed.
    Error = 1 << 5,
    /// After a call returned `fmi2Fatal`: only `fmi2FreeInstance` is allowed.
    Fatal = 1 << 6,
}

impl State {
    /// The states an FMU state can have been taken in (every one but `Fatal`), for reading serialized states.
    pub const RESTORABLE: [State; 6] = [
        State::Instantiated,
        State::InitializationMode,
        State::StepComplete,
        State::StepFailed,
        State::Terminated,
        State::Error,
    ];

    pub fn from_bits(bits: u32) -> Option<State> {
        State::RESTORABLE.into_iter().find(|&s| s as u32 == bits)
    }

    pub fn name(self) -> &'static str {
        match self {
            State::Instantiated => "Instantiated",
            State::InitializationMode => "InitializationMode",
            State::StepComplete => "StepComplete",
            State::StepFailed => "StepFailed",
            State::Terminated => "Terminated",
            State::Error => "Error",
            State::Fatal => "Fatal",
        }
    }
}

const INSTANTIATED: u32 = State::Instantiated as u32;
const INIT: u32 = State::InitializationMode as u32;
const STEP_COMPLETE: u32 = State::StepComplete as u32;
const STEP_FAILED: u32 = State::StepFailed as u32;
const TERMINATED: u32 = State::Terminated as u32;
const ERROR: u32 = State::Error as u32;
const FATAL: u32 = State::Fatal as u32;
const ANY_BUT_FATAL: u32 = INSTANTIATED | INIT | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR;
const READABLE: u32 = INIT | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR;
/// The standard allows the status queries in stepComplete, stepInProgress, stepFailed and terminated (not in
/// error): after a failed step the master asks where it failed.
const STATUS: u32 = STEP_COMPLETE | STEP_FAILED | TERMINATED;
/// fmi2CancelStep is only allowed in stepInProgress, which these FMUs never enter: never allowed.
const NEVER: u32 = 0;

macro_rules! functions {
    ($($variant:ident = $name:literal, $mask:expr;)*) => {
        /// Every FMI 2.0 function an instance can be asked to run (`fmi2Instantiate` excepted: no instance yet).
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum Function { $($variant),* }

        impl Function {
            /// The C name of the function, for log messages.
            pub fn name(self) -> &'static str {
                match self { $(Function::$variant => $name),* }
            }

            /// The states in which the standard allows the call, as a mask of `State` bits.
            fn allowed(self) -> u32 {
                match self { $(Function::$variant => $mask),* }
            }
        }
    };
}

functions! {
    SetDebugLogging = "fmi2SetDebugLogging", ANY_BUT_FATAL;
    FreeInstance = "fmi2FreeInstance", ANY_BUT_FATAL | FATAL;
    SetupExperiment = "fmi2SetupExperiment", INSTANTIATED;
    EnterInitializationMode = "fmi2EnterInitializationMode", INSTANTIATED;
    ExitInitializationMode = "fmi2ExitInitializationMode", INIT;
    Terminate = "fmi2Terminate", STEP_COMPLETE | STEP_FAILED;
    Reset = "fmi2Reset", ANY_BUT_FATAL;
    GetReal = "fmi2GetReal", READABLE;
    GetInteger = "fmi2GetInteger", READABLE;
    GetBoolean = "fmi2GetBoolean", READABLE;
    GetString = "fmi2GetString", READABLE;
    SetReal = "fmi2SetReal", INSTANTIATED | INIT | STEP_COMPLETE;
    SetInteger = "fmi2SetInteger", INSTANTIATED | INIT | STEP_COMPLETE;
    SetBoolean = "fmi2SetBoolean", INSTANTIATED | INIT | STEP_COMPLETE;
    SetString = "fmi2SetString", INSTANTIATED | INIT | STEP_COMPLETE;
    GetFmuState = "fmi2GetFMUstate", ANY_BUT_FATAL;
    SetFmuState = "fmi2SetFMUstate", ANY_BUT_FATAL;
    FreeFmuState = "fmi2FreeFMUstate", ANY_BUT_FATAL;
    SerializedFmuStateSize = "fmi2SerializedFMUstateSize", ANY_BUT_FATAL;
    SerializeFmuState = "fmi2SerializeFMUstate", ANY_BUT_FATAL;
    DeSerializeFmuState = "fmi2DeSerializeFMUstate", ANY_BUT_FATAL;
    GetDirectionalDerivative = "fmi2GetDirectionalDerivative", READABLE;
    SetRealInputDerivatives = "fmi2SetRealInputDerivatives", INSTANTIATED | INIT | STEP_COMPLETE;
    GetRealOutputDerivatives = "fmi2GetRealOutputDerivatives", STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR;
    DoStep = "fmi2DoStep", STEP_COMPLETE;
    CancelStep = "fmi2CancelStep", NEVER;
    GetStatus = "fmi2GetStatus", STATUS;
    GetRealStatus = "fmi2GetRealStatus", STATUS;
    GetIntegerStatus = "fmi2GetIntegerStatus", STATUS;
    GetBooleanStatus = "fmi2GetBooleanStatus", STATUS;
    GetStringStatus = "fmi2GetStringStatus", STATUS;
}

impl Function {
    pub fn is_allowed_in(self, state: State) -> bool {
        self.allowed() & state as u32 != 0
    }

    /// Whether the function is allowed in no state these FMUs can be in (fmi2CancelStep).
    pub fn is_never_allowed(self) -> bool {
        self.allowed() == NEVER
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
