//! Every packed FMU as Model Exchange under a native master, the `fmi` crate: it unzips the archive, parses the
//! description, loads the binary and calls it through the C ABI. The master's loop below is a plain classical
//! Runge–Kutta integrator with the time events the FMUs announce; each FMU is compared with an independent
//! reference (the plant: docs/model.md's equations written out in the tests; the closed loop: the Co-Simulation FMU
//! through the same crate; the controller: its law at the same inputs in Co-Simulation).

mod common;

use std::path::PathBuf;

use common::open_loop_reference;
use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceME, ModelExchange};
use fmi::traits::FmiImport;
use fmi::EventFlags;
use segway_fmu::package::{find_cdylib, fmu_bytes};

const STATE: [&str; 4] = ["x", "v", "theta", "omega"];

/// The FMU of `identifier`, packed from the cdylib cargo built for this test run.
fn packed(identifier: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows where it runs");
    let cdylib = find_cdylib(&exe).expect("cargo builds the crate's cdylib beside the integration tests");
    let binary = std::fs::read(&cdylib).unwrap_or_else(|e| panic!("reading {}: {e}", cdylib.display()));
    let entry = segway_fmu::registry::entry(identifier).expect("a model of this binary");
    common::scratch_fmu("native_model_exchange", identifier, &fmu_bytes(entry, &binary).expect("packing"))
}

fn import(identifier: &str) -> Fmi2Import {
    fmi::import::from_path(packed(identifier)).expect("the fmi crate imports the packed FMU")
}

fn vr(import: &Fmi2Import, name: &str) -> u32 {
    let variables = &import.model_description().model_variables.variables;
    variables.iter().find(|v| v.name == name).unwrap_or_else(|| panic!("no variable {name}")).value_reference
}

/// Initialization with `inputs` set in Initialization Mode, then the event iteration at the start; returns the
/// time event the FMU announces.
fn start(me: &mut InstanceME, inputs: &[(u32, f64)]) -> Option<f64> {
    Common::setup_experiment(me, None, 0.0, None).expect("fmi2SetupExperiment");
    Common::enter_initialization_mode(me).expect("fmi2EnterInitializationMode");
    for &(r, value) in inputs {
        Common::set_real(me, &[r], &[value]).expect("fmi2SetReal");
    }
    Common::exit_initialization_mode(me).expect("fmi2ExitInitializationMode");
    event_iteration(me)
}

fn event_iteration(me: &mut InstanceME) -> Option<f64> {
    let mut flags = EventFlags::default();
    loop {
        flags.reset();
        ModelExchange::new_discrete_states(me, &mut flags).expect("fmi2NewDiscreteStates");
        assert!(!flags.terminate_simulation);
        if !flags.discrete_states_need_update {
            return flags.next_event_time;
        }
    }
}

fn derivatives(me: &mut InstanceME, t: f64, x: &[f64; 4]) -> [f64; 4] {
    ModelExchange::set_time(me, t).expect("fmi2SetTime");
    ModelExchange::set_continuous_states(me, x).expect("fmi2SetContinuousStates");
    let mut dx = [0.0; 4];
    ModelExchange::get_derivatives(me, &mut dx).expect("fmi2GetDerivatives");
    dx
}

