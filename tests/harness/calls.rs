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
use segway_fmu::fmi2::serialize::{Field, FieldKind};
use segway_fmu::fmus::MODELS;

use super::guest::*;

pub static SEQUENCES: AtomicUsize = AtomicUsize::new(0);
pub static CALLS: AtomicUsize = AtomicUsize::new(0);
/// Steps taken and states restored, to show the sequences get past initialization.
pub static STEPS: AtomicUsize = AtomicUsize::new(0);
pub static RESTORES: AtomicUsize = AtomicUsize::new(0);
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
    /// One explicit Euler step of `h` as a master's solver takes it ([`integrate`]), events handled.
    Integrate(f64),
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

/// One instance of a model under a random sequence, with the FMU states it handed out (and the time the instance
/// had when each was taken, which a restore brings back).
pub struct Run {
    guest: Guest,
    /// The model's `nx` and `ni`.
    sizes: (usize, usize),
    states: Vec<(fmi2FMUstate, f64)>,
    /// The instance's time as a master would track it.
    time: f64,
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
                }
                status
            }
            Op::EnterInitializationMode => fmi2EnterInitializationMode(c),
            Op::ExitInitializationMode => fmi2ExitInitializationMode(c),
            Op::Terminate => fmi2Terminate(c),
            Op::Reset => {
                let status = fmi2Reset(c);
                self.time = 0.0;
                status
            }
            Op::GetReal(vr) => {
                let (p, n) = raw(vr);
                let mut out = vec![0.0; n];
                fmi2GetReal(c, p, n, if vr.is_some() { out.as_mut_ptr() } else { null_mut() })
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
                    self.states.push((state, self.time));
                }
                status
            }
            Op::SetFmuState(k) => {
                let (state, time) = self.states.get(*k).copied().unwrap_or((null_mut(), self.time));
                let status = fmi2SetFMUstate(c, state);
                if status == OK {
                    self.time = time;
                }
                status
            }
            Op::FreeFmuState(k) => {
                if *k < self.states.len() {
                    let (mut state, _) = self.states.remove(*k);
                    fmi2FreeFMUstate(c, &mut state)
                } else {
                    fmi2FreeFMUstate(c, &mut null_mut())
                }
            }
            Op::RoundTrip(k, at, flip) => {
                let (state, time) = self.states.get(*k).copied().unwrap_or((null_mut(), self.time));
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
                self.deserialize(&bytes, time)
            }
            Op::AlterRoundTrip(k, field, which, raw) => {
                let (state, time) = self.states.get(*k).copied().unwrap_or((null_mut(), self.time));
                let mut bytes = match self.guest.serialize(state) {
                    Ok(bytes) => bytes,
                    Err(status) => return status,
                };
                let entry = segway_fmu::fmus::entry(self.guest.identifier).expect("a model");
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
            Op::DeSerializeBytes(bytes) => self.deserialize(bytes, self.time),
            Op::DirectionalDerivative(unknowns, knowns) => {
                let (k, seed) = split(knowns);
                let ((u, nu), (kp, nk), (sp, _)) = (raw(unknowns), raw(&k), raw(&seed));
                let mut out = vec![0.0; nu];
                fmi2GetDirectionalDerivative(c, u, nu, kp, nk, sp, if unknowns.is_some() { out.as_mut_ptr() } else { null_mut() })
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
                fmi2GetRealOutputDerivatives(c, p, n, o, out.as_mut_ptr())
            }
            Op::DoStep(drift, h) => {
                let t = self.time + drift;
                let status = fmi2DoStep(c, t, *h, 0);
                if status == OK {
                    self.time = t + h;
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
            Op::Integrate(h) => {
                match integrate(c, self.sizes, self.time, *h) {
                    Ok(status) => {
                        if status == OK {
                            self.time += h;
                        }
                        status
                    }
                    Err(finding) => {
                        self.findings.push(finding);
                        ERROR
                    }
                }
            }
        }
    }

    unsafe fn deserialize(&mut self, bytes: &[u8], time: f64) -> fmi2Status {
        let mut state = null_mut();
        let p = if bytes.is_empty() { null() } else { bytes.as_ptr() as *const fmi2Byte };
        let status = fmi2DeSerializeFMUstate(self.guest.c, p, bytes.len(), &mut state);
        if !state.is_null() {
            self.states.push((state, time));
        }
        status
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        for (mut state, _) in self.states.drain(..) {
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
/// derivative or an indicator answered with fmi2OK is not finite.
pub unsafe fn integrate(c: fmi2Component, (nx, ni): (usize, usize), t: f64, h: f64) -> Result<fmi2Status, String> {
    let (mut x, mut dx, mut z) = (vec![0.0; nx], vec![0.0; nx], vec![0.0; ni]);
    let non_finite = |what: &str, v: &[f64]| {
        if v.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(format!("{what} answered fmi2OK with {v:?}")) }
    };
    let mut status = fmi2GetContinuousStates(c, x.as_mut_ptr(), nx);
    if status == OK {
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
    Ok(status)
}

/// Run `ops` on one instance of model `model`, for Model Exchange when `model_exchange`.
pub fn check_sequence(model: usize, model_exchange: bool, ops: &[Op]) -> Result<(), String> {
    let entry = &MODELS[model];
    let identifier = entry.identifier;
    let fmu_type = if model_exchange { fmi2ModelExchange } else { fmi2CoSimulation };
    let mut run = Run {
        guest: Guest::instantiate(identifier, fmu_type, false),
        sizes: ((entry.continuous_states)(), entry.event_indicators),
        states: Vec::new(),
        time: 0.0,
        logging_changed: false,
        findings: Vec::new(),
    };
    let identifier = if model_exchange { format!("{identifier} (ME)") } else { identifier.to_string() };
    for (i, op) in ops.iter().enumerate() {
        run.guest.log.take();
        let status = unsafe { run.apply(op) };
        CALLS.fetch_add(1, Ordering::Relaxed);
        match (op, status) {
            (Op::DoStep(..) | Op::Integrate(_), OK | DISCARD) => STEPS.fetch_add(1, Ordering::Relaxed),
            (Op::SetFmuState(_), OK) => RESTORES.fetch_add(1, Ordering::Relaxed),
            _ => 0,
        };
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
                let h = if self.u8() < 204 { 1e-4 + self.u8() as f64 / 255.0 * 0.5 } else { self.real() };
                Op::DoStep(drift, h)
            }
            248..=249 => Op::CancelStep,
            250 => Op::Status(self.below(5) as u8, self.below(6) as i32 - 1, self.bool()),
            _ => self.model_exchange_op(),
        }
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
            _ => Op::Integrate(if self.u8() < 216 { 1e-4 + self.u8() as f64 / 255.0 * 0.05 } else { self.real() }),
        }
    }
}

/// A call sequence from the bytes of a fuzz input: byte 0 picks the model, then each call takes the bytes it needs
/// (at most 64 calls: longer inputs are cut there).
pub fn decode(data: &[u8]) -> (usize, bool, Vec<Op>) {
    let mut bytes = Bytes(data);
    let pick = bytes.below(2 * MODELS.len());
    let (model, model_exchange) = (pick % MODELS.len(), pick >= MODELS.len());
    let mut ops = Vec::new();
    while !bytes.0.is_empty() && ops.len() < 64 {
        ops.push(bytes.op());
    }
    (model, model_exchange, ops)
}
