//! Call sequences through the C exports, shared by the proptest fuzzer (tests/fuzz.rs, which generates [`Op`]s
//! with its strategies) and the libFuzzer target `calls` (which decodes them from its bytes with [`decode`]): the
//! calls, their execution on one instance ([`Run`]), and the checks of a sequence ([`check_sequence`]). Every call
//! must return one of the standard's statuses and never fmi2Fatal (which the layer returns only for a panic it
//! caught), no panic may escape, every call that did not succeed must say why in the log, and an altered state
//! that is accepted must not answer fmi2OK with a non-finite output.

use std::ffi::CString;
use std::ptr::{null, null_mut};
use std::sync::atomic::{AtomicUsize, Ordering};

use segway_fmu::fmi2::exports::*;
use segway_fmu::core::serialize::{Field, FieldKind};
use segway_fmu::registry::MODELS;

use super::guest::*;

pub static SEQUENCES: AtomicUsize = AtomicUsize::new(0);
pub static CALLS: AtomicUsize = AtomicUsize::new(0);
/// What was answered fmi2OK, to show how deep the sequences go: steps completed (a Co-Simulation step or one
/// Euler step of Model Exchange), event iterations completed, FMU states restored, serialized states read back,
/// and releases of the rod crossed (a completed step after which the `mode` output went from 1 to 2).
pub static STEPS: AtomicUsize = AtomicUsize::new(0);
pub static EVENTS: AtomicUsize = AtomicUsize::new(0);
pub static RESTORES: AtomicUsize = AtomicUsize::new(0);
pub static SERIALIZED: AtomicUsize = AtomicUsize::new(0);
pub static RELEASES: AtomicUsize = AtomicUsize::new(0);
/// Calls answered fmi2OK, by the [`Phase`] the harness's model of the state machine had the instance in before
/// the call ([`Phase::index`]).
pub static OK_IN: [AtomicUsize; Phase::ALL.len()] = [const { AtomicUsize::new(0) }; Phase::ALL.len()];
/// Calls the generator made as legal in the phase it had the instance in, and how many of them were refused
/// (fmi2Error): the second stays small when the model of the state machine is right.
pub static LEGAL: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];
/// Altered states refused ([0]) and accepted ([1]).
pub static ALTERED: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];

/// The reals an alteration or a decoded argument picks most often: the corners and a few ordinary values.
pub const SPECIAL_REALS: [f64; 14] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::MAX,
    -f64::MAX,
    0.0,
    -0.0,
    f64::MIN_POSITIVE,
    1e-300,
    1e300,
    -1.0,
    1.0,
    1e6,
    -1e6,
];

/// Write over `field` of `frame`: for a real, one of [`SPECIAL_REALS`] or (for `which` past them) the bits `raw`;
/// for a boolean 0, 1, 2 or the low byte of `raw`; for a word 0 to 7, `u32::MAX`, `i32::MIN` or the low bits of
/// `raw`.
pub fn alter(frame: &mut [u8], field: &Field, which: u8, raw: u64) {
    let at = field.offset;
    match field.kind {
        FieldKind::Real => {
            let value = SPECIAL_REALS.get(which as usize % 16).copied().unwrap_or(f64::from_bits(raw));
            frame[at..at + 8].copy_from_slice(&value.to_le_bytes());
        }
        FieldKind::Boolean => frame[at] = [0, 1, 2, raw as u8][which as usize % 4],
        FieldKind::Word => {
            let words = [0, 1, 2, 3, 4, 5, 6, 7, u32::MAX, i32::MIN as u32, raw as u32];
            frame[at..at + 4].copy_from_slice(&words[which as usize % words.len()].to_le_bytes());
        }
    }
}

/// Where the harness's model of the FMI 2.0 state machine (FMI 2.0, 4.3.1 and 3.2.1) has the instance: the
/// generator makes the calls legal there most of the time, so that sequences get deep.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Instantiated,
    InitializationMode,
    StepComplete,
    StepFailed,
    EventMode,
    ContinuousTimeMode,
    Terminated,
    Error,
    /// After an altered state was accepted: the phase it held is not known to the model.
    Unknown,
}

impl Phase {
    pub const ALL: [Phase; 9] = [
        Phase::Instantiated,
        Phase::InitializationMode,
        Phase::StepComplete,
        Phase::StepFailed,
        Phase::EventMode,
        Phase::ContinuousTimeMode,
        Phase::Terminated,
        Phase::Error,
        Phase::Unknown,
    ];

    pub fn index(self) -> usize {
        Phase::ALL.iter().position(|&p| p == self).unwrap()
    }

    /// The phase after `op` answered `status` in this one (`model_exchange` for a Model Exchange instance;
    /// `restored` is the phase of the state an fmi2SetFMUstate restored).
    fn after(self, op: &Op, status: fmi2Status, model_exchange: bool, restored: Option<Phase>) -> Phase {
        let running = if model_exchange { Phase::ContinuousTimeMode } else { Phase::StepComplete };
        match (op, status) {
            (_, ERROR) => Phase::Error,
            (Op::DoStep(..), DISCARD) => Phase::StepFailed,
            (_, OK | WARNING) => match op {
                Op::Initialize => running,
                Op::EnterInitializationMode => Phase::InitializationMode,
                Op::ExitInitializationMode if model_exchange => Phase::EventMode,
                Op::ExitInitializationMode => Phase::StepComplete,
                Op::Terminate => Phase::Terminated,
                Op::Reset => Phase::Instantiated,
                Op::SetFmuState(_) => restored.unwrap_or(Phase::Unknown),
                Op::AlterRoundTrip(..) => Phase::Unknown,
                Op::DoStep(..) => Phase::StepComplete,
                Op::EnterEventMode => Phase::EventMode,
                Op::EnterContinuousTimeMode | Op::Integrate(..) => Phase::ContinuousTimeMode,
                _ => self,
            },
            _ => self,
        }
    }
}

