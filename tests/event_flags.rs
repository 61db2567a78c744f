//! The event flags of Model Exchange, in both standards: at every event the FMU says that its continuous states
//! changed exactly when they did. FMI 2.0.4 (section 3.2.2, fmi2NewDiscreteStates): `valuesOfContinuousStatesChanged`
//! "must return fmi2False" when no state value changed, and FMI 3.0's fmi3UpdateDiscreteStates answers
//! `valuesOfContinuousStatesChanged` alike. The rider's release (the closed loop's and the controller's time event at
//! `t_hold`, the plant's `hold` turned false) changes no state, only the right-hand side, which jumps there: the
//! flag is false, and the importer's solver must restart at the event because it left Event Mode (FMI 3.0,
//! section 3.1: a hybrid ODE solver must "restart the integration algorithm when leaving Event Mode"), not
//! because of the flag. `hold` turned true stops a turning rod (omega reset to 0): the flag is true.
//!
//! Each case runs through the C exports of both standards (fmi2NewDiscreteStates, fmi3UpdateDiscreteStates), in
//! process.

mod common;

use std::ffi::{c_char, c_void, CStr, CString};
use std::ptr::null_mut;

use common::*;
use segway_fmu::fmi2::exports::*;
use segway_fmu::fmi3::exports as fmi3;

/// What a Model Exchange importer does with an instance, in either standard.
trait ModelExchangeInstance {
    fn initialized(identifier: &'static str) -> Self
    where
        Self: Sized;
    /// The event iteration in Event Mode: (valuesOfContinuousStatesChanged, nominalsOfContinuousStatesChanged,
    /// the next time event).
    fn update(&self) -> (bool, bool, Option<f64>);
    fn enter_continuous_time_mode(&self);
    fn enter_event_mode(&self);
    fn set_time(&self, t: f64);
    fn set_states(&self, x: &[f64; 4]);
    fn states(&self) -> [f64; 4];
    fn derivatives(&self) -> [f64; 4];
    fn set_hold(&self, hold: bool);
    fn mode(&self) -> i32;
}

impl ModelExchangeInstance for Slave {
    fn initialized(identifier: &'static str) -> Slave {
        let me = Slave::model_exchange(identifier);
        me.initialize(None);
        me
    }

    fn update(&self) -> (bool, bool, Option<f64>) {
        let mut info = no_event_info();
        self.ok(unsafe { fmi2NewDiscreteStates(self.c, &mut info) }, "fmi2NewDiscreteStates");
        assert_eq!(info.newDiscreteStatesNeeded, 0, "one pass of the event iteration");
        let next = (info.nextEventTimeDefined != 0).then_some(info.nextEventTime);
        (info.valuesOfContinuousStatesChanged != 0, info.nominalsOfContinuousStatesChanged != 0, next)
    }

    fn enter_continuous_time_mode(&self) {
        self.ok(unsafe { fmi2EnterContinuousTimeMode(self.c) }, "fmi2EnterContinuousTimeMode");
    }

    fn enter_event_mode(&self) {
        self.ok(unsafe { fmi2EnterEventMode(self.c) }, "fmi2EnterEventMode");
    }

    fn set_time(&self, t: f64) {
        self.ok(unsafe { fmi2SetTime(self.c, t) }, "fmi2SetTime");
    }

    fn set_states(&self, x: &[f64; 4]) {
        self.ok(unsafe { fmi2SetContinuousStates(self.c, x.as_ptr(), 4) }, "fmi2SetContinuousStates");
    }

    fn states(&self) -> [f64; 4] {
        let mut x = [f64::NAN; 4];
        self.ok(unsafe { fmi2GetContinuousStates(self.c, x.as_mut_ptr(), 4) }, "fmi2GetContinuousStates");
        x
    }

    fn derivatives(&self) -> [f64; 4] {
        let mut dx = [f64::NAN; 4];
        self.ok(unsafe { fmi2GetDerivatives(self.c, dx.as_mut_ptr(), 4) }, "fmi2GetDerivatives");
        dx
    }

    fn set_hold(&self, hold: bool) {
        self.ok(self.set_boolean("hold", hold), "fmi2SetBoolean(hold)");
    }

