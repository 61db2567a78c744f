//! The FMI 3.0 archives driven by a native master, the `fmi` crate's FMI 3.0 importer: it unzips each archive,
//! parses its FMI 3.0 description, loads `binaries/<arch>-<os>/<Model>.so` with the dynamic loader and calls it
//! through the C ABI. Every model in Co-Simulation against the FMI 2.0 archive through the same crate's FMI 2.0
//! importer (the same bits); every model in Model Exchange under a fixed-step RK4 loop written here, with its time
//! events handled in Event Mode, against the Co-Simulation results and model.md's figures.
//!
//! The test packs the archives itself, from the cdylib cargo built for this very test run. The `fmi` crate's
//! schema (fmi-schema 0.8) parses FMI 3.0 descriptions strictly and does not know the `unit` attribute of
//! `Float64` variables (fmi3RealVariableAttributes of the FMI 3.0 schema, which fmpy validates): the FMI 3.0
//! archives this test gives it carry their description without those attributes, everything else as packed.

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
    let entry = segway_fmu::fmus::entry(identifier).expect("a registered model");
    let bytes = if standard == 3 { fmu3_bytes(entry, &binary) } else { fmu_bytes(entry, &binary) };
    let mut bytes = bytes.expect("packing");
    if standard == 3 {
        bytes = without_float64_units(&bytes);
    }
    common::scratch_fmu(&format!("native_master_fmi{standard}"), identifier, &bytes)
}

/// The archive `fmu` with the `unit` attributes of its description's `Float64` elements left out (see above).
fn without_float64_units(fmu: &[u8]) -> Vec<u8> {
    use std::io::Read;
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(fmu)).expect("an archive");
    let mut files: Vec<(String, Vec<u8>, u32)> = Vec::new();
    for i in 0..archive.len() {
        let mut file = archive.by_index(i).expect("an entry");
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).expect("reading an entry");
        if file.name() == "modelDescription.xml" {
            let text = String::from_utf8(bytes).expect("UTF-8");
            let lines: Vec<String> = text
                .lines()
                .map(|line| match (line.trim_start().starts_with("<Float64 "), line.find(" unit=\"")) {
                    (true, Some(at)) => {
                        let end = at + 7 + line[at + 7..].find('"').expect("a closed attribute") + 1;
                        format!("{}{}", &line[..at], &line[end..])
                    }
                    _ => line.to_string(),
                })
                .collect();
            bytes = (lines.join("\n") + "\n").into_bytes();
        }
        files.push((file.name().to_string(), bytes, file.unix_mode().unwrap_or(0o644)));
    }
    let entries: Vec<(&str, &[u8], u32)> = files.iter().map(|(n, b, m)| (n.as_str(), b.as_slice(), *m)).collect();
    segway_fmu::package::archive_bytes(&entries).expect("repacking")
}

/// The value reference of `name` in the FMI 3.0 description the master parsed.
fn vr(import: &Fmi3Import, name: &str) -> u32 {
    let variables = &import.model_description().model_variables;
    let found = variables.iter_abstract().find(|v| v.name() == name);
    found.unwrap_or_else(|| panic!("no variable {name}")).value_reference()
}

/// The Float64 outputs of the FMI 3.0 description, by value reference.
fn real_outputs(identifier: &str) -> Vec<u32> {
    let entry = segway_fmu::fmus::entry(identifier).unwrap();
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
    // model.md's figures of the paper's scenario, through the closed loop's FMI 3.0 run.
    let segway = cs_fmi3("Segway");
    let entry = segway_fmu::fmus::entry("Segway").unwrap();
    let x = (entry.real_outputs)().iter().position(|&r| r == segway_fmu::fmi2::variables::value_reference(
        <segway_fmu::fmus::closed_loop::Segway as segway_fmu::fmi2::Model>::VARIABLES, "x")).unwrap();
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
    // The plant's open-loop step (model.md, Figure 2) to the printed digits, and the CS plant to 1e-9.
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

    // The closed loop: the release as a time event at t_hold, model.md's figures after it.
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
