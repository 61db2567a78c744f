//! The FMI 3.0 exports of variable dependencies, FMU states and partial derivatives (directional and adjoint).
//!
//! # Safety
//!
//! Every export has the contract the FMI 3.0 standard gives its C function: `instance` is NULL or an instance
//! this binary returned and has not freed, called from one thread at a time; array arguments are NULL or point
//! to as many elements as their length argument says; strings are NULL or NUL-terminated. Within that contract
//! no argument, however wrong its value, makes an export misbehave: it answers with a status and a log message.
#![allow(unsafe_code, non_snake_case, non_camel_case_types, non_upper_case_globals)]
#![allow(clippy::missing_safety_doc, clippy::too_many_arguments)]

use crate::core::boundary::{free_state, input, load_state, output, store_state};
use crate::core::Fault;

use super::super::c_api::*;
use super::super::state::Function;
use super::super::{access, require, CAPABILITIES};
use super::{answer, guard};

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
    guard(instance, Function::GetDirectionalDerivative, |i| {
        require(CAPABILITIES.directional_derivatives, "fmi3GetDirectionalDerivative", i.identifier())?;
        access::check_scalars(nKnowns, nSeed)?;
        access::check_scalars(nUnknowns, nSensitivity)?;
        i.get_directional_derivative(
            input(unknowns, nUnknowns, "unknowns")?,
            input(knowns, nKnowns, "knowns")?,
            input(seed, nSeed, "seed")?,
            output(sensitivity, nSensitivity, "sensitivity")?,
        )
    })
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
    guard(instance, Function::GetAdjointDerivative, |i| {
        require(CAPABILITIES.adjoint_derivatives, "fmi3GetAdjointDerivative", i.identifier())?;
        access::check_scalars(nUnknowns, nSeed)?;
        access::check_scalars(nKnowns, nSensitivity)?;
        i.get_adjoint_derivative(
            input(unknowns, nUnknowns, "unknowns")?,
            input(knowns, nKnowns, "knowns")?,
            input(seed, nSeed, "seed")?,
            output(sensitivity, nSensitivity, "sensitivity")?,
        )
    })
}

