//! The C boundary both fronts share: the instance behind a C pointer, the path of every export
//! ([`run_call`]), the master's arrays and strings as slices and text (typed errors: `n == 0` is an empty slice
//! whatever the pointer, NULL with `n > 0` is an error, as are misaligned pointers and impossible lengths), and
//! the FMU states handed to the master. With the fronts' export modules, the only `unsafe` of the library.
//!
//! # Safety
//!
//! Each function states what its pointers must be; the fronts' exports pass on what the master gave under the
//! contract their standard states (an instance pointer is NULL or one this binary returned and has not freed,
//! called from one thread at a time; arrays are NULL or as long as their length argument says; strings are NULL
//! or NUL-terminated).
#![allow(unsafe_code)]

use std::any::Any;
use std::ffi::{c_char, c_void, CStr, CString};

use super::instance::call::attempt;
use super::instance::Component;
use super::state::Standard;
use super::status::{Fault, FmiResult, Status};

/// A C string of `text`, with any NUL byte (which C cannot carry) replaced.
pub(crate) fn c_string(text: &str) -> CString {
    CString::new(text.replace('\0', "\u{FFFD}")).unwrap_or_default()
}

/// What an instance pointer points to: the instance, and the standard it was made through, which an export can
/// ask without a call into the instance ([`component_made_through`]).
#[repr(C)]
struct Handle {
    /// First, so that the instance is where the pointer points.
    instance: Box<dyn Component>,
    standard: Standard,
}

/// The instance behind a component pointer, or `None` for NULL.
///
/// SAFETY: `c` must be NULL or a pointer returned by an instantiate function of this binary ([`into_component`])
/// and not yet freed; the master calls an instance from one thread at a time.
#[inline(always)]
pub(crate) unsafe fn component<'a>(c: *mut c_void) -> Option<&'a mut Box<dyn Component>> {
    (c as *mut Handle).as_mut().map(|handle| &mut handle.instance)
}

/// [`component`], where the instance was made through `standard`: `None` for NULL and for an instance of the
/// other standard.
///
/// SAFETY: as for `component`.
#[inline(always)]
pub(crate) unsafe fn component_made_through<'a>(c: *mut c_void, standard: Standard) -> Option<&'a mut Box<dyn Component>> {
    (c as *mut Handle).as_mut().filter(|handle| handle.standard == standard).map(|handle| &mut handle.instance)
}

/// The path of every call of either standard: the instance behind `c`, `begin` (the standard's state-machine
/// check), then `body`, under `catch_unwind`; a failure is logged as the call `name` (a communication step if
/// `stepping`) and moves the instance to the state its status leads to.
#[inline(always)]
pub(crate) fn run_call(
    c: *mut c_void,
    name: &str,
    stepping: bool,
    begin: impl FnOnce(&mut dyn Component) -> FmiResult,
    body: impl FnOnce(&mut dyn Component) -> FmiResult,
) -> Status {
    // SAFETY: see `component`.
    let Some(instance) = (unsafe { component(c) }) else {
        return Status::Error;
    };
    attempt(instance.as_mut(), name, stepping, begin, body)
}
fn check_pointer<T>(p: *const T, n: usize, what: &str) -> FmiResult {
    if p.is_null() {
        return Err(Fault::error(format!("{what} is NULL but its length is {n}")));
    }
    if !(p as usize).is_multiple_of(std::mem::align_of::<T>()) {
        return Err(Fault::error(format!("{what} is not aligned for its type")));
    }
    if n.checked_mul(std::mem::size_of::<T>()).is_none_or(|bytes| bytes > isize::MAX as usize) {
        return Err(Fault::error(format!("{what} has an impossible length {n}")));
    }
    Ok(())
}

/// Whether the master's arrays of `n` elements at `a` and `b` are ones the hot calls take as they are (not NULL,
/// aligned, of a possible length); otherwise the full path (`input`, `output`) takes them, or names what is wrong.
#[inline(always)]
pub(crate) fn plain<A, B>(a: *const A, b: *const B, n: usize) -> bool {
    // One expression for the usual call; empty arrays take the full path, which lets them be NULL.
    let misaligned = (a as usize & (std::mem::align_of::<A>() - 1)) | (b as usize & (std::mem::align_of::<B>() - 1));
    let longest = isize::MAX as usize / std::mem::size_of::<A>().max(std::mem::size_of::<B>());
    !a.is_null() & !b.is_null() & (misaligned == 0) & (n <= longest)
}

/// The master's array `p[0..n]` where [`plain`] said it can be taken as it is.
///
/// SAFETY: `plain` holds for `p` and `n`, and `p` points to `n` valid values of `T` for the duration of the call.
#[inline(always)]
pub(crate) unsafe fn plain_slice<'a, T>(p: *const T, n: usize) -> &'a [T] {
    std::slice::from_raw_parts(p, n)
}

