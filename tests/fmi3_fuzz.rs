//! A fuzzer of the FMI 3.0 C ABI in process (proptest): random call sequences, for every model, as Co-Simulation
//! (with and without Event Mode) and Model Exchange instances. The harness keeps a model of the FMI 3.0 state
//! machine ([`Phase`]), and seven calls in eight are legal where it has the instance ([`legal`]: initializations,
//! steps, explicit Euler steps with their events handled, sets near the start values, reads, states restored and
//! serialized, events entered, terminations, resets); the eighth is any of the functions of every interface with
//! any arguments: non-finite and huge reals, unknown value references (the table's, the independent
//! variable's, the event indicators', beyond), NULL out pointers, wrong vector lengths, enumeration values out of
//! range and beyond Int32, Boolean bytes other than 0 and 1, serialized states with one byte changed, steps of
//! any size from any time. Every call must answer fmi3OK, fmi3Warning, fmi3Discard or fmi3Error, never fmi3Fatal
//! (which the layer returns only for a panic it caught); no panic may escape (it would abort the test binary);
//! every call that did not succeed must say why in the log, under its own name; the time an instance reports is
//! always finite, and so is every value `fmi3GetFloat64`, the derivatives, the event indicators and the partial
//! derivatives answer with fmi3OK once the instance is initialized.
//!
//! The test counts what was answered fmi3OK (steps, event iterations, restores, releases of the rod, calls per
//! phase) and asserts a floor on each, given at the default case count and scaled to the run's
//! (`harness::scaled_floor`). `SEGWAY_FUZZ_CASES` sets the number of sequences (default 600); the counts are
//! printed.

mod harness;

use std::ffi::{c_char, c_void, CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use segway_fmu::fmi3::exports::*;
use segway_fmu::registry::MODELS;

type Log = Mutex<Vec<(fmi3Status, String)>>;

unsafe extern "C" fn collect(env: fmi3InstanceEnvironment, status: fmi3Status, _: fmi3String, message: fmi3String) {
    let log = &*(env as *const Log);
    log.lock().unwrap().push((status, CStr::from_ptr(message as *const c_char).to_string_lossy().into_owned()));
}

#[derive(Clone, Debug)]
enum Op {
    SetFloat64(u32, f64),
    GetFloat64(u32, bool),
    SetInt64(u32, i64),
    GetInt64(u32),
    SetInt32(u32, i32),
    SetBoolean(u32, u8),
    GetBoolean(u32),
    EnterInitializationMode(bool, f64, f64, bool, f64),
    ExitInitializationMode,
    EnterEventMode,
    UpdateDiscreteStates(bool),
    EnterContinuousTimeMode,
    EnterStepMode,
    DoStep(f64, f64, bool),
    SetTime(f64),
    SetContinuousStates(Vec<f64>),
    GetDerivatives(usize),
    GetEventIndicators(usize),
    RoundTripState(Option<usize>),
    Directional(u32, u32, f64),
    Adjoint(u32, u32, f64),
    OutputDerivative(u32, i32),
    Dependencies(u32),
    CompletedIntegratorStep,
    Terminate,
    Reset,
    EnterConfigurationMode,
    /// fmi3Reset, fmi3EnterInitializationMode (no tolerance, start 0, no stop time), fmi3ExitInitializationMode.
    Initialize,
    /// `n` explicit Euler steps of `h` in Continuous-Time Mode as a master's solver takes them ([`euler`]).
    Euler(f64, usize),
}

/// Where the harness's model of the FMI 3.0 state machine (FMI 3.0, 3.2 and 4.2) has the instance.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Instantiated,
    InitializationMode,
    EventMode,
    ContinuousTimeMode,
    StepMode,
    Terminated,
    Error,
}

const PHASES: [Phase; 7] = [
    Phase::Instantiated,
    Phase::InitializationMode,
    Phase::EventMode,
    Phase::ContinuousTimeMode,
    Phase::StepMode,
    Phase::Terminated,
    Phase::Error,
];

impl Phase {
    fn index(self) -> usize {
        PHASES.iter().position(|&p| p == self).unwrap()
    }

