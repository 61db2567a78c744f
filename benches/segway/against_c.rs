//! SegwayPlant and SegwayController against plain C doing the same job (benches/c, built by scripts/bench.sh with
//! the machine's `cc -O2`): the plant against a program that advances the same equations by one RK4 step per
//! communication step, the controller against a minimal C FMU of the same law. Timed alternately in the same run
//! like the rest of section 1, each pair checked to compute the same trajectory, and counted in instructions with
//! callgrind (deterministic, unlike time on a shared machine): the benchmark runs itself under valgrind in its
//! `--count` mode (below) for the whole timed run and for none of it and takes the difference, so that loading,
//! instantiation and initialization cancel out and the count covers the same mix of paths as the times.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use segway_fmu::fmus::controller::Controller;
use segway_fmu::fmus::plant::PAPER_TILT;
use segway_fmu::fmus::Plant;
use segway_fmu::segway::Params;

use crate::c_api::{value_reference, Api, CInstance, Fmi3Instance, Rk4Program, Stepping};
use crate::paper;
use crate::stats::{array, num, object, text, Samples};
use crate::step_cost::{alternately, sampled_closed_loop, Effort, H};

/// The C side, loaded from the directory scripts/bench.sh builds it into.
pub struct CPrograms {
    dir: PathBuf,
    rk4: Rk4Program,
    controller: Api,
}

impl CPrograms {
    /// The two libraries in `dir`, or `None` where they were not built (`cargo bench` without the script).
    pub fn load(dir: &Path) -> Option<CPrograms> {
        let (rk4, controller) = (dir.join("libsegway_rk4.so"), dir.join("libcontroller_fmu.so"));
        if !(rk4.exists() && controller.exists()) {
            return None;
        }
        Some(CPrograms { dir: dir.to_path_buf(), rk4: Rk4Program::load(&rk4), controller: Api::load(&controller) })
    }
}

/// One FMU against its C counterpart.
pub struct Against {
    pub name: &'static str,
    pub calls: &'static str,
    pub c_side: &'static str,
    pub steps: usize,
    pub fmu_ns: Samples,
    pub c_ns: Samples,
    pub ratio: Samples,
    /// The bar for the ratio, where it sets one.
    pub bar: Option<f64>,
    /// The largest difference of the two trajectories, max |a − b| / (|b| + 1e-3) over steps and outputs, and the
    /// bound it is checked against.
    pub difference: f64,
    pub difference_bound: f64,
    /// Instructions per step (label, FMU, C), where valgrind ran.
    pub instructions: Vec<(&'static str, f64, f64)>,
}

impl Against {
    pub fn json(&self) -> String {
        object(&[
            ("name", text(self.name)),
            ("calls", text(self.calls)),
            ("c_side", text(self.c_side)),
            ("steps", num(self.steps as f64)),
            ("fmu_ns", self.fmu_ns.json()),
            ("c_ns", self.c_ns.json()),
            ("ratio", self.ratio.json()),
            ("bar", self.bar.map_or_else(|| "null".to_string(), num)),
            ("difference", num(self.difference)),
            ("difference_bound", num(self.difference_bound)),
            ("counted_over", text("the whole timed run")),
            (
                "instructions",
                array(self.instructions.iter().map(|(label, fmu, c)| {
                    object(&[("calls", text(label)), ("fmu", num(*fmu)), ("c", num(*c))])
                })),
            ),
        ])
    }

