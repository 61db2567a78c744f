//! FMI 3.0's typed variable access mapped onto the core's: Float64 for Reals (with the independent variable and
//! the event indicators after the table), Int32 for Integers, Int64 for enumerations, Boolean as C `bool`; the
//! types these FMUs have none of; and the initialization and dependency queries FMI 3.0 shapes its own way.

use crate::core::{Component, Fault, FmiResult, Status};

use super::description;

/// FMI 3.0 passes the number of values beside the number of value references; every variable of these FMUs is
/// a scalar, so the two must agree.
pub(crate) fn check_scalars(n_references: usize, n_values: usize) -> FmiResult {
    if n_references == n_values {
        Ok(())
    } else {
        Err(Fault::error(format!(
            "nValues = {n_values} but nValueReferences = {n_references}: every variable of these FMUs is a scalar"
        )))
    }
}

/// What an FMI 3.0 Float64 value reference names: a row of the table, the independent variable, or an event
/// indicator (see [`description`]).
enum Float64Variable {
    Row,
    Time,
    EventIndicator(usize),
}

fn float64_variable(i: &dyn Component, vr: u32) -> Float64Variable {
    let rows = i.number_of_variables() as u64;
    match vr as u64 {
        r if r < rows => Float64Variable::Row,
        r if r == rows => Float64Variable::Time,
        r if r - rows - 1 < i.number_of_event_indicators() as u64 => Float64Variable::EventIndicator((r - rows - 1) as usize),
        _ => Float64Variable::Row,
    }
}

/// `fmi3GetFloat64`: the table's Reals through the core (a call that names only those is handed over whole),
/// the time, and the event indicators.
pub(crate) fn get_float64(i: &mut dyn Component, vr: &[u32], values: &mut [f64]) -> FmiResult {
    check_scalars(vr.len(), values.len())?;
    if vr.iter().all(|&r| matches!(float64_variable(i, r), Float64Variable::Row)) {
        return i.get_real(vr, values);
    }
    let mut indicators = Vec::new();
    for (&r, out) in vr.iter().zip(values.iter_mut()) {
        *out = match float64_variable(i, r) {
            Float64Variable::Row => {
                let mut one = [0.0];
                i.get_real(&[r], &mut one)?;
                one[0]
            }
            Float64Variable::Time => i.time(),
            Float64Variable::EventIndicator(k) => {
                if indicators.is_empty() {
                    indicators = vec![0.0; i.number_of_event_indicators()];
                    i.get_event_indicators(&mut indicators)?;
                }
                indicators[k]
            }
        };
    }
    Ok(())
}

/// `fmi3SetFloat64`: the table's Reals through the core; the time and the event indicators are the FMU's own.
pub(crate) fn set_float64(i: &mut dyn Component, vr: &[u32], values: &[f64]) -> FmiResult {
    check_scalars(vr.len(), values.len())?;
    for &r in vr {
        match float64_variable(i, r) {
            Float64Variable::Row => {}
            Float64Variable::Time => {
                return Err(Fault::error(format!(
                    "value reference {r} is the independent variable 'time', which is never set (fmi3SetTime in Model Exchange, fmi3DoStep in Co-Simulation)"
                )))
            }
            Float64Variable::EventIndicator(k) => {
                return Err(Fault::error(format!(
                    "value reference {r} is '{}', which the FMU computes and a master cannot set",
                    description::event_indicator_name(k)
                )))
            }
        }
    }
    i.set_real(vr, values)
}

/// Refuse enumerations in Int32 access and anything else in Int64 access: FMI 3.0 reads and writes
/// enumerations as Int64 only.
fn check_integer_kind(i: &dyn Component, vr: &[u32], enumerations: bool) -> FmiResult {
    match vr.iter().find(|&&r| i.is_enumeration(r) != enumerations && (r as usize) < i.number_of_variables()) {
        Some(r) if enumerations => Err(Fault::error(format!(
            "value reference {r} is not an Enumeration: fmi3GetInt64 and fmi3SetInt64 reach only the enumerations of these FMUs"
        ))),
        Some(r) => Err(Fault::error(format!(
            "value reference {r} is an Enumeration, which FMI 3.0 reads and writes as Int64 (fmi3GetInt64, fmi3SetInt64)"
        ))),
        None => Ok(()),
    }
}

pub(crate) fn get_int32(i: &mut dyn Component, vr: &[u32], values: &mut [i32]) -> FmiResult {
    check_scalars(vr.len(), values.len())?;
    check_integer_kind(i, vr, false)?;
    i.get_integer(vr, values)
}

pub(crate) fn set_int32(i: &mut dyn Component, vr: &[u32], values: &[i32]) -> FmiResult {
    check_scalars(vr.len(), values.len())?;
    check_integer_kind(i, vr, false)?;
    i.set_integer(vr, values)
}

