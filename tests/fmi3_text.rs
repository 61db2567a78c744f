//! FMI 3.0.2 read a third time against the FMUs, through the C ABI in process, each test quoting the text it
//! checks: what `needsCompletedIntegratorStep` promises (3.4) and what the documentation page says of it, the
//! dependency queries of a known and before fmi3ExitInitializationMode (2.2.10, 2.3.1), and the words of the
//! messages (the standard's own modes, attributes and the real range of value references).
#![allow(clippy::missing_safety_doc)]

mod fmi3_common;

use std::collections::BTreeMap;

use fmi3_common::*;
use segway_fmu::core::State;
use segway_fmu::fmi3::exports::*;
use segway_fmu::registry::MODELS;

const PLANT: &str = "SegwayPlant";

/// The value of `attribute` on the first element `element` of `xml`.
fn attribute(xml: &str, element: &str, attribute: &str) -> String {
    let at = xml.find(&format!("<{element} ")).unwrap_or_else(|| panic!("no <{element}>"));
    let tag = &xml[at..at + xml[at..].find('>').unwrap()];
    let value = &tag[tag.find(&format!(" {attribute}=\"")).unwrap_or_else(|| panic!("<{element}> has no {attribute}"))
        + attribute.len()
        + 3..];
    value[..value.find('"').unwrap()].to_string()
}

/// fmi3UpdateDiscreteStates, and fmi3EnterContinuousTimeMode after it.
fn into_continuous_time_mode(fmu: &Fmu3) {
    let mut b = [false; 5];
    let mut next = 0.0;
    let [a, c, d, e, g] = &mut b;
    fmu.ok(unsafe { fmi3UpdateDiscreteStates(fmu.instance, a, c, d, e, g, &mut next) }, "update");
    fmu.ok(unsafe { fmi3EnterContinuousTimeMode(fmu.instance) }, "continuous-time mode");
}

/// fmi3CompletedIntegratorStep: (status, enterEventMode).
fn completed(fmu: &Fmu3) -> (fmi3Status, bool) {
    let (mut enter, mut terminate) = (false, false);
    let status = unsafe { fmi3CompletedIntegratorStep(fmu.instance, 1, &mut enter, &mut terminate) };
    (status, enter)
}

// ------------------------------------------------------------------------------------------------------------
// 3.4: needsCompletedIntegratorStep
// ------------------------------------------------------------------------------------------------------------

#[test]
fn fmi3_completed_integrator_step_has_effects_so_every_description_says_it_is_needed() {
    // 3.4, needsCompletedIntegratorStep: "If true, function fmi3CompletedIntegratorStep must be called after every
    // completed step of the integration algorithm. If false and the function is called anyway, it has no effect."
    for model in MODELS {
        let id = model.identifier;
        // The call's effects. In every model: past the stop time it is an error (2.3.2: "If the environment tries
        // to compute past stopTime, the FMU has to return fmi3Status = fmi3Error").
        let fmu = Fmu3::new(id, Kind::ModelExchange);
        fmu.ok(unsafe { fmi3EnterInitializationMode(fmu.instance, 0, 0.0, 0.0, 1, 1.0) }, "enter");
        fmu.ok(unsafe { fmi3ExitInitializationMode(fmu.instance) }, "exit");
        into_continuous_time_mode(&fmu);
        fmu.ok(unsafe { fmi3SetTime(fmu.instance, 0.5) }, "fmi3SetTime(0.5)");
        assert_eq!(completed(&fmu), (OK, false), "{id}: within the stop time, nothing to do");
        fmu.ok(unsafe { fmi3SetTime(fmu.instance, 1.5) }, "fmi3SetTime(1.5)");
        let mut effects = vec![];
        if completed(&fmu).0 == ERROR {
            effects.push("refuses a step past the stop time");
        }
        // In the plant: the event that takes a `hold` set in Continuous-Time Mode.
        if id == PLANT {
            let fmu = Fmu3::new(id, Kind::ModelExchange);
            fmu.initialize();
            into_continuous_time_mode(&fmu);
            fmu.ok(unsafe { fmi3SetTime(fmu.instance, 0.1) }, "fmi3SetTime(0.1)");
            let (vr, hold) = (reference(id, "hold"), 1u8);
            assert_eq!(unsafe { fmi3SetBoolean(fmu.instance, &vr, 1, &hold, 1) }, WARNING);
            if completed(&fmu) == (OK, true) {
                effects.push("asks for the event that takes the new hold");
            }
            assert_eq!(effects.len(), 2, "{id}: {effects:?}");
        }
        assert!(!effects.is_empty(), "{id}: the call has its effects");
        let description = (model.description3)();
        assert_eq!(attribute(&description, "ModelExchange", "needsCompletedIntegratorStep"), "true", "{id}: {effects:?}");
        // FMI 2.0.4, 3.3.1, completedIntegratorStepNotNeeded: "If true, function fmi2CompletedIntegratorStep need
        // not to be called": the same call, the same effects, so false there.
        assert_eq!(attribute(&(model.description)(), "ModelExchange", "completedIntegratorStepNotNeeded"), "false", "{id}");
    }
}

