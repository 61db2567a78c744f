//! The fuzz harnesses: one function per parser that takes bytes from outside, each taking the bytes of one fuzz
//! input and panicking on a finding. The libFuzzer targets in fuzz/fuzz_targets/ call them (coverage-guided, with
//! AddressSanitizer: `bash scripts/fuzz.sh`), and tests/fuzz_corpus.rs replays the committed corpus fuzz/corpus/
//! through the same functions on stable Rust, as part of the test command. They need nothing but the crate.
//!
//! - [`deserialize`]: serialized FMU states through `fmi2DeSerializeFMUstate`, `fmi2SetFMUstate` and a step;
//! - [`uri`]: the resource-location URI (`core::uri`, and `fmi2Instantiate`, which reads it);
//! - [`calls`]: a call sequence decoded from the bytes as it runs ([`calls::check_sequence`]) through the C
//!   exports, by the same generator and checks as the proptest fuzzer (tests/fuzz.rs).
#![allow(dead_code)] // each user takes its own part
#![allow(clippy::missing_safety_doc)]

pub mod calls;
pub mod guest;

use std::ffi::CString;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use guest::*;
use segway_fmu::fmi2::exports::*;
use segway_fmu::core::serialize::crc32;
use segway_fmu::core::uri::{file_uri_to_path, path_to_file_uri};
use segway_fmu::registry::MODELS;

/// Byte 0 of a [`deserialize`] input: the model is its low bits modulo the number of models; with this bit the
/// harness makes the checksum right again, as a tool that edits states does, so that the fuzzer reaches what the
/// payload holds.
pub const RESEAL: u8 = 0x80;
/// With this bit of byte 0 the state is restored into a Model Exchange instance.
pub const MODEL_EXCHANGE: u8 = 0x40;
/// The bits of byte 0 that pick the model.
const MODEL_BITS: u8 = !(RESEAL | MODEL_EXCHANGE);

/// The instance a [`deserialize`] input is restored into, from its byte 0.
pub fn guest_for(head: u8) -> Guest {
    let identifier = MODELS[(head & MODEL_BITS) as usize % MODELS.len()].identifier;
    Guest::instantiate(identifier, if head & MODEL_EXCHANGE != 0 { fmi2ModelExchange } else { fmi2CoSimulation }, false)
}

/// A serialized FMU state: byte 0 picks the model, the interface ([`MODEL_EXCHANGE`]) and whether to reseal
/// ([`RESEAL`]), the rest is the frame.
/// Refused bytes must say why; accepted ones go through [`restore_and_step`].
pub fn deserialize(data: &[u8]) {
    deserialize_accepted(data);
}

/// [`deserialize`], and whether the state was accepted (for the replay's floor on accepted inputs).
pub fn deserialize_accepted(data: &[u8]) -> bool {
    let Some((&head, frame)) = data.split_first() else { return false };
    let guest = guest_for(head);
    let mut frame = frame.to_vec();
    if head & RESEAL != 0 {
        reseal(&mut frame);
    }
    unsafe { restore_and_step(&guest, &frame) }.unwrap_or_else(|finding| panic!("{}: {finding}", guest.identifier))
}

/// The step [`restore_and_step`] takes: short, because altered parameters can make the loop as stiff as they
/// like, and the stepper then takes as many substeps as that needs (a master with those parameters would wait as
/// long), which would slow the fuzzer down to a crawl without finding more.
const STEP: f64 = 1e-4;

/// Write the CRC-32 of everything before the last four bytes into them.
pub fn reseal(frame: &mut [u8]) {
    if let Some(body) = frame.len().checked_sub(4) {
        let checksum = crc32(&frame[..body]);
        frame[body..].copy_from_slice(&checksum.to_le_bytes());
    }
}

/// Deserialize `bytes` on `guest` and restore them; if the restored instance can step (StepComplete in
/// Co-Simulation, Continuous-Time Mode in Model Exchange: [`calls::integrate`]), take one step from where it is
/// and read every Real output. A refusal (fmi2Error) must come with a message, which
/// errors always do; the finding is an accepted state that answers fmi2OK with a non-finite output. Returns
/// whether the state was accepted.
pub unsafe fn restore_and_step(guest: &Guest, bytes: &[u8]) -> Result<bool, String> {
    guest.log.take();
    let (status, mut state) = guest.deserialize(bytes);
    let status = match status {
        OK => {
            let status = fmi2SetFMUstate(guest.c, state);
            fmi2FreeFMUstate(guest.c, &mut state);
            status
        }
        status => status,
    };
    if status == FATAL {
        return Err(format!("fmi2Fatal (a panic inside the FMU): {:#?}", guest.log.messages()));
    }
    if status != OK {
        return if status != ERROR || guest.said(status) { Ok(false) } else { Err(format!("{} without a message", status_name(status))) };
    }
    if guest.fmu_type == fmi2ModelExchange {
        // Model Exchange has no status query for the time: the state's own field tells it.
        let entry = segway_fmu::registry::entry(guest.identifier).expect("a model");
        let fields = entry.payload_fields(bytes).map_err(|e| format!("an accepted state has no layout: {e:?}"))?;
        let at = fields.iter().find(|f| f.name == "time").expect("a time field").offset;
        let t = f64::from_le_bytes(bytes[at..at + 8].try_into().unwrap());
        if calls::integrate(guest.c, ((entry.continuous_states)(), entry.event_indicators), t, STEP)? != OK {
            return Ok(true);
        }
    } else {
        let mut t = f64::NAN;
        if fmi2GetRealStatus(guest.c, LAST_SUCCESSFUL_TIME, &mut t) != OK || fmi2DoStep(guest.c, t, STEP, 0) != OK {
            return Ok(true);
        }
    }
    let outputs = (segway_fmu::registry::entry(guest.identifier).expect("a model").real_outputs)();
    let mut values = vec![0.0; outputs.len()];
    if fmi2GetReal(guest.c, outputs.as_ptr(), outputs.len(), values.as_mut_ptr()) == OK {
        if let Some((vr, v)) = outputs.iter().zip(&values).find(|(_, v)| !v.is_finite()) {
            return Err(format!("an accepted state stepped to the non-finite output {v} (value reference {vr}) with fmi2OK"));
        }
    }
    Ok(true)
}