/// What the generator of legal calls needs of a model's description: the variables it may set in each phase
/// (with the value their start suggests), those it may read, and the `mode` output whose change is the release.
pub struct Spec {
    /// Real parameters and inputs, settable before initialization ends, with their start value.
    reals_before: Vec<(u32, f64)>,
    /// Real inputs, settable after it.
    real_inputs: Vec<(u32, f64)>,
    boolean_inputs: Vec<u32>,
    /// Every Real and every Real output.
    reals: Vec<u32>,
    real_outputs: Vec<u32>,
    mode: Option<u32>,
}

impl Spec {
    /// The spec from the FMI 2.0 `modelDescription.xml` text.
    pub fn of(description: &str) -> Spec {
        let mut spec = Spec {
            reals_before: Vec::new(),
            real_inputs: Vec::new(),
            boolean_inputs: Vec::new(),
            reals: Vec::new(),
            real_outputs: Vec::new(),
            mode: None,
        };
        for chunk in description.split("<ScalarVariable").skip(1) {
            let chunk = &chunk[..chunk.find("</ScalarVariable>").unwrap_or(chunk.len())];
            let attribute = |name: &str| super::attribute(chunk, name);
            let Some(vr) = attribute("valueReference").and_then(|v| v.parse::<u32>().ok()) else { continue };
            let causality = attribute("causality").unwrap_or_else(|| "local".into());
            let variability = attribute("variability").unwrap_or_else(|| "continuous".into());
            let start = attribute("start").and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
            let name = attribute("name").unwrap_or_default();
            if chunk.contains("<Real") {
                spec.reals.push(vr);
                match causality.as_str() {
                    "parameter" if variability != "constant" => spec.reals_before.push((vr, start)),
                    "input" => {
                        spec.reals_before.push((vr, start));
                        spec.real_inputs.push((vr, start));
                    }
                    "output" => spec.real_outputs.push(vr),
                    _ => {}
                }
            } else if chunk.contains("<Boolean") && causality == "input" {
                spec.boolean_inputs.push(vr);
            } else if chunk.contains("<Integer") && causality == "output" && name == "mode" {
                spec.mode = Some(vr);
            }
        }
        spec
    }
}

/// The instance's time as fmi2GetRealStatus(fmi2LastSuccessfulTime) tells it, where it tells it.
unsafe fn fmi2_time(c: fmi2Component) -> Option<f64> {
    let mut t = f64::NAN;
    (fmi2GetRealStatus(c, LAST_SUCCESSFUL_TIME, &mut t) == OK).then_some(t)
}

#[derive(Clone, Debug)]
pub enum Op {
    /// fmi2Reset, then a sane fmi2SetupExperiment, fmi2EnterInitializationMode, fmi2ExitInitializationMode, so that
    /// sequences get back into stepping as often as random calls throw them out of it.
    Initialize,
    SetDebugLogging(bool, Option<Vec<Vec<u8>>>),
    SetupExperiment(bool, f64, f64, bool, f64),
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetReal(Option<Vec<u32>>),
    GetInteger(Option<Vec<u32>>),
    GetBoolean(Option<Vec<u32>>),
    GetString(Option<Vec<u32>>),
    SetReal(Option<Vec<(u32, f64)>>),
    SetInteger(Option<Vec<(u32, i32)>>),
    SetBoolean(Option<Vec<(u32, i32)>>),
    SetString(Option<Vec<(u32, Vec<u8>)>>),
    GetFmuState,
    /// Restore the k-th state kept so far (NULL when there is none).
    SetFmuState(usize),
    FreeFmuState(usize),
    /// Serialize the k-th kept state, then deserialize it with byte `at` xor `flip` (nothing changed for 0).
    RoundTrip(usize, usize, u8),
    /// Serialize the k-th kept state, alter one field of its payload ([`alter`]: the field at `field` modulo their
    /// number, with the value `which`/`raw` pick for its kind), make the checksum right again as a tool that edits
    /// states would, then restore it and step ([`super::restore_and_step`]).
    AlterRoundTrip(usize, usize, u8, u64),
    DeSerializeBytes(Vec<u8>),
    DirectionalDerivative(Option<Vec<u32>>, Option<Vec<(u32, f64)>>),
    SetRealInputDerivatives(Option<Vec<(u32, i32, f64)>>),
    GetRealOutputDerivatives(Option<Vec<(u32, i32)>>),
    /// A step from the instance's time plus `drift` (0 most often), of size `h`.
    DoStep(f64, f64),
    CancelStep,
    Status(u8, i32, bool),
    // Model Exchange (on a Co-Simulation instance each is an error naming it, as CS calls are on ME instances).
    EnterEventMode,
    /// fmi2NewDiscreteStates, with a NULL event info for `true`.
    NewDiscreteStates(bool),
    EnterContinuousTimeMode,
    /// fmi2CompletedIntegratorStep(noSetFMUStatePriorToCurrentPoint, NULL out pointers for `true`).
    CompletedIntegratorStep(bool, bool),
    /// fmi2SetTime at the instance's time plus the drift.
    SetTime(f64),
    SetContinuousStates(Option<Vec<f64>>),
    /// One of the four vector getters ([`Vector`]) with a buffer of the given length (NULL with the model's
    /// length for `None`).
    GetVector(Vector, Option<usize>),
    /// `n` explicit Euler steps of `h` as a master's solver takes them ([`integrate`]), events handled, up to
    /// the first that is not answered fmi2OK.
    Integrate(f64, usize),
}

/// The Model Exchange getters of a vector.
#[derive(Clone, Copy, Debug)]
pub enum Vector {
    ContinuousStates,
    Derivatives,
    EventIndicators,
    Nominals,
}