    fn mode(&self) -> i32 {
        self.get_integer("mode")
    }
}

unsafe extern "C" fn ignore(_: fmi3::fmi3InstanceEnvironment, _: fmi3::fmi3Status, _: fmi3::fmi3String, message: fmi3::fmi3String) {
    // Only calls that fail log here (logging is off), and every call below must succeed: show why it did not.
    eprintln!("{}", CStr::from_ptr(message as *const c_char).to_string_lossy());
}

/// An FMI 3.0 Model Exchange instance, freed when dropped.
struct Fmi3 {
    instance: fmi3::fmi3Instance,
    identifier: &'static str,
}

impl Drop for Fmi3 {
    fn drop(&mut self) {
        unsafe { fmi3::fmi3FreeInstance(self.instance) };
    }
}

impl Fmi3 {
    fn ok(&self, status: fmi3::fmi3Status, what: &str) {
        assert_eq!(status, 0, "{}: {what}", self.identifier);
    }

    /// Value references are the table's positions in both standards, so the FMI 2.0 description names them.
    fn vr(&self, name: &str) -> u32 {
        description(self.identifier).model_variable_by_name(name).unwrap().value_reference
    }
}

impl ModelExchangeInstance for Fmi3 {
    fn initialized(identifier: &'static str) -> Fmi3 {
        let token = CString::new(segway_fmu::registry::entry(identifier).unwrap().instantiation_token()).unwrap();
        let instance = unsafe {
            fmi3::fmi3InstantiateModelExchange(
                c"flags".as_ptr(), token.as_ptr(), c"/tmp/resources/".as_ptr(), 0, 0, null_mut::<c_void>(), Some(ignore),
            )
        };
        assert!(!instance.is_null());
        let me = Fmi3 { instance, identifier };
        me.ok(unsafe { fmi3::fmi3EnterInitializationMode(instance, 0, 0.0, 0.0, 0, 0.0) }, "fmi3EnterInitializationMode");
        me.ok(unsafe { fmi3::fmi3ExitInitializationMode(instance) }, "fmi3ExitInitializationMode");
        me
    }

    fn update(&self) -> (bool, bool, Option<f64>) {
        let (mut again, mut terminate, mut nominals, mut values, mut defined, mut next) = (true, true, true, true, true, f64::NAN);
        let status = unsafe {
            fmi3::fmi3UpdateDiscreteStates(self.instance, &mut again, &mut terminate, &mut nominals, &mut values, &mut defined, &mut next)
        };
        self.ok(status, "fmi3UpdateDiscreteStates");
        assert!(!again && !terminate, "one pass of the event iteration");
        (values, nominals, defined.then_some(next))
    }

    fn enter_continuous_time_mode(&self) {
        self.ok(unsafe { fmi3::fmi3EnterContinuousTimeMode(self.instance) }, "fmi3EnterContinuousTimeMode");
    }

    fn enter_event_mode(&self) {
        self.ok(unsafe { fmi3::fmi3EnterEventMode(self.instance) }, "fmi3EnterEventMode");
    }

    fn set_time(&self, t: f64) {
        self.ok(unsafe { fmi3::fmi3SetTime(self.instance, t) }, "fmi3SetTime");
    }

    fn set_states(&self, x: &[f64; 4]) {
        self.ok(unsafe { fmi3::fmi3SetContinuousStates(self.instance, x.as_ptr(), 4) }, "fmi3SetContinuousStates");
    }

    fn states(&self) -> [f64; 4] {
        let mut x = [f64::NAN; 4];
        self.ok(unsafe { fmi3::fmi3GetContinuousStates(self.instance, x.as_mut_ptr(), 4) }, "fmi3GetContinuousStates");
        x
    }

    fn derivatives(&self) -> [f64; 4] {
        let mut dx = [f64::NAN; 4];
        let status = unsafe { fmi3::fmi3GetContinuousStateDerivatives(self.instance, dx.as_mut_ptr(), 4) };
        self.ok(status, "fmi3GetContinuousStateDerivatives");
        dx
    }

    fn set_hold(&self, hold: bool) {
        let (vr, value) = (self.vr("hold"), hold as u8);
        self.ok(unsafe { fmi3::fmi3SetBoolean(self.instance, &vr, 1, &value, 1) }, "fmi3SetBoolean(hold)");
    }