/// [`plain_slice`] to write into.
///
/// SAFETY: as for `plain_slice`, and the values writable.
#[inline(always)]
pub(crate) unsafe fn plain_slice_mut<'a, T>(p: *mut T, n: usize) -> &'a mut [T] {
    std::slice::from_raw_parts_mut(p, n)
}

/// The master's array `p[0..n]`, read-only.
///
/// SAFETY: where `p` is not NULL, it must point to `n` valid values of `T` for the duration of the call.
pub(crate) unsafe fn input<'a, T>(p: *const T, n: usize, what: &str) -> FmiResult<&'a [T]> {
    if n == 0 {
        return Ok(&[]);
    }
    check_pointer(p, n, what)?;
    Ok(std::slice::from_raw_parts(p, n))
}

/// The master's array `p[0..n]`, to write into.
///
/// SAFETY: where `p` is not NULL, it must point to `n` writable values of `T` for the duration of the call.
pub(crate) unsafe fn output<'a, T>(p: *mut T, n: usize, what: &str) -> FmiResult<&'a mut [T]> {
    if n == 0 {
        return Ok(&mut []);
    }
    check_pointer(p, n, what)?;
    Ok(std::slice::from_raw_parts_mut(p, n))
}

/// A string argument: NULL and text that is not UTF-8 are errors.
///
/// SAFETY: where `p` is not NULL, it must point to a NUL-terminated string.
pub(crate) unsafe fn text<'a>(p: *const c_char, what: &str) -> FmiResult<&'a str> {
    if p.is_null() {
        return Err(Fault::error(format!("{what} is NULL")));
    }
    CStr::from_ptr(p).to_str().map_err(|_| Fault::error(format!("{what} is not valid UTF-8")))
}

/// An array of string arguments.
///
/// SAFETY: as for `input` and `text`.
pub(crate) unsafe fn texts<'a>(p: *const *const c_char, n: usize, what: &str) -> FmiResult<Vec<&'a str>> {
    input(p, n, what)?.iter().enumerate().map(|(i, &s)| text(s, &format!("{what}[{i}]"))).collect()
}

/// What an FMU state pointer (`fmi2FMUstate`, `fmi3FMUState`) points to: a snapshot made by one of the instances of this binary.
pub(crate) type StateBox = Box<dyn Any + Send>;

/// Hand a snapshot to the master through `slot`, replacing the one it held (the standard lets a master pass a
/// previous state back to be overwritten).
///
/// SAFETY: `*slot` must be NULL or a state this binary returned and that was not freed.
pub(crate) unsafe fn store_state(slot: &mut *mut c_void, state: StateBox) {
    if !slot.is_null() {
        drop(Box::from_raw(*slot as *mut StateBox));
    }
    *slot = Box::into_raw(Box::new(state)) as *mut c_void;
}

/// SAFETY: `state` must be NULL or a state this binary returned and that was not freed.
pub(crate) unsafe fn load_state<'a>(state: *mut c_void) -> FmiResult<&'a StateBox> {
    (state as *const StateBox).as_ref().ok_or_else(|| Fault::error("FMUstate is NULL"))
}

/// An instance as the pointer the instantiate functions return (freed by [`free_instance`]).
pub(crate) fn into_component(instance: Box<dyn Component>) -> *mut c_void {
    let standard = instance.standard();
    Box::into_raw(Box::new(Handle { instance, standard })) as *mut c_void
}

/// Free the instance behind `c`; NULL is ignored, and a panic while dropping it does not unwind into the master.
///
/// SAFETY: `c` must be NULL or a pointer [`into_component`] made and that was not freed.
pub(crate) unsafe fn free_instance(c: *mut c_void) {
    if c.is_null() {
        return;
    }
    // SAFETY: `c` came from `Box::into_raw` in `into_component`.
    let instance = Box::from_raw(c as *mut Handle);
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(move || drop(instance)));
}

/// Free the FMU state `*slot` and set it to NULL. A NULL `slot`, or a slot that holds NULL, is ignored (FMI 2.0,
/// 2.1.8: "If a null pointer is provided, the call is ignored"; FMI 3.0 alike).
///
/// SAFETY: `slot` must be NULL or point to NULL or to a state this binary returned and that was not freed.
pub(crate) unsafe fn free_state(slot: *mut *mut c_void) {
    let Some(slot) = slot.as_mut() else { return };
    if !slot.is_null() {
        drop(Box::from_raw(*slot as *mut StateBox));
        *slot = std::ptr::null_mut();
    }
}