#[test]
fn the_documentation_page_says_of_the_completed_step_what_each_description_says() {
    // The page (the same bytes in both standards' archives) names each standard's attribute with its value.
    for model in MODELS {
        let id = model.identifier;
        let page = (model.documentation)();
        let fmi2 = attribute(&(model.description)(), "ModelExchange", "completedIntegratorStepNotNeeded");
        let fmi3 = attribute(&(model.description3)(), "ModelExchange", "needsCompletedIntegratorStep");
        let item = |call: &str| {
            let at = page.find(&format!("<li><code>{call}</code>")).unwrap_or_else(|| panic!("{id}: no item on {call}"));
            page[at..at + page[at..].find("</li>").unwrap()].to_string()
        };
        let (two, three) = (item("fmi2CompletedIntegratorStep"), item("fmi3CompletedIntegratorStep"));
        assert!(two.contains(&format!("completedIntegratorStepNotNeeded = {fmi2}")), "{id}: {two}");
        assert!(three.contains(&format!("needsCompletedIntegratorStep = {fmi3}")), "{id}: {three}");
        for (text, needed) in [(&two, fmi2 == "false"), (&three, fmi3 == "true")] {
            assert_eq!(text.contains("</code> needed"), needed, "{id}: {text}");
            assert_eq!(text.contains("not needed"), !needed, "{id}: {text}");
        }
        // Why, in the model's own terms: only the plant has a discrete input to take at the event.
        assert_eq!(two.contains("discrete input"), id == PLANT, "{id}: {two}");
    }
}

// ------------------------------------------------------------------------------------------------------------
// 2.2.10, 2.3.1: the dependency queries
// ------------------------------------------------------------------------------------------------------------

/// fmi3GetNumberOfVariableDependencies of `vr`, and the message it logged.
fn number_of_dependencies(fmu: &Fmu3, vr: u32) -> (fmi3Status, usize, Option<String>) {
    let count = fmu.log.lock().unwrap().len();
    let mut n = usize::MAX;
    let status = unsafe { fmi3GetNumberOfVariableDependencies(fmu.instance, vr, &mut n) };
    let message = fmu.log.lock().unwrap()[count..].iter().map(|m| m.2.clone()).find(|m| m.contains("value reference"));
    (status, n, message)
}

/// Every Float64, Int32, Int64 and Boolean the FMI 3.0 description declares: value reference, name and causality.
fn declared(id: &str) -> Vec<(u32, String, String)> {
    let description = (segway_fmu::registry::entry(id).unwrap().description3)();
    let types = ["<Float64 ", "<Int32 ", "<Int64 ", "<Boolean ", "<Enumeration "];
    description
        .lines()
        .map(str::trim_start)
        .filter(|l| types.iter().any(|t| l.starts_with(t)))
        .map(|l| {
            let value = |a: &str| l.find(&format!(" {a}=\"")).map(|at| l[at + a.len() + 3..].split('"').next().unwrap().to_string());
            (value("valueReference").unwrap().parse().unwrap(), value("name").unwrap(), value("causality").unwrap_or("local".into()))
        })
        .collect()
}