/// The pointer and length of an optional array: NULL with a length of 3 for `None`.
fn raw<T>(values: &Option<Vec<T>>) -> (*const T, usize) {
    match values {
        Some(v) => (if v.is_empty() { null() } else { v.as_ptr() }, v.len()),
        None => (null(), 3),
    }
}

fn split<A: Clone, B: Clone>(pairs: &Option<Vec<(A, B)>>) -> (Option<Vec<A>>, Option<Vec<B>>) {
    match pairs {
        Some(p) => (Some(p.iter().map(|x| x.0.clone()).collect()), Some(p.iter().map(|x| x.1.clone()).collect())),
        None => (None, None),
    }
}

/// One instance of a model under a random sequence, with the FMU states it handed out (and the time and the
/// [`Phase`] the instance had when each was taken, which a restore brings back).
pub struct Run {
    guest: Guest,
    /// The model's `nx` and `ni`.
    sizes: (usize, usize),
    states: Vec<(fmi2FMUstate, f64, Phase)>,
    /// The instance's time as a master would track it.
    time: f64,
    /// Where the model of the state machine has the instance, and whether fmi2SetupExperiment was called since
    /// the last reset (fmi2EnterInitializationMode is legal only after it).
    phase: Phase,
    set_up: bool,
    spec: Spec,
    /// The `mode` output after the last completed step (None when unknown), to see the release.
    mode: Option<i32>,
    /// Whether logging was switched by the sequence (then a failed call need not be reported).
    logging_changed: bool,
    /// What [`Op::AlterRoundTrip`] found wrong.
    findings: Vec<String>,
}