    /// The phase after `op` answered `status` here, on an instance of `kind` (0: Co-Simulation, 1: with Event
    /// Mode, 2: Model Exchange). A discarded step leaves the instance in Step Mode (FMI 3.0, 4.2.1).
    fn after(self, op: &Op, status: fmi3Status, kind: u8) -> Phase {
        let initialized = if kind == 0 { Phase::StepMode } else { Phase::EventMode };
        match status {
            0 | 1 => match op {
                Op::Initialize | Op::ExitInitializationMode => initialized,
                Op::EnterInitializationMode(..) => Phase::InitializationMode,
                Op::EnterEventMode => Phase::EventMode,
                Op::EnterContinuousTimeMode | Op::Euler(..) => Phase::ContinuousTimeMode,
                Op::EnterStepMode => Phase::StepMode,
                Op::Terminate => Phase::Terminated,
                Op::Reset => Phase::Instantiated,
                _ => self,
            },
            2 => self,
            _ => Phase::Error,
        }
    }
}

/// What the legal calls need of a model's FMI 3.0 description: the Float64 parameters and inputs with their
/// start values (settable before initialization ends), the Float64 inputs (settable after), every Float64 and
/// Float64 output, and the `mode` output whose change is the release.
struct Spec {
    before: Vec<(u32, f64)>,
    inputs: Vec<(u32, f64)>,
    floats: Vec<u32>,
    outputs: Vec<u32>,
    mode: Option<u32>,
}

impl Spec {
    fn of(description: &str) -> Spec {
        let mut spec = Spec { before: Vec::new(), inputs: Vec::new(), floats: Vec::new(), outputs: Vec::new(), mode: None };
        for line in description.lines().map(str::trim) {
            let attribute = |name: &str| harness::attribute(line, name);
            let Some(vr) = attribute("valueReference").and_then(|v| v.parse::<u32>().ok()) else { continue };
            let causality = attribute("causality").unwrap_or_default();
            let start = attribute("start").and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
            if line.starts_with("<Float64 ") {
                spec.floats.push(vr);
                match causality.as_str() {
                    "parameter" if attribute("variability").as_deref() != Some("constant") => spec.before.push((vr, start)),
                    "input" => {
                        spec.before.push((vr, start));
                        spec.inputs.push((vr, start));
                    }
                    "output" => spec.outputs.push(vr),
                    _ => {}
                }
            } else if line.starts_with("<Int32 ") && causality == "output" && attribute("name").as_deref() == Some("mode") {
                spec.mode = Some(vr);
            }
        }
        spec
    }
}

/// The numbers a legal call's arguments are drawn from: a splitmix64 sequence from the seed proptest gave.
struct Draw(u64);

impl Draw {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }

    /// A number in (0, 1].
    fn unit(&mut self) -> f64 {
        (1 + self.below(1 << 20)) as f64 / (1 << 20) as f64
    }

    fn one<T: Copy>(&mut self, values: &[T]) -> Option<T> {
        (!values.is_empty()).then(|| values[self.below(values.len())])
    }

    /// A variable set near its start: within 10 % of it, or in [0, 1] for a start of 0 (a torque limit of 0
    /// means none, and a negative one is refused).
    fn set(&mut self, variables: &[(u32, f64)]) -> Option<Op> {
        let (vr, start) = self.one(variables)?;
        let u = self.unit();
        Some(Op::SetFloat64(vr, if start == 0.0 { u } else { start * (0.9 + 0.2 * u) }))
    }

    fn get(&mut self, spec: &Spec) -> Op {
        Op::GetFloat64(self.one(&spec.floats).unwrap_or(0), false)
    }
}

