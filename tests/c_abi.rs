//! The C-ABI contract of the FMI 2.0 Co-Simulation exports, called in process as a master calls them: every bad
//! call gets the documented status AND a log message that names the problem, and the instance then behaves as
//! the standard prescribes (an `fmi2Error` leaves it in the Error state, where values can be read and from which
//! `fmi2Reset` or `fmi2SetFMUstate` bring it back).

mod common;

use std::ffi::{c_char, CStr, CString};
use std::ptr::{null, null_mut};

use common::*;
use segway_fmu::fmi2::exports::*;
use segway_fmu::core::State;

const PLANT: &str = "SegwayPlant";
const PAPER_TILT: f64 = std::f64::consts::PI / 12.0;

fn plant() -> Slave {
    Slave::new(PLANT)
}

fn initialized() -> Slave {
    Slave::initialized(PLANT)
}

// ------------------------------------------------------------------------------------------------------------
// No instance, and instantiation
// ------------------------------------------------------------------------------------------------------------

#[test]
fn every_function_refuses_a_null_instance() {
    let calls = every_function(0, 0, 0);
    // 34 functions: these 30, fmi2FreeInstance, and the three that take no instance.
    assert_eq!(calls.len(), 30);
    for call in &calls {
        assert_eq!((call.call)(null_mut()), ERROR, "{}(NULL)", call.name);
    }
    // Freeing nothing is allowed and does nothing.
    unsafe { fmi2FreeInstance(null_mut()) };
}

#[test]
fn instantiate_without_callbacks_or_logger_returns_null() {
    let guid = guid(PLANT);
    let c = unsafe { fmi2Instantiate(c"a".as_ptr(), fmi2CoSimulation, guid.as_ptr(), RESOURCES.as_ptr(), null(), 0, 1) };
    assert!(c.is_null());
    let log = Log::new();
    let callbacks = fmi2CallbackFunctions { logger: None, ..log.callbacks() };
    let c = unsafe { fmi2Instantiate(c"a".as_ptr(), fmi2CoSimulation, guid.as_ptr(), RESOURCES.as_ptr(), &callbacks, 0, 1) };
    assert!(c.is_null());
}

#[test]
fn instantiate_refuses_bad_arguments_and_says_why() {
    let guid = guid(PLANT);
    let unknown = c"{00000000-0000-0000-0000-000000000000}";
    let not_utf8 = c"{\xff\xfe}";
    let cases: [(&str, *const c_char, fmi2Type, *const c_char, &[&str]); 6] = [
        ("NULL instance name", null(), fmi2CoSimulation, guid.as_ptr(), &["instanceName is NULL"]),
        ("empty instance name", c"".as_ptr(), fmi2CoSimulation, guid.as_ptr(), &["instanceName is empty"]),
        ("unknown GUID", c"a".as_ptr(), fmi2CoSimulation, unknown.as_ptr(), &[unknown.to_str().unwrap(), PLANT]),
        ("NULL GUID", c"a".as_ptr(), fmi2CoSimulation, null(), &["fmuGUID is NULL"]),
        ("GUID that is not UTF-8", c"a".as_ptr(), fmi2CoSimulation, not_utf8.as_ptr(), &["fmuGUID", "UTF-8"]),
        ("an fmuType that does not exist", c"a".as_ptr(), 7, guid.as_ptr(), &["fmuType = 7"]),
    ];
    for (case, name, fmu_type, guid, needles) in cases {
        for logging_on in [false, true] {
            let log = Log::new();
            let c = unsafe { instantiate_raw(&log, name, fmu_type, guid, RESOURCES.as_ptr(), logging_on) };
            assert!(c.is_null(), "{case}: an instance was returned");
            let message = log.expect(ERROR, needles);
            assert!(message.text.starts_with("fmi2Instantiate"), "{case}: {message:?}");
            assert_eq!(message.format, "%s");
        }
    }
}

#[test]
fn any_instance_name_is_accepted_and_reported_intact() {
    let guid = guid(PLANT);
    for name in ["/home/user/models/SegwayPlant.fmu", "Ségway 平衡 🛴", "spaces, 100% and %s %n", "a"] {
        let log = Log::new();
        let c = {
            // Both the name and the callback struct die right after the call: the instance keeps copies.
            let owned = CString::new(name).unwrap();
            let mut callbacks = log.callbacks();
            let c = unsafe { fmi2Instantiate(owned.as_ptr(), fmi2CoSimulation, guid.as_ptr(), RESOURCES.as_ptr(), &callbacks, 0, 0) };
            callbacks.logger = None;
            callbacks.componentEnvironment = null_mut();
            drop(owned);
            c
        };
        assert!(!c.is_null(), "instance name {name:?} refused: {:#?}", log.messages());
        let slave = Slave::adopt(PLANT, c, log);
        let message = slave.refused(|| slave.step(0.0, 1e-3), ERROR, &["fmi2DoStep"]);
        assert_eq!(message.instance, name);
    }
}