    pub fn console(&self) -> String {
        let mut out = format!(
            "  {:<18} FMU {:>10} ns/step   C {:>10} ns/step   ratio {} ({})   trajectories agree to {:.1e}\n",
            self.name,
            self.fmu_ns.show(0),
            self.c_ns.show(0),
            self.ratio.show(3),
            self.bar.map_or_else(|| "no bar".to_string(), |bar| format!("bar {bar}")),
            self.difference
        );
        for (label, fmu, c) in &self.instructions {
            out += &format!("      instructions, {label}: FMU {fmu:.0}, C {c:.0} ({:.2}x)\n", fmu / c);
        }
        out
    }
}

/// The pause between groups of timed pairs in the full run, so that its pairs span about five seconds rather than a
/// fraction of one. The machine is shared: while a neighbour keeps the other hyperthread of the core busy, the
/// FMU's code (more instructions to issue) slows by up to a half and the C programs' (bound by the latency of
/// their arithmetic) hardly at all, and such spells last seconds. Spread out, the pairs sample the machine's usual
/// state, and the interquartile range shows how much of the time a neighbour was busy, where 101 pairs in 30 ms
/// would all fall in one spell or all outside it.
const PAUSE: Duration = Duration::from_millis(100);

/// [`alternately`] in groups of two pairs (one of each order) with [`PAUSE`] between them, each group after an
/// untimed run of both; the quick mode's few pairs are not spread.
fn spread_out<A, B>(effort: Effort, mut a: impl FnMut() -> A, mut b: impl FnMut() -> B) -> (Samples, Samples, Samples) {
    if effort.pairs < 10 {
        return alternately(effort, a, b);
    }
    let (mut a_ns, mut b_ns, mut ratio) = (Samples::default(), Samples::default(), Samples::default());
    let mut left = effort.pairs;
    while left > 0 {
        let group = Effort { pairs: left.min(2), steps: effort.steps };
        let (x, y, r) = alternately(group, &mut a, &mut b);
        a_ns.0.extend(x.0);
        b_ns.0.extend(y.0);
        ratio.0.extend(r.0);
        left -= group.pairs;
        if left > 0 {
            std::thread::sleep(PAUSE);
            // Untimed, so that the timed runs find their code and data in the caches again, as the others do.
            std::hint::black_box((a(), b()));
        }
    }
    (a_ns, b_ns, ratio)
}

/// The largest difference of two trajectories in the benchmark's error measure.
fn largest_difference(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs() / (q.abs() + 1e-3)))
        .fold(0.0, f64::max)
}

// ---------------------------------------------------------------------------------------------------------------
// The plant

fn coefficients() -> [f64; 7] {
    let c = Params::default().coefficients();
    [c.k1, c.k2, c.k3, c.k4, c.k5, c.k6, c.torque_ratio]
}

fn gain() -> [f64; 4] {
    let g = paper::balancing_gain();
    [g[0], g[1], g[2], g[3]]
}

/// SegwayPlant under the balancing feedback for `steps` steps (set torque, step, get the four outputs); every
/// state when `record`.
struct PlantRun {
    instance: CInstance,
    torque_vr: [u32; 1],
    outputs: [u32; 4],
}

impl PlantRun {
    fn new() -> PlantRun {
        PlantRun {
            instance: CInstance::new("SegwayPlant"),
            torque_vr: [value_reference::<Plant>("torque")],
            outputs: ["x", "v", "theta", "omega"].map(value_reference::<Plant>),
        }
    }

    fn run(&mut self, steps: usize, mut record: Option<&mut Vec<Vec<f64>>>) -> f64 {
        let gain = paper::balancing_gain();
        self.instance.restart();
        let mut y = [0.0; 4];
        self.instance.get_real(&self.outputs, &mut y);
        for k in 0..steps {
            self.instance.set_real(&self.torque_vr, &[paper::balancing_torque(&gain, &y)]);
            self.instance.do_step(k as f64 * H, H);
            self.instance.get_real(&self.outputs, &mut y);
            if let Some(r) = record.as_deref_mut() {
                r.push(y.to_vec());
            }
        }
        y.iter().sum()
    }
}

fn rk4_run(c: &CPrograms, steps: usize, record: Option<&mut Vec<[f64; 4]>>) -> f64 {
    let mut state = [0.0, 0.0, PAPER_TILT, 0.0];
    c.rk4.run(&coefficients(), &gain(), H, steps, &mut state, record);
    state.iter().sum()
}