impl Run {
    pub unsafe fn apply(&mut self, op: &Op) -> fmi2Status {
        let c = self.guest.c;
        match op {
            Op::Initialize => {
                let mut status = fmi2Reset(c);
                if status == OK {
                    status = fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0);
                }
                for next in [fmi2EnterInitializationMode, fmi2ExitInitializationMode] {
                    if status == OK {
                        status = next(c);
                    }
                }
                if status == OK && self.guest.fmu_type == fmi2ModelExchange {
                    // Model Exchange goes on through the event iteration into Continuous-Time Mode.
                    status = event_iteration(c);
                }
                if status == OK {
                    self.time = 0.0;
                    self.set_up = true;
                }
                status
            }
            Op::SetDebugLogging(on, categories) => {
                self.logging_changed = true;
                let owned: Option<Vec<CString>> = categories
                    .as_ref()
                    .map(|c| c.iter().map(|b| CString::new(b.iter().map(|&x| x.max(1)).collect::<Vec<_>>()).unwrap()).collect());
                let pointers: Option<Vec<fmi2String>> = owned.as_ref().map(|o| o.iter().map(|s| s.as_ptr()).collect());
                let (p, n) = raw(&pointers);
                fmi2SetDebugLogging(c, *on as fmi2Boolean, n, p)
            }
            Op::SetupExperiment(td, tol, start, sd, stop) => {
                let status = fmi2SetupExperiment(c, *td as fmi2Boolean, *tol, *start, *sd as fmi2Boolean, *stop);
                if status == OK {
                    self.time = *start;
                    self.set_up = true;
                }
                status
            }
            Op::EnterInitializationMode => fmi2EnterInitializationMode(c),
            Op::ExitInitializationMode => fmi2ExitInitializationMode(c),
            Op::Terminate => fmi2Terminate(c),
            Op::Reset => {
                let status = fmi2Reset(c);
                self.time = 0.0;
                if status == OK {
                    self.set_up = false;
                }
                status
            }
            Op::GetReal(vr) => {
                let (p, n) = raw(vr);
                let mut out = vec![0.0; n];
                let status = fmi2GetReal(c, p, n, if vr.is_some() { out.as_mut_ptr() } else { null_mut() });
                if status == OK && vr.is_some() {
                    self.finite("fmi2GetReal", &out);
                }
                status
            }
            Op::GetInteger(vr) => {
                let (p, n) = raw(vr);
                let mut out = vec![0; n];
                fmi2GetInteger(c, p, n, out.as_mut_ptr())
            }
            Op::GetBoolean(vr) => {
                let (p, n) = raw(vr);
                let mut out = vec![0; n];
                fmi2GetBoolean(c, p, n, out.as_mut_ptr())
            }
            Op::GetString(vr) => {
                let (p, n) = raw(vr);
                let mut out = vec![null(); n];
                fmi2GetString(c, p, n, out.as_mut_ptr())
            }
            Op::SetReal(pairs) => {
                let (vr, values) = split(pairs);
                let ((p, n), (v, _)) = (raw(&vr), raw(&values));
                fmi2SetReal(c, p, n, v)
            }
            Op::SetInteger(pairs) => {
                let (vr, values) = split(pairs);
                let ((p, n), (v, _)) = (raw(&vr), raw(&values));
                fmi2SetInteger(c, p, n, v)
            }
            Op::SetBoolean(pairs) => {
                let (vr, values) = split(pairs);
                let ((p, n), (v, _)) = (raw(&vr), raw(&values));
                fmi2SetBoolean(c, p, n, v)
            }
            Op::SetString(pairs) => {
                let (vr, texts) = split(pairs);
                let owned: Option<Vec<CString>> =
                    texts.map(|t| t.into_iter().map(|b| CString::new(b.iter().map(|&x| x.max(1)).collect::<Vec<_>>()).unwrap()).collect());
                let pointers: Option<Vec<fmi2String>> = owned.as_ref().map(|o| o.iter().map(|s| s.as_ptr()).collect());
                let ((p, n), (v, _)) = (raw(&vr), raw(&pointers));
                fmi2SetString(c, p, n, v)
            }
            Op::GetFmuState => {
                let mut state = null_mut();
                let status = fmi2GetFMUstate(c, &mut state);
                if !state.is_null() {
                    self.states.push((state, self.time, self.phase));
                }
                status
            }
            Op::SetFmuState(k) => {
                let (state, time, _) = self.states.get(*k).copied().unwrap_or((null_mut(), self.time, self.phase));
                let status = fmi2SetFMUstate(c, state);
                if status == OK {
                    self.time = time;
                }
                status
            }
            Op::FreeFmuState(k) => {
                if *k < self.states.len() {
                    let (mut state, _, _) = self.states.remove(*k);
                    fmi2FreeFMUstate(c, &mut state)
                } else {
                    fmi2FreeFMUstate(c, &mut null_mut())
                }
            }
            Op::RoundTrip(k, at, flip) => {
                let (state, time, phase) = self.states.get(*k).copied().unwrap_or((null_mut(), self.time, self.phase));
                let mut size = 0;
                let status = fmi2SerializedFMUstateSize(c, state, &mut size);
                if status != OK {
                    return status;
                }
                let mut bytes = vec![0u8; size];
                let status = fmi2SerializeFMUstate(c, state, bytes.as_mut_ptr() as *mut fmi2Byte, size);
                if status != OK {
                    return status;
                }
                if !bytes.is_empty() {
                    let i = at % bytes.len();
                    bytes[i] ^= flip;
                }
                let status = self.deserialize(&bytes, time, phase);
                if status == OK && *flip == 0 {
                    SERIALIZED.fetch_add(1, Ordering::Relaxed);
                }
                status
            }
            Op::AlterRoundTrip(k, field, which, raw) => {
                let (state, time, _) = self.states.get(*k).copied().unwrap_or((null_mut(), self.time, self.phase));
                let mut bytes = match self.guest.serialize(state) {
                    Ok(bytes) => bytes,
                    Err(status) => return status,
                };
                let entry = segway_fmu::registry::entry(self.guest.identifier).expect("a model");
                let fields = entry.payload_fields(&bytes).expect("a state this instance serialized has a layout");
                if fields.is_empty() {
                    return OK;
                }
                alter(&mut bytes, &fields[field % fields.len()], *which, *raw);
                super::reseal(&mut bytes);
                match super::restore_and_step(&self.guest, &bytes) {
                    Ok(accepted) => {
                        ALTERED[accepted as usize].fetch_add(1, Ordering::Relaxed);
                        if accepted {
                            self.time = fmi2_time(c).unwrap_or(time);
                        }
                        OK
                    }
                    Err(finding) => {
                        self.findings.push(finding);
                        ERROR
                    }
                }
            }
            Op::DeSerializeBytes(bytes) => self.deserialize(bytes, self.time, Phase::Unknown),
            Op::DirectionalDerivative(unknowns, knowns) => {
                let (k, seed) = split(knowns);
                let ((u, nu), (kp, nk), (sp, _)) = (raw(unknowns), raw(&k), raw(&seed));
                let mut out = vec![0.0; nu];
                let status =
                    fmi2GetDirectionalDerivative(c, u, nu, kp, nk, sp, if unknowns.is_some() { out.as_mut_ptr() } else { null_mut() });
                if status == OK && unknowns.is_some() && seed.as_ref().is_some_and(|s| s.iter().all(|v| v.is_finite())) {
                    self.finite("fmi2GetDirectionalDerivative", &out);
                }
                status
            }
            Op::SetRealInputDerivatives(triples) => {
                let (vr, rest) = split(&triples.as_ref().map(|t| t.iter().map(|&(a, b, c)| (a, (b, c))).collect::<Vec<_>>()));
                let (orders, values) = split(&rest);
                let ((p, n), (o, _), (v, _)) = (raw(&vr), raw(&orders), raw(&values));
                fmi2SetRealInputDerivatives(c, p, n, o, v)
            }
            Op::GetRealOutputDerivatives(pairs) => {
                let (vr, orders) = split(pairs);
                let ((p, n), (o, _)) = (raw(&vr), raw(&orders));
                let mut out = vec![0.0; n];
                let status = fmi2GetRealOutputDerivatives(c, p, n, o, out.as_mut_ptr());
                if status == OK && vr.is_some() {
                    self.finite("fmi2GetRealOutputDerivatives", &out);
                }
                status
            }
            Op::DoStep(drift, h) => {
                let t = self.time + drift;
                let status = fmi2DoStep(c, t, *h, 0);
                if status == OK {
                    self.time = t + h;
                    STEPS.fetch_add(1, Ordering::Relaxed);
                    self.see_mode();
                }
                status
            }
            Op::CancelStep => fmi2CancelStep(c),
            Op::Status(function, kind, null_value) => match (function, null_value) {
                (0, false) => fmi2GetStatus(c, *kind, &mut 0),
                (1, false) => fmi2GetRealStatus(c, *kind, &mut 0.0),
                (2, false) => fmi2GetIntegerStatus(c, *kind, &mut 0),
                (3, false) => fmi2GetBooleanStatus(c, *kind, &mut 0),
                (_, false) => fmi2GetStringStatus(c, *kind, &mut null()),
                (0, true) => fmi2GetStatus(c, *kind, null_mut()),
                (1, true) => fmi2GetRealStatus(c, *kind, null_mut()),
                (2, true) => fmi2GetIntegerStatus(c, *kind, null_mut()),
                (3, true) => fmi2GetBooleanStatus(c, *kind, null_mut()),
                (_, true) => fmi2GetStringStatus(c, *kind, null_mut()),
            },
            Op::EnterEventMode => fmi2EnterEventMode(c),
            Op::NewDiscreteStates(null_info) => {
                let mut info = no_event_info();
                fmi2NewDiscreteStates(c, if *null_info { null_mut() } else { &mut info })
            }
            Op::EnterContinuousTimeMode => fmi2EnterContinuousTimeMode(c),
            Op::CompletedIntegratorStep(no_prior, null_out) => {
                let (mut event, mut terminate) = (0, 0);
                if *null_out {
                    fmi2CompletedIntegratorStep(c, *no_prior as fmi2Boolean, null_mut(), null_mut())
                } else {
                    fmi2CompletedIntegratorStep(c, *no_prior as fmi2Boolean, &mut event, &mut terminate)
                }
            }
            Op::SetTime(drift) => {
                let t = self.time + drift;
                let status = fmi2SetTime(c, t);
                if status == OK {
                    self.time = t;
                }
                status
            }
            Op::SetContinuousStates(x) => {
                let (p, n) = raw(x);
                fmi2SetContinuousStates(c, p, n)
            }
            Op::GetVector(which, length) => {
                let n = length.unwrap_or(match which {
                    Vector::EventIndicators => self.sizes.1,
                    _ => self.sizes.0,
                });
                let mut out = vec![0.0; n];
                let p = if length.is_some() { out.as_mut_ptr() } else { null_mut() };
                let status = match which {
                    Vector::ContinuousStates => fmi2GetContinuousStates(c, p, n),
                    Vector::Derivatives => fmi2GetDerivatives(c, p, n),
                    Vector::EventIndicators => fmi2GetEventIndicators(c, p, n),
                    Vector::Nominals => fmi2GetNominalsOfContinuousStates(c, p, n),
                };
                if status == OK && length.is_some() {
                    if let Some(v) = out.iter().find(|v| !v.is_finite()) {
                        self.findings.push(format!("{which:?} answered fmi2OK with the non-finite {v}"));
                    }
                }
                status
            }
            Op::Integrate(h, n) => {
                for _ in 0..(*n).max(1) {
                    match integrate_counting(c, self.sizes, self.time, *h) {
                        Ok((status, event)) => {
                            if status != OK {
                                return status;
                            }
                            self.time += h;
                            STEPS.fetch_add(1, Ordering::Relaxed);
                            EVENTS.fetch_add(event as usize, Ordering::Relaxed);
                            self.see_mode();
                        }
                        Err(finding) => {
                            self.findings.push(finding);
                            return ERROR;
                        }
                    }
                }
                OK
            }
        }
    }

    /// A finding when a getter that answered fmi2OK gave a value that is not finite, once the instance is
    /// initialized (before, the values that parameters not yet checked cannot make read as not a number, which
    /// docs/dev/conformance.md says).
    fn finite(&mut self, what: &str, values: &[f64]) {
        let initialized = !matches!(self.phase, Phase::Instantiated | Phase::InitializationMode | Phase::Error | Phase::Unknown);
        if let Some(v) = values.iter().find(|v| initialized && !v.is_finite()) {
            self.findings.push(format!("{what} answered fmi2OK with the non-finite {v} in {values:?}"));
        }
    }

    /// Read the `mode` output after a completed step and count a release where it went from 1 to 2.
    unsafe fn see_mode(&mut self) {
        let Some(vr) = self.spec.mode else { return };
        let mut mode = 0;
        let now = (fmi2GetInteger(self.guest.c, &vr, 1, &mut mode) == OK).then_some(mode);
        if self.mode == Some(1) && now == Some(2) {
            RELEASES.fetch_add(1, Ordering::Relaxed);
        }
        self.mode = now;
    }

    unsafe fn deserialize(&mut self, bytes: &[u8], time: f64, phase: Phase) -> fmi2Status {
        let mut state = null_mut();
        let p = if bytes.is_empty() { null() } else { bytes.as_ptr() as *const fmi2Byte };
        let status = fmi2DeSerializeFMUstate(self.guest.c, p, bytes.len(), &mut state);
        if !state.is_null() {
            self.states.push((state, time, phase));
        }
        status
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        for (mut state, _, _) in self.states.drain(..) {
            unsafe { fmi2FreeFMUstate(self.guest.c, &mut state) };
        }
    }
}