/// A call legal in `phase` on an instance of `kind` (see [`Phase::after`]) with `sizes` (`nx`, `ni`), with
/// ordinary arguments: steps of up to 0.5 s, runs of up to 8 Euler steps of up to 20 ms, values near the start.
/// Steps most, then reads, sets, serialized states restored, and now and then the calls that leave the phase.
fn legal(phase: Phase, kind: u8, sizes: (usize, usize), spec: &Spec, draw: &mut Draw) -> Op {
    let pick = draw.below(32);
    let derivative = |draw: &mut Draw| {
        let (unknown, known) = (draw.one(&spec.outputs), draw.one(&spec.inputs));
        let (Some(unknown), Some((known, _))) = (unknown, known) else { return None };
        Some(if draw.below(2) == 0 { Op::Directional(unknown, known, 1.0) } else { Op::Adjoint(unknown, known, 1.0) })
    };
    match phase {
        Phase::Instantiated => match pick % 8 {
            0..=2 => Op::Initialize,
            3..=5 => draw.set(&spec.before).unwrap_or(Op::Initialize),
            _ => Op::EnterInitializationMode(false, 0.0, 0.0, false, 0.0),
        },
        Phase::InitializationMode => match pick % 6 {
            0 | 1 => draw.set(&spec.before).unwrap_or(Op::ExitInitializationMode),
            2 => draw.get(spec),
            _ => Op::ExitInitializationMode,
        },
        Phase::EventMode => match pick % 8 {
            0 | 1 => Op::UpdateDiscreteStates(false),
            2 => draw.get(spec),
            3 => draw.set(&spec.inputs).unwrap_or(Op::UpdateDiscreteStates(false)),
            4 => Op::RoundTripState(None),
            _ if kind == 2 => Op::EnterContinuousTimeMode,
            _ => Op::EnterStepMode,
        },
        Phase::ContinuousTimeMode => match pick {
            16 | 17 => draw.get(spec),
            18 | 19 => draw.set(&spec.inputs).unwrap_or(Op::GetDerivatives(sizes.0)),
            20 => Op::GetDerivatives(sizes.0),
            21 => Op::GetEventIndicators(sizes.1),
            22 | 23 => Op::RoundTripState(None),
            24 => Op::EnterEventMode,
            25 => derivative(draw).unwrap_or(Op::GetEventIndicators(sizes.1)),
            26 => Op::CompletedIntegratorStep,
            27 => Op::Terminate,
            28 => Op::Reset,
            _ => Op::Euler(0.02 * draw.unit(), 1 + draw.below(8)),
        },
        Phase::StepMode => match pick {
            16 | 17 => draw.get(spec),
            18 | 19 => draw.set(&spec.inputs).unwrap_or(Op::RoundTripState(None)),
            20 | 21 => Op::RoundTripState(None),
            22 => derivative(draw).unwrap_or(Op::RoundTripState(None)),
            23 => Op::OutputDerivative(draw.one(&spec.outputs).unwrap_or(0), 1 + draw.below(2) as i32),
            24 if kind == 1 => Op::EnterEventMode,
            25 => Op::Terminate,
            26 => Op::Reset,
            _ => Op::DoStep(0.0, 0.5 * draw.unit(), false),
        },
        Phase::Terminated => match pick % 4 {
            0 => draw.get(spec),
            1 => Op::Reset,
            _ => Op::Initialize,
        },
        Phase::Error => match pick % 2 {
            0 => Op::Reset,
            _ => Op::Initialize,
        },
    }
}

fn real() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(-f64::INFINITY),
        Just(f64::MAX),
        Just(1e-300),
        Just(1e300),
        -10.0..10.0f64,
    ]
}