/// A resource location: what `core::uri` makes of the text (a folder must come back from its own URI; a refusal
/// must say why), then `fmi2Instantiate` with it, which must instantiate whatever the location (no model reads
/// resources; the location is only logged). Instantiation costs some fifty times the parse under
/// AddressSanitizer, so it runs for every location that names a folder and for one refused location in eight
/// (by length): the refusals all take the same path through `fmi2Instantiate`, and the parser gets the time.
pub fn uri(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let parsed = file_uri_to_path(text);
    if parsed.is_err() && data.len() % 8 != 0 {
        if let Err(why) = parsed {
            assert!(!why.is_empty(), "{text:?} refused without a reason");
        }
        return;
    }
    match parsed {
        Ok(folder) => {
            let again = path_to_file_uri(&folder);
            let back = file_uri_to_path(&again).unwrap_or_else(|why| panic!("{text:?} -> {folder:?} -> {again:?}: {why}"));
            // Windows separators become '/' on the way back: the same folder there, another one here.
            if !folder.to_string_lossy().contains('\\') {
                assert_eq!(back.as_path(), Path::new(&folder), "{text:?} -> {folder:?} -> {again:?}");
            }
        }
        Err(why) => assert!(!why.is_empty(), "{text:?} refused without a reason"),
    }
    let Ok(location) = CString::new(text) else { return };
    let log = Log::new();
    let entry = &MODELS[data.len() % MODELS.len()];
    let (name, guid) = (CString::new(entry.identifier).unwrap(), CString::new(entry.guid()).unwrap());
    let c = unsafe { instantiate_raw(&log, name.as_ptr(), fmi2CoSimulation, guid.as_ptr(), location.as_ptr(), true) };
    assert!(!c.is_null(), "fmi2Instantiate refused the resource location {text:?}: {:#?}", log.messages());
    unsafe { fmi2FreeInstance(c) };
}

/// What a call-sequence fuzzer reached at `cases` sequences, printed after `title`, and its floors: each
/// `(what, count, floor)` must reach its floor, given for `default` cases and scaled to `cases` in any run (below
/// `default`, less three standard deviations of a count of that size, what chance alone takes from a small run),
/// and of the `legal` calls (made, refused) at most one in a hundred may be refused: the model of the state
/// machine agrees with the FMU but where ordinary values happen to make parameters it refuses.
pub fn report_and_assert_floors(
    title: &str,
    (cases, default): (u32, u32),
    counters: &[(&str, &AtomicUsize, usize)],
    per_phase: impl IntoIterator<Item = (String, usize, usize)>,
    legal: (usize, usize),
) {
    let counts: Vec<(String, usize, usize)> = counters
        .iter()
        .map(|(what, counter, floor)| (what.to_string(), counter.load(Ordering::Relaxed), *floor))
        .chain(per_phase)
        .collect();
    let shown: Vec<String> = counts.iter().map(|(what, n, _)| format!("{n} {what}")).collect();
    println!("{title}: {}; {} calls legal by the model of the state machine, {} of them refused", shown.join(", "), legal.0, legal.1);
    let short: Vec<String> = counts
        .iter()
        .filter_map(|(what, n, given)| {
            let floor = scaled_floor(*given, cases, default);
            (*n < floor).then(|| format!("{n} {what}, fewer than {floor} ({given} at {default} cases, scaled to {cases})"))
        })
        .collect();
    assert!(short.is_empty(), "{}", short.join("; "));
    assert!(legal.1 * 100 <= legal.0, "{} of {} legal calls refused", legal.1, legal.0);
}

/// A floor given for `default` cases, at `cases`: in proportion, and below `default` less three standard
/// deviations of a count of that size (a count of independent hits, about Poisson).
pub fn scaled_floor(floor: usize, cases: u32, default: u32) -> usize {
    let expected = floor as f64 * cases as f64 / default as f64;
    let slack = if cases < default { 3.0 * expected.sqrt() } else { 0.0 };
    (expected - slack).max(0.0) as usize
}

/// The value of the first attribute `name` in `element` (the text of a model description's element), as written.
pub fn attribute(element: &str, name: &str) -> Option<String> {
    let mark = format!(" {name}=\"");
    let rest = &element[element.find(&mark)? + mark.len()..];
    Some(rest[..rest.find('"').unwrap_or(rest.len())].to_string())
}

/// A call sequence decoded from the bytes as it runs, by the generator the proptest fuzzer uses too
/// ([`calls::check_sequence`]).
pub fn calls(data: &[u8]) {
    if let Err(finding) = calls::check_sequence(data) {
        panic!("{finding}");
    }
}