/// fmi2NewDiscreteStates until the model asks for no more (at most ten rounds), then fmi2EnterContinuousTimeMode.
pub unsafe fn event_iteration(c: fmi2Component) -> fmi2Status {
    for _ in 0..10 {
        let mut info = no_event_info();
        let status = fmi2NewDiscreteStates(c, &mut info);
        if status != OK {
            return status;
        }
        if info.newDiscreteStatesNeeded == 0 {
            break;
        }
    }
    fmi2EnterContinuousTimeMode(c)
}

/// One explicit Euler step of `h` from `t` as a master's solver takes it in Continuous-Time Mode: read the states
/// and their derivatives, set the time and the advanced states, read the event indicators, complete the
/// integrator step, and handle the event it asks for. The first status that is not fmi2OK; a finding when a
/// state, a derivative or an indicator answered with fmi2OK is not finite.
pub unsafe fn integrate(c: fmi2Component, sizes: (usize, usize), t: f64, h: f64) -> Result<fmi2Status, String> {
    integrate_counting(c, sizes, t, h).map(|(status, _)| status)
}

/// [`integrate`], and whether an event was handled.
pub unsafe fn integrate_counting(c: fmi2Component, (nx, ni): (usize, usize), t: f64, h: f64) -> Result<(fmi2Status, bool), String> {
    let (mut x, mut dx, mut z) = (vec![0.0; nx], vec![0.0; nx], vec![0.0; ni]);
    let non_finite = |what: &str, v: &[f64]| {
        if v.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(format!("{what} answered fmi2OK with {v:?}")) }
    };
    let mut status = fmi2GetContinuousStates(c, x.as_mut_ptr(), nx);
    if status == OK {
        non_finite("fmi2GetContinuousStates", &x)?;
        status = fmi2GetDerivatives(c, dx.as_mut_ptr(), nx);
    }
    if status == OK {
        non_finite("fmi2GetDerivatives", &dx)?;
        status = fmi2SetTime(c, t + h);
    }
    if status == OK {
        let next: Vec<f64> = x.iter().zip(&dx).map(|(x, dx)| x + h * dx).collect();
        status = fmi2SetContinuousStates(c, next.as_ptr(), nx);
    }
    if status == OK {
        status = fmi2GetEventIndicators(c, z.as_mut_ptr(), ni);
    }
    let (mut event, mut terminate) = (0, 0);
    if status == OK {
        non_finite("fmi2GetEventIndicators", &z)?;
        status = fmi2CompletedIntegratorStep(c, 1, &mut event, &mut terminate);
    }
    if status == OK && event != 0 {
        status = fmi2EnterEventMode(c);
        if status == OK {
            status = event_iteration(c);
        }
    }
    Ok((status, event != 0))
}

