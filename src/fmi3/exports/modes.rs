//! The FMI 3.0 exports of variable dependencies, FMU states and partial derivatives (directional and adjoint),
//! of Model Exchange (continuous states, derivatives, event indicators) and of Co-Simulation (Step Mode, output
//! derivatives, the communication step and its hot path).
//!
//! # Safety
//!
//! Every export has the contract the FMI 3.0 standard gives its C function: `instance` is NULL or an instance
//! this binary returned and has not freed, called from one thread at a time; array arguments are NULL or point
//! to as many elements as their length argument says; strings are NULL or NUL-terminated. Within that contract
//! no argument, however wrong its value, makes an export misbehave: it answers with a status and a log message.
#![allow(unsafe_code, non_snake_case, non_camel_case_types, non_upper_case_globals)]
#![allow(clippy::missing_safety_doc, clippy::too_many_arguments)]

use crate::core::boundary::{component, free_state, input, load_state, output, store_state};
use crate::core::instance::Product;
use crate::core::{Fault, Standard};

// The C types, and what every export uses (`guard`, `answer`).
use super::*;
use super::super::state::Function;
use super::super::{access, require, CAPABILITIES};

// ------------------------------------------------------------------------------------------------------------
// Variable dependencies, FMU states, derivatives
// ------------------------------------------------------------------------------------------------------------

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetNumberOfVariableDependencies(
    instance: fmi3Instance,
    valueReference: fmi3ValueReference,
    nDependencies: *mut usize,
) -> fmi3Status {
    guard(instance, Function::GetNumberOfVariableDependencies, |i| {
        let n = answer(nDependencies, "nDependencies")?;
        *n = access::dependencies(i, valueReference)?.len();
        Ok(())
    })
}

