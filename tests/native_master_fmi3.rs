//! The FMI 3.0 archives driven by a native master, the `fmi` crate's FMI 3.0 importer: it unzips each archive,
//! parses its FMI 3.0 description, loads `binaries/<arch>-<os>/<Model>.so` with the dynamic loader and calls it
//! through the C ABI. Every model in Co-Simulation against the FMI 2.0 archive through the same crate's FMI 2.0
//! importer (the same bits); every model in Model Exchange under a fixed-step RK4 loop written here, with its time
//! events handled in Event Mode, against the Co-Simulation results and docs/model.md's figures.
//!
//! The test packs the archives itself, from the cdylib cargo built for this very test run, and hands them over as
//! they ship: the `fmi` crate's schema (fmi-schema 0.8) parses FMI 3.0 descriptions strictly, and reads the units
//! the descriptions declare through `<TypeDefinitions>` (`Float64Type` and the variables' `declaredType`).

mod common;

use std::path::PathBuf;

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation as _, Common as _};
use fmi::fmi3::import::Fmi3Import;
use fmi::fmi3::{CoSimulation, Common, Fmi3Model, GetSet, ModelExchange};
use fmi::traits::FmiImport;
use fmi::EventFlags;
use segway_fmu::package::{find_cdylib, fmu3_bytes, fmu_bytes};

const MODELS: [&str; 3] = ["SegwayPlant", "SegwayController", "Segway"];

/// `<Model>.fmu` of `standard` (2 or 3), packed into cargo's scratch directory for integration tests.
fn packed(identifier: &str, standard: u32) -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows where it runs");
    let cdylib = find_cdylib(&exe).expect("cargo builds the crate's cdylib beside the integration tests");
    let binary = std::fs::read(&cdylib).unwrap_or_else(|e| panic!("reading {}: {e}", cdylib.display()));
    let entry = segway_fmu::registry::entry(identifier).expect("a registered model");
    let bytes = if standard == 3 { fmu3_bytes(entry, &binary) } else { fmu_bytes(entry, &binary) }.expect("packing");
    common::scratch_fmu(&format!("native_master_fmi{standard}"), identifier, &bytes)
}

/// The value reference of `name` in the FMI 3.0 description the master parsed.
fn vr(import: &Fmi3Import, name: &str) -> u32 {
    let variables = &import.model_description().model_variables;
    let found = variables.iter_abstract().find(|v| v.name() == name);
    found.unwrap_or_else(|| panic!("no variable {name}")).value_reference()
}

/// The Float64 outputs of the FMI 3.0 description, by value reference.
fn real_outputs(identifier: &str) -> Vec<u32> {
    let entry = segway_fmu::registry::entry(identifier).unwrap();
    (entry.real_outputs)()
}

const H: f64 = 0.01;
const STEPS: usize = 2000;

/// The Real outputs at every communication point of a 20 s run at h = 10 ms, through FMI 3.0.
fn cs_fmi3(identifier: &str) -> Vec<Vec<f64>> {
    let import: Fmi3Import = fmi::import::from_path(packed(identifier, 3)).expect("the fmi crate imports the FMU");
    assert_eq!(import.model_description().fmi_version, "3.0");
    let mut instance = import.instantiate_cs("native", false, true, false, false, &[]).expect("fmi3InstantiateCoSimulation");
    instance.enter_initialization_mode(None, 0.0, Some(20.0)).expect("fmi3EnterInitializationMode");
    instance.exit_initialization_mode().expect("fmi3ExitInitializationMode");
    let outputs = real_outputs(identifier);
    let mut rows = Vec::new();
    for k in 0..STEPS {
        let mut row = vec![0.0; outputs.len()];
        instance.get_float64(&outputs, &mut row).expect("fmi3GetFloat64");
        rows.push(row);
        let (mut event, mut terminate, mut early, mut last) = (false, false, false, 0.0);
        let t = k as f64 * H;
        instance.do_step(t, H, true, &mut event, &mut terminate, &mut early, &mut last).expect("fmi3DoStep");
        assert!(!event && !terminate && !early && last == t + H, "{identifier} at {t}");
    }
    instance.terminate().expect("fmi3Terminate");
    rows
}

