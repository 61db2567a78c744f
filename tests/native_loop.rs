//! The two-FMU closed loop driven by a native master, the `fmi` crate: SegwayPlant.fmu and SegwayController.fmu,
//! packed from this test run's cdylib, each unzipped and loaded with the dynamic loader, wired as a fixed-step
//! co-simulation master wires them (plant state to the controller's inputs, torque and hold back).
//!
//! Against: the same loop in process through the crate's exports (the same bits), and docs/model.md's continuous
//! reference (within O(h): 5e-3 m at h = 1 ms).

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use fmi::fmi2::binding::fmi2Boolean;
use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceCS};
use fmi::traits::FmiImport;
use segway_fmu::package::{find_cdylib, fmu_bytes};

const STATE: [&str; 4] = ["x", "v", "theta", "omega"];
const T_HOLD: f64 = 3.0;

/// SegwayPlant.fmu and SegwayController.fmu, packed once per test run from the cdylib cargo built for it, in
/// cargo's scratch directory (once: the tests run in parallel and must not rewrite an archive another reads).
fn packed() -> &'static (PathBuf, PathBuf) {
    static FMUS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    FMUS.get_or_init(|| {
        let exe = std::env::current_exe().expect("the test knows where it runs");
        let cdylib = find_cdylib(&exe).expect("cargo builds the crate's cdylib beside the integration tests");
        let binary = std::fs::read(&cdylib).unwrap_or_else(|e| panic!("reading {}: {e}", cdylib.display()));
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("native_loop");
        std::fs::create_dir_all(&dir).expect("creating the scratch directory");
        let pack = |identifier: &str| {
            let entry = segway_fmu::registry::entry(identifier).expect("a registered model");
            let path = dir.join(format!("{identifier}.fmu"));
            std::fs::write(&path, fmu_bytes(entry, &binary).expect("packing")).expect("writing the .fmu");
            path
        };
        (pack("SegwayPlant"), pack("SegwayController"))
    })
}

/// One instance as the native master sees it: value references from the description it parsed.
struct Native {
    instance: InstanceCS,
    references: Vec<(String, u32)>,
}

impl Native {
    fn new(import: &Fmi2Import, name: &str) -> Native {
        let instance = import.instantiate_cs(name, false, true).expect("fmi2Instantiate");
        let references =
            import.model_description().model_variables.variables.iter().map(|v| (v.name.clone(), v.value_reference)).collect();
        let mut native = Native { instance, references };
        Common::setup_experiment(&mut native.instance, None, 0.0, Some(20.0)).expect("fmi2SetupExperiment");
        Common::enter_initialization_mode(&mut native.instance).expect("fmi2EnterInitializationMode");
        Common::exit_initialization_mode(&mut native.instance).expect("fmi2ExitInitializationMode");
        native
    }

    fn vr(&self, name: &str) -> u32 {
        self.references.iter().find(|(n, _)| n == name).unwrap_or_else(|| panic!("no variable {name}")).1
    }

    fn vrs(&self, names: &[&str]) -> Vec<u32> {
        names.iter().map(|n| self.vr(n)).collect()
    }
}

