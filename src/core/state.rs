//! The life of an FMU instance, whatever the standard it was made through: the two interfaces, the states an
//! instance can be in (instantiated, initializing, stepping, events, continuous time, terminated, error), the
//! standard that made it, and the form of each standard's state table (one allowed-state mask per function,
//! [`functions!`]), which each front fills in with its own functions.

/// The FMI standard an instance was made through (`fmi2Instantiate` or one of the `fmi3Instantiate*`): the same
/// core serves both, and the standard decides which functions may call it and where an FMU state may go.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Standard {
    Fmi2,
    Fmi3,
}

impl Standard {
    pub fn name(self) -> &'static str {
        match self {
            Standard::Fmi2 => "FMI 2.0",
            Standard::Fmi3 => "FMI 3.0",
        }
    }

    /// What the standard's C names begin with (`fmi2`, `fmi3`), for messages that name its functions.
    pub fn prefix(self) -> &'static str {
        match self {
            Standard::Fmi2 => "fmi2",
            Standard::Fmi3 => "fmi3",
        }
    }
}

/// The two interfaces an instance can have (Scheduled Execution is declared by no FMU of this crate), chosen when
/// it is made (`fmuType` of `fmi2Instantiate`, the `fmi3Instantiate*` function called).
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

/// The states of an instance, named as FMI 2.0 names them (each front names them as its standard does).
/// Co-Simulation (FMI 2.0, section 4.2.4) has `StepComplete` and `StepFailed` (`StepInProgress` and `StepCanceled`
/// are never entered: these FMUs step synchronously); Model Exchange (section 3.2.3) has `EventMode` and
/// `ContinuousTimeMode` (FMI 3.0's Co-Simulation with `eventModeUsed` has an Event Mode too); the others are
/// common. The discriminants are bits, so that a state table holds one mask per function.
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

    /// The name `standard` gives this state, for messages: FMI 2.0's are the names above; FMI 3.0 speaks of modes
    /// (its Co-Simulation's `StepComplete` is Step Mode, section 4.2).
    pub fn name_in(self, standard: Standard) -> &'static str {
        if standard == Standard::Fmi2 {
            return self.name();
        }
        match self {
            State::Instantiated => "Instantiated",
            State::InitializationMode => "Initialization Mode",
            State::StepComplete => "Step Mode",
            State::StepFailed => "Step Mode after a discarded step (only reading, restoring and terminating are left)",
            State::EventMode => "Event Mode",
            State::ContinuousTimeMode => "Continuous-Time Mode",
            State::Terminated => "Terminated",
            State::Error => "the error state (after fmi3Error)",
            State::Fatal => "the fatal state (after fmi3Fatal)",
        }
    }
}

/// The states as bits, for the fronts' state tables.
pub mod bits {
    use super::State;

    pub const INSTANTIATED: u32 = State::Instantiated as u32;
    pub const INIT: u32 = State::InitializationMode as u32;
    pub const STEP_COMPLETE: u32 = State::StepComplete as u32;
    pub const STEP_FAILED: u32 = State::StepFailed as u32;
    pub const TERMINATED: u32 = State::Terminated as u32;
    pub const ERROR: u32 = State::Error as u32;
    pub const FATAL: u32 = State::Fatal as u32;
    pub const EVENT: u32 = State::EventMode as u32;
    pub const CONTINUOUS: u32 = State::ContinuousTimeMode as u32;
    pub const ANY_BUT_FATAL: u32 = INSTANTIATED | INIT | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR | EVENT | CONTINUOUS;
    /// Where Model Exchange's state vectors can be read (also in Initialization Mode and after the end).
    pub const ME_READABLE: u32 = INIT | EVENT | CONTINUOUS | TERMINATED | ERROR;
    /// A function of a mode or a feature these FMUs never have: allowed in no state.
    pub const NEVER: u32 = 0;
}

/// A standard's table: one row per function, its C name, the interface it belongs to (a `Scope` of the module
/// that expands it) and the mask of the states it is allowed in. Each front expands it once, in its own `state` module.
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

