//! The FMI 2.0 state machines of Co-Simulation and Model Exchange: the states an instance can be in, the functions a
//! master can call, and which function is allowed in which state (the standard's two tables, sections 3.2.3 and
//! 4.2.4, as one bit mask per function over the states of both interfaces, and the interface a function belongs to).

/// The two interfaces of FMI 2.0; an instance has one, chosen by `fmuType` at `fmi2Instantiate`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interface {
    ModelExchange,
    CoSimulation,
}

impl Interface {
    pub fn name(self) -> &'static str {
        match self {
            Interface::ModelExchange => "Model Exchange",
            Interface::CoSimulation => "Co-Simulation",
        }
    }
}

/// The states of an FMI 2.0 instance. Co-Simulation (section 4.2.4) has `StepComplete` and `StepFailed`
/// (`StepInProgress` and `StepCanceled` are never entered: these FMUs step synchronously); Model Exchange (section
/// 3.2.3) has `EventMode` and `ContinuousTimeMode`; the others are common.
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
    /// Model Exchange: discrete states are updated (after `fmi2ExitInitializationMode` and `fmi2EnterEventMode`).
    EventMode = 1 << 7,
    /// Model Exchange: the importer's solver integrates the continuous states.
    ContinuousTimeMode = 1 << 8,
}

impl State {
    /// The states an FMU state can have been taken in (every one but `Fatal`), for reading serialized states.
    pub const RESTORABLE: [State; 8] = [
        State::Instantiated,
        State::InitializationMode,
        State::StepComplete,
        State::StepFailed,
        State::Terminated,
        State::Error,
        State::EventMode,
        State::ContinuousTimeMode,
    ];

    /// Whether an instance of `interface` can be in this state.
    pub fn belongs_to(self, interface: Interface) -> bool {
        match self {
            State::StepComplete | State::StepFailed => interface == Interface::CoSimulation,
            State::EventMode | State::ContinuousTimeMode => interface == Interface::ModelExchange,
            _ => true,
        }
    }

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
            State::EventMode => "EventMode",
            State::ContinuousTimeMode => "ContinuousTimeMode",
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
const EVENT: u32 = State::EventMode as u32;
const CONTINUOUS: u32 = State::ContinuousTimeMode as u32;
const ANY_BUT_FATAL: u32 = INSTANTIATED | INIT | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR | EVENT | CONTINUOUS;
/// Where values can be read: from Initialization Mode on, in both interfaces (in Error for debugging only).
const READABLE: u32 = INIT | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR | EVENT | CONTINUOUS;
/// Where Model Exchange's state vectors can be read (its table: also in Initialization Mode and after the end).
const ME_READABLE: u32 = INIT | EVENT | CONTINUOUS | TERMINATED | ERROR;
/// The standard allows the status queries in stepComplete, stepInProgress, stepFailed and terminated (not in
/// error): after a failed step the master asks where it failed.
const STATUS: u32 = STEP_COMPLETE | STEP_FAILED | TERMINATED;
/// fmi2CancelStep is only allowed in stepInProgress, which these FMUs never enter: never allowed.
const NEVER: u32 = 0;

/// Which interface a function belongs to: both, or only one (the standard's tables mark those of one only).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scope {
    Common,
    Only(Interface),
}

const CS: Scope = Scope::Only(Interface::CoSimulation);
const ME: Scope = Scope::Only(Interface::ModelExchange);

/// A standard's table: one row per function, its C name, the interface it belongs to (a `Scope` of the module
/// that expands it) and the mask of the states it is allowed in. FMI 2.0's is below, FMI 3.0's in `fmi3::state`.
macro_rules! functions {
    ($($variant:ident = $name:literal, $scope:expr, $mask:expr;)*) => {
        /// Every function of the standard an instance can be asked to run (the instantiate functions excepted: no
        /// instance yet).
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum Function { $($variant),* }

        impl Function {
            /// Every function, in the standard's order.
            pub const ALL: &'static [Function] = &[$(Function::$variant),*];

            /// The C name of the function, for log messages.
            pub const fn name(self) -> &'static str {
                match self { $(Function::$variant => $name),* }
            }

            /// The interface the function belongs to.
            pub fn scope(self) -> Scope {
                match self { $(Function::$variant => $scope),* }
            }

            /// The states in which the standard allows the call, as a mask of `State` bits.
            pub(crate) const fn allowed(self) -> u32 {
                match self { $(Function::$variant => $mask),* }
            }
        }
    };
}

pub(crate) use functions;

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