/// The most calls one input makes.
pub const MAX_CALLS: usize = 64;

/// Run the calls of `data` on one instance: byte 0 picks the model and the interface, then each call is decoded
/// from the bytes that follow ([`Bytes::next_op`]: mostly a call the model of the state machine has legal where
/// the instance is, now and then any call with any arguments), at most [`MAX_CALLS`]. The checks: every status is
/// one of the standard's and never fmi2Fatal, every fmi2Error says why, a warning or a discard logs nothing with
/// logging off, and every value read with fmi2OK is finite.
pub fn check_sequence(data: &[u8]) -> Result<(), String> {
    let mut bytes = Bytes(data);
    let pick = bytes.below(2 * MODELS.len());
    let (model, model_exchange) = (pick % MODELS.len(), pick >= MODELS.len());
    let entry = &MODELS[model];
    let identifier = entry.identifier;
    let fmu_type = if model_exchange { fmi2ModelExchange } else { fmi2CoSimulation };
    let mut run = Run {
        guest: Guest::instantiate(identifier, fmu_type, false),
        sizes: ((entry.continuous_states)(), entry.event_indicators),
        states: Vec::new(),
        time: 0.0,
        phase: Phase::Instantiated,
        set_up: false,
        spec: Spec::of(&(entry.description)()),
        mode: None,
        logging_changed: false,
        findings: Vec::new(),
    };
    let identifier = if model_exchange { format!("{identifier} (ME)") } else { identifier.to_string() };
    let mut i = 0;
    while !bytes.0.is_empty() && i < MAX_CALLS {
        let (op, legal) = bytes.next_op(&run);
        run.guest.log.take();
        let before = run.phase;
        let restored = match op {
            Op::SetFmuState(k) => run.states.get(k).map(|s| s.2),
            _ => None,
        };
        let status = unsafe { run.apply(&op) };
        CALLS.fetch_add(1, Ordering::Relaxed);
        if legal {
            LEGAL[0].fetch_add(1, Ordering::Relaxed);
            LEGAL[1].fetch_add((status == ERROR) as usize, Ordering::Relaxed);
        }
        if status == OK {
            OK_IN[before.index()].fetch_add(1, Ordering::Relaxed);
            match op {
                Op::SetFmuState(_) => RESTORES.fetch_add(1, Ordering::Relaxed),
                Op::EnterContinuousTimeMode if before == Phase::EventMode => EVENTS.fetch_add(1, Ordering::Relaxed),
                _ => 0,
            };
        }
        run.phase = before.after(&op, status, model_exchange, restored);
        if matches!(op, Op::Initialize | Op::Reset | Op::SetFmuState(_) | Op::AlterRoundTrip(..)) {
            run.mode = None;
        }
        if let Some(finding) = run.findings.pop() {
            return Err(format!("{identifier}, call {i} {op:?}: {finding}"));
        }
        if ![OK, WARNING, DISCARD, ERROR].contains(&status) {
            return Err(format!(
                "{identifier}, call {i} {op:?}: status {} ({status}); log {:#?}",
                status_name(status),
                run.guest.log.messages()
            ));
        }
        // Logging is off: an error is always reported; a warning or a discard only where the master enabled
        // its category (FMI 2.0, 2.1.5: the logger "should only be called for log categories that were enabled").
        let said = run.guest.said(status);
        if status == ERROR && !said {
            return Err(format!("{identifier}, call {i} {op:?}: fmi2Error without a message"));
        } else if status != OK && status != ERROR && !run.logging_changed && said {
            return Err(format!("{identifier}, call {i} {op:?}: {} logged with logging off", status_name(status)));
        }
        i += 1;
    }
    SEQUENCES.fetch_add(1, Ordering::Relaxed);
    Ok(())
}

