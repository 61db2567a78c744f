//! The FMI 3.0 exports that get and set variables: Float64 (with the hot get and set of a stepping master),
//! Int32, Int64 (the enumerations), Boolean, and the types and clocks these FMUs have none of.
//!
//! # Safety
//!
//! Every export has the contract the FMI 3.0 standard gives its C function: `instance` is NULL or an instance
//! this binary returned and has not freed, called from one thread at a time; array arguments are NULL or point
//! to as many elements as their length argument says; strings are NULL or NUL-terminated. Within that contract
//! no argument, however wrong its value, makes an export misbehave: it answers with a status and a log message.
#![allow(unsafe_code, non_snake_case, non_camel_case_types, non_upper_case_globals)]
#![allow(clippy::missing_safety_doc, clippy::too_many_arguments)]

use crate::core::boundary::{component, input, output, plain, plain_slice, plain_slice_mut};
use crate::core::instance::call::{GetCall, HotCall, SetCall};
use crate::core::Standard;

use super::super::c_api::*;
use super::super::state::Function;
use super::super::access;
use super::{fully, guard};

// ------------------------------------------------------------------------------------------------------------
// Getting and setting variable values
// ------------------------------------------------------------------------------------------------------------

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetFloat64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Float64,
    nValues: usize,
) -> fmi3Status {
    // The usual call, as fmi2GetReal's: outputs the model keeps, read in one virtual call (which takes the full
    // path where they are not).
    let n = nValueReferences;
    match component(instance) {
        Some(i) if n == nValues && plain(valueReferences, values, n) => {
            i.get_outputs_or(&GET_FLOAT64, plain_slice(valueReferences, n), plain_slice_mut(values, n)) as fmi3Status
        }
        _ => get_float64_otherwise(instance, valueReferences, nValueReferences, values, nValues),
    }
}

/// fmi3GetFloat64, for the instance's hot get; its full path for the arrays the usual call was given.
static GET_FLOAT64: GetCall = HotCall {
    standard: Standard::Fmi3,
    allowed: Function::GetFloat64.allowed(),
    name: Function::GetFloat64.name(),
    otherwise: |i, vr, values| fully(i, Function::GetFloat64, |i| access::get_float64(i, vr, values)),
};

/// `fmi3GetFloat64` with arguments the usual call does not take: the full path, which names what is wrong. Out of line.
#[inline(never)]
unsafe fn get_float64_otherwise(
    instance: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *mut fmi3Float64,
    n: usize,
) -> fmi3Status {
    guard(instance, Function::GetFloat64, |i| access::get_float64(i, input(vr, nvr, "valueReferences")?, output(values, n, "values")?))
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetFloat64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Float64,
    nValues: usize,
) -> fmi3Status {
    // The usual call, as fmi2SetReal's: inputs the model keeps, written in one virtual call (which takes the
    // full path where they are not).
    let n = nValueReferences;
    match component(instance) {
        Some(i) if n == nValues && plain(valueReferences, values, n) => {
            i.set_inputs_or(&SET_FLOAT64, plain_slice(valueReferences, n), plain_slice(values, n)) as fmi3Status
        }
        _ => set_float64_otherwise(instance, valueReferences, nValueReferences, values, nValues),
    }
}

/// fmi3SetFloat64, for the instance's hot set (as [`GET_FLOAT64`]).
static SET_FLOAT64: SetCall = HotCall {
    standard: Standard::Fmi3,
    allowed: Function::SetFloat64.allowed(),
    name: Function::SetFloat64.name(),
    otherwise: |i, vr, values| fully(i, Function::SetFloat64, |i| access::set_float64(i, vr, values)),
};

