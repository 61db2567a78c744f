//! The packed SegwayPlant.fmu driven by a native master, the `fmi` crate: it unzips the archive, parses the
//! description, loads `binaries/<platform>/SegwayPlant.so` with the dynamic loader and calls it through the C ABI,
//! as any FMI tool would.
//!
//! The test packs the archive itself, from the cdylib cargo built for this very test run, so that it never loads
//! a stale `.fmu`.

mod common;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use common::{close, open_loop_reference, Slave};
use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceCS};
use fmi::fmi2::Fmi2Error;
use fmi::traits::{FmiImport, FmiStatus};
use segway_fmu::package::{find_cdylib, fmu_bytes};

const PLANT: &str = "SegwayPlant";
const PAPER_TILT: f64 = std::f64::consts::PI / 12.0;
const STATE: [&str; 4] = ["x", "v", "theta", "omega"];

/// `SegwayPlant.fmu`, packed once per test run into cargo's scratch directory for integration tests.
fn packed_plant() -> &'static Path {
    static FMU: OnceLock<PathBuf> = OnceLock::new();
    FMU.get_or_init(|| {
        let exe = std::env::current_exe().expect("the test knows where it runs");
        let cdylib = find_cdylib(&exe).expect("cargo builds the crate's cdylib beside the integration tests");
        let binary = std::fs::read(&cdylib).unwrap_or_else(|e| panic!("reading {}: {e}", cdylib.display()));
        let entry = segway_fmu::registry::entry(PLANT).expect("the plant is registered");
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("native_master");
        std::fs::create_dir_all(&dir).expect("creating the scratch directory");
        let path = dir.join(format!("{PLANT}.fmu"));
        std::fs::write(&path, fmu_bytes(entry, &binary).expect("packing")).expect("writing the .fmu");
        path
    })
}

fn import() -> Fmi2Import {
    fmi::import::from_path(packed_plant()).expect("the fmi crate imports the packed FMU")
}

/// A master's view of one plant instance: value references from the description the master parsed.
struct Plant {
    instance: InstanceCS,
    references: Vec<(String, u32)>,
    /// The master's clock, accumulated by float addition as masters do.
    t: f64,
}

impl Plant {
    fn new(import: &Fmi2Import, name: &str) -> Plant {
        let instance = import.instantiate_cs(name, false, true).expect("fmi2Instantiate");
        let references = import
            .model_description()
            .model_variables
            .variables
            .iter()
            .map(|v| (v.name.clone(), v.value_reference))
            .collect();
        Plant { instance, references, t: 0.0 }
    }

    fn vr(&self, name: &str) -> u32 {
        self.references.iter().find(|(n, _)| n == name).unwrap_or_else(|| panic!("no variable {name}")).1
    }

    /// Start values, setup (start 0, stop 1 s), initialization mode, `inputs` set there, end of initialization.
    fn initialize(&mut self, start_values: &[(&str, f64)], inputs: &[(&str, f64)]) {
        self.set(start_values);
        Common::setup_experiment(&mut self.instance, None, 0.0, Some(1.0)).expect("fmi2SetupExperiment");
        Common::enter_initialization_mode(&mut self.instance).expect("fmi2EnterInitializationMode");
        self.set(inputs);
        Common::exit_initialization_mode(&mut self.instance).expect("fmi2ExitInitializationMode");
    }

    fn set(&mut self, values: &[(&str, f64)]) {
        let vr: Vec<u32> = values.iter().map(|(n, _)| self.vr(n)).collect();
        let v: Vec<f64> = values.iter().map(|&(_, x)| x).collect();
        Common::set_real(&mut self.instance, &vr, &v).expect("fmi2SetReal");
    }

    fn state(&mut self) -> [f64; 4] {
        let vr = STATE.map(|n| self.vr(n));
        let mut values = [f64::NAN; 4];
        Common::get_real(&mut self.instance, &vr, &mut values).expect("fmi2GetReal");
        values
    }

    fn step(&mut self, h: f64) {
        CoSimulation::do_step(&self.instance, self.t, h, true)
            .unwrap_or_else(|e| panic!("fmi2DoStep(t = {}, h = {h}): {e}", self.t));
        self.t += h;
    }

    /// `n` steps of `h`, with the state after each, bit for bit.
    fn trajectory(&mut self, h: f64, n: usize) -> Vec<[u64; 4]> {
        (0..n)
            .map(|_| {
                self.step(h);
                self.state().map(f64::to_bits)
            })
            .collect()
    }
}

#[test]
fn the_packed_plant_reproduces_the_open_loop_step() {
    let import = import();
    let entry = segway_fmu::registry::entry(PLANT).unwrap();
    assert_eq!(import.model_description().guid, entry.guid());
    let mut plant = Plant::new(&import, "open loop");
    assert_eq!(Common::get_version(&plant.instance), "2.0");
    assert_eq!(Common::get_types_platform(&plant.instance), "default");

    // docs/model.md, "Open-loop step": T ≡ 1 N·m from [0, 0, π/12, 0], to t = 1 s at h = 1 ms.
    plant.initialize(&[], &[("torque", 1.0)]);
    for _ in 0..1000 {
        plant.step(1e-3);
    }
    let got = plant.state();
    let time = CoSimulation::last_successful_time(&mut plant.instance).expect("fmi2GetRealStatus");
    assert!((time - 1.0).abs() < 1e-12, "{time}");

    assert!(close(&got, &[1.8473, 3.6751, -0.6582, -2.4942], 0.0, 5e-5), "{got:?}");
    // The reference's own error is far below the bar: halving its step changes it by less than 1e-12.
    let fine = open_loop_reference(PAPER_TILT, 1.0, 1.0, 20_000);
    let finer = open_loop_reference(PAPER_TILT, 1.0, 1.0, 40_000);
    assert!(close(&fine, &finer, 1e-12, 1e-14), "{fine:?} vs {finer:?}");
    let worst = got.iter().zip(&finer).map(|(g, w)| (g - w).abs() / w.abs()).fold(0.0, f64::max);
    assert!(worst < 1e-10, "{got:?} vs {finer:?}: worst relative error {worst:e} after 1000 steps");

    Common::terminate(&mut plant.instance).expect("fmi2Terminate");
}

