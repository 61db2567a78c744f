//! The serialized form of an FMU state (`fmi2SerializeFMUstate`): a versioned, self-checking frame around the
//! instance's snapshot, and the little-endian [`Writer`] and [`Reader`] with which the instance and each model
//! write and read their part of it. Reals are stored as their IEEE 754 bits, so a restored state continues bit
//! for bit.
//!
//! The frame, every integer little-endian:
//!
//! | field | encoding |
//! |---|---|
//! | magic | the 8 bytes `SEGWAYFS` |
//! | format version | u32, [`FORMAT_VERSION`] |
//! | model identifier | u32 length, then UTF-8 |
//! | model GUID | u32 length, then UTF-8: the GUID (FMI 2.0) or the instantiation token (FMI 3.0), which marks the standard the state was taken through |
//! | payload | u64 length, then the snapshot: the instance's fields, then the model's ([`super::Model::save`]) |
//! | checksum | u32, CRC-32 of every byte before it |
//!
//! Bytes that are too short, of another format version, another model or another GUID (another build of the
//! model's interface), of an inconsistent length, or whose checksum does not match, are refused with a message
//! that says which; a payload is only read after all of that passed, and must be consumed exactly.
//!
//! A frame that passes is still input from outside: a tool that edits a state recomputes the checksum. So the
//! payload holds only what the model cannot derive (what is derived from parameters — coefficients, gains,
//! references, the stepper — is derived again on reading, by the same functions, so it is the same to the bit
//! and cannot disagree), and what it holds is checked as a whole before the state is used (the instance's
//! `Snapshot::validate` and the model's [`super::Model::validate`]): a field the model cannot have produced is an
//! `fmi2Error` naming it.
//!
//! Why CRC-32 (IEEE 802.3, the polynomial of zlib, PNG and zip): it detects every error burst up to 32 bits and
//! every 1-, 2- and 3-bit error in frames far longer than ours, which is what a checksum against truncated or
//! damaged files must do; a hash such as FNV-1a promises no such thing. It is written out here (a 256-entry table
//! computed at compile time, a dozen lines) rather than taken from a crate because that is all it takes, and the
//! unit tests check it against the standard check value.

use super::status::{Fault, FmiResult};

const MAGIC: [u8; 8] = *b"SEGWAYFS";

/// The layout of the frame and of every snapshot in it. Bump it whenever the instance's or any model's
/// `save`/`load` changes: states of another version are refused, never misread.
pub const FORMAT_VERSION: u32 = 4;

/// Magic, version, two empty strings, the payload length and the checksum.
const SMALLEST_FRAME: usize = 8 + 4 + 4 + 4 + 8 + 4;

/// Writes values in the order a [`Reader`] reads them back.
#[derive(Default)]
pub struct Writer {
    bytes: Vec<u8>,
}

impl Writer {
    pub fn f64(&mut self, x: f64) {
        self.bytes.extend_from_slice(&x.to_bits().to_le_bytes());
    }

    pub fn f64s(&mut self, xs: &[f64]) {
        for &x in xs {
            self.f64(x);
        }
    }

    pub fn i32(&mut self, x: i32) {
        self.bytes.extend_from_slice(&x.to_le_bytes());
    }

    pub fn u32(&mut self, x: u32) {
        self.bytes.extend_from_slice(&x.to_le_bytes());
    }

    pub fn u64(&mut self, x: u64) {
        self.bytes.extend_from_slice(&x.to_le_bytes());
    }

    pub fn bool(&mut self, b: bool) {
        self.bytes.push(b as u8);
    }

    pub fn option_f64(&mut self, x: Option<f64>) {
        self.bool(x.is_some());
        self.f64(x.unwrap_or(0.0));
    }

    fn text(&mut self, s: &str) {
        self.u32(s.len() as u32);
        self.bytes.extend_from_slice(s.as_bytes());
    }

    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }
}

/// What a field of a serialized payload is, for [`Field`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldKind {
    Real,
    Boolean,
    /// A 32-bit word: a count, a value reference, a state or an enumeration.
    Word,
}