/// A value reference: mostly the table's and the two after it (time, an event indicator), sometimes anything.
fn reference() -> impl Strategy<Value = u32> {
    prop_oneof![8 => 0..60u32, 1 => any::<u32>()]
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        (reference(), real()).prop_map(|(r, v)| Op::SetFloat64(r, v)),
        (reference(), any::<bool>()).prop_map(|(r, null)| Op::GetFloat64(r, null)),
        (reference(), prop_oneof![0..5i64, any::<i64>()]).prop_map(|(r, v)| Op::SetInt64(r, v)),
        reference().prop_map(Op::GetInt64),
        (reference(), -3..5i32).prop_map(|(r, v)| Op::SetInt32(r, v)),
        (reference(), any::<u8>()).prop_map(|(r, v)| Op::SetBoolean(r, v)),
        reference().prop_map(Op::GetBoolean),
        (any::<bool>(), real(), real(), any::<bool>(), real())
            .prop_map(|(a, b, c, d, e)| Op::EnterInitializationMode(a, b, c, d, e)),
        Just(Op::ExitInitializationMode),
        Just(Op::EnterEventMode),
        any::<bool>().prop_map(Op::UpdateDiscreteStates),
        Just(Op::EnterContinuousTimeMode),
        Just(Op::EnterStepMode),
        (prop_oneof![Just(0.0), real()], prop_oneof![Just(0.01), Just(0.5), real()], any::<bool>())
            .prop_map(|(dt, h, null)| Op::DoStep(dt, h, null)),
        real().prop_map(Op::SetTime),
        prop::collection::vec(real(), 0..6).prop_map(Op::SetContinuousStates),
        (0..6usize).prop_map(Op::GetDerivatives),
        (0..4usize).prop_map(Op::GetEventIndicators),
        prop::option::of(0..500usize).prop_map(Op::RoundTripState),
        (reference(), reference(), real()).prop_map(|(u, k, s)| Op::Directional(u, k, s)),
        (reference(), reference(), real()).prop_map(|(u, k, s)| Op::Adjoint(u, k, s)),
        (reference(), -1..4i32).prop_map(|(r, o)| Op::OutputDerivative(r, o)),
        reference().prop_map(Op::Dependencies),
        Just(Op::CompletedIntegratorStep),
        Just(Op::Terminate),
        Just(Op::Reset),
        Just(Op::EnterConfigurationMode),
    ]
}

static SEQUENCES: AtomicUsize = AtomicUsize::new(0);
static CALLS: AtomicUsize = AtomicUsize::new(0);
/// What was answered fmi3OK: steps completed (a Co-Simulation step or one Euler step), event iterations
/// completed (Event Mode left for Continuous-Time or Step Mode), serialized states restored, releases of the rod
/// (a completed step after which the `mode` output went from 1 to 2), calls by the phase they were made in.
static STEPS: AtomicUsize = AtomicUsize::new(0);
static EVENTS: AtomicUsize = AtomicUsize::new(0);
static RESTORES: AtomicUsize = AtomicUsize::new(0);
static RELEASES: AtomicUsize = AtomicUsize::new(0);
static OK_IN: [AtomicUsize; PHASES.len()] = [const { AtomicUsize::new(0) }; PHASES.len()];
/// Calls made as legal, and how many of them were refused (fmi3Error).
static LEGAL: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];

/// The time of the instance, through the independent variable's value reference, when it can be read.
unsafe fn time_of(instance: fmi3Instance, time_vr: u32) -> Option<f64> {
    let mut t = f64::NAN;
    (fmi3GetFloat64(instance, &time_vr, 1, &mut t, 1) == 0).then_some(t)
}