#[test]
fn the_loaded_binary_computes_what_the_crate_computes_in_process() {
    // The same sources, once behind dlopen and once linked into this test: the same bits after every step.
    let import = import();
    let mut loaded = Plant::new(&import, "loaded");
    loaded.initialize(&[("theta", 0.3)], &[("torque", 0.7)]);
    let through_loader = loaded.trajectory(0.01, 100);

    let in_process = Slave::new(PLANT);
    in_process.ok(in_process.set_real("theta", 0.3), "fmi2SetReal(theta)");
    in_process.initialize(Some(1.0));
    in_process.ok(in_process.set_real("torque", 0.7), "fmi2SetReal(torque)");
    let mut t = 0.0;
    let direct: Vec<[u64; 4]> = (0..100)
        .map(|_| {
            in_process.ok(in_process.step(t, 0.01), "fmi2DoStep");
            t += 0.01;
            let (_, s) = in_process.get_reals(&STATE);
            std::array::from_fn(|i| s[i].to_bits())
        })
        .collect();
    assert_eq!(through_loader, direct);
}

#[test]
fn instances_in_one_process_do_not_disturb_each_other() {
    let first_import = import();
    // A second import unpacks the archive again, so its binary is loaded from another path as well.
    let second_import = import();

    let mut alone = Plant::new(&first_import, "alone");
    alone.initialize(&[], &[("torque", 1.0)]);
    let solo = alone.trajectory(0.01, 100);
    drop(alone);

    let mut a = Plant::new(&first_import, "a");
    let mut b = Plant::new(&first_import, "b");
    let mut c = Plant::new(&second_import, "c");
    a.initialize(&[], &[("torque", 1.0)]);
    b.initialize(&[("theta", 0.1)], &[("torque", -0.5)]);
    c.initialize(&[], &[("torque", 1.0)]);
    let (mut from_a, mut from_c) = (Vec::new(), Vec::new());
    for _ in 0..100 {
        a.step(0.01);
        b.step(0.01);
        c.step(0.01);
        from_a.push(a.state().map(f64::to_bits));
        from_c.push(c.state().map(f64::to_bits));
    }
    assert_eq!(from_a, solo, "an instance stepped among others matches one stepped alone");
    assert_eq!(from_c, solo, "an instance of another load of the binary matches too");
    let got = b.state();
    let want = open_loop_reference(0.1, -0.5, 1.0, 20_000);
    assert!(close(&got, &want, 1e-10, 1e-12), "{got:?} vs {want:?}");
}

#[test]
fn fmu_state_saved_and_restored_through_the_fmi_crate_continues_bit_for_bit() {
    let import = import();
    let mut plant = Plant::new(&import, "rollback");
    plant.initialize(&[], &[("torque", 1.0)]);
    plant.trajectory(0.01, 30);
    let saved_at = plant.t;
    let state = plant.instance.get_fmu_state().expect("fmi2GetFMUstate");
    let first = plant.trajectory(0.01, 50);

    // Wander off with another torque, then roll back and redo the same steps.
    plant.set(&[("torque", -2.0)]);
    plant.trajectory(0.01, 20);
    plant.instance.set_fmu_state(&state).ok().expect("fmi2SetFMUstate");
    plant.t = saved_at;
    assert_eq!(CoSimulation::last_successful_time(&mut plant.instance).unwrap(), saved_at);
    assert_eq!(plant.trajectory(0.01, 50), first);

    // Overwriting the saved state in place (fmi2GetFMUstate into the same slot) saves the new point.
    plant.instance.update_fmu_state(&state).ok().expect("fmi2GetFMUstate into a used slot");
    let at_end = plant.state();
    plant.trajectory(0.01, 5);
    plant.instance.set_fmu_state(&state).ok().expect("fmi2SetFMUstate");
    assert_eq!(plant.state().map(f64::to_bits), at_end.map(f64::to_bits));
}

#[test]
fn bad_calls_through_the_fmi_crate_fail_cleanly() {
    let import = import();
    let mut plant = Plant::new(&import, "bad calls");
    // Stepping before initialization, then a negative step: fmi2Error, and the process carries on.
    assert!(matches!(CoSimulation::do_step(&plant.instance, 0.0, 1e-3, true), Err(Fmi2Error::Error)));
    Common::reset(&mut plant.instance).expect("fmi2Reset after the error");
    plant.initialize(&[], &[]);
    assert!(matches!(CoSimulation::do_step(&plant.instance, 0.0, -1.0, true), Err(Fmi2Error::Error)));
    assert!(matches!(Common::set_debug_logging(&mut plant.instance, true, &["no such category"]), Err(Fmi2Error::Error)));
    Common::reset(&mut plant.instance).expect("fmi2Reset after the error");
    plant.initialize(&[], &[]);
    plant.step(0.1);
}
