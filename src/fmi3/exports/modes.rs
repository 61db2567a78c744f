//! The FMI 3.0 exports of Model Exchange (continuous states, derivatives, event indicators) and of Co-Simulation
//! (Step Mode, output derivatives, the communication step and its hot path).
//!
//! # Safety
//!
//! Every export has the contract the FMI 3.0 standard gives its C function: `instance` is NULL or an instance
//! this binary returned and has not freed, called from one thread at a time; array arguments are NULL or point
//! to as many elements as their length argument says; strings are NULL or NUL-terminated. Within that contract
//! no argument, however wrong its value, makes an export misbehave: it answers with a status and a log message.
#![allow(unsafe_code, non_snake_case, non_camel_case_types, non_upper_case_globals)]
#![allow(clippy::missing_safety_doc, clippy::too_many_arguments)]

use crate::core::boundary::{component, input, output};
use crate::core::Standard;

use super::super::c_api::*;
use super::super::state::Function;
use super::super::{access, require, CAPABILITIES};
use super::{answer, guard};

// ------------------------------------------------------------------------------------------------------------
// Model Exchange
// ------------------------------------------------------------------------------------------------------------

/// SAFETY: `instance` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterContinuousTimeMode(instance: fmi3Instance) -> fmi3Status {
    guard(instance, Function::EnterContinuousTimeMode, |i| i.enter_continuous_time_mode())
}

/// SAFETY: the output pointers must be NULL or point to one value each.
#[no_mangle]
pub unsafe extern "C" fn fmi3CompletedIntegratorStep(
    instance: fmi3Instance,
    noSetFMUStatePriorToCurrentPoint: fmi3BooleanIn,
    enterEventMode: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
) -> fmi3Status {
    // No state is kept for a roll-back, so whether the master may still roll back changes nothing.
    let _ = noSetFMUStatePriorToCurrentPoint;
    guard(instance, Function::CompletedIntegratorStep, |i| {
        let enter = answer(enterEventMode, "enterEventMode")?;
        let terminate = answer(terminateSimulation, "terminateSimulation")?;
        (*enter, *terminate) = i.completed_integrator_step()?;
        Ok(())
    })
}

/// SAFETY: `instance` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetTime(instance: fmi3Instance, time: fmi3Float64) -> fmi3Status {
    guard(instance, Function::SetTime, |i| i.set_time(time))
}

/// SAFETY: `continuousStates` must be NULL or point to `nContinuousStates` values.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetContinuousStates(
    instance: fmi3Instance,
    continuousStates: *const fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    guard(instance, Function::SetContinuousStates, |i| {
        i.set_continuous_states(input(continuousStates, nContinuousStates, "continuousStates")?)
    })
}

/// SAFETY: `derivatives` must be NULL or point to `nContinuousStates` writable values.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetContinuousStateDerivatives(
    instance: fmi3Instance,
    derivatives: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    guard(instance, Function::GetContinuousStateDerivatives, |i| {
        i.get_derivatives(output(derivatives, nContinuousStates, "derivatives")?)
    })
}

/// SAFETY: `eventIndicators` must be NULL or point to `nEventIndicators` writable values.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetEventIndicators(
    instance: fmi3Instance,
    eventIndicators: *mut fmi3Float64,
    nEventIndicators: usize,
) -> fmi3Status {
    guard(instance, Function::GetEventIndicators, |i| {
        i.get_event_indicators(output(eventIndicators, nEventIndicators, "eventIndicators")?)
    })
}

/// SAFETY: `continuousStates` must be NULL or point to `nContinuousStates` writable values.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetContinuousStates(
    instance: fmi3Instance,
    continuousStates: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    guard(instance, Function::GetContinuousStates, |i| {
        i.get_continuous_states(output(continuousStates, nContinuousStates, "continuousStates")?)
    })
}

/// SAFETY: `nominals` must be NULL or point to `nContinuousStates` writable values.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetNominalsOfContinuousStates(
    instance: fmi3Instance,
    nominals: *mut fmi3Float64,
    nContinuousStates: usize,
) -> fmi3Status {
    guard(instance, Function::GetNominalsOfContinuousStates, |i| {
        i.get_nominals_of_continuous_states(output(nominals, nContinuousStates, "nominals")?)
    })
}

/// SAFETY: `nEventIndicators` must be NULL or point to a writable value.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetNumberOfEventIndicators(instance: fmi3Instance, nEventIndicators: *mut usize) -> fmi3Status {
    guard(instance, Function::GetNumberOfEventIndicators, |i| {
        *answer(nEventIndicators, "nEventIndicators")? = i.number_of_event_indicators();
        Ok(())
    })
}

