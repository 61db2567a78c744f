//! Status codes and the error type every fallible operation of the layer returns.

use std::fmt;

/// `fmi2Status`, in the standard's order (the discriminant is the C value). Of the C enum's size, so that an
/// export returns an instance's status as it is (a jump into the instance, with nothing to convert after).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(i32)]
pub enum Status {
    Ok = 0,
    Warning = 1,
    Discard = 2,
    Error = 3,
    Fatal = 4,
    Pending = 5,
}

impl Status {
    /// The name the standard gives the status, for log messages.
    pub fn name(self) -> &'static str {
        match self {
            Status::Ok => "fmi2OK",
            Status::Warning => "fmi2Warning",
            Status::Discard => "fmi2Discard",
            Status::Error => "fmi2Error",
            Status::Fatal => "fmi2Fatal",
            Status::Pending => "fmi2Pending",
        }
    }
}

/// Why a call did not succeed: the status to return and the message to log.
///
/// Inside the crate every FMI operation returns `Result<_, Fault>`; only the C boundary turns it into a status.
#[derive(Clone, Debug, PartialEq)]
pub struct Fault {
    pub status: Status,
    pub message: String,
}

impl Fault {
    pub fn error(message: impl Into<String>) -> Self {
        Fault { status: Status::Error, message: message.into() }
    }

    pub fn warning(message: impl Into<String>) -> Self {
        Fault { status: Status::Warning, message: message.into() }
    }

    pub fn discard(message: impl Into<String>) -> Self {
        Fault { status: Status::Discard, message: message.into() }
    }

    pub fn fatal(message: impl Into<String>) -> Self {
        Fault { status: Status::Fatal, message: message.into() }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.status.name(), self.message)
    }
}

impl std::error::Error for Fault {}

pub type FmiResult<T = ()> = Result<T, Fault>;