/// Make the call `op` on `i`: its status and the name of the function that gave it. A value answered with
/// fmi3OK that is not finite once the instance is `initialized` goes into `findings`.
unsafe fn run(i: fmi3Instance, op: &Op, time_vr: u32, initialized: bool, findings: &mut Vec<String>) -> (fmi3Status, &'static str) {
    let (mut b, mut f) = ([false; 6], [0.0f64; 8]);
    let result = match op {
        Op::SetFloat64(r, v) => (fmi3SetFloat64(i, r, 1, v, 1), "fmi3SetFloat64"),
        Op::GetFloat64(r, null) => {
            let out = if *null { null_mut() } else { f.as_mut_ptr() };
            (fmi3GetFloat64(i, r, 1, out, 1), "fmi3GetFloat64")
        }
        Op::SetInt64(r, v) => (fmi3SetInt64(i, r, 1, v, 1), "fmi3SetInt64"),
        Op::GetInt64(r) => {
            let mut v = 0;
            (fmi3GetInt64(i, r, 1, &mut v, 1), "fmi3GetInt64")
        }
        Op::SetInt32(r, v) => (fmi3SetInt32(i, r, 1, v, 1), "fmi3SetInt32"),
        Op::SetBoolean(r, v) => (fmi3SetBoolean(i, r, 1, v, 1), "fmi3SetBoolean"),
        Op::GetBoolean(r) => (fmi3GetBoolean(i, r, 1, b.as_mut_ptr(), 1), "fmi3GetBoolean"),
        Op::EnterInitializationMode(td, tol, start, sd, stop) => {
            let start = if start.is_finite() { start.clamp(-5.0, 5.0) } else { *start };
            (fmi3EnterInitializationMode(i, *td as u8, *tol, start, *sd as u8, *stop), "fmi3EnterInitializationMode")
        }
        Op::ExitInitializationMode => (fmi3ExitInitializationMode(i), "fmi3ExitInitializationMode"),
        Op::EnterEventMode => (fmi3EnterEventMode(i), "fmi3EnterEventMode"),
        Op::UpdateDiscreteStates(null) => {
            let [a, c, d, e, g, _] = &mut b;
            let first: *mut bool = if *null { null_mut() } else { a };
            (fmi3UpdateDiscreteStates(i, first, c, d, e, g, &mut f[0]), "fmi3UpdateDiscreteStates")
        }
        Op::EnterContinuousTimeMode => (fmi3EnterContinuousTimeMode(i), "fmi3EnterContinuousTimeMode"),
        Op::EnterStepMode => (fmi3EnterStepMode(i), "fmi3EnterStepMode"),
        Op::DoStep(dt, h, null) => {
            let t = time_of(i, time_vr).unwrap_or(0.0) + dt;
            let [a, c, d, ..] = &mut b;
            let last: *mut f64 = if *null { null_mut() } else { &mut f[0] };
            (fmi3DoStep(i, t, *h, 0, a, c, d, last), "fmi3DoStep")
        }
        Op::SetTime(t) => (fmi3SetTime(i, *t), "fmi3SetTime"),
        Op::SetContinuousStates(x) => (fmi3SetContinuousStates(i, x.as_ptr(), x.len()), "fmi3SetContinuousStates"),
        Op::GetDerivatives(n) => (fmi3GetContinuousStateDerivatives(i, f.as_mut_ptr(), *n), "fmi3GetContinuousStateDerivatives"),
        Op::GetEventIndicators(n) => (fmi3GetEventIndicators(i, f.as_mut_ptr(), *n), "fmi3GetEventIndicators"),
        Op::RoundTripState(flip) => {
            let mut state: fmi3FMUState = null_mut();
            let status = fmi3GetFMUState(i, &mut state);
            if status != 0 {
                return (status, "fmi3GetFMUState");
            }
            let mut size = 0;
            let mut result = (fmi3SerializedFMUStateSize(i, state, &mut size), "fmi3SerializedFMUStateSize");
            if result.0 == 0 {
                let mut bytes = vec![0u8; size];
                result = (fmi3SerializeFMUState(i, state, bytes.as_mut_ptr(), size), "fmi3SerializeFMUState");
                if let (0, Some(at)) = (result.0, flip) {
                    bytes[at % size] ^= 0x5a;
                }
                if result.0 == 0 {
                    let mut restored: fmi3FMUState = null_mut();
                    result = (fmi3DeserializeFMUState(i, bytes.as_ptr(), size, &mut restored), "fmi3DeserializeFMUState");
                    if result.0 == 0 {
                        result = (fmi3SetFMUState(i, restored), "fmi3SetFMUState");
                        RESTORES.fetch_add((result.0 == 0) as usize, Ordering::Relaxed);
                    }
                    fmi3FreeFMUState(i, &mut restored);
                }
            }
            fmi3FreeFMUState(i, &mut state);
            result
        }
        Op::Directional(u, k, s) => {
            (fmi3GetDirectionalDerivative(i, u, 1, k, 1, s, 1, &mut f[0], 1), "fmi3GetDirectionalDerivative")
        }
        Op::Adjoint(u, k, s) => (fmi3GetAdjointDerivative(i, u, 1, k, 1, s, 1, &mut f[0], 1), "fmi3GetAdjointDerivative"),
        Op::OutputDerivative(r, o) => (fmi3GetOutputDerivatives(i, r, 1, o, &mut f[0], 1), "fmi3GetOutputDerivatives"),
        Op::Dependencies(r) => {
            let mut n = 0;
            let status = fmi3GetNumberOfVariableDependencies(i, *r, &mut n);
            if status != 0 {
                return (status, "fmi3GetNumberOfVariableDependencies");
            }
            let (mut e, mut v, mut e2, mut kinds) = (vec![0; n], vec![0; n], vec![0; n], vec![0; n]);
            let p = |v: &mut Vec<usize>| if v.is_empty() { null_mut() } else { v.as_mut_ptr() };
            let status = fmi3GetVariableDependencies(i, *r, p(&mut e), v.as_mut_ptr(), p(&mut e2), kinds.as_mut_ptr(), n);
            (status, "fmi3GetVariableDependencies")
        }
        Op::CompletedIntegratorStep => {
            let [a, c, ..] = &mut b;
            (fmi3CompletedIntegratorStep(i, 1, a, c), "fmi3CompletedIntegratorStep")
        }
        Op::Terminate => (fmi3Terminate(i), "fmi3Terminate"),
        Op::Reset => (fmi3Reset(i), "fmi3Reset"),
        Op::EnterConfigurationMode => (fmi3EnterConfigurationMode(i), "fmi3EnterConfigurationMode"),
        Op::Initialize => {
            let mut result = (fmi3Reset(i), "fmi3Reset");
            if result.0 == 0 {
                result = (fmi3EnterInitializationMode(i, 0, 0.0, 0.0, 0, 0.0), "fmi3EnterInitializationMode");
            }
            if result.0 == 0 {
                result = (fmi3ExitInitializationMode(i), "fmi3ExitInitializationMode");
            }
            result
        }
        Op::Euler(h, n) => {
            for _ in 0..*n {
                let t = time_of(i, time_vr).unwrap_or(0.0);
                let (status, name, event) = match euler(i, t, *h) {
                    Ok(outcome) => outcome,
                    Err(finding) => {
                        findings.push(finding);
                        return (0, "Euler");
                    }
                };
                if status != 0 {
                    return (status, name);
                }
                STEPS.fetch_add(1, Ordering::Relaxed);
                EVENTS.fetch_add(event as usize, Ordering::Relaxed);
            }
            (0, "Euler")
        }
    };
    // The values read with fmi3OK, where the arguments were ordinary (a finite seed).
    let read = match op {
        Op::GetFloat64(_, false) | Op::OutputDerivative(..) => 1,
        Op::Directional(_, _, seed) | Op::Adjoint(_, _, seed) if seed.is_finite() => 1,
        Op::GetDerivatives(n) | Op::GetEventIndicators(n) => *n,
        _ => 0,
    };
    if result.0 == 0 && initialized && read <= f.len() && f[..read].iter().any(|v| !v.is_finite()) {
        findings.push(format!("{} answered fmi3OK with {:?}", result.1, &f[..read]));
    }
    if let (Op::DoStep(..), 0) = (op, result.0) {
        STEPS.fetch_add(1, Ordering::Relaxed);
    }
    result
}