/// SAFETY: arrays as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetVariableDependencies(
    instance: fmi3Instance,
    dependent: fmi3ValueReference,
    elementIndicesOfDependent: *mut usize,
    independents: *mut fmi3ValueReference,
    elementIndicesOfIndependents: *mut usize,
    dependencyKinds: *mut fmi3DependencyKind,
    nDependencies: usize,
) -> fmi3Status {
    guard(instance, Function::GetVariableDependencies, |i| {
        let knowns = access::dependencies(i, dependent)?;
        if nDependencies != knowns.len() {
            return Err(Fault::error(format!(
                "nDependencies = {nDependencies} but value reference {dependent} has {} (fmi3GetNumberOfVariableDependencies)",
                knowns.len()
            )));
        }
        let dependent_elements = output(elementIndicesOfDependent, nDependencies, "elementIndicesOfDependent")?;
        let independents = output(independents, nDependencies, "independents")?;
        let independent_elements = output(elementIndicesOfIndependents, nDependencies, "elementIndicesOfIndependents")?;
        let kinds = output(dependencyKinds, nDependencies, "dependencyKinds")?;
        // Every variable is a scalar (element index 0); the model structure says whether an unknown depends on a
        // known, not how, so each dependency is of the kind that covers all: fmi3Dependent.
        for (k, &known) in knowns.iter().enumerate() {
            (dependent_elements[k], independents[k], independent_elements[k], kinds[k]) = (0, known, 0, fmi3Dependent);
        }
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetFMUState(instance: fmi3Instance, FMUState: *mut fmi3FMUState) -> fmi3Status {
    guard(instance, Function::GetFmuState, |i| {
        require(CAPABILITIES.fmu_state, "fmi3GetFMUState", i.identifier())?;
        let slot = answer(FMUState, "FMUState")?;
        let state = i.get_fmu_state()?;
        store_state(slot, state);
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetFMUState(instance: fmi3Instance, FMUState: fmi3FMUState) -> fmi3Status {
    guard(instance, Function::SetFmuState, |i| {
        require(CAPABILITIES.fmu_state, "fmi3SetFMUState", i.identifier())?;
        i.set_fmu_state(load_state(FMUState)?.as_ref())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3FreeFMUState(instance: fmi3Instance, FMUState: *mut fmi3FMUState) -> fmi3Status {
    guard(instance, Function::FreeFmuState, |i| {
        require(CAPABILITIES.fmu_state, "fmi3FreeFMUState", i.identifier())?;
        // As in FMI 2.0: a NULL pointer, or a pointer to NULL, is ignored.
        free_state(FMUState);
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SerializedFMUStateSize(
    instance: fmi3Instance,
    FMUState: fmi3FMUState,
    size: *mut usize,
) -> fmi3Status {
    guard(instance, Function::SerializedFmuStateSize, |i| {
        require(CAPABILITIES.fmu_state, "fmi3SerializedFMUStateSize", i.identifier())?;
        let size = answer(size, "size")?;
        *size = i.serialize_fmu_state(load_state(FMUState)?.as_ref())?.len();
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SerializeFMUState(
    instance: fmi3Instance,
    FMUState: fmi3FMUState,
    serializedState: *mut fmi3Byte,
    size: usize,
) -> fmi3Status {
    guard(instance, Function::SerializeFmuState, |i| {
        require(CAPABILITIES.fmu_state, "fmi3SerializeFMUState", i.identifier())?;
        let bytes = i.serialize_fmu_state(load_state(FMUState)?.as_ref())?;
        if size < bytes.len() {
            return Err(Fault::error(format!("the buffer has {size} bytes, the state needs {}", bytes.len())));
        }
        output(serializedState, size, "serializedState")?[..bytes.len()].copy_from_slice(&bytes);
        Ok(())
    })
}

/// SAFETY: pointers as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3DeserializeFMUState(
    instance: fmi3Instance,
    serializedState: *const fmi3Byte,
    size: usize,
    FMUState: *mut fmi3FMUState,
) -> fmi3Status {
    guard(instance, Function::DeserializeFmuState, |i| {
        require(CAPABILITIES.fmu_state, "fmi3DeserializeFMUState", i.identifier())?;
        let slot = answer(FMUState, "FMUState")?;
        let state = i.deserialize_fmu_state(input(serializedState, size, "serializedState")?)?;
        store_state(slot, state);
        Ok(())
    })
}

/// SAFETY: arrays as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetDirectionalDerivative(
    instance: fmi3Instance,
    unknowns: *const fmi3ValueReference,
    nUnknowns: usize,
    knowns: *const fmi3ValueReference,
    nKnowns: usize,
    seed: *const fmi3Float64,
    nSeed: usize,
    sensitivity: *mut fmi3Float64,
    nSensitivity: usize,
) -> fmi3Status {
    let (f, offered) = (Function::GetDirectionalDerivative, CAPABILITIES.directional_derivatives);
    let arrays = (unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity, nSensitivity);
    partial_derivatives(instance, f, offered, Product::Directional, arrays)
}

/// SAFETY: arrays as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetAdjointDerivative(
    instance: fmi3Instance,
    unknowns: *const fmi3ValueReference,
    nUnknowns: usize,
    knowns: *const fmi3ValueReference,
    nKnowns: usize,
    seed: *const fmi3Float64,
    nSeed: usize,
    sensitivity: *mut fmi3Float64,
    nSensitivity: usize,
) -> fmi3Status {
    let (f, offered) = (Function::GetAdjointDerivative, CAPABILITIES.adjoint_derivatives);
    let arrays = (unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity, nSensitivity);
    partial_derivatives(instance, f, offered, Product::Adjoint, arrays)
}

/// The arrays of the two derivative functions: unknowns, knowns, seed and sensitivity, each with its length.
type DerivativeArrays =
    (*const fmi3ValueReference, usize, *const fmi3ValueReference, usize, *const fmi3Float64, usize, *mut fmi3Float64, usize);

/// `fmi3GetDirectionalDerivative` and `fmi3GetAdjointDerivative` (function `f`, offered if `offered`): the seed
/// holds one value per known (directional) or per unknown (adjoint), the sensitivity one per the other.
///
/// SAFETY: arrays as the standard describes.
unsafe fn partial_derivatives(instance: fmi3Instance, f: Function, offered: bool, product: Product, arrays: DerivativeArrays) -> fmi3Status {
    let (unknowns, n_unknowns, knowns, n_knowns, seed, n_seed, sensitivity, n_sensitivity) = arrays;
    guard(instance, f, |i| {
        require(offered, f.name(), i.identifier())?;
        let (seeded, answered) = match product {
            Product::Directional => (n_knowns, n_unknowns),
            Product::Adjoint => (n_unknowns, n_knowns),
        };
        access::check_scalars(seeded, n_seed)?;
        access::check_scalars(answered, n_sensitivity)?;
        i.partial_derivatives(
            product,
            input(unknowns, n_unknowns, "unknowns")?,
            input(knowns, n_knowns, "knowns")?,
            input(seed, n_seed, "seed")?,
            output(sensitivity, n_sensitivity, "sensitivity")?,
        )
    })
}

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