/// SegwayPlant (set torque, fmi2DoStep, get x, v, theta, omega) against the C program's RK4 steps.
pub fn plant(c: &CPrograms, effort: Effort, count: bool) -> Against {
    let steps = effort.steps;
    let mut fmu = PlantRun::new();
    let (mut fmu_states, mut c_states) = (Vec::new(), Vec::new());
    fmu.run(steps, Some(&mut fmu_states));
    rk4_run(c, steps, Some(&mut c_states));
    let c_states: Vec<Vec<f64>> = c_states.iter().map(|s| s.to_vec()).collect();
    let difference = largest_difference(&fmu_states, &c_states);
    // RK4 at 1 ms errs by about 1e-13 of the measure per step (section 2); over a run of the balancing loop that
    // stays below the plant's one-step bar.
    let difference_bound = 1e-9;
    assert!(difference <= difference_bound, "SegwayPlant and the C RK4 program disagree: {difference:e}");
    let (fmu_ns, c_ns, ratio) = spread_out(effort, || fmu.run(steps, None), || rk4_run(c, steps, None));
    let instructions = if count {
        per_step_instructions(&c.dir, &["plant-fmu", "plant-c"], steps).map_or_else(Vec::new, |n| {
            vec![("fmi2SetReal(torque) + fmi2DoStep + fmi2GetReal(4) against one RK4 step", n[0], n[1])]
        })
    } else {
        Vec::new()
    };
    Against {
        name: "SegwayPlant",
        calls: "fmi2SetReal(torque), fmi2DoStep(h = 1 ms), fmi2GetReal(x, v, theta, omega); balancing feedback",
        c_side: "plain C: one classical RK4 step per communication step (benches/c/segway_rk4.c)",
        steps,
        fmu_ns,
        c_ns,
        ratio,
        bar: Some(1.2),
        difference,
        difference_bound,
        instructions,
    }
}

// ---------------------------------------------------------------------------------------------------------------
// The controller

/// The C FMU's parameters (benches/c/controller_fmu.c): the gains and references SegwayController designs.
fn c_controller_parameters() -> (Vec<u32>, Vec<f64>) {
    let l = paper::closed_loop();
    let (k1, k2) = (l.gains.mode1, l.gains.mode2);
    let values = vec![
        k1[0], k1[1], k1[2], k1[3], k2[0], k2[1], k2[2], k2[3], l.v_ref, l.cp.theta_i, l.cp.t_hold, l.cp.stop_factor,
        l.cp.torque_limit,
    ];
    ((5..5 + values.len() as u32).collect(), values)
}

/// Which of the three calls a controller run makes per step (the instruction counts tell them apart by difference).
#[derive(Clone, Copy)]
enum Calls {
    All,
    StepGet,
    SetStep,
}

struct ControllerRun<I: Stepping> {
    instance: I,
    inputs: [u32; 4],
    torque: [u32; 1],
    states: Vec<[f64; 4]>,
}

fn fours(states: &[segway_fmu::segway::State]) -> Vec<[f64; 4]> {
    states.iter().map(|s| [s[0], s[1], s[2], s[3]]).collect()
}

/// SegwayController's inputs and torque: the rows of its table, in either standard.
fn controller_run<I: Stepping>(instance: I, states: &[segway_fmu::segway::State]) -> ControllerRun<I> {
    let inputs = ["x", "v", "theta", "omega"].map(value_reference::<Controller>);
    ControllerRun { instance, inputs, torque: [value_reference::<Controller>("torque")], states: fours(states) }
}

/// The C FMU, with its own value references.
fn c_controller_run(api: Api, states: &[segway_fmu::segway::State]) -> ControllerRun<CInstance> {
    let instance = CInstance::with(api, "controller_fmu", "", c_controller_parameters());
    ControllerRun { instance, inputs: [0, 1, 2, 3], torque: [4], states: fours(states) }
}