/// `fmi3SetFloat64` with arguments the usual call does not take: the full path, which names what is wrong. Out of line.
#[inline(never)]
unsafe fn set_float64_otherwise(
    instance: fmi3Instance,
    vr: *const fmi3ValueReference,
    nvr: usize,
    values: *const fmi3Float64,
    n: usize,
) -> fmi3Status {
    guard(instance, Function::SetFloat64, |i| access::set_float64(i, input(vr, nvr, "valueReferences")?, input(values, n, "values")?))
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetInt32(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Int32,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::GetInt32, |i| {
        access::get_int32(i, input(valueReferences, nValueReferences, "valueReferences")?, output(values, nValues, "values")?)
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetInt32(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Int32,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::SetInt32, |i| {
        access::set_int32(i, input(valueReferences, nValueReferences, "valueReferences")?, input(values, nValues, "values")?)
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetInt64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Int64,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::GetInt64, |i| {
        access::get_int64(i, input(valueReferences, nValueReferences, "valueReferences")?, output(values, nValues, "values")?)
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetInt64(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3Int64,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::SetInt64, |i| {
        access::set_int64(i, input(valueReferences, nValueReferences, "valueReferences")?, input(values, nValues, "values")?)
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetBoolean(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *mut fmi3Boolean,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::GetBoolean, |i| {
        // Written as bytes, read back by the master as C bool: 0 or 1 only.
        let out = output(values as *mut u8, nValues, "values")?;
        let mut answers = vec![false; out.len()];
        access::get_boolean(i, input(valueReferences, nValueReferences, "valueReferences")?, &mut answers)?;
        for (o, a) in out.iter_mut().zip(answers) {
            *o = a as u8;
        }
        Ok(())
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetBoolean(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    values: *const fmi3BooleanIn,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::SetBoolean, |i| {
        access::set_boolean(i, input(valueReferences, nValueReferences, "valueReferences")?, input(values, nValues, "values")?)
    })
}

/// The typed get and set functions of the types no variable of these FMUs has: each checks its arrays and
/// refuses any value reference, naming the type.
macro_rules! absent_type {
    ($($get:ident, $get_row:ident, $set:ident, $set_row:ident, $ty:ty, $name:literal;)*) => {$(
        /// SAFETY: arrays of the given lengths, as the standard describes.
        #[no_mangle]
        pub unsafe extern "C" fn $get(
            instance: fmi3Instance,
            valueReferences: *const fmi3ValueReference,
            nValueReferences: usize,
            values: *mut $ty,
            nValues: usize,
        ) -> fmi3Status {
            guard(instance, Function::$get_row, |i| {
                output(values, nValues, "values")?;
                access::no_variables_of(i, $name, input(valueReferences, nValueReferences, "valueReferences")?, nValues)
            })
        }

        /// SAFETY: arrays of the given lengths, as the standard describes.
        #[no_mangle]
        pub unsafe extern "C" fn $set(
            instance: fmi3Instance,
            valueReferences: *const fmi3ValueReference,
            nValueReferences: usize,
            values: *const $ty,
            nValues: usize,
        ) -> fmi3Status {
            guard(instance, Function::$set_row, |i| {
                input(values, nValues, "values")?;
                access::no_variables_of(i, $name, input(valueReferences, nValueReferences, "valueReferences")?, nValues)
            })
        }
    )*};
}

absent_type! {
    fmi3GetFloat32, GetFloat32, fmi3SetFloat32, SetFloat32, fmi3Float32, "Float32";
    fmi3GetInt8, GetInt8, fmi3SetInt8, SetInt8, fmi3Int8, "Int8";
    fmi3GetUInt8, GetUInt8, fmi3SetUInt8, SetUInt8, fmi3UInt8, "UInt8";
    fmi3GetInt16, GetInt16, fmi3SetInt16, SetInt16, fmi3Int16, "Int16";
    fmi3GetUInt16, GetUInt16, fmi3SetUInt16, SetUInt16, fmi3UInt16, "UInt16";
    fmi3GetUInt32, GetUInt32, fmi3SetUInt32, SetUInt32, fmi3UInt32, "UInt32";
    fmi3GetUInt64, GetUInt64, fmi3SetUInt64, SetUInt64, fmi3UInt64, "UInt64";
    fmi3GetString, GetString, fmi3SetString, SetString, fmi3String, "String";
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3GetBinary(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    valueSizes: *mut usize,
    values: *mut fmi3Binary,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::GetBinary, |i| {
        output(valueSizes, nValues, "valueSizes")?;
        output(values, nValues, "values")?;
        access::no_variables_of(i, "Binary", input(valueReferences, nValueReferences, "valueReferences")?, nValues)
    })
}

/// SAFETY: arrays of the given lengths, as the standard describes.
#[no_mangle]
pub unsafe extern "C" fn fmi3SetBinary(
    instance: fmi3Instance,
    valueReferences: *const fmi3ValueReference,
    nValueReferences: usize,
    valueSizes: *const usize,
    values: *const fmi3Binary,
    nValues: usize,
) -> fmi3Status {
    guard(instance, Function::SetBinary, |i| {
        input(valueSizes, nValues, "valueSizes")?;
        input(values, nValues, "values")?;
        access::no_variables_of(i, "Binary", input(valueReferences, nValueReferences, "valueReferences")?, nValues)
    })
}

/// The clock functions: these FMUs declare no clocks, so the state table allows none of them anywhere and each
/// answers with fmi3Error and the reason, whatever its arguments.
macro_rules! no_clocks {
    ($($name:ident, $row:ident, ($($arg:ident: $ty:ty),*);)*) => {$(
        /// SAFETY: `instance` as for every export; no other argument is read.
        #[no_mangle]
        pub unsafe extern "C" fn $name(instance: fmi3Instance, $($arg: $ty),*) -> fmi3Status {
            let _ = ($($arg),*);
            guard(instance, Function::$row, |_| Ok(()))
        }
    )*};
}

no_clocks! {
    fmi3GetClock, GetClock, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, values: *mut fmi3Clock);
    fmi3SetClock, SetClock, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, values: *const fmi3Clock);
    fmi3GetIntervalDecimal, GetIntervalDecimal, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, intervals: *mut fmi3Float64, qualifiers: *mut fmi3IntervalQualifier);
    fmi3GetIntervalFraction, GetIntervalFraction, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, counters: *mut fmi3UInt64, resolutions: *mut fmi3UInt64, qualifiers: *mut fmi3IntervalQualifier);
    fmi3GetShiftDecimal, GetShiftDecimal, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, shifts: *mut fmi3Float64);
    fmi3GetShiftFraction, GetShiftFraction, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, counters: *mut fmi3UInt64, resolutions: *mut fmi3UInt64);
    fmi3SetIntervalDecimal, SetIntervalDecimal, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, intervals: *const fmi3Float64);
    fmi3SetIntervalFraction, SetIntervalFraction, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, counters: *const fmi3UInt64, resolutions: *const fmi3UInt64);
    fmi3SetShiftDecimal, SetShiftDecimal, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, shifts: *const fmi3Float64);
    fmi3SetShiftFraction, SetShiftFraction, (valueReferences: *const fmi3ValueReference, nValueReferences: usize, counters: *const fmi3UInt64, resolutions: *const fmi3UInt64);
    fmi3ActivateModelPartition, ActivateModelPartition, (clockReference: fmi3ValueReference, activationTime: fmi3Float64);
}