#[test]
fn a_known_has_no_dependencies_and_the_answer_follows_exit_initialization_mode() {
    // 2.2.10: "If this function is called before the fmi3ExitInitializationMode call, it returns the initial
    // dependencies. If this function is called after the fmi3ExitInitializationMode call, it returns the runtime
    // dependencies." 2.3.1: an fmi3Error "the FMU is in the state Terminated" afterwards: an error ends the
    // instance, so a query of a known, which has no dependencies, answers 0 rather than an error.
    let mut walked = BTreeMap::new();
    for model in MODELS {
        let id = model.identifier;
        let variables = declared(id);
        let last = variables.iter().map(|v| v.0).max().unwrap();
        for (kind, state) in [
            (Kind::ModelExchange, State::Instantiated),
            (Kind::ModelExchange, State::InitializationMode),
            (Kind::ModelExchange, State::EventMode),
            (Kind::ModelExchange, State::ContinuousTimeMode),
            (Kind::CoSimulation, State::StepComplete),
        ] {
            let fmu = Fmu3::in_state(id, kind, state);
            let mut answers = vec![];
            for (vr, name, causality) in &variables {
                let (status, n, message) = number_of_dependencies(&fmu, *vr);
                answers.push(if status == OK { n.to_string() } else { format!("status {status}") });
                let known = matches!(causality.as_str(), "input" | "parameter" | "independent");
                if known {
                    assert_eq!((status, n), (OK, 0), "{id} {state:?}: '{name}' is a known: {message:?}");
                }
                if status != OK {
                    let line = format!("{id} {state:?} '{name}': {}", message.clone().unwrap_or_default());
                    walked.insert(line, ());
                }
            }
            println!("{id} {state:?}: the number of dependencies of value references 0 to {last}: {}", answers.join(" "));
            let refused: Vec<&String> = walked.keys().filter(|l| l.starts_with(&format!("{id} {state:?} "))).collect();
            assert_eq!(fmu_state_still(&fmu, state), OK, "{id} {state:?}: the walk left the instance usable: {refused:#?}");
            // A value reference of no variable stays an error, naming the real range.
            let (status, _, message) = number_of_dependencies(&fmu, last + 1);
            assert_eq!(status, ERROR, "{id} {state:?}");
            let message = message.unwrap();
            assert!(message.contains(&format!("value references 0 to {last}")), "{id}: {message}");
        }
    }
    // What the walk refused (locals and calculated parameters that are no unknown of the mode), for the record.
    for line in walked.keys() {
        println!("refused: {line}");
    }
    // After such an error, before fmi3ExitInitializationMode, the answers are still the initial dependencies.
    let plant = Fmu3::in_state(PLANT, Kind::ModelExchange, State::Instantiated);
    let der_v = reference(PLANT, "der(v)");
    assert_eq!(number_of_dependencies(&plant, 1000).0, ERROR);
    let (status, n, _) = number_of_dependencies(&plant, der_v);
    assert_eq!((status, n), (OK, 13), "theta, omega, torque, hold and the nine parameters, as in Instantiated");
    let running = Fmu3::in_state(PLANT, Kind::ModelExchange, State::EventMode);
    assert_eq!(number_of_dependencies(&running, 1000).0, ERROR);
    assert_eq!(number_of_dependencies(&running, der_v).1, 4, "theta, omega, torque, hold: after initialization");
}

/// A call of `state` that must still work after the dependency walk: 0 from fmi3GetNumberOfVariableDependencies
/// would not show an instance gone to its error state, the next mode's call does.
fn fmu_state_still(fmu: &Fmu3, state: State) -> fmi3Status {
    unsafe {
        match state {
            State::Instantiated => fmi3EnterInitializationMode(fmu.instance, 0, 0.0, 0.0, 0, 0.0),
            State::InitializationMode => fmi3ExitInitializationMode(fmu.instance),
            State::EventMode => fmi3EnterContinuousTimeMode(fmu.instance),
            State::ContinuousTimeMode => fmi3EnterEventMode(fmu.instance),
            _ => fmu.step(0.0, 0.01),
        }
    }
}

#[test]
fn the_event_indicators_and_time_answer_their_declared_dependencies() {
    // 2.4.8: an <EventIndicator> without a dependencies attribute may depend on every known; the independent
    // variable is a known.
    let fmu = Fmu3::in_state(PLANT, Kind::ModelExchange, State::ContinuousTimeMode);
    let time = reference(PLANT, "time");
    let (status, n, _) = number_of_dependencies(&fmu, time);
    assert_eq!((status, n), (OK, 0), "time is a known");
    let knowns: Vec<u32> = declared(PLANT)
        .iter()
        .filter(|(_, name, causality)| causality == "input" || ["x", "v", "theta", "omega"].contains(&name.as_str()))
        .map(|v| v.0)
        .collect();
    for k in 1..=2 {
        let vr = reference(PLANT, &format!("event_indicator_{k}"));
        let (status, n, _) = number_of_dependencies(&fmu, vr);
        assert_eq!((status, n), (OK, knowns.len()), "event indicator {k}: the inputs and the states");
        let mut independents = vec![u32::MAX; n];
        let (mut elements, mut independent_elements) = (vec![9; n], vec![9; n]);
        let mut kinds = vec![-1; n];
        fmu.ok(
            unsafe {
                fmi3GetVariableDependencies(
                    fmu.instance, vr, elements.as_mut_ptr(), independents.as_mut_ptr(), independent_elements.as_mut_ptr(),
                    kinds.as_mut_ptr(), n,
                )
            },
            "fmi3GetVariableDependencies",
        );
        assert_eq!(independents, knowns);
        assert!(kinds.iter().all(|&k| k == fmi3Dependent), "{kinds:?}");
    }
}