impl<I: Stepping> ControllerRun<I> {
    fn run(&mut self, steps: usize, calls: Calls, mut record: Option<&mut Vec<Vec<f64>>>) -> f64 {
        self.instance.restart();
        let mut sum = 0.0;
        let mut torque = [0.0];
        let n = self.states.len();
        for k in 0..steps {
            if !matches!(calls, Calls::StepGet) {
                self.instance.set_real(&self.inputs, &self.states[k % n]);
            }
            self.instance.do_step(k as f64 * H, H);
            if !matches!(calls, Calls::SetStep) {
                self.instance.get_real(&self.torque, &mut torque);
            }
            sum += torque[0];
            if let Some(r) = record.as_deref_mut() {
                r.push(torque.to_vec());
            }
        }
        sum
    }
}

/// SegwayController (set x, v, theta, omega, fmi2DoStep, get torque) against the same calls on the C FMU.
pub fn controller(c: &CPrograms, effort: Effort, count: bool) -> Against {
    let fmu = controller_run(CInstance::new("SegwayController"), &sampled_closed_loop(effort.steps));
    let calls = ["the three calls", "fmi2SetReal(4 inputs)", "fmi2DoStep", "fmi2GetReal(torque)"];
    let mut row = controller_against(c, effort, count, fmu, "fmu", calls);
    row.calls = "fmi2SetReal(x, v, theta, omega), fmi2DoStep(h = 1 ms), fmi2GetReal(torque); the paper's closed loop sampled";
    row
}

/// The same through the FMI 3.0 exports (fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64), against the same C FMU.
pub fn controller_fmi3(c: &CPrograms, effort: Effort, count: bool) -> Against {
    let fmu = controller_run(Fmi3Instance::new("SegwayController"), &sampled_closed_loop(effort.steps));
    let calls = ["the three calls", "fmi3SetFloat64(4 inputs)", "fmi3DoStep", "fmi3GetFloat64(torque)"];
    let mut row = controller_against(c, effort, count, fmu, "fmi3", calls);
    row.name = "SegwayController (FMI 3.0)";
    // The bar is for the FMI 2.0 calls; these are shown beside them.
    row.bar = None;
    row.calls = "fmi3SetFloat64(x, v, theta, omega), fmi3DoStep(h = 1 ms), fmi3GetFloat64(torque); the paper's closed loop sampled";
    row
}