/// The same run through FMI 2.0, through the same crate's FMI 2.0 importer.
fn cs_fmi2(identifier: &str) -> Vec<Vec<f64>> {
    let import: Fmi2Import = fmi::import::from_path(packed(identifier, 2)).expect("the fmi crate imports the FMU");
    let mut instance = import.instantiate_cs("native", false, true).expect("fmi2Instantiate");
    instance.setup_experiment(None, 0.0, Some(20.0)).expect("fmi2SetupExperiment");
    instance.enter_initialization_mode().expect("fmi2EnterInitializationMode");
    instance.exit_initialization_mode().expect("fmi2ExitInitializationMode");
    let outputs = real_outputs(identifier);
    let mut rows = Vec::new();
    for k in 0..STEPS {
        let mut row = vec![0.0; outputs.len()];
        instance.get_real(&outputs, &mut row).expect("fmi2GetReal");
        rows.push(row);
        instance.do_step(k as f64 * H, H, true).expect("fmi2DoStep");
    }
    rows
}

#[test]
fn every_fmi3_fmu_in_co_simulation_is_its_fmi2_twin_to_the_bit() {
    for identifier in MODELS {
        let (three, two) = (cs_fmi3(identifier), cs_fmi2(identifier));
        assert_eq!(three.len(), STEPS);
        for (k, (a, b)) in three.iter().zip(&two).enumerate() {
            let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "{identifier} at t = {}: {a:?} vs {b:?}", k as f64 * H);
        }
    }
    // docs/model.md's figures of the paper's scenario, through the closed loop's FMI 3.0 run.
    let segway = cs_fmi3("Segway");
    let entry = segway_fmu::registry::entry("Segway").unwrap();
    let x = (entry.real_outputs)().iter().position(|&r| r == segway_fmu::core::variables::value_reference(
        <segway_fmu::fmus::closed_loop::Segway as segway_fmu::core::Model>::VARIABLES, "x")).unwrap();
    assert!((segway[300][x] - 6.544749).abs() < 1e-6, "x(3) = {}", segway[300][x]);
}