/// SAFETY: `nContinuousStates` must be NULL or point to a writable value.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetNumberOfContinuousStates(instance: fmi3Instance, nContinuousStates: *mut usize) -> fmi3Status {
    guard(instance, Function::GetNumberOfContinuousStates, |i| {
        *answer(nContinuousStates, "nContinuousStates")? = i.number_of_continuous_states();
        Ok(())
    })
}

// ------------------------------------------------------------------------------------------------------------
// Co-Simulation
// ------------------------------------------------------------------------------------------------------------

/// SAFETY: `instance` as for every export.
#[no_mangle]
pub unsafe extern "C" fn fmi3EnterStepMode(instance: fmi3Instance) -> fmi3Status {
    guard(instance, Function::EnterStepMode, |i| i.enter_step_mode())
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetOutputDerivatives(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    orders: *const fmi3Int32,
    values: *mut fmi3Float64,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::GetOutputDerivatives, |i| {
        require(CAPABILITIES.output_derivatives, "fmi3GetOutputDerivatives", i.identifier())?;
        access::check_scalars(nValueReferences, nValues)?;
        i.get_real_output_derivatives(
            input(valueReferences, nValueReferences, "valueReferences")?,
            input(orders, nValueReferences, "orders")?,
            output(values, nValues, "values")?,
        )
    })
}

/// SAFETY: the output pointers must be NULL or point to one value each.
#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    instance: fmi3Instance,
    currentCommunicationPoint: fmi3Float64,
    communicationStepSize: fmi3Float64,
    noSetFMUStatePriorToCurrentPoint: fmi3BooleanIn,
    eventHandlingNeeded: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    earlyReturn: *mut fmi3Boolean,
    lastSuccessfulTime: *mut fmi3Float64,
) -> fmi3Status {
    // Whether the master may still roll back changes nothing: a state is a copy, and none is kept here.
    let _ = noSetFMUStatePriorToCurrentPoint;
    // The usual step first, as fmi2DoStep's: every answer pointer given (and, checked in the instance, no Event
    // Mode to ask for).
    let answers = !eventHandlingNeeded.is_null()
        && !terminateSimulation.is_null()
        && !earlyReturn.is_null()
        && !lastSuccessfulTime.is_null();
    if let Some(i) = component(instance).filter(|_| answers) {
        let (f, (t, h)) = (Function::DoStep, (currentCommunicationPoint, communicationStepSize));
        if let Some((status, time)) = i.step_plainly(Standard::Fmi3, f.allowed(), f.name(), t, h) {
            // As below: the master learns where the instance is (after fmi3Discard, still at t).
            (*eventHandlingNeeded, *earlyReturn, *terminateSimulation) = (false, false, false);
            *lastSuccessfulTime = time;
            return status as fmi3Status;
        }
    }
    do_step_otherwise(instance, currentCommunicationPoint, communicationStepSize, eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime)
}

/// `fmi3DoStep` where the usual step declined: the full path. Out of line.
#[inline(never)]
unsafe fn do_step_otherwise(
    instance: fmi3Instance,
    currentCommunicationPoint: fmi3Float64,
    communicationStepSize: fmi3Float64,
    eventHandlingNeeded: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    earlyReturn: *mut fmi3Boolean,
    lastSuccessfulTime: *mut fmi3Float64,
) -> fmi3Status {
    guard(instance, Function::DoStep, |i| {
        let event = answer(eventHandlingNeeded, "eventHandlingNeeded")?;
        let terminate = answer(terminateSimulation, "terminateSimulation")?;
        let early = answer(earlyReturn, "earlyReturn")?;
        let last = answer(lastSuccessfulTime, "lastSuccessfulTime")?;
        // With Event Mode, a step in which a discrete variable changed (the controller's release, the closed loop's
        // switch, the plant's rod passing the horizontal changes none) asks for Event Mode at its end, where the
        // master sets the inputs of that instant and the event iteration latches what depends on them.
        let before = if i.event_mode_used() { i.discrete_values() } else { Vec::new() };
        let outcome = i.do_step(currentCommunicationPoint, communicationStepSize);
        // Also after a discarded step, which leaves the instance at the communication point in Step Mode, where
        // the master may step again with a smaller step: nothing asks to end the simulation. earlyReturn is never
        // set: FMI 3.0, 4.2.1, "earlyReturn = fmi3True must not be used to signal that the requested step was not
        // completed due to an error".
        *event = outcome.is_ok() && i.event_mode_used() && i.discrete_values() != before;
        *early = false;
        *terminate = false;
        *last = i.time();
        outcome
    })
}