#[test]
fn resource_locations_that_real_masters_send_are_accepted() {
    let guid = guid(PLANT);
    // Each location, and what the instance says of it in its instantiation event.
    let locations = [
        (Some(c"file:///models/plant/resources"), "resources in /models/plant/resources"),
        (Some(c"file:////models/plant/resources"), "resources in /models/plant/resources"),
        (Some(c"file:///models/plant/resources/"), "resources in /models/plant/resources"),
        (Some(c"file:///C:/My%20Models/plant%E2%82%AC/resources"), "resources in C:/My Models/plant\u{20ac}/resources"),
        (Some(c"file://localhost/models/plant/resources"), "resources in /models/plant/resources"),
        (Some(c""), "names no folder here"),
        (None, "no resource location given"),
    ];
    for (location, said) in locations {
        let log = Log::new();
        let resources = location.map_or(null(), |l| l.as_ptr());
        let c = unsafe { instantiate_raw(&log, c"plant".as_ptr(), fmi2CoSimulation, guid.as_ptr(), resources, true) };
        assert!(!c.is_null(), "{location:?} refused: {:#?}", log.messages());
        let events: Vec<String> = log.messages().into_iter().map(|m| m.text).collect();
        assert!(events.iter().any(|text| text.contains(said)), "{location:?}: {events:#?}");
        let slave = Slave::adopt(PLANT, c, log);
        slave.initialize(None);
        slave.ok(slave.step(0.0, 1e-3), "fmi2DoStep");
    }
}

#[test]
fn platform_and_version() {
    assert_eq!(unsafe { CStr::from_ptr(fmi2GetTypesPlatform()) }, c"default");
    assert_eq!(unsafe { CStr::from_ptr(fmi2GetVersion()) }, c"2.0");
}

// ------------------------------------------------------------------------------------------------------------
// The state machine
// ------------------------------------------------------------------------------------------------------------

/// Calls the standard forbids in a state, each answered with fmi2Error and a message naming the function and the
/// state. (The full matrix, every function in every state, grows from this table.)
#[test]
fn calls_in_a_forbidden_state_are_errors_naming_function_and_state() {
    let forbidden: &[(State, &[&str])] = &[
        (
            State::Instantiated,
            &["fmi2DoStep", "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2GetReal", "fmi2GetStatus"],
        ),
        (
            State::InitializationMode,
            &["fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2DoStep", "fmi2Terminate", "fmi2GetRealStatus"],
        ),
        (State::StepComplete, &["fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode"]),
        (State::StepFailed, &["fmi2DoStep", "fmi2SetReal", "fmi2ExitInitializationMode", "fmi2SetupExperiment"]),
        (State::Terminated, &["fmi2DoStep", "fmi2SetReal", "fmi2Terminate", "fmi2EnterInitializationMode"]),
        (State::Error, &["fmi2DoStep", "fmi2SetReal", "fmi2Terminate", "fmi2ExitInitializationMode", "fmi2GetRealStatus"]),
    ];
    for &(state, functions) in forbidden {
        for &function in functions {
            let slave = Slave::in_state(PLANT, state);
            let calls = every_function(slave.vr("torque"), slave.vr("dynamics"), slave.vr("hold"));
            let call = calls.iter().find(|c| c.name == function).unwrap();
            let message = slave.refused(|| (call.call)(slave.c), ERROR, &[function, "not allowed", state.name()]);
            assert!(message.text.starts_with(function), "{message:?}");
            // The refusal escalates: the instance is now in the Error state, where stepping is refused too.
            slave.refused(|| slave.step(0.0, 1e-3), ERROR, &["fmi2DoStep", "state Error"]);
        }
    }
}

#[test]
fn exit_initialization_twice_is_an_error() {
    let slave = initialized();
    slave.refused(|| unsafe { fmi2ExitInitializationMode(slave.c) }, ERROR, &["fmi2ExitInitializationMode", "StepComplete"]);
}