/// One field of a payload as a [`Reader`] read it: its name (a variable's name where the field holds one), where
/// it starts in the bytes the reader was given, and its kind. Tests alter serialized states field by field with it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Field {
    pub name: String,
    pub offset: usize,
    pub kind: FieldKind,
}

/// Reads back what a [`Writer`] wrote. Every read names its field: a read past the end, and every value that
/// cannot have been written (a boolean that is neither 0 nor 1, an absent value that is not 0), is an `fmi2Error`
/// naming it; the reader keeps the list of the fields it read ([`Reader::fields`]).
pub struct Reader<'a> {
    bytes: &'a [u8],
    /// How many bytes were read so far.
    at: usize,
    fields: Vec<Field>,
}

fn malformed(what: &str) -> Fault {
    Fault::error(format!("the serialized FMU state is malformed: {what}"))
}

/// The error for a restored FMU state whose field `name` holds something the model cannot have produced.
pub fn refused(name: &str, why: impl std::fmt::Display) -> Fault {
    Fault::error(format!("the FMU state is refused: its field '{name}' {why}"))
}

impl<'a> Reader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Reader { bytes, at: 0, fields: Vec::new() }
    }

    fn take<const N: usize>(&mut self, name: &str) -> FmiResult<[u8; N]> {
        let (head, rest) = self.bytes.split_first_chunk::<N>().ok_or_else(|| {
            malformed(&format!("field '{name}': {N} more bytes expected, {} left", self.bytes.len()))
        })?;
        self.bytes = rest;
        self.at += N;
        Ok(*head)
    }

    fn record(&mut self, name: &str, kind: FieldKind, size: usize) {
        self.fields.push(Field { name: name.to_string(), offset: self.at - size, kind });
    }

    pub fn f64(&mut self, name: &str) -> FmiResult<f64> {
        let x = f64::from_bits(u64::from_le_bytes(self.take(name)?));
        self.record(name, FieldKind::Real, 8);
        Ok(x)
    }

    /// `N` reals, named in order.
    pub fn f64s<const N: usize>(&mut self, names: [&str; N]) -> FmiResult<[f64; N]> {
        let mut xs = [0.0; N];
        for (x, name) in xs.iter_mut().zip(names) {
            *x = self.f64(name)?;
        }
        Ok(xs)
    }

    pub fn i32(&mut self, name: &str) -> FmiResult<i32> {
        let x = i32::from_le_bytes(self.take(name)?);
        self.record(name, FieldKind::Word, 4);
        Ok(x)
    }

    pub fn u32(&mut self, name: &str) -> FmiResult<u32> {
        let x = u32::from_le_bytes(self.take(name)?);
        self.record(name, FieldKind::Word, 4);
        Ok(x)
    }

    fn u64(&mut self, name: &str) -> FmiResult<u64> {
        Ok(u64::from_le_bytes(self.take(name)?))
    }

    pub fn bool(&mut self, name: &str) -> FmiResult<bool> {
        let value = match self.take::<1>(name)? {
            [0] => false,
            [1] => true,
            [b] => return Err(refused(name, format_args!("holds {b}, which is not a boolean"))),
        };
        self.record(name, FieldKind::Boolean, 1);
        Ok(value)
    }

    /// A value that may be absent: a presence flag, then the value, which an absent one writes as 0.
    pub fn option_f64(&mut self, name: &str) -> FmiResult<Option<f64>> {
        let present = self.bool(name)?;
        let x = self.f64(name)?;
        if !present && x.to_bits() != 0 {
            return Err(refused(name, format_args!("is absent but holds {x} where an absent value holds 0")));
        }
        Ok(present.then_some(x))
    }

    fn bytes(&mut self, n: usize) -> FmiResult<&'a [u8]> {
        if n > self.bytes.len() {
            return Err(malformed(&format!("{n} more bytes expected, {} left", self.bytes.len())));
        }
        let (head, rest) = self.bytes.split_at(n);
        self.bytes = rest;
        self.at += n;
        Ok(head)
    }

    fn text(&mut self, name: &str) -> FmiResult<&'a str> {
        let n = u32::from_le_bytes(self.take(name)?) as usize;
        std::str::from_utf8(self.bytes(n)?).map_err(|_| malformed(&format!("the {name} is not UTF-8")))
    }

    /// How many bytes are left to read.
    pub fn remaining(&self) -> usize {
        self.bytes.len()
    }

    /// The end of the payload: bytes left over mean it was written by something else.
    pub fn finish(self) -> FmiResult<Vec<Field>> {
        match self.bytes.len() {
            0 => Ok(self.fields),
            n => Err(malformed(&format!("{n} bytes left over after the last field"))),
        }
    }
}

/// CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320, initial value and final XOR all ones).
pub fn crc32(bytes: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut table = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
                k += 1;
            }
            table[i] = c;
            i += 1;
        }
        table
    };
    !bytes.iter().fold(!0u32, |c, &b| TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8))
}

/// The frame around `payload`, for the model `identifier` with `guid`.
pub fn seal(identifier: &str, guid: &str, payload: &[u8]) -> Vec<u8> {
    let mut w = Writer::default();
    w.bytes.extend_from_slice(&MAGIC);
    w.u32(FORMAT_VERSION);
    w.text(identifier);
    w.text(guid);
    w.u64(payload.len() as u64);
    w.bytes.extend_from_slice(payload);
    let checksum = crc32(&w.bytes);
    w.u32(checksum);
    w.into_bytes()
}

/// The payload of a frame, once the frame proved to be whole, undamaged, of this format version, and made for
/// the model `identifier` with `guid`.
pub fn open<'a>(bytes: &'a [u8], identifier: &str, guid: &str) -> FmiResult<&'a [u8]> {
    if bytes.len() < SMALLEST_FRAME {
        return Err(Fault::error(format!(
            "{} bytes are too few to be a serialized FMU state (at least {SMALLEST_FRAME}): truncated?",
            bytes.len()
        )));
    }
    let mut r = Reader::new(bytes);
    if r.take::<8>("magic")? != MAGIC {
        return Err(Fault::error("these bytes are not a serialized FMU state of this FMU (no SEGWAYFS mark)"));
    }
    let version = u32::from_le_bytes(r.take("format version")?);
    if version != FORMAT_VERSION {
        return Err(Fault::error(format!(
            "the serialized FMU state has format version {version}; this FMU reads version {FORMAT_VERSION} only"
        )));
    }
    let truncated = |_| Fault::error(format!("the serialized FMU state is truncated ({} bytes)", bytes.len()));
    let their_identifier = r.text("model identifier").map_err(truncated)?;
    let their_guid = r.text("model GUID").map_err(truncated)?;
    let payload_length = r.u64("payload length").map_err(truncated)?;
    let header = bytes.len() - r.bytes.len();
    let expected = (header as u64).saturating_add(payload_length).saturating_add(4);
    if expected != bytes.len() as u64 {
        return Err(Fault::error(format!(
            "the serialized FMU state should have {expected} bytes but has {}: truncated or damaged",
            bytes.len()
        )));
    }
    let (body, checksum) = bytes.split_at(bytes.len() - 4);
    let checksum = u32::from_le_bytes(checksum.try_into().expect("four bytes"));
    if crc32(body) != checksum {
        return Err(Fault::error("the serialized FMU state is damaged: its CRC-32 checksum does not match"));
    }
    if their_identifier != identifier {
        return Err(Fault::error(format!(
            "the serialized FMU state belongs to the model {their_identifier}, not to {identifier}"
        )));
    }
    if their_guid != guid {
        return Err(Fault::error(format!(
            "the serialized FMU state was made by another version of {identifier} (GUID {their_guid}; this one is {guid})"
        )));
    }
    Ok(&body[header..])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_check_value() {
        // The check value of CRC-32/ISO-HDLC (the catalogue of parametrised CRC algorithms) and the empty input.
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn values_round_trip_bit_for_bit() {
        let mut w = Writer::default();
        let reals = [0.1, -0.0, f64::MIN_POSITIVE / 2.0, f64::INFINITY, f64::from_bits(0x7ff8_dead_beef_0001)];
        w.f64s(&reals);
        w.i32(-7);
        w.u32(u32::MAX);
        w.u64(1 << 40);
        w.bool(true);
        w.option_f64(None);
        w.option_f64(Some(2.5));
        let bytes = w.into_bytes();
        let mut r = Reader::new(&bytes);
        let back = r.f64s(["a", "b", "c", "d", "e"]).unwrap();
        assert_eq!(back.map(f64::to_bits), reals.map(f64::to_bits));
        assert_eq!((r.i32("i").unwrap(), r.u32("u").unwrap(), r.u64("n").unwrap()), (-7, u32::MAX, 1 << 40));
        assert!(r.bool("flag").unwrap());
        assert_eq!((r.option_f64("none").unwrap(), r.option_f64("some").unwrap()), (None, Some(2.5)));
        let fields = r.finish().unwrap();
        // Every named field where it was written (the u64, a length, is not a field of a payload).
        let at = |name: &str| fields.iter().find(|f| f.name == name).map(|f| (f.offset, f.kind));
        assert_eq!((at("a"), at("e"), at("i"), at("u")), (Some((0, FieldKind::Real)), Some((32, FieldKind::Real)),
            Some((40, FieldKind::Word)), Some((44, FieldKind::Word))));
        assert_eq!((at("flag"), at("n")), (Some((56, FieldKind::Boolean)), None));
        assert_eq!(fields.iter().filter(|f| f.name == "some").map(|f| f.offset).collect::<Vec<_>>(), [66, 67]);
    }

    #[test]
    fn reading_past_the_end_or_leaving_bytes_or_impossible_values_is_refused() {
        let mut r = Reader::new(&[1, 2, 3]);
        assert!(r.f64("x").unwrap_err().message.contains("field 'x': 8 more bytes expected, 3 left"));
        assert!(Reader::new(&[2]).bool("hold").unwrap_err().message.contains("'hold' holds 2, which is not a boolean"));
        assert!(Reader::new(&[0]).finish().unwrap_err().message.contains("1 bytes left over"));
        let mut absent_but_set = Writer::default();
        absent_but_set.bool(false);
        absent_but_set.f64(1.0);
        let message = Reader::new(&absent_but_set.into_bytes()).option_f64("stop_time").unwrap_err().message;
        assert!(message.contains("'stop_time' is absent but holds 1"), "{message}");
    }

    fn refusal(bytes: &[u8]) -> String {
        open(bytes, "Model", "{guid}").unwrap_err().message
    }

    #[test]
    fn a_frame_opens_only_for_its_model_whole_and_undamaged() {
        let frame = seal("Model", "{guid}", b"payload");
        assert_eq!(open(&frame, "Model", "{guid}").unwrap(), b"payload");
        assert!(refusal(&frame[..10]).contains("too few"));
        assert!(refusal(&frame[..frame.len() - 1]).contains("truncated or damaged"));
        let mut longer = frame.clone();
        longer.push(0);
        assert!(refusal(&longer).contains("truncated or damaged"));
        assert!(open(&frame, "Other", "{guid}").unwrap_err().message.contains("belongs to the model Model"));
        assert!(open(&frame, "Model", "{other}").unwrap_err().message.contains("another version"));
        let mut not_ours = frame.clone();
        not_ours[0] = b'X';
        assert!(refusal(&not_ours).contains("not a serialized FMU state"));
        let mut next_version = frame.clone();
        let next = FORMAT_VERSION + 1;
        next_version[8..12].copy_from_slice(&next.to_le_bytes());
        assert!(refusal(&next_version).contains(&format!("format version {next}")));
        // Every single-bit error in the body or the checksum is caught.
        for i in 12..frame.len() {
            for bit in 0..8 {
                let mut damaged = frame.clone();
                damaged[i] ^= 1 << bit;
                assert!(open(&damaged, "Model", "{guid}").is_err(), "byte {i} bit {bit}");
            }
        }
    }
}