/// One classical Runge-Kutta step of the Model Exchange instance from `t` by `h`.
fn rk4(instance: &mut impl ModelExchange, x: &mut [f64], t: f64, h: f64) {
    let n = x.len();
    let rate = |instance: &mut dyn FnMut(f64, &[f64], &mut [f64]), t: f64, y: &[f64]| {
        let mut dy = vec![0.0; n];
        instance(t, y, &mut dy);
        dy
    };
    let mut f = |t: f64, y: &[f64], dy: &mut [f64]| {
        instance.set_time(t).expect("fmi3SetTime");
        instance.set_continuous_states(y).expect("fmi3SetContinuousStates");
        instance.get_continuous_state_derivatives(dy).expect("fmi3GetContinuousStateDerivatives");
    };
    let k1 = rate(&mut f, t, x);
    let y2: Vec<f64> = (0..n).map(|i| x[i] + h / 2.0 * k1[i]).collect();
    let k2 = rate(&mut f, t + h / 2.0, &y2);
    let y3: Vec<f64> = (0..n).map(|i| x[i] + h / 2.0 * k2[i]).collect();
    let k3 = rate(&mut f, t + h / 2.0, &y3);
    let y4: Vec<f64> = (0..n).map(|i| x[i] + h * k3[i]).collect();
    let k4 = rate(&mut f, t + h, &y4);
    for i in 0..n {
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    instance.set_time(t + h).expect("fmi3SetTime");
    instance.set_continuous_states(x).expect("fmi3SetContinuousStates");
}

/// The event iteration: update the discrete states until they settle; returns the next time event.
fn event_iteration(instance: &mut impl ModelExchange) -> Option<f64> {
    let mut flags = EventFlags::default();
    loop {
        instance.update_discrete_states(&mut flags).expect("fmi3UpdateDiscreteStates");
        if !flags.discrete_states_need_update {
            return flags.next_event_time;
        }
    }
}

/// A Model Exchange run of `identifier` over `t_end` at h = 1 ms, time events in Event Mode; returns the
/// instance's Float64 `names` at the end and the times of the events handled.
fn me_run(identifier: &str, t_end: f64, names: &[&str]) -> (Vec<f64>, Vec<f64>) {
    let import: Fmi3Import = fmi::import::from_path(packed(identifier, 3)).expect("the fmi crate imports the FMU");
    let references: Vec<u32> = names.iter().map(|n| vr(&import, n)).collect();
    let mut instance = import.instantiate_me("native", false, true).expect("fmi3InstantiateModelExchange");
    let mut n = 0;
    n += instance.get_number_of_continuous_states().expect("fmi3GetNumberOfContinuousStates");
    instance.enter_initialization_mode(None, 0.0, Some(t_end)).expect("fmi3EnterInitializationMode");
    instance.exit_initialization_mode().expect("fmi3ExitInitializationMode");
    let mut next_event = event_iteration(&mut instance);
    instance.enter_continuous_time_mode().expect("fmi3EnterContinuousTimeMode");
    let mut x = vec![0.0; n];
    instance.get_continuous_states(&mut x).expect("fmi3GetContinuousStates");
    let (h, steps) = (1e-3, (t_end / 1e-3).round() as usize);
    let mut events = Vec::new();
    for k in 0..steps {
        let t = k as f64 * h;
        rk4(&mut instance, &mut x, t, h);
        let (mut enter, mut terminate) = (false, false);
        instance.completed_integrator_step(true, &mut enter, &mut terminate).expect("fmi3CompletedIntegratorStep");
        if next_event.is_some_and(|te| te <= t + h + 1e-12) {
            events.push(t + h);
            instance.enter_event_mode().expect("fmi3EnterEventMode");
            next_event = event_iteration(&mut instance);
            instance.enter_continuous_time_mode().expect("fmi3EnterContinuousTimeMode");
            instance.get_continuous_states(&mut x).expect("fmi3GetContinuousStates");
        }
    }
    let mut values = vec![0.0; references.len()];
    instance.get_float64(&references, &mut values).expect("fmi3GetFloat64");
    (values, events)
}

#[test]
fn every_fmi3_fmu_in_model_exchange_under_a_native_rk4_loop() {
    // The plant's open-loop step (docs/model.md, Figure 2) to the printed digits, and the CS plant to 1e-9.
    let import: Fmi3Import = fmi::import::from_path(packed("SegwayPlant", 3)).unwrap();
    let mut cs = import.instantiate_cs("cs", false, true, false, false, &[]).unwrap();
    cs.set_float64(&[vr(&import, "theta"), vr(&import, "torque")], &[std::f64::consts::PI / 12.0, 1.0]).unwrap();
    cs.enter_initialization_mode(None, 0.0, None).unwrap();
    cs.exit_initialization_mode().unwrap();
    let (mut e, mut s, mut r, mut l) = (false, false, false, 0.0);
    cs.do_step(0.0, 1.0, true, &mut e, &mut s, &mut r, &mut l).unwrap();
    let state: Vec<u32> = ["x", "v", "theta", "omega"].iter().map(|n| vr(&import, n)).collect();
    let mut reference = [0.0; 4];
    cs.get_float64(&state, &mut reference).unwrap();
    let mut me = import.instantiate_me("me", false, true).unwrap();
    me.set_float64(&[vr(&import, "theta"), vr(&import, "torque")], &[std::f64::consts::PI / 12.0, 1.0]).unwrap();
    me.enter_initialization_mode(None, 0.0, None).unwrap();
    me.exit_initialization_mode().unwrap();
    event_iteration(&mut me);
    me.enter_continuous_time_mode().unwrap();
    let mut x = [0.0; 4];
    me.get_continuous_states(&mut x).unwrap();
    for k in 0..1000 {
        rk4(&mut me, &mut x, k as f64 * 1e-3, 1e-3);
    }
    let gap = x.iter().zip(reference).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
    println!("FMI 3.0 plant, ME under native RK4 (h = 1 ms) vs CS after the Figure 2 step: {gap:.1e}");
    // Ten times the measured 2.0e-12.
    assert!(gap <= 2e-11, "{x:?} vs {reference:?}");
    let rounded: Vec<f64> = x.iter().map(|v| (v * 1e4).round() / 1e4).collect();
    assert_eq!(rounded, [1.8473, 3.6751, -0.6582, -2.4942]);

    // The closed loop: the release as a time event at t_hold, docs/model.md's figures after it.
    let (values, events) = me_run("Segway", 20.0, &["x", "x_target"]);
    assert_eq!(events.len(), 1);
    assert!((events[0] - 3.0).abs() < 1e-9, "{events:?}");
    assert!((values[0] - 14.27733).abs() < 1e-5 && (values[1] - 14.27834).abs() < 1e-5, "{values:?}");

    // The controller has no states: its time event alone, where the mode switches.
    let import: Fmi3Import = fmi::import::from_path(packed("SegwayController", 3)).unwrap();
    let (_, events) = me_run("SegwayController", 4.0, &["torque"]);
    assert_eq!(events.len(), 1);
    assert!((events[0] - 3.0).abs() < 1e-9, "{events:?}");
    let _ = import;
}

/// (name, unit) of every `Real` with a unit in the FMI 2.0 description text of `identifier`, read here with a plain
/// XML reader (the `fmi` crate's FMI 2.0 schema does not keep the `unit` attribute of a variable).
fn fmi2_units(identifier: &str) -> Vec<(String, String)> {
    use quick_xml::events::Event;
    let text = (segway_fmu::registry::entry(identifier).unwrap().description)();
    let mut reader = quick_xml::Reader::from_str(&text);
    let (mut name, mut units) = (String::new(), Vec::new());
    loop {
        match reader.read_event().expect("the FMI 2.0 description is XML") {
            Event::Start(e) | Event::Empty(e) => {
                let attribute = |key: &[u8]| {
                    let found = e.attributes().flatten().find(|a| a.key.as_ref() == key);
                    found.map(|a| a.unescape_value().unwrap().into_owned())
                };
                match e.name().as_ref() {
                    b"ScalarVariable" => name = attribute(b"name").unwrap(),
                    b"Real" => units.extend(attribute(b"unit").map(|unit| (name.clone(), unit))),
                    _ => {}
                }
            }
            Event::Eof => return units,
            _ => {}
        }
    }
}

#[test]
fn the_fmi3_descriptions_declare_their_units_through_type_definitions_the_fmi_crate_reads() {
    use fmi::schema::fmi3::TypeDefinition;
    for identifier in MODELS {
        let import: Fmi3Import = fmi::import::from_path(packed(identifier, 3)).expect("the fmi crate imports the FMU");
        let description = import.model_description();
        let types = description.type_definitions.as_ref().expect("<TypeDefinitions>");
        let unit_of_type = |name: &str| {
            let found = types.type_definitions.iter().find_map(|t| match t {
                TypeDefinition::Float64(t) if t.name == name => Some(t.unit.clone()),
                _ => None,
            });
            found.unwrap_or_else(|| panic!("{identifier}: no Float64Type {name}"))
        };
        let declared: Vec<&str> = description.unit_definitions.as_ref().unwrap().units.iter().map(|u| u.name.as_str()).collect();
        let float64s = description.model_variables.float64();
        let mut with_units = 0;
        for (name, unit) in fmi2_units(identifier) {
            let variable = float64s.iter().find(|v| v.name == name).unwrap_or_else(|| panic!("{identifier}: no Float64 {name}"));
            let declared_type = variable.declared_type.as_deref().unwrap_or_else(|| panic!("{identifier}.{name} has no declaredType"));
            assert_eq!(unit_of_type(declared_type).as_deref(), Some(unit.as_str()), "{identifier}.{name}");
            assert!(declared.contains(&unit.as_str()), "{identifier}: unit {unit} is in <UnitDefinitions>");
            with_units += 1;
        }
        let time = float64s.iter().find(|v| v.name == "time").unwrap();
        assert_eq!(unit_of_type(time.declared_type.as_deref().unwrap()).as_deref(), Some("s"));
        assert!(with_units >= 6, "{identifier}: {with_units} variables with units");
        println!("{identifier}: the units of {with_units} variables through declaredType, as in FMI 2.0");
    }
}