/// One explicit Euler step of `h` from `t` in Continuous-Time Mode, as a master's solver takes it: the states
/// and their derivatives, the time and the advanced states set, the event indicators, the integrator step
/// completed, and the event it asks for handled (Event Mode, the discrete states updated until none needs it,
/// Continuous-Time Mode again). The first status that is not fmi3OK with the function that gave it, and whether
/// an event was handled; a finding where a state, a derivative or an indicator answered fmi3OK is not finite.
unsafe fn euler(i: fmi3Instance, t: f64, h: f64) -> Result<(fmi3Status, &'static str, bool), String> {
    let (mut nx, mut ni) = (0, 0);
    fmi3GetNumberOfContinuousStates(i, &mut nx);
    fmi3GetNumberOfEventIndicators(i, &mut ni);
    let (mut x, mut dx, mut z) = (vec![0.0; nx], vec![0.0; nx], vec![0.0; ni]);
    let finite = |what: &str, v: &[f64]| {
        if v.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(format!("{what} answered fmi3OK with {v:?}")) }
    };
    let status = fmi3GetContinuousStates(i, x.as_mut_ptr(), nx);
    if status != 0 {
        return Ok((status, "fmi3GetContinuousStates", false));
    }
    finite("fmi3GetContinuousStates", &x)?;
    let status = fmi3GetContinuousStateDerivatives(i, dx.as_mut_ptr(), nx);
    if status != 0 {
        return Ok((status, "fmi3GetContinuousStateDerivatives", false));
    }
    finite("fmi3GetContinuousStateDerivatives", &dx)?;
    let status = fmi3SetTime(i, t + h);
    if status != 0 {
        return Ok((status, "fmi3SetTime", false));
    }
    let next: Vec<f64> = x.iter().zip(&dx).map(|(x, dx)| x + h * dx).collect();
    let status = fmi3SetContinuousStates(i, next.as_ptr(), nx);
    if status != 0 {
        return Ok((status, "fmi3SetContinuousStates", false));
    }
    let status = fmi3GetEventIndicators(i, z.as_mut_ptr(), ni);
    if status != 0 {
        return Ok((status, "fmi3GetEventIndicators", false));
    }
    finite("fmi3GetEventIndicators", &z)?;
    let (mut enter, mut terminate) = (false, false);
    let status = fmi3CompletedIntegratorStep(i, 1, &mut enter, &mut terminate);
    if status != 0 || !enter {
        return Ok((status, "fmi3CompletedIntegratorStep", false));
    }
    let status = fmi3EnterEventMode(i);
    if status != 0 {
        return Ok((status, "fmi3EnterEventMode", false));
    }
    for _ in 0..10 {
        let (mut again, mut stop, mut nominals, mut values, mut defined, mut next_time) = (false, false, false, false, false, 0.0);
        let status = fmi3UpdateDiscreteStates(i, &mut again, &mut stop, &mut nominals, &mut values, &mut defined, &mut next_time);
        if status != 0 {
            return Ok((status, "fmi3UpdateDiscreteStates", false));
        }
        if !again {
            break;
        }
    }
    Ok((fmi3EnterContinuousTimeMode(i), "fmi3EnterContinuousTimeMode", true))
}