pub(crate) fn get_int64(i: &mut dyn Component, vr: &[u32], values: &mut [i64]) -> FmiResult {
    check_scalars(vr.len(), values.len())?;
    check_integer_kind(i, vr, true)?;
    let mut narrow = vec![0; vr.len()];
    i.get_integer(vr, &mut narrow)?;
    for (out, v) in values.iter_mut().zip(narrow) {
        *out = v.into();
    }
    Ok(())
}

pub(crate) fn set_int64(i: &mut dyn Component, vr: &[u32], values: &[i64]) -> FmiResult {
    check_scalars(vr.len(), values.len())?;
    check_integer_kind(i, vr, true)?;
    let narrow = vr
        .iter()
        .zip(values)
        .map(|(r, &v)| {
            i32::try_from(v).map_err(|_| Fault::error(format!("value reference {r}: {v} is no item of its enumeration")))
        })
        .collect::<FmiResult<Vec<i32>>>()?;
    i.set_integer(vr, &narrow)
}

/// `fmi3GetBoolean`: the core's Booleans, as C `bool`.
pub(crate) fn get_boolean(i: &mut dyn Component, vr: &[u32], values: &mut [bool]) -> FmiResult {
    check_scalars(vr.len(), values.len())?;
    let mut ints = vec![0; vr.len()];
    i.get_boolean(vr, &mut ints)?;
    for (out, v) in values.iter_mut().zip(ints) {
        *out = v != 0;
    }
    Ok(())
}

/// `fmi3SetBoolean`, from the bytes of the master's C `bool` array (any non-zero byte is true: a Rust `bool` may
/// hold only 0 or 1, a master's array anything).
pub(crate) fn set_boolean(i: &mut dyn Component, vr: &[u32], values: &[u8]) -> FmiResult {
    check_scalars(vr.len(), values.len())?;
    let ints: Vec<i32> = values.iter().map(|&b| (b != 0) as i32).collect();
    i.set_boolean(vr, &ints)
}

/// The typed access of a type no variable of these FMUs has (Float32, the other integer types, String, Binary):
/// nothing to do for no value reference, an error naming the type for any.
pub(crate) fn no_variables_of(i: &dyn Component, ty: &str, vr: &[u32], n_values: usize) -> FmiResult {
    check_scalars(vr.len(), n_values)?;
    if vr.is_empty() {
        Ok(())
    } else {
        Err(Fault::error(format!(
            "{} has no {ty} variable (value references {vr:?}): its variables are Float64, Int32, Enumeration (as Int64) and Boolean",
            i.identifier()
        )))
    }
}

/// `fmi3EnterInitializationMode`: FMI 2.0's `fmi2SetupExperiment` and `fmi2EnterInitializationMode` in one
/// call. A tolerance that cannot be one is ignored with a warning, as there; any other refusal enters nothing.
pub(crate) fn enter_initialization_mode(
    i: &mut dyn Component,
    tolerance: Option<f64>,
    start: f64,
    stop: Option<f64>,
) -> FmiResult {
    let experiment = i.setup_experiment(tolerance, start, stop);
    if let Err(fault) = &experiment {
        if fault.status != Status::Warning {
            return experiment;
        }
    }
    i.enter_initialization_mode()?;
    experiment
}

/// The knowns `vr` depends on now (`fmi3GetNumberOfVariableDependencies`, `fmi3GetVariableDependencies`). FMI
/// 3.0, 2.2.10: "If this function is called before the fmi3ExitInitializationMode call, it returns the initial
/// dependencies. If this function is called after the fmi3ExitInitializationMode call, it returns the runtime
/// dependencies": the initial ones (of its `<InitialUnknown>`) until that call succeeded, whatever state an error
/// left the instance in, the runtime ones (of its `<Output>` or `<ContinuousStateDerivative>`) after it. A known
/// (an input, a state, a parameter, the independent variable) and a calculated parameter once fixed depend on no
/// known: none, not an error, which would end the instance (2.3.1). The event indicators declare no dependencies,
/// so they may depend on every known. A local that is no unknown now, and a value reference of no variable, are
/// refused with a message.
pub(crate) fn dependencies(i: &dyn Component, vr: u32) -> FmiResult<Vec<u32>> {
    let initial = !i.initialized();
    let rows = i.number_of_variables();
    let last = rows + i.number_of_event_indicators();
    match vr as usize {
        r if r == rows => return Ok(Vec::new()),
        r if r > rows && r <= last => return Ok(i.knowns(initial)),
        _ => {}
    }
    i.dependencies(vr, initial).ok_or_else(|| {
        Fault::error(if (vr as usize) < rows {
            format!(
                "value reference {vr} is neither an unknown nor a known {}",
                if initial {
                    "before fmi3ExitInitializationMode (no <InitialUnknown>, no input, no initial = exact)"
                } else {
                    "after fmi3ExitInitializationMode (no output, state derivative, input, state, or parameter)"
                }
            )
        } else {
            format!("unknown value reference {vr} ({} has value references 0 to {last})", i.identifier())
        })
    })
}