/// The master's loop: RK4 with `steps` steps per second from t = 0 to `t_end`, stopping at the FMU's time events
/// to run the event iteration there. Returns the state at `t_end`.
fn integrate(me: &mut InstanceME, mut next_event: Option<f64>, t_end: f64, steps_per_second: usize) -> [f64; 4] {
    ModelExchange::enter_continuous_time_mode(me).expect("fmi2EnterContinuousTimeMode");
    let mut x = [0.0; 4];
    ModelExchange::get_continuous_states(me, &mut x).expect("fmi2GetContinuousStates");
    let mut t = 0.0;
    let h_max = 1.0 / steps_per_second as f64;
    while t < t_end - 1e-12 {
        let until = next_event.filter(|&e| e < t_end).unwrap_or(t_end);
        let h = h_max.min(until - t);
        let k1 = derivatives(me, t, &x);
        let at = |k: &[f64; 4], f: f64| std::array::from_fn::<f64, 4, _>(|i| x[i] + f * h * k[i]);
        let k2 = derivatives(me, t + h / 2.0, &at(&k1, 0.5));
        let k3 = derivatives(me, t + h / 2.0, &at(&k2, 0.5));
        let k4 = derivatives(me, t + h, &at(&k3, 1.0));
        x = std::array::from_fn(|i| x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
        t = if (until - (t + h)).abs() < 1e-12 { until } else { t + h };
        ModelExchange::set_time(me, t).expect("fmi2SetTime");
        ModelExchange::set_continuous_states(me, &x).expect("fmi2SetContinuousStates");
        let (mut enter, mut stop) = (false, false);
        ModelExchange::completed_integrator_step(me, true, &mut enter, &mut stop).expect("completed step");
        assert!(!enter && !stop);
        if next_event == Some(t) {
            ModelExchange::enter_event_mode(me).expect("fmi2EnterEventMode");
            next_event = event_iteration(me);
            ModelExchange::enter_continuous_time_mode(me).expect("fmi2EnterContinuousTimeMode");
            ModelExchange::get_continuous_states(me, &mut x).expect("fmi2GetContinuousStates");
        }
    }
    x
}

#[test]
fn the_plant_under_a_native_rk4_follows_the_open_loop_reference() {
    let import = import("SegwayPlant");
    let mut me = import.instantiate_me("plant", false, true).expect("fmi2Instantiate(ME)");
    let event = start(&mut me, &[(vr(&import, "torque"), 1.0)]);
    assert_eq!(event, None, "the plant has no time event");
    let x = integrate(&mut me, event, 1.0, 1000);
    // docs/model.md's open-loop step, from the tests' own RK4 of the equations at a finer step.
    let reference = open_loop_reference(std::f64::consts::PI / 12.0, 1.0, 1.0, 20_000);
    let worst = x.iter().zip(&reference).map(|(a, b)| (a - b).abs() / b.abs().max(1.0)).fold(0.0, f64::max);
    println!("SegwayPlant (ME, native RK4 at 1 ms): {worst:.1e} from the reference at t = 1 s");
    assert!(worst < 1e-9, "{x:?} vs {reference:?}");
}

#[test]
fn the_closed_loop_under_a_native_rk4_is_the_co_simulation_fmu() {
    let import = import("Segway");
    let mut me = import.instantiate_me("segway", false, true).expect("fmi2Instantiate(ME)");
    let event = start(&mut me, &[]);
    assert_eq!(event, Some(3.0), "the release at t_hold is announced");
    let x = integrate(&mut me, event, 8.0, 1000);
    let mode = vr(&import, "mode");
    let mut value = [0];
    Common::get_integer(&mut me, &[mode], &mut value).expect("fmi2GetInteger");
    assert_eq!(value, [2]);

    let mut cs = import.instantiate_cs("segway cs", false, true).expect("fmi2Instantiate(CS)");
    Common::setup_experiment(&mut cs, None, 0.0, None).unwrap();
    Common::enter_initialization_mode(&mut cs).unwrap();
    Common::exit_initialization_mode(&mut cs).unwrap();
    CoSimulation::do_step(&cs, 0.0, 8.0, true).expect("one step of 8 s");
    let mut reference = [0.0; 4];
    Common::get_real(&mut cs, &STATE.map(|n| vr(&import, n)), &mut reference).unwrap();
    let worst = x.iter().zip(&reference).map(|(a, b)| (a - b).abs() / b.abs().max(1.0)).fold(0.0, f64::max);
    println!("Segway (ME, native RK4 at 1 ms, the release as a time event): {worst:.1e} from the CS FMU at t = 8 s");
    assert!(worst < 1e-8, "{x:?} vs {reference:?}");
}

#[test]
fn the_controller_answers_its_law_and_releases_at_the_time_event() {
    let import = import("SegwayController");
    let measured = STATE.map(|n| vr(&import, n));
    let (torque, x_target) = (vr(&import, "torque"), vr(&import, "x_target"));
    let mut me = import.instantiate_me("controller", false, true).expect("fmi2Instantiate(ME)");
    let mut cs = import.instantiate_cs("controller cs", false, true).expect("fmi2Instantiate(CS)");
    let event = start(&mut me, &[]);
    assert_eq!(event, Some(3.0));
    Common::setup_experiment(&mut cs, None, 0.0, None).unwrap();
    Common::enter_initialization_mode(&mut cs).unwrap();
    Common::exit_initialization_mode(&mut cs).unwrap();
    ModelExchange::enter_continuous_time_mode(&mut me).unwrap();
    let s = [6.5, 2.4, 0.26, 0.0];
    Common::set_real(&mut me, &measured, &s).unwrap();
    Common::set_real(&mut cs, &measured, &s).unwrap();
    let (mut a, mut b) = ([0.0], [0.0]);
    Common::get_real(&mut me, &[torque], &mut a).unwrap();
    Common::get_real(&mut cs, &[torque], &mut b).unwrap();
    assert_eq!(a[0].to_bits(), b[0].to_bits(), "mode 1: the same law in both interfaces");
    // The release: in ME at the time event, in CS at the communication point t = 3.
    ModelExchange::set_time(&mut me, 3.0).unwrap();
    ModelExchange::enter_event_mode(&mut me).unwrap();
    assert_eq!(event_iteration(&mut me), None);
    CoSimulation::do_step(&cs, 0.0, 3.0, true).unwrap();
    let (mut me_out, mut cs_out) = ([0.0; 2], [0.0; 2]);
    Common::get_real(&mut me, &[torque, x_target], &mut me_out).unwrap();
    Common::get_real(&mut cs, &[torque, x_target], &mut cs_out).unwrap();
    assert_eq!(me_out.map(f64::to_bits), cs_out.map(f64::to_bits), "mode 2 and its target, the same in both");
    assert_eq!(me_out[1], 6.5 + 3.2 * 2.4);
}