// ------------------------------------------------------------------------------------------------------------
// The messages' words
// ------------------------------------------------------------------------------------------------------------

#[test]
fn messages_name_the_standards_own_modes_attributes_and_the_real_range() {
    // FMI 3.0 names its states Initialization Mode, Step Mode, Event Mode, Continuous-Time Mode (2.3, 3.2, 4.2),
    // the number of event indicators is that of the <EventIndicator> elements (2.4.8; FMI 2.0's
    // numberOfEventIndicators is no attribute of FMI 3.0), a length is named as FMI 3.0's arguments name it
    // (nEventIndicators, nContinuousStates: 3.2.1), and time and the event indicators have value
    // references of their own after the table's rows.
    let words = |msg: &str| {
        println!("{msg}");
        for fmi2 in ["StepComplete", "InitializationMode", "numberOfEventIndicators", "ContinuousTimeMode"] {
            assert!(!msg.contains(fmi2), "an FMI 2.0 word in an FMI 3.0 message: {msg}");
        }
    };
    let cs = Fmu3::in_state(PLANT, Kind::CoSimulation, State::StepComplete);
    let message = cs.refused(|| cs.set_float64("wheel_mass", 2.0), ERROR, &["'wheel_mass'", "cannot be set in Step Mode"]);
    words(&message);
    let controller = Fmu3::in_state("SegwayController", Kind::CoSimulation, State::InitializationMode);
    let message = controller.refused(|| controller.set_float64("K1_v", 2.0), ERROR, &["'K1_v'", "Initialization Mode"]);
    words(&message);
    let me = Fmu3::in_state(PLANT, Kind::ModelExchange, State::ContinuousTimeMode);
    let mut z = [0.0; 3];
    let message = me.refused(
        || unsafe { fmi3GetEventIndicators(me.instance, z.as_mut_ptr(), 3) },
        ERROR,
        &["nEventIndicators = 3", "2 event indicators", "<EventIndicator>"],
    );
    words(&message);
    let mut dx = [0.0; 5];
    let message = me.refused(
        || unsafe { fmi3GetContinuousStateDerivatives(me.instance, dx.as_mut_ptr(), 5) },
        ERROR,
        &["nContinuousStates = 5", "4 continuous states"],
    );
    words(&message);
    let me = Fmu3::in_state(PLANT, Kind::ModelExchange, State::ContinuousTimeMode);
    let (unknown, known, seed) = (reference(PLANT, "der(v)"), reference(PLANT, "wheel_mass"), 1.0);
    let mut sensitivity = 0.0;
    let message = me.refused(
        || unsafe { fmi3GetDirectionalDerivative(me.instance, &unknown, 1, &known, 1, &seed, 1, &mut sensitivity, 1) },
        ERROR,
        &["'wheel_mass'", "is not a known in Continuous-Time Mode"],
    );
    words(&message);
    let me = Fmu3::in_state(PLANT, Kind::ModelExchange, State::EventMode);
    let (vr, mut value) = (22, 0.0);
    let message = me.refused(|| unsafe { fmi3GetFloat64(me.instance, &vr, 1, &mut value, 1) }, ERROR, &["value references 0 to 21"]);
    words(&message);
    assert_eq!(reference(PLANT, "event_indicator_2"), 21, "the last value reference is the second indicator's");
    let (vr, mut int) = (20, 0);
    let message = me.refused(|| unsafe { fmi3GetInt32(me.instance, &vr, 1, &mut int, 1) }, ERROR, &["value reference 20", "event indicator"]);
    words(&message);
}

/// Setting one Float64 by name.
trait SetByName {
    fn set_float64(&self, name: &str, value: f64) -> fmi3Status;
}

impl SetByName for Fmu3 {
    fn set_float64(&self, name: &str, value: f64) -> fmi3Status {
        let vr = reference(self.identifier, name);
        unsafe { fmi3SetFloat64(self.instance, &vr, 1, &value, 1) }
    }
}