/// Run the calls on one instance of `model` of `kind` (see [`Phase::after`]): for each, with its seed, the call
/// [`legal`] makes in the phase the model of the state machine has the instance in, or (for one seed in eight) the
/// call proptest made.
fn check_sequence(model: usize, kind: u8, calls: &[(u64, Op)]) -> Result<(), String> {
    let entry = &MODELS[model];
    let token = CString::new(entry.instantiation_token()).unwrap();
    let log: Box<Log> = Box::default();
    let env = &*log as *const Log as *mut c_void;
    let description = (entry.description3)();
    let mark = "name=\"time\" valueReference=\"";
    let time = &description[description.find(mark).expect("the independent variable") + mark.len()..];
    let time_vr: u32 = time[..time.find('"').unwrap()].parse().unwrap();
    assert_eq!(time_vr as usize, description.matches("<Float64 ").count() + description.matches("<Int32 ").count()
        + description.matches("<Boolean ").count() + description.matches("<Enumeration ").count() - 1 - 2);
    let i = unsafe {
        match kind {
            0 | 1 => fmi3InstantiateCoSimulation(
                c"fuzz".as_ptr(), token.as_ptr(), null(), 0, 1, kind, 0, null(), 0, env, Some(collect), None,
            ),
            _ => fmi3InstantiateModelExchange(c"fuzz".as_ptr(), token.as_ptr(), null(), 0, 1, env, Some(collect)),
        }
    };
    if i.is_null() {
        return Err(format!("instantiation refused: {:?}", log.lock().unwrap()));
    }
    let spec = Spec::of(&description);
    let sizes = ((entry.continuous_states)(), entry.event_indicators);
    let (mut phase, mut mode, mut findings) = (Phase::Instantiated, None, Vec::new());
    let mut outcome = Ok(());
    for (seed, any) in calls {
        let mut draw = Draw(*seed);
        let is_legal = draw.below(8) != 0;
        let op = &if is_legal { legal(phase, kind, sizes, &spec, &mut draw) } else { any.clone() };
        CALLS.fetch_add(1, Ordering::Relaxed);
        log.lock().unwrap().clear();
        let initialized = !matches!(phase, Phase::Instantiated | Phase::InitializationMode | Phase::Error);
        let (status, name) = unsafe { run(i, op, time_vr, initialized, &mut findings) };
        if let Some(finding) = findings.pop() {
            outcome = Err(format!("{op:?} in {phase:?}: {finding}"));
            break;
        }
        if is_legal {
            LEGAL[0].fetch_add(1, Ordering::Relaxed);
            LEGAL[1].fetch_add((status == 3) as usize, Ordering::Relaxed);
        }
        if status == 0 {
            OK_IN[phase.index()].fetch_add(1, Ordering::Relaxed);
            if matches!(op, Op::EnterContinuousTimeMode | Op::EnterStepMode) && phase == Phase::EventMode {
                EVENTS.fetch_add(1, Ordering::Relaxed);
            }
        }
        phase = phase.after(op, status, kind);
        if !(0..=3).contains(&status) {
            outcome = Err(format!("{name} ({op:?}) answered {status}: {:?}", log.lock().unwrap()));
            break;
        }
        if status != 0 {
            let said = log.lock().unwrap().iter().any(|(s, m)| *s == status && m.starts_with(&format!("{name}: ")));
            if !said {
                outcome = Err(format!("{name} ({op:?}) answered {status} without saying why: {:?}", log.lock().unwrap()));
                break;
            }
        }
        // Values cannot be read before initialization: a read there would be refused, and put the instance in
        // the error state.
        if phase == Phase::Instantiated {
            mode = None;
            continue;
        }
        if let Some(t) = unsafe { time_of(i, time_vr) } {
            if !t.is_finite() {
                outcome = Err(format!("after {op:?} the time is {t}"));
                break;
            }
        }
        if let Some(vr) = spec.mode {
            // The release: a completed step after which the mode went from 1 to 2.
            let mut now = 0;
            let now = (unsafe { fmi3GetInt32(i, &vr, 1, &mut now, 1) } == 0).then_some(now);
            if matches!(op, Op::DoStep(..) | Op::Euler(..)) && status == 0 && mode == Some(1) && now == Some(2) {
                RELEASES.fetch_add(1, Ordering::Relaxed);
            }
            mode = now;
        }
    }
    unsafe { fmi3FreeInstance(i) };
    SEQUENCES.fetch_add(1, Ordering::Relaxed);
    outcome
}