#[test]
fn after_an_error_values_can_be_read_and_reset_restores_the_start_values() {
    let slave = plant();
    slave.ok(slave.set_reals(&[("theta", 0.4), ("torque", 1.0)]), "fmi2SetReal");
    slave.ok(slave.set_integer("dynamics", 3), "fmi2SetInteger");
    slave.initialize(None);
    slave.step_to(0.0, 0.2, 0.05);
    let before = slave.real_values();

    slave.refused(|| slave.setup_experiment(None, 0.0, None), ERROR, &["fmi2SetupExperiment", "StepComplete"]);
    // In the Error state the values are still there to read, unchanged by the refused call.
    assert_eq!(slave.real_values(), before);
    assert_eq!(slave.get_integer("dynamics"), 3);
    slave.refused(|| slave.step(0.2, 0.05), ERROR, &["fmi2DoStep", "Error"]);

    slave.ok(unsafe { fmi2Reset(slave.c) }, "fmi2Reset");
    // Back in Instantiated: fmi2SetupExperiment is allowed again (it is only allowed there), and the start values
    // are back, time included.
    slave.ok(slave.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
    slave.enter_initialization();
    assert_eq!(slave.get_real("theta"), PAPER_TILT);
    assert_eq!(slave.get_real("torque"), 0.0);
    assert_eq!(slave.get_real("x"), 0.0);
    assert_eq!(slave.get_integer("dynamics"), 1);
    slave.exit_initialization();
    slave.ok(slave.step(0.0, 0.05), "fmi2DoStep from t = 0 after the reset");
}

// ------------------------------------------------------------------------------------------------------------
// Arrays and value references
// ------------------------------------------------------------------------------------------------------------

#[test]
fn null_arrays_with_a_length_are_errors() {
    type Case = (&'static str, fn(&Slave) -> fmi2Status, &'static str);
    let cases: [Case; 12] = [
        ("fmi2GetReal", |s| unsafe { fmi2GetReal(s.c, null(), 1, &mut 0.0) }, "vr is NULL"),
        ("fmi2GetReal", |s| unsafe { fmi2GetReal(s.c, &s.vr("x"), 1, null_mut()) }, "value is NULL"),
        ("fmi2SetReal", |s| unsafe { fmi2SetReal(s.c, null(), 1, &1.0) }, "vr is NULL"),
        ("fmi2SetReal", |s| unsafe { fmi2SetReal(s.c, &s.vr("torque"), 1, null()) }, "value is NULL"),
        ("fmi2GetInteger", |s| unsafe { fmi2GetInteger(s.c, null(), 2, null_mut()) }, "is NULL"),
        ("fmi2SetInteger", |s| unsafe { fmi2SetInteger(s.c, &s.vr("dynamics"), 1, null()) }, "value is NULL"),
        ("fmi2GetBoolean", |s| unsafe { fmi2GetBoolean(s.c, &s.vr("hold"), 1, null_mut()) }, "value is NULL"),
        ("fmi2SetBoolean", |s| unsafe { fmi2SetBoolean(s.c, null(), 1, &1) }, "vr is NULL"),
        ("fmi2GetString", |s| unsafe { fmi2GetString(s.c, &0, 1, null_mut()) }, "value is NULL"),
        ("fmi2SetString", |s| unsafe { fmi2SetString(s.c, &0, 1, null()) }, "value is NULL"),
        ("fmi2SetString", |s| unsafe { fmi2SetString(s.c, &0, 1, &null()) }, "value[0] is NULL"),
        ("fmi2SetDebugLogging", |s| unsafe { fmi2SetDebugLogging(s.c, 1, 1, null()) }, "categories is NULL"),
    ];
    for (function, call, needle) in cases {
        let slave = initialized();
        slave.refused(|| call(&slave), ERROR, &[function, needle]);
    }
}

#[test]
fn empty_arrays_may_be_null() {
    let slave = initialized();
    let calls: [(&str, fmi2Status); 8] = unsafe {
        [
            ("fmi2GetReal", fmi2GetReal(slave.c, null(), 0, null_mut())),
            ("fmi2GetInteger", fmi2GetInteger(slave.c, null(), 0, null_mut())),
            ("fmi2GetBoolean", fmi2GetBoolean(slave.c, null(), 0, null_mut())),
            ("fmi2GetString", fmi2GetString(slave.c, null(), 0, null_mut())),
            ("fmi2SetReal", fmi2SetReal(slave.c, null(), 0, null())),
            ("fmi2SetInteger", fmi2SetInteger(slave.c, null(), 0, null())),
            ("fmi2SetBoolean", fmi2SetBoolean(slave.c, null(), 0, null())),
            ("fmi2SetString", fmi2SetString(slave.c, null(), 0, null())),
        ]
    };
    for (function, status) in calls {
        slave.ok(status, function);
    }
    slave.ok(slave.step(0.0, 1e-3), "fmi2DoStep after the empty calls");
}

#[test]
fn unknown_and_wrongly_typed_value_references_are_errors_naming_them() {
    type Case = (&'static str, fn(&Slave) -> fmi2Status, &'static [&'static str]);
    let cases: [Case; 8] = [
        ("fmi2GetReal", |s| unsafe { fmi2GetReal(s.c, &999, 1, &mut 0.0) }, &["unknown value reference 999"]),
        ("fmi2SetReal", |s| unsafe { fmi2SetReal(s.c, [s.vr("torque"), 4000].as_ptr(), 2, [1.0, 2.0].as_ptr()) }, &["4000"]),
        ("fmi2GetInteger", |s| unsafe { fmi2GetInteger(s.c, &s.vr("x"), 1, &mut 0) }, &["'x'", "Real", "Integer"]),
        ("fmi2GetBoolean", |s| unsafe { fmi2GetBoolean(s.c, &s.vr("theta"), 1, &mut 0) }, &["'theta'", "Boolean"]),
        ("fmi2GetReal", |s| unsafe { fmi2GetReal(s.c, &s.vr("hold"), 1, &mut 0.0) }, &["'hold'", "Boolean", "Real"]),
        ("fmi2GetReal", |s| unsafe { fmi2GetReal(s.c, &s.vr("dynamics"), 1, &mut 0.0) }, &["'dynamics'", "Real"]),
        ("fmi2SetBoolean", |s| unsafe { fmi2SetBoolean(s.c, &s.vr("torque"), 1, &1) }, &["'torque'", "Boolean"]),
        ("fmi2GetString", |s| unsafe { fmi2GetString(s.c, &s.vr("x"), 1, &mut null()) }, &["'x'", "String"]),
    ];
    for (function, call, needles) in cases {
        let slave = initialized();
        let torque = slave.get_real("torque");
        let message = slave.refused(|| call(&slave), ERROR, needles);
        assert!(message.text.starts_with(function), "{message:?}");
        // A refused call changes nothing, not even its valid entries.
        assert_eq!(slave.get_real("torque"), torque);
    }
}

#[test]
fn parameters_and_outputs_cannot_be_set_after_initialization() {
    for (name, value) in [("rod_mass", 3.0), ("gravity", 1.6), ("x", 1.0), ("omega", 0.1)] {
        let slave = initialized();
        let before = slave.get_real(name);
        slave.refused(|| slave.set_real(name, value), ERROR, &["fmi2SetReal", &format!("'{name}'"), "StepComplete"]);
        assert_eq!(slave.get_real(name), before);
    }
    let slave = initialized();
    slave.refused(|| slave.set_integer("dynamics", 2), ERROR, &["fmi2SetInteger", "'dynamics'", "StepComplete"]);
    // Inputs can be set between steps.
    let slave = initialized();
    slave.ok(slave.set_real("torque", 1.0), "fmi2SetReal(torque)");
    slave.ok(slave.set_boolean("hold", true), "fmi2SetBoolean(hold)");
}

#[test]
fn non_finite_reals_are_refused_and_change_nothing() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        // Before initialization, with a valid entry in the same call.
        let slave = plant();
        slave.ok(slave.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
        slave.enter_initialization();
        slave.refused(|| slave.set_reals(&[("torque", 2.0), ("rod_mass", 4.0), ("theta", bad)]), ERROR, &["fmi2SetReal", "'theta'", "not a finite number"]);
        assert_eq!(slave.get_real("torque"), 0.0);
        assert_eq!(slave.get_real("rod_mass"), 2.0);
        assert_eq!(slave.get_real("theta"), PAPER_TILT);

        // Between steps.
        let slave = initialized();
        slave.ok(slave.set_real("torque", 0.5), "fmi2SetReal(torque)");
        slave.refused(|| slave.set_real("torque", bad), ERROR, &["'torque'", &format!("{bad}")]);
        assert_eq!(slave.get_real("torque"), 0.5);
    }
    let slave = plant();
    slave.refused(|| slave.set_real("gravity", f64::NAN), ERROR, &["'gravity'", "NaN"]);
}

#[test]
fn enumeration_values_out_of_range_are_refused() {
    for bad in [0, 4, -1, i32::MAX] {
        let slave = plant();
        slave.refused(|| slave.set_integer("dynamics", bad), ERROR, &["'dynamics'", &format!("{bad}"), "[1, 3]"]);
        assert_eq!(slave.get_integer("dynamics"), 1);
    }
    for good in 1..=3 {
        let slave = plant();
        slave.ok(slave.set_integer("dynamics", good), "fmi2SetInteger(dynamics)");
        slave.initialize(None);
        assert_eq!(slave.get_integer("dynamics"), good);
    }
}

// ------------------------------------------------------------------------------------------------------------
// Logging
// ------------------------------------------------------------------------------------------------------------

fn set_debug_logging(slave: &Slave, on: bool, categories: &[&CStr]) -> fmi2Status {
    let pointers: Vec<*const c_char> = categories.iter().map(|c| c.as_ptr()).collect();
    unsafe { fmi2SetDebugLogging(slave.c, on as fmi2Boolean, pointers.len(), pointers.as_ptr()) }
}

#[test]
fn debug_logging_refuses_unknown_categories_and_bytes_that_are_not_utf8() {
    let slave = plant();
    slave.refused(|| set_debug_logging(&slave, true, &[c"logEvents", c"log\xffCalls"]), ERROR, &["fmi2SetDebugLogging", "categories[1]", "UTF-8"]);

    let slave = plant();
    slave.refused(|| set_debug_logging(&slave, true, &[c"logEverything"]), ERROR, &["fmi2SetDebugLogging", "unknown log category 'logEverything'", "logEvents"]);

    let slave = plant();
    slave.refused(|| unsafe { fmi2SetDebugLogging(slave.c, 1, 1, &null()) }, ERROR, &["categories[0] is NULL"]);
}

/// Steps an instance whose rod starts near the horizontal through its turning over (an event), returning the
/// log categories that arrived while it did.
fn categories_while_the_rod_turns_over(slave: &Slave) -> Vec<String> {
    slave.ok(slave.set_real("theta", 1.5), "fmi2SetReal(theta)");
    slave.initialize(None);
    slave.log.take();
    slave.step_to(0.0, 0.5, 0.05);
    let mut categories: Vec<String> = slave.log.take().into_iter().map(|m| m.category).collect();
    categories.dedup();
    categories
}

#[test]
fn debug_logging_filters_by_category() {
    // Everything on at instantiation: events and calls.
    let slave = Slave::with_logging(PLANT, true);
    let all = categories_while_the_rod_turns_over(&slave);
    assert!(all.contains(&"logEvents".to_string()) && all.contains(&"logCalls".to_string()), "{all:?}");

    // Events switched off: calls still arrive, events do not.
    let slave = Slave::with_logging(PLANT, true);
    slave.ok(set_debug_logging(&slave, false, &[c"logEvents"]), "fmi2SetDebugLogging");
    let got = categories_while_the_rod_turns_over(&slave);
    assert!(!got.contains(&"logEvents".to_string()) && got.contains(&"logCalls".to_string()), "{got:?}");

    // Everything off (no category named), then only events on.
    let slave = Slave::with_logging(PLANT, true);
    slave.ok(set_debug_logging(&slave, false, &[]), "fmi2SetDebugLogging(off)");
    slave.ok(set_debug_logging(&slave, true, &[c"logEvents"]), "fmi2SetDebugLogging(logEvents)");
    assert_eq!(categories_while_the_rod_turns_over(&slave), ["logEvents"]);

    // Logging off at instantiation, then logAll on: everything.
    let slave = Slave::with_logging(PLANT, false);
    slave.ok(set_debug_logging(&slave, true, &[c"logAll"]), "fmi2SetDebugLogging(logAll)");
    let got = categories_while_the_rod_turns_over(&slave);
    assert!(got.contains(&"logEvents".to_string()) && got.contains(&"logCalls".to_string()), "{got:?}");

    // Logging off and nothing switched on: no message at all while stepping.
    let slave = Slave::with_logging(PLANT, false);
    assert_eq!(categories_while_the_rod_turns_over(&slave), Vec::<String>::new());
}

#[test]
fn messages_arrive_through_a_percent_s_format_intact() {
    let slave = Slave::with_logging(PLANT, true);
    let tricky = c"100% %s %n %x %%";
    slave.refused(|| set_debug_logging(&slave, true, &[tricky]), ERROR, &[tricky.to_str().unwrap()]);
    slave.ok(unsafe { fmi2Reset(slave.c) }, "fmi2Reset");
    categories_while_the_rod_turns_over(&slave);
    slave.step(0.0, -1.0);
    let messages = slave.log.messages();
    assert!(!messages.is_empty());
    for m in messages {
        assert_eq!(m.format, "%s", "{m:?}");
        assert_eq!(m.instance, PLANT);
    }
}

// ------------------------------------------------------------------------------------------------------------
// Stepping and time
// ------------------------------------------------------------------------------------------------------------

#[test]
fn bad_step_sizes_and_communication_points_are_errors() {
    let cases: [(f64, f64, &[&str]); 8] = [
        (0.0, 0.0, &["h = 0", "positive"]),
        (0.0, -1e-3, &["h = -0.001"]),
        (0.0, f64::NAN, &["h = NaN"]),
        (0.0, f64::INFINITY, &["h = inf"]),
        (f64::NAN, 1e-3, &["t = NaN"]),
        (0.5, 1e-3, &["t = 0.5", "time 0"]),
        (-1e-3, 1e-3, &["t = -0.001"]),
        (1e-6, 1e-3, &["t = 0.000001"]),
    ];
    for (t, h, needles) in cases {
        let slave = initialized();
        let before = slave.real_values();
        let message = slave.refused(|| slave.step(t, h), ERROR, needles);
        assert!(message.text.starts_with("fmi2DoStep"), "{message:?}");
        assert_eq!(slave.real_values(), before, "a refused step changes nothing");
    }
    // After some steps the instance's time is where they ended, not where they began.
    let slave = initialized();
    slave.ok(slave.step(0.0, 0.1), "fmi2DoStep");
    slave.refused(|| slave.step(0.0, 0.1), ERROR, &["t = 0", "time 0.1"]);
}

#[test]
fn a_step_too_small_to_move_the_clock_is_an_error() {
    // At t = 1, 1e-17 is below half an ulp: t + h == t, so the plant would integrate while the clock stood still.
    let slave = initialized();
    slave.ok(slave.step(0.0, 1.0), "fmi2DoStep to 1 s");
    let before = slave.real_values();
    slave.refused(|| slave.step(1.0, 1e-17), ERROR, &["h = 0.00000000000000001", "too small", "t = 1"]);
    assert_eq!(slave.real_values(), before, "a refused step changes nothing");
}

#[test]
fn drifted_communication_points_are_accepted() {
    let slave = initialized();
    slave.ok(slave.step(0.0, 0.1), "fmi2DoStep");
    slave.ok(slave.step(0.1 + 1e-13, 0.1), "fmi2DoStep at t + 1e-13");
    slave.ok(slave.step(0.2 - 1e-13, 0.1), "fmi2DoStep at t - 1e-13");
    // A clock accumulated by float addition (0.1 + 0.1 + 0.1 = 0.30000000000000004 ...), with a step size that
    // varies by 1e-15 relative.
    let slave = initialized();
    let mut t = 0.0;
    for i in 0..100 {
        let h = 0.01 * (1.0 + if i % 2 == 0 { 1e-15 } else { -1e-15 });
        slave.ok(slave.step(t, h), &format!("step {i} at t = {t}"));
        t += h;
    }
    assert!((slave.last_successful_time() - 1.0).abs() < 1e-12);
}

#[test]
fn steps_past_a_defined_stop_time_are_errors() {
    let slave = Slave::new(PLANT);
    slave.initialize(Some(0.5));
    let t = slave.step_to(0.0, 0.5, 0.1);
    assert!((slave.last_successful_time() - 0.5).abs() < 1e-12);
    let before = slave.real_values();
    let message = slave.refused(|| slave.step(t, 0.1), ERROR, &["fmi2DoStep", "stop time 0.5"]);
    assert!(message.text.contains("h = 0.1"), "{message:?}");
    assert_eq!(slave.real_values(), before, "a refused step changes nothing");

    // A clock that lands on the stop time with drift (0.1 added three times is 0.30000000000000004) is not past it.
    let slave = Slave::new(PLANT);
    slave.initialize(Some(0.3));
    slave.step_to(0.0, 0.3, 0.1);
}

#[test]
fn an_undefined_stop_time_is_ignored_whatever_its_value() {
    for garbage in [-1.0, f64::NAN, f64::NEG_INFINITY, 0.0] {
        let slave = plant();
        slave.ok(unsafe { fmi2SetupExperiment(slave.c, 0, f64::NAN, 0.0, 0, garbage) }, "fmi2SetupExperiment");
        slave.enter_initialization();
        slave.exit_initialization();
        slave.step_to(0.0, 2.0, 0.5);
    }
}

#[test]
fn impossible_experiments_are_refused_naming_the_argument() {
    // (tolerance, startTime, stopTime, what the message says). A tolerance that cannot be one is ignored with a
    // warning, not refused (tests/conformance.rs).
    type Case = (Option<f64>, f64, Option<f64>, &'static [&'static str]);
    let cases: [Case; 3] = [
        (None, f64::NAN, None, &["startTime = NaN"]),
        (None, f64::INFINITY, None, &["startTime = inf"]),
        (None, 2.0, Some(1.0), &["stopTime = 1", "startTime = 2"]),
    ];
    for (tolerance, start, stop, needles) in cases {
        let slave = plant();
        let status = slave.setup_experiment(tolerance, start, stop);
        let message = slave.refused_status(status, ERROR, needles);
        assert!(message.text.starts_with("fmi2SetupExperiment"), "{message:?}");
    }
}

#[test]
fn what_real_masters_send_to_setup_experiment_works() {
    // toleranceDefined with 1e-4 (looser than the plant's own accuracy: the plant keeps its accuracy), a start
    // time that is not 0, and visible = loggingOn = 1 at instantiation.
    let log = Log::new();
    let guid = guid(PLANT);
    let callbacks = log.callbacks();
    let c = unsafe { fmi2Instantiate(c"master".as_ptr(), fmi2CoSimulation, guid.as_ptr(), RESOURCES.as_ptr(), &callbacks, 1, 1) };
    assert!(!c.is_null(), "{:#?}", log.messages());
    let slave = Slave::adopt(PLANT, c, log);
    slave.ok(slave.setup_experiment(Some(1e-4), 2.0, Some(3.0)), "fmi2SetupExperiment");
    slave.enter_initialization();
    slave.exit_initialization();
    slave.refused(|| slave.step(0.0, 0.1), ERROR, &["t = 0", "time 2"]);
    let slave = Slave::new(PLANT);
    slave.ok(slave.setup_experiment(Some(1e-4), 2.0, Some(3.0)), "fmi2SetupExperiment");
    slave.enter_initialization();
    slave.exit_initialization();
    let t = slave.step_to(2.0, 3.0, 0.125);
    assert_eq!(t, 3.0);
    assert_eq!(slave.last_successful_time(), 3.0);
    let (_, got) = slave.get_reals(&["x", "v", "theta", "omega"]);
    let want = open_loop_reference(PAPER_TILT, 0.0, 1.0, 20_000);
    assert!(close(&got, &want, 1e-10, 1e-12), "{got:?} vs {want:?}");
}

#[test]
fn a_last_step_of_a_fraction_of_a_picosecond_works() {
    let slave = initialized();
    let last = 1.7e-13;
    slave.ok(slave.step(0.0, 1.0 - last), "fmi2DoStep to just before 1 s");
    slave.ok(slave.step(1.0 - last, last), "fmi2DoStep by 1.7e-13 s");
    assert!((slave.last_successful_time() - 1.0).abs() <= f64::EPSILON);
    // The rod fell freely (torque 0) for one second.
    let want = open_loop_reference(PAPER_TILT, 0.0, 1.0, 20_000);
    let (_, got) = slave.get_reals(&["x", "v", "theta", "omega"]);
    assert!(close(&got, &want, 1e-10, 1e-12), "{got:?} vs {want:?}");
}

#[test]
fn variable_step_sizes_land_at_the_right_time_and_state() {
    let slave = plant();
    slave.ok(slave.set_real("torque", 1.0), "fmi2SetReal(torque)");
    slave.initialize(Some(1.0));
    let sizes: [f64; 7] = [1e-3, 0.037, 0.2, 1e-4, 0.0123, 0.3, 5e-3];
    let mut t = 0.0;
    for i in 0.. {
        let h = sizes[i % sizes.len()].min(1.0 - t);
        slave.ok(slave.step(t, h), &format!("fmi2DoStep(t = {t}, h = {h})"));
        t += h;
        assert!((slave.last_successful_time() - t).abs() <= 1e-15, "{} vs {t}", slave.last_successful_time());
        if t >= 1.0 {
            break;
        }
    }
    let (_, got) = slave.get_reals(&["x", "v", "theta", "omega"]);
    let want = open_loop_reference(PAPER_TILT, 1.0, 1.0, 20_000);
    assert!(close(&got, &want, 1e-10, 1e-12), "{got:?} vs {want:?}");
    // docs/model.md, "Open-loop step": x = 1.8473, v = 3.6751, θ = −0.6582, ω = −2.4942 at t = 1 s.
    assert!(close(&got, &[1.8473, 3.6751, -0.6582, -2.4942], 0.0, 5e-5), "{got:?}");
}

// ------------------------------------------------------------------------------------------------------------
// Parameters
// ------------------------------------------------------------------------------------------------------------

#[test]
fn impossible_parameters_are_refused_at_exit_initialization_naming_them() {
    for (name, value) in [("rod_mass", -1.0), ("wheel_radius", 0.0), ("rod_length", 0.0), ("wheel_inertia", -1e-3)] {
        let slave = plant();
        slave.ok(slave.set_real(name, value), &format!("fmi2SetReal({name} = {value})"));
        slave.ok(slave.setup_experiment(None, 0.0, None), "fmi2SetupExperiment");
        slave.enter_initialization();
        slave.refused(|| unsafe { fmi2ExitInitializationMode(slave.c) }, ERROR, &["fmi2ExitInitializationMode", name]);
        slave.refused(|| slave.step(0.0, 1e-3), ERROR, &["fmi2DoStep"]);
        // A reset brings the paper's values back, and they initialize.
        slave.ok(unsafe { fmi2Reset(slave.c) }, "fmi2Reset");
        slave.initialize(None);
        slave.ok(slave.step(0.0, 1e-3), "fmi2DoStep after the reset");
    }
}

// ------------------------------------------------------------------------------------------------------------
// Asynchronous stepping and status queries
// ------------------------------------------------------------------------------------------------------------

#[test]
fn cancel_step_is_an_error_because_no_step_is_ever_in_progress() {
    let slave = initialized();
    slave.refused(|| unsafe { fmi2CancelStep(slave.c) }, ERROR, &["fmi2CancelStep", "asynchronous step"]);
}

#[test]
fn status_queries_answer_as_the_standard_says() {
    let slave = Slave::with_logging(PLANT, true);
    slave.initialize(None);
    slave.ok(slave.step(0.0, 0.25), "fmi2DoStep");
    slave.log.take();
    // fmi2DoStep never returns fmi2Pending, so there is no asynchronous status to report: fmi2Discard, the
    // standard's answer when the slave cannot provide the status asked for.
    let mut status = -1;
    slave.refused(|| unsafe { fmi2GetStatus(slave.c, DO_STEP_STATUS, &mut status) }, DISCARD, &["fmi2GetStatus", "pending"]);
    slave.refused(|| unsafe { fmi2GetStatus(slave.c, PENDING_STATUS, &mut status) }, DISCARD, &["fmi2GetStatus"]);
    slave.refused(|| unsafe { fmi2GetStringStatus(slave.c, PENDING_STATUS, &mut null()) }, DISCARD, &["fmi2GetStringStatus"]);
    let mut terminated = -1;
    slave.ok(unsafe { fmi2GetBooleanStatus(slave.c, TERMINATED, &mut terminated) }, "fmi2GetBooleanStatus");
    assert_eq!(terminated, 0);
    assert_eq!(slave.last_successful_time(), 0.25);
    // A kind of the wrong type is a status the slave cannot give (fmi2Discard); a number that is no kind at all is
    // an error.
    slave.refused(|| unsafe { fmi2GetRealStatus(slave.c, TERMINATED, &mut 0.0) }, DISCARD, &["fmi2Terminated", "fmi2Real"]);
    let slave = initialized();
    slave.refused(|| unsafe { fmi2GetRealStatus(slave.c, 42, &mut 0.0) }, ERROR, &["42"]);
    // A discarded query leaves the instance stepping.
    let slave = Slave::with_logging(PLANT, true);
    slave.initialize(None);
    assert_eq!(unsafe { fmi2GetStatus(slave.c, DO_STEP_STATUS, &mut status) }, DISCARD);
    slave.ok(slave.step(0.0, 0.1), "fmi2DoStep after a discarded status query");
}

// ------------------------------------------------------------------------------------------------------------
// FMU states
// ------------------------------------------------------------------------------------------------------------

/// The Real values after each of `n` steps of `h` from `t`.
fn trajectory(slave: &Slave, mut t: f64, h: f64, n: usize) -> Vec<Vec<u64>> {
    (0..n)
        .map(|_| {
            slave.ok(slave.step(t, h), "fmi2DoStep");
            t += h;
            slave.real_values()
        })
        .collect()
}

#[test]
fn a_restored_fmu_state_continues_bit_for_bit() {
    let slave = initialized();
    slave.ok(slave.set_real("torque", 1.0), "fmi2SetReal(torque)");
    let t = slave.step_to(0.0, 0.3, 0.01);
    let mut state: fmi2FMUstate = null_mut();
    slave.ok(unsafe { fmi2GetFMUstate(slave.c, &mut state) }, "fmi2GetFMUstate");
    assert!(!state.is_null());
    let first = trajectory(&slave, t, 0.01, 50);

    // Wander off: another torque, more steps, then an error.
    slave.ok(slave.set_real("torque", -3.0), "fmi2SetReal(torque)");
    trajectory(&slave, t + 0.5, 0.02, 10);
    slave.refused(|| slave.step(0.0, 0.0), ERROR, &["fmi2DoStep"]);

    // Restoring leaves the Error state too (the standard's way to continue after an fmi2Error).
    slave.ok(unsafe { fmi2SetFMUstate(slave.c, state) }, "fmi2SetFMUstate");
    assert_eq!(slave.last_successful_time(), t);
    assert_eq!(slave.get_real("torque"), 1.0);
    assert_eq!(trajectory(&slave, t, 0.01, 50), first);

    // A state can be restored again, and a slot can be overwritten with a newer state.
    slave.ok(unsafe { fmi2SetFMUstate(slave.c, state) }, "fmi2SetFMUstate again");
    assert_eq!(trajectory(&slave, t, 0.01, 50), first);
    slave.ok(unsafe { fmi2GetFMUstate(slave.c, &mut state) }, "fmi2GetFMUstate into a used slot");
    let later = slave.real_values();
    trajectory(&slave, t + 0.5, 0.01, 5);
    slave.ok(unsafe { fmi2SetFMUstate(slave.c, state) }, "fmi2SetFMUstate of the newer state");
    assert_eq!(slave.real_values(), later);

    slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut state) }, "fmi2FreeFMUstate");
    assert!(state.is_null(), "fmi2FreeFMUstate leaves the slot NULL");
}

#[test]
fn fmu_state_calls_with_null_arguments() {
    let slave = initialized();
    // A NULL state in the slot: nothing to free, the call is ignored.
    let mut empty: fmi2FMUstate = null_mut();
    slave.ok(unsafe { fmi2FreeFMUstate(slave.c, &mut empty) }, "fmi2FreeFMUstate(&NULL)");
    // No slot at all: "If a null pointer is provided, the call is ignored." (FMI 2.0, 2.1.8)
    slave.ok(unsafe { fmi2FreeFMUstate(slave.c, null_mut()) }, "fmi2FreeFMUstate(NULL)");
    let slave = initialized();
    slave.refused(|| unsafe { fmi2GetFMUstate(slave.c, null_mut()) }, ERROR, &["fmi2GetFMUstate", "the FMUstate argument is NULL"]);
    let slave = initialized();
    slave.refused(|| unsafe { fmi2SetFMUstate(slave.c, null_mut()) }, ERROR, &["fmi2SetFMUstate", "FMUstate is NULL"]);
}