    fn mode(&self) -> i32 {
        let (vr, mut mode) = (self.vr("mode"), 0);
        self.ok(unsafe { fmi3::fmi3GetInt32(self.instance, &vr, 1, &mut mode, 1) }, "fmi3GetInt32(mode)");
        mode
    }
}

/// The closed loop's release at `t_hold` = 3 s: a time event that switches the mode, after which the states are
/// where they were and the right-hand side is another one (the torque jumps from mode 1's law to mode 2's).
fn the_closed_loops_release_changes_no_state_but_the_right_hand_side<I: ModelExchangeInstance>(standard: &str) {
    let me = I::initialized("Segway");
    assert_eq!(me.update(), (false, false, Some(3.0)), "{standard}: the release announced at initialization");
    me.enter_continuous_time_mode();
    // A state in motion, as an integrator would have reached it just before the release.
    let x = [6.5, 2.4, std::f64::consts::PI / 12.0, 0.0];
    me.set_time(3.0);
    me.set_states(&x);
    let before = me.derivatives();
    me.enter_event_mode();
    let (values_changed, nominals_changed, next) = me.update();
    assert!(!values_changed, "{standard}: no state changed at the release, so valuesOfContinuousStatesChanged is false");
    assert!(!nominals_changed, "{standard}: nor did a nominal");
    assert_eq!(next, None, "{standard}: no event after the release");
    assert_eq!(me.mode(), 2, "{standard}");
    assert_eq!(me.states(), x, "{standard}: the states are untouched");
    me.enter_continuous_time_mode();
    let after = me.derivatives();
    assert_eq!((before[0], after[0]), (x[1], x[1]), "{standard}: der(x) = v on both sides");
    assert!((before[1] - after[1]).abs() > 0.1, "{standard}: der(v) jumps at the release: {before:?} -> {after:?}");
    assert!(after[3] != 0.0 && before[3] == 0.0, "{standard}: the rod turns only after the release: {before:?} -> {after:?}");
}

/// The plant's `hold`: turned true it stops the rod (omega reset to 0, a state change); turned false it changes
/// no state, and only the right-hand side (theta and omega evolve again); turned true on a rod at rest it changes
/// nothing either.
fn the_plants_hold_reports_exactly_the_state_it_resets<I: ModelExchangeInstance>(standard: &str) {
    let me = I::initialized("SegwayPlant");
    assert_eq!(me.update(), (false, false, None), "{standard}");
    me.enter_continuous_time_mode();
    let turning = [0.5, 1.0, 0.2, 0.7];
    me.set_states(&turning);
    me.enter_event_mode();
    me.set_hold(true);
    assert!(me.update().0, "{standard}: hold stops the turning rod: a state reset");
    let held = me.states();
    assert_eq!(held, [0.5, 1.0, 0.2, 0.0], "{standard}");
    me.enter_continuous_time_mode();
    let while_held = me.derivatives();
    assert_eq!((while_held[2], while_held[3]), (0.0, 0.0), "{standard}: held, theta and omega stand still");

    me.enter_event_mode();
    me.set_hold(false);
    assert_eq!(me.update(), (false, false, None), "{standard}: the release changes no state");
    assert_eq!(me.states(), held, "{standard}");
    me.enter_continuous_time_mode();
    let released = me.derivatives();
    assert!(released[3] > 0.1, "{standard}: released, the rod falls (der(omega) jumps from 0): {released:?}");
    assert!((released[1] - while_held[1]).abs() <= 1e-12, "{standard}: der(v) is the same equation at omega = 0");

    me.set_states(&[0.5, 1.0, 0.2, 0.0]);
    me.enter_event_mode();
    me.set_hold(true);
    assert!(!me.update().0, "{standard}: holding a rod that does not turn resets nothing");
}

/// The controller has no states: its release changes none.
fn the_controllers_release_changes_no_state<I: ModelExchangeInstance>(standard: &str) {
    let me = I::initialized("SegwayController");
    assert_eq!(me.update(), (false, false, Some(3.0)), "{standard}");
    me.enter_continuous_time_mode();
    me.set_time(3.0);
    me.enter_event_mode();
    assert_eq!(me.update(), (false, false, None), "{standard}: the release");
    assert_eq!(me.mode(), 2, "{standard}");
}

#[test]
fn the_closed_loops_release_says_no_state_changed_in_both_standards() {
    the_closed_loops_release_changes_no_state_but_the_right_hand_side::<Slave>("FMI 2.0");
    the_closed_loops_release_changes_no_state_but_the_right_hand_side::<Fmi3>("FMI 3.0");
}

#[test]
fn the_plants_hold_says_a_state_changed_exactly_when_omega_is_reset_in_both_standards() {
    the_plants_hold_reports_exactly_the_state_it_resets::<Slave>("FMI 2.0");
    the_plants_hold_reports_exactly_the_state_it_resets::<Fmi3>("FMI 3.0");
}

#[test]
fn the_controllers_release_says_no_state_changed_in_both_standards() {
    the_controllers_release_changes_no_state::<Slave>("FMI 2.0");
    the_controllers_release_changes_no_state::<Fmi3>("FMI 3.0");
}