/// Rows (t, x, v, θ, ω, torque, x_target) of the native loop at every communication point.
fn native_loop(h: f64, t_end: f64) -> Vec<[f64; 7]> {
    let (plant_fmu, controller_fmu) = packed();
    let (plant_import, controller_import): (Fmi2Import, Fmi2Import) = (
        fmi::import::from_path(plant_fmu).expect("importing the plant"),
        fmi::import::from_path(controller_fmu).expect("importing the controller"),
    );
    let mut plant = Native::new(&plant_import, "plant");
    let mut controller = Native::new(&controller_import, "controller");
    let (state, inputs) = (plant.vrs(&STATE), controller.vrs(&STATE));
    let outputs = controller.vrs(&["torque", "x_target"]);
    let (hold_out, torque_in, hold_in) = (controller.vr("hold"), plant.vr("torque"), plant.vr("hold"));
    let mut rows = Vec::new();
    let n = (t_end / h).round() as usize;
    let mut t = 0.0;
    for k in 0..=n {
        let mut s = [0.0; 4];
        Common::get_real(&mut plant.instance, &state, &mut s).expect("plant fmi2GetReal");
        Common::set_real(&mut controller.instance, &inputs, &s).expect("controller fmi2SetReal");
        let (mut out, mut hold) = ([0.0; 2], [0 as fmi2Boolean]);
        Common::get_real(&mut controller.instance, &outputs, &mut out).expect("controller fmi2GetReal");
        Common::get_boolean(&mut controller.instance, &[hold_out], &mut hold).expect("controller fmi2GetBoolean");
        rows.push([t, s[0], s[1], s[2], s[3], out[0], out[1]]);
        if k == n {
            break;
        }
        Common::set_real(&mut plant.instance, &[torque_in], &out[..1]).expect("plant fmi2SetReal");
        Common::set_boolean(&mut plant.instance, &[hold_in], &hold).expect("plant fmi2SetBoolean");
        CoSimulation::do_step(&plant.instance, t, h, true).expect("plant fmi2DoStep");
        CoSimulation::do_step(&controller.instance, t, h, true).expect("controller fmi2DoStep");
        t += h;
    }
    rows
}

/// The same loop in process, through the crate's exports.
fn in_process_loop(h: f64, t_end: f64) -> Vec<[f64; 7]> {
    let (plant, controller) = (common::Slave::initialized("SegwayPlant"), common::Slave::initialized("SegwayController"));
    let mut rows = Vec::new();
    let n = (t_end / h).round() as usize;
    let mut t = 0.0;
    for k in 0..=n {
        let (status, s) = plant.get_reals(&STATE);
        plant.ok(status, "plant fmi2GetReal");
        controller.ok(controller.set_reals(&STATE.iter().copied().zip(s.iter().copied()).collect::<Vec<_>>()), "set");
        let (torque, x_target) = (controller.get_real("torque"), controller.get_real("x_target"));
        rows.push([t, s[0], s[1], s[2], s[3], torque, x_target]);
        if k == n {
            break;
        }
        plant.ok(plant.set_real("torque", torque), "plant fmi2SetReal");
        plant.ok(plant.set_boolean("hold", controller.get_boolean("hold")), "plant fmi2SetBoolean");
        plant.ok(plant.step(t, h), "plant fmi2DoStep");
        controller.ok(controller.step(t, h), "controller fmi2DoStep");
        t += h;
    }
    rows
}

#[test]
fn native_loop_is_bit_for_bit_the_in_process_loop() {
    let (native, in_process) = (native_loop(0.01, 6.0), in_process_loop(0.01, 6.0));
    assert_eq!(native.len(), in_process.len());
    for (a, b) in native.iter().zip(&in_process) {
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "t = {}", a[0]);
    }
}

#[test]
fn native_loop_at_1ms_stays_near_the_continuous_reference() {
    let h = 1e-3;
    let rows = native_loop(h, 20.0);
    let at = |t: f64| rows[(t / h).round() as usize];
    // docs/model.md: x at t = 1, 3, 3.1, 5, 10, 20 s and the stop target.
    let reference = [(1.0, 1.734048839), (T_HOLD, 6.544749), (3.1, 6.839444977), (5.0, 12.16770279), (10.0, 14.12609553), (20.0, 14.27733)];
    let mut worst = 0.0f64;
    for (t, x) in reference {
        worst = worst.max((at(t)[1] - x).abs());
    }
    let end = rows[rows.len() - 1];
    worst = worst.max((end[6] - 14.27834).abs());
    eprintln!("native two-FMU loop at h = 1 ms: max |x - x_ref| = {worst:.2e} m; x(20) = {:.6}, x_target = {:.6}", end[1], end[6]);
    assert!(worst < 5e-3, "{worst}");
    // At rest at its target.
    assert!((end[1] - end[6]).abs() < 5e-3 && end[2].abs() < 1e-3 && end[3].abs() < 1e-3, "{end:?}");
}