const DEFAULT_CASES: u32 = 600;

fn count(counter: &AtomicUsize) -> usize {
    counter.load(Ordering::Relaxed)
}

#[test]
fn random_fmi3_call_sequences_never_crash_and_always_answer_a_standard_status() {
    let cases = std::env::var("SEGWAY_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(DEFAULT_CASES);
    let mut runner = TestRunner::new(Config { cases, failure_persistence: None, ..Config::default() });
    let strategy = (0..MODELS.len(), 0..3u8, prop::collection::vec((any::<u64>(), op()), 1..64));
    runner.run(&strategy, |(model, kind, calls)| check_sequence(model, kind, &calls).map_err(TestCaseError::fail)).unwrap();
    assert!(count(&SEQUENCES) >= cases as usize);
    // The floors: about half the least of six runs at the default case count (docs/dev/conformance.md quotes one run).
    harness::report_and_assert_floors(
        &format!("fuzzed {} FMI 3.0 call sequences ({} calls) over {} models and three kinds of instance", count(&SEQUENCES), count(&CALLS), MODELS.len()),
        (cases, DEFAULT_CASES),
        &[("steps completed", &STEPS, 4800), ("event iterations completed", &EVENTS, 570), ("states restored", &RESTORES, 520), ("releases of the rod", &RELEASES, 8)],
        PHASES.iter().zip([1150, 470, 1500, 1000, 2900, 150, 850]).map(|(p, floor)| (format!("calls answered OK in {p:?}"), count(&OK_IN[p.index()]), floor)),
        (count(&LEGAL[0]), count(&LEGAL[1])),
    );
}
