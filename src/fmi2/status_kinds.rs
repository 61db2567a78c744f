//! FMI 2.0's status queries of Co-Simulation (`fmi2GetStatus`, `fmi2GetRealStatus`, ...): the kinds a master may
//! ask for, and the answers these FMUs give (they step synchronously, so only the last successful time and
//! whether the simulation is to end have an answer).

use crate::core::{Component, Fault, FmiResult, Status};

/// `fmi2StatusKind`
pub const DO_STEP_STATUS: i32 = 0;
pub const PENDING_STATUS: i32 = 1;
pub const LAST_SUCCESSFUL_TIME: i32 = 2;
pub const TERMINATED: i32 = 3;

pub fn status(kind: i32) -> FmiResult<Status> {
    Err(unavailable_status(kind, "fmi2Status"))
}

pub fn real_status(i: &dyn Component, kind: i32) -> FmiResult<f64> {
    match kind {
        LAST_SUCCESSFUL_TIME => Ok(i.last_successful_time()),
        _ => Err(unavailable_status(kind, "fmi2Real")),
    }
}

pub fn integer_status(kind: i32) -> FmiResult<i32> {
    Err(unavailable_status(kind, "fmi2Integer"))
}

pub fn boolean_status(kind: i32) -> FmiResult<bool> {
    match kind {
        // These FMUs never ask the master to end the simulation.
        TERMINATED => Ok(false),
        _ => Err(unavailable_status(kind, "fmi2Boolean")),
    }
}

pub fn string_status(kind: i32) -> FmiResult {
    Err(unavailable_status(kind, "fmi2String"))
}

/// The answer to a status query the instance cannot give. The standard: "If a status is required which cannot be
/// retrieved by the slave it returns fmi2Discard"; a kind that is not an `fmi2StatusKind` at all is an error.
fn unavailable_status(kind: i32, ty: &str) -> Fault {
    let why = match kind {
        DO_STEP_STATUS | PENDING_STATUS => "no asynchronous step is pending (fmi2DoStep never returns fmi2Pending)",
        LAST_SUCCESSFUL_TIME => "fmi2LastSuccessfulTime is an fmi2Real (ask fmi2GetRealStatus)",
        TERMINATED => "fmi2Terminated is an fmi2Boolean (ask fmi2GetBooleanStatus)",
        _ => return Fault::error(format!("{kind} is not an fmi2StatusKind (0 to 3)")),
    };
    Fault::discard(format!("no {ty} status of kind {}: {why}", status_kind_name(kind)))
}

fn status_kind_name(kind: i32) -> &'static str {
    match kind {
        DO_STEP_STATUS => "fmi2DoStepStatus",
        PENDING_STATUS => "fmi2PendingStatus",
        LAST_SUCCESSFUL_TIME => "fmi2LastSuccessfulTime",
        _ => "fmi2Terminated",
    }
}
