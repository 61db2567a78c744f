//! How every call of either front ends: `body` under `catch_unwind` after the front's state-machine check
//! ([`attempt`]), its `Result` concluded into a status ([`conclude`]: a failure logged and the instance moved to
//! the state its status leads to, a panic a fatal internal error), and the statics a front's hot calls hand the
//! instance ([`HotCall`]), with the front's full path to fall back to. Safe Rust: the pointers are
//! [`crate::core::boundary`]'s.

use std::any::Any;
use std::panic::{catch_unwind, AssertUnwindSafe};

use super::super::state::Standard;
use super::super::status::{Fault, FmiResult, Status};
use super::Component;

/// An export's hot set or get, as it tells the instance ([`Access::set_inputs_or`](super::Access::set_inputs_or), [`Access::get_outputs_or`](super::Access::get_outputs_or),
/// [`Stepping::step_plainly`](super::Stepping::step_plainly)):
/// one static per export, so that the call passes one pointer for all of it.
pub struct HotCall<Otherwise: 'static> {
    /// The standard whose function it is: an instance made through the other takes the full path, which refuses.
    pub standard: Standard,
    /// The function's state mask (its `Function::allowed` in the front's state table).
    pub allowed: u32,
    /// The function's C name, for messages.
    pub name: &'static str,
    /// The export's full path, given the instance and the arrays the usual call was given.
    pub otherwise: Otherwise,
}

pub type SetCall = HotCall<fn(&mut dyn Component, &[u32], &[f64]) -> Status>;
pub type GetCall = HotCall<fn(&mut dyn Component, &[u32], &mut [f64]) -> Status>;
/// A front's communication step, as it gives it to the instances it makes
/// ([`Lifecycle::use_step_call`](super::Lifecycle::use_step_call)): the export checks that the instance is its
/// own, the instance checks the rest, so that the hot step passes nothing but the step.
pub struct StepCall {
    /// The function's C name, for messages.
    pub name: &'static str,
    /// The export's full path, given the instance and the step.
    pub otherwise: fn(&mut dyn Component, f64, f64) -> Status,
}

/// The status of a call of either standard from what its body came to under `catch_unwind`: a failure is logged
/// as the call `name` (a communication step if `stepping`) and moves the instance to the state its status leads
/// to; a panic is a fatal internal error.
#[inline(always)]
pub(crate) fn conclude(
    instance: &mut dyn Component,
    name: &str,
    stepping: bool,
    outcome: std::thread::Result<FmiResult>,
) -> Status {
    match outcome {
        Ok(Ok(())) => Status::Ok,
        failed => conclude_failure(instance, name, stepping, failed),
    }
}

/// [`conclude`] where the call failed or panicked. Out of line: the usual call succeeds.
#[cold]
#[inline(never)]
fn conclude_failure(
    instance: &mut dyn Component,
    name: &str,
    stepping: bool,
    outcome: std::thread::Result<FmiResult>,
) -> Status {
    let fault = match outcome {
        Ok(Ok(())) => return Status::Ok,
        Ok(Err(fault)) => fault,
        Err(payload) => Fault::fatal(format!("internal error: {}", panic_text(payload.as_ref()))),
    };
    // Reporting must not unwind either; if it panics too, the status is still returned.
    catch_unwind(AssertUnwindSafe(|| instance.fail_call(name, stepping, &fault))).unwrap_or(Status::Fatal)
}

/// A call of either standard on `instance`: `begin` (the standard's state-machine check), then `body`, under
/// `catch_unwind`, concluded (`conclude`). The path of every call: [`crate::core::boundary::run_call`] and the hot calls'
/// full path.
#[inline(always)]
pub(crate) fn attempt(
    instance: &mut dyn Component,
    name: &str,
    stepping: bool,
    begin: impl FnOnce(&mut dyn Component) -> FmiResult,
    body: impl FnOnce(&mut dyn Component) -> FmiResult,
) -> Status {
    let outcome = catch_unwind(AssertUnwindSafe(|| {
        begin(&mut *instance)?;
        body(&mut *instance)
    }));
    conclude(instance, name, stepping, outcome)
}

/// The message of a panic's payload.
pub(crate) fn panic_text(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic".to_string()
    }
}