/// The bytes of a fuzz input, read front to back; past the end every read gives 0, so that every input decodes.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn u8(&mut self) -> u8 {
        let (&b, rest) = self.0.split_first().unwrap_or((&0, &[]));
        self.0 = rest;
        b
    }

    fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }

    fn u64(&mut self) -> u64 {
        (self.u32() as u64) << 32 | self.u32() as u64
    }

    fn bool(&mut self) -> bool {
        self.u8() & 1 != 0
    }

    fn below(&mut self, n: usize) -> usize {
        self.u8() as usize % n
    }

    /// Mostly the corners, as often ordinary values, now and then any bits.
    fn real(&mut self) -> f64 {
        match self.u8() {
            b @ 0..=111 => SPECIAL_REALS[b as usize % SPECIAL_REALS.len()],
            112..=191 => (self.u8() as f64 - 128.0) / 12.8,
            192..=239 => (self.u32() as f64 / u32::MAX as f64 - 0.5) * 2e6,
            _ => f64::from_bits(self.u64()),
        }
    }

    /// A value reference: mostly one of the table's rows (up to ~40), now and then anything.
    fn vr(&mut self) -> u32 {
        match self.u8() {
            b @ 0..=239 => (b % 48) as u32,
            240..=247 => u32::MAX,
            _ => self.u32(),
        }
    }

    /// An array argument: up to four elements, or NULL with a length (`None`).
    fn array<T>(&mut self, mut element: impl FnMut(&mut Self) -> T) -> Option<Vec<T>> {
        match self.u8() % 8 {
            7 => None,
            n => Some((0..n % 5).map(|_| element(self)).collect()),
        }
    }

    fn text(&mut self) -> Vec<u8> {
        match self.u8() % 6 {
            0 => b"logEvents".to_vec(),
            1 => b"logAll".to_vec(),
            2 => b"logStatusError".to_vec(),
            _ => (0..self.below(12)).map(|_| self.u8()).collect(),
        }
    }

    fn op(&mut self) -> Op {
        // One byte picks the call, weighted as the proptest fuzzer weighs them: steps and initializations most.
        match self.u8() {
            0..=15 => Op::Initialize,
            16..=18 => Op::SetDebugLogging(self.bool(), self.array(|b| b.text())),
            19..=26 => Op::SetupExperiment(self.bool(), self.real(), self.real(), self.bool(), self.real()),
            27..=36 => Op::EnterInitializationMode,
            37..=46 => Op::ExitInitializationMode,
            47..=49 => Op::Terminate,
            50..=52 => Op::Reset,
            53..=60 => Op::GetReal(self.array(|b| b.vr())),
            61..=63 => Op::GetInteger(self.array(|b| b.vr())),
            64..=66 => Op::GetBoolean(self.array(|b| b.vr())),
            67..=68 => Op::GetString(self.array(|b| b.vr())),
            69..=81 => Op::SetReal(self.array(|b| (b.vr(), b.real()))),
            82..=86 => Op::SetInteger(self.array(|b| (b.vr(), b.u32() as i32))),
            87..=91 => Op::SetBoolean(self.array(|b| (b.vr(), b.u32() as i32))),
            92..=93 => Op::SetString(self.array(|b| (b.vr(), b.text()))),
            94..=99 => Op::GetFmuState,
            100..=105 => Op::SetFmuState(self.below(4)),
            106..=108 => Op::FreeFmuState(self.below(4)),
            109..=113 => Op::RoundTrip(self.below(4), self.u32() as usize, self.u8()),
            114..=123 => Op::AlterRoundTrip(self.below(4), self.u8() as usize, self.u8(), self.u64()),
            124..=126 => Op::DeSerializeBytes((0..self.u8()).map(|_| self.u8()).collect()),
            127..=131 => Op::DirectionalDerivative(self.array(|b| b.vr()), self.array(|b| (b.vr(), b.real()))),
            132..=136 => Op::SetRealInputDerivatives(self.array(|b| (b.vr(), b.below(5) as i32 - 1, b.real()))),
            137..=141 => Op::GetRealOutputDerivatives(self.array(|b| (b.vr(), b.below(5) as i32 - 1))),
            142..=247 => {
                let drift = if self.u8() < 216 { 0.0 } else { self.real() };
                // A step of any size one time in 32: one of the huge ones costs the stepper its 2000 substeps.
                let h = if self.u8() < 248 { 1e-4 + self.u8() as f64 / 255.0 * 0.5 } else { self.real() };
                Op::DoStep(drift, h)
            }
            248..=249 => Op::CancelStep,
            250 => Op::Status(self.below(5) as u8, self.below(6) as i32 - 1, self.bool()),
            _ => self.model_exchange_op(),
        }
    }

    /// The next call: for a first byte of 224 or more (one in eight) any call with any arguments ([`Bytes::op`]),
    /// else one the model of the state machine has legal in the instance's phase ([`Bytes::legal_op`]); and
    /// whether it is that legal one (an altered state, which is mostly refused, does not count as one).
    fn next_op(&mut self, run: &Run) -> (Op, bool) {
        if self.u8() >= 224 {
            return (self.op(), false);
        }
        let op = self.legal_op(run);
        let legal = !matches!(op, Op::AlterRoundTrip(..));
        (op, legal)
    }

    /// A call legal in the phase the model of the state machine has the instance in, with ordinary arguments:
    /// the variables their causality lets be set there, values near their start, steps of up to 0.5 s
    /// (Co-Simulation) and runs of up to 32 Euler steps of up to 20 ms (Model Exchange), restores of the states
    /// kept so far. Steps most, then reads, sets, states kept, restored and serialized, and now and then the
    /// calls that leave the phase (terminate, reset, an event).
    fn legal_op(&mut self, run: &Run) -> Op {
        let spec = &run.spec;
        let kept = run.states.len();
        let pick = self.u8();
        let vector = |b: &mut Self| {
            let which = [Vector::ContinuousStates, Vector::Derivatives, Vector::EventIndicators, Vector::Nominals][b.below(4)];
            let n = if matches!(which, Vector::EventIndicators) { run.sizes.1 } else { run.sizes.0 };
            Op::GetVector(which, Some(n))
        };
        match run.phase {
            // fmi2GetReal is not allowed before initialization starts.
            Phase::Instantiated => match pick % 8 {
                0 | 1 => Op::Initialize,
                2 | 3 => self.set_real(&spec.reals_before),
                4 => self.set_boolean(&spec.boolean_inputs),
                5 if kept > 0 => Op::SetFmuState(self.below(kept)),
                5 => Op::GetFmuState,
                _ if run.set_up => Op::EnterInitializationMode,
                _ => Op::SetupExperiment(false, 0.0, 0.0, false, 0.0),
            },
            Phase::InitializationMode => match pick % 6 {
                0 | 1 => self.set_real(&spec.reals_before),
                2 => self.set_boolean(&spec.boolean_inputs),
                3 => Op::GetReal(Some(self.subset(&spec.reals))),
                _ => Op::ExitInitializationMode,
            },
            Phase::StepComplete => match pick % 32 {
                27 if !spec.real_inputs.is_empty() => self.directional(spec),
                28 => Op::GetRealOutputDerivatives(Some(self.subset(&spec.real_outputs).into_iter().map(|vr| (vr, 1 + self.below(2) as i32)).collect())),
                29 => Op::Status(self.below(5) as u8, [DO_STEP_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED][self.below(3)], false),
                _ => self.while_running(run, pick % 32).unwrap_or_else(|| Op::DoStep(0.0, self.step(0.5))),
            },
            Phase::StepFailed => match pick % 4 {
                0 => Op::GetReal(Some(self.subset(&spec.reals))),
                1 => Op::Status(self.below(5) as u8, [DO_STEP_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED][self.below(3)], false),
                2 if kept > 0 => Op::SetFmuState(self.below(kept)),
                _ => Op::Initialize,
            },
            Phase::EventMode => match pick % 6 {
                0 | 1 => Op::NewDiscreteStates(false),
                2 => self.set_real(&spec.real_inputs),
                3 => Op::GetReal(Some(self.subset(&spec.reals))),
                4 => Op::GetFmuState,
                _ => Op::EnterContinuousTimeMode,
            },
            Phase::ContinuousTimeMode => match pick % 32 {
                14 | 15 => vector(self),
                27 => Op::EnterEventMode,
                28 if !spec.real_inputs.is_empty() => self.directional(spec),
                29 => Op::SetTime(self.step(0.01)),
                _ => self.while_running(run, pick % 32).unwrap_or_else(|| Op::Integrate(self.step(0.02), 1 + self.below(8))),
            },
            Phase::Terminated => match pick % 4 {
                0 => Op::GetReal(Some(self.subset(&spec.reals))),
                1 => Op::GetFmuState,
                2 => Op::Reset,
                _ => Op::Initialize,
            },
            Phase::Error | Phase::Unknown => match pick % 4 {
                0 => Op::Reset,
                1 if kept > 0 => Op::SetFmuState(self.below(kept)),
                _ => Op::Initialize,
            },
        }
    }

    /// The calls both running phases (Step Complete, Continuous-Time Mode) have legal besides their steps, for
    /// `pick` from 16 to 26, 30 and 31: sets of inputs, reads, states kept, restored, serialized and altered, a
    /// kept state freed, termination and reset. None for the other picks, and for those that need a kept state
    /// where there is none.
    fn while_running(&mut self, run: &Run, pick: u8) -> Option<Op> {
        let (spec, kept) = (&run.spec, run.states.len());
        Some(match pick {
            16 | 17 => self.set_real(&spec.real_inputs),
            18 => self.set_boolean(&spec.boolean_inputs),
            19 | 20 => Op::GetReal(Some(self.subset(&spec.reals))),
            21 | 22 => Op::GetFmuState,
            23 | 24 if kept > 0 => Op::SetFmuState(self.below(kept)),
            25 if kept > 0 => Op::RoundTrip(self.below(kept), 0, 0),
            26 if kept > 0 => Op::AlterRoundTrip(self.below(kept), self.u8() as usize, self.u8(), self.u64()),
            30 if kept > 0 => Op::FreeFmuState(self.below(kept)),
            30 => Op::Terminate,
            31 if self.bool() => Op::Reset,
            31 => Op::Terminate,
            _ => return None,
        })
    }

    /// A size of step in (0, `max`].
    fn step(&mut self, max: f64) -> f64 {
        max * (1 + self.u8() as u32) as f64 / 256.0
    }

    /// One to all of `values`, each at most once, in table order.
    fn subset<T: Copy>(&mut self, values: &[T]) -> Vec<T> {
        if values.is_empty() {
            return Vec::new();
        }
        let first = self.below(values.len());
        let n = 1 + self.below(values.len() - first);
        values[first..first + n].to_vec()
    }

    /// Some of `variables` set near their start: within 10 % of it, or in [0, 1] for a start of 0 (a torque
    /// limit of 0 means none, and a negative one is refused).
    fn set_real(&mut self, variables: &[(u32, f64)]) -> Op {
        let chosen = self.subset(variables);
        Op::SetReal(Some(
            chosen
                .into_iter()
                .map(|(vr, start)| {
                    let u = self.u8() as f64 / 255.0;
                    (vr, if start == 0.0 { u } else { start * (0.9 + 0.2 * u) })
                })
                .collect(),
        ))
    }

    fn set_boolean(&mut self, variables: &[u32]) -> Op {
        let chosen = self.subset(variables);
        Op::SetBoolean(Some(chosen.into_iter().map(|vr| (vr, self.bool() as i32)).collect()))
    }

    /// The directional derivative of some Real outputs with respect to one Real input, seed 1.
    fn directional(&mut self, spec: &Spec) -> Op {
        let unknowns = self.subset(&spec.real_outputs);
        let known = spec.real_inputs[self.below(spec.real_inputs.len())].0;
        Op::DirectionalDerivative(Some(unknowns), Some(vec![(known, 1.0)]))
    }

    /// A Model Exchange call: one byte picks which, Euler steps most.
    fn model_exchange_op(&mut self) -> Op {
        match self.u8() {
            0..=15 => Op::EnterEventMode,
            16..=35 => Op::NewDiscreteStates(self.u8() < 16),
            36..=55 => Op::EnterContinuousTimeMode,
            56..=71 => Op::CompletedIntegratorStep(self.bool(), self.u8() < 16),
            72..=87 => Op::SetTime(if self.u8() < 128 { self.u8() as f64 / 255.0 * 0.1 } else { self.real() }),
            88..=103 => Op::SetContinuousStates(self.array(|b| b.real())),
            104..=135 => {
                let which = [Vector::ContinuousStates, Vector::Derivatives, Vector::EventIndicators, Vector::Nominals];
                let length = match self.u8() {
                    0..=31 => None,
                    n => Some(n as usize % 6),
                };
                Op::GetVector(which[self.below(4)], length)
            }
            _ => Op::Integrate(if self.u8() < 216 { 1e-4 + self.u8() as f64 / 255.0 * 0.05 } else { self.real() }, 1 + self.below(8)),
        }
    }
}