/// A run of SegwayController against the C FMU over the same states: checked to agree, timed alternately, and
/// counted (the count kinds of `side`, labelled with `calls`: all three, then each).
fn controller_against<I: Stepping>(
    c: &CPrograms,
    effort: Effort,
    count: bool,
    mut fmu: ControllerRun<I>,
    side: &str,
    calls: [&'static str; 4],
) -> Against {
    let steps = effort.steps;
    let mut c_fmu = c_controller_run(c.controller, &sampled_closed_loop(steps));
    let (mut fmu_torques, mut c_torques) = (Vec::new(), Vec::new());
    fmu.run(steps, Calls::All, Some(&mut fmu_torques));
    c_fmu.run(steps, Calls::All, Some(&mut c_torques));
    let difference = largest_difference(&fmu_torques, &c_torques);
    // The same law on the same numbers: only the order of the dot products' additions may differ.
    let difference_bound = 1e-12;
    assert!(difference <= difference_bound, "SegwayController and the C FMU disagree: {difference:e}");
    let (fmu_ns, c_ns, ratio) =
        spread_out(effort, || fmu.run(steps, Calls::All, None), || c_fmu.run(steps, Calls::All, None));
    let mut instructions = Vec::new();
    if count {
        let kinds = ["all", "step-get", "set-step"].map(|k| format!("controller-{side}-{k}"));
        let c_kinds = ["controller-c-all", "controller-c-step-get", "controller-c-set-step"];
        let both = kinds.iter().map(String::as_str).chain(c_kinds).collect::<Vec<_>>();
        if let Some(n) = per_step_instructions(&c.dir, &both, steps) {
            // all = set + step + get; step-get lacks the set, set-step the get.
            let split = |all: f64, step_get: f64, set_step: f64| {
                let (set, get) = (all - step_get, all - set_step);
                [all, set, all - set - get, get]
            };
            let (f, cc) = (split(n[0], n[1], n[2]), split(n[3], n[4], n[5]));
            instructions = calls.iter().zip(f.iter().zip(&cc)).map(|(l, (a, b))| (*l, *a, *b)).collect();
        }
    }
    Against {
        name: "SegwayController",
        calls: "",
        c_side: "a minimal C FMU of the same law, the same three calls (benches/c/controller_fmu.c)",
        steps,
        fmu_ns,
        c_ns,
        ratio,
        bar: Some(1.5),
        difference,
        difference_bound,
        instructions,
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Counting instructions

/// The `--count KIND STEPS OF` mode: run only KIND for the first STEPS steps of the timed run of OF steps (under
/// callgrind, started by [`per_step_instructions`]).
pub fn count_mode(c_dir: &Path, kind: &str, steps: usize, of: usize) {
    let c = CPrograms::load(c_dir).expect("the C programs are built");
    // The controller is fed the timed run's states whatever the count, so that computing them cancels out.
    let states = sampled_closed_loop(of);
    let sum = match kind {
        "plant-fmu" => PlantRun::new().run(steps, None),
        "plant-c" => rk4_run(&c, steps, None),
        _ => {
            let (side, calls) = kind.strip_prefix("controller-").and_then(|k| k.split_once('-')).map_or_else(
                || panic!("unknown count kind {kind}"),
                |(side, calls)| (side, calls),
            );
            let calls = match calls {
                "all" => Calls::All,
                "step-get" => Calls::StepGet,
                "set-step" => Calls::SetStep,
                _ => panic!("unknown count kind {kind}"),
            };
            match side {
                "fmu" => controller_run(CInstance::new("SegwayController"), &states).run(steps, calls, None),
                "fmi3" => controller_run(Fmi3Instance::new("SegwayController"), &states).run(steps, calls, None),
                "c" => c_controller_run(c.controller, &states).run(steps, calls, None),
                _ => panic!("unknown count kind {kind}"),
            }
        }
    };
    std::hint::black_box(sum);
}

/// Instructions per step of each count kind over the whole timed run of `steps` steps (so that they count the
/// mix of paths the times measure: the controller's two modes in their proportions): callgrind's total for the
/// run less that for a run of no steps, over `steps`. `None` (with a note) where valgrind is not installed or
/// fails.
fn per_step_instructions(c_dir: &Path, kinds: &[&str], steps: usize) -> Option<Vec<f64>> {
    let exe = std::env::current_exe().ok()?;
    let total = |kind: &str, taken: usize| -> Option<f64> {
        let out = Command::new("valgrind")
            .args(["--tool=callgrind", "--callgrind-out-file=/dev/null"])
            .arg(&exe)
            .args(["--count", kind, &taken.to_string(), &steps.to_string(), "--c-dir"])
            .arg(c_dir)
            .output()
            .map_err(|e| eprintln!("  (no instruction counts: valgrind did not start: {e})"))
            .ok()?;
        let stderr = String::from_utf8_lossy(&out.stderr);
        let collected = stderr.lines().find_map(|l| l.split("Collected :").nth(1)).and_then(|n| n.trim().parse().ok());
        if !out.status.success() || collected.is_none() {
            eprintln!("  (no instruction counts: valgrind failed on {kind}: {stderr})");
            return None;
        }
        collected
    };
    kinds
        .iter()
        .map(|kind| {
            let (none, all) = (total(kind, 0)?, total(kind, steps)?);
            Some((all - none) / steps as f64)
        })
        .collect()
}
