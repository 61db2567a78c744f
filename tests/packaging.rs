//! The `.fmu` archives: packing the same sources twice gives the same bytes, and each archive holds exactly the
//! description, the binary under the model's identifier, and the documentation page.

use std::collections::BTreeMap;
use std::fs;
use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

use segway_fmu::fmus::{self, MODELS};
use segway_fmu::package::{fmu_bytes, pack_all};

/// A folder of its own under the system's temporary folder, removed when dropped.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let path = std::env::temp_dir().join(format!("segway-fmu-packaging-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&path);
        fs::create_dir_all(&path).expect("a temporary folder");
        TempDir(path)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.0);
    }
}

/// Stands in for the cdylib: the packer copies the binary, whatever it is.
const FAKE_BINARY: &[u8] = b"\x7fELF not really a shared library, but the packer only copies it";

/// The platform folder the standard names for this machine (FMI 2.0, section 2.4).
fn platform_folder() -> &'static str {
    match (std::env::consts::OS, std::env::consts::ARCH) {
        ("linux", "x86_64" | "aarch64") => "linux64",
        ("linux", _) => "linux32",
        ("macos", _) => "darwin64",
        ("windows", "x86_64" | "aarch64") => "win64",
        ("windows", _) => "win32",
        other => panic!("no FMI 2.0 platform for {other:?}"),
    }
}

struct Entry {
    bytes: Vec<u8>,
    unix_mode: Option<u32>,
}

fn entries(archive: &[u8]) -> BTreeMap<String, Entry> {
    let mut zip = zip::ZipArchive::new(Cursor::new(archive)).expect("a zip archive");
    let mut entries = BTreeMap::new();
    for i in 0..zip.len() {
        let mut file = zip.by_index(i).expect("a readable entry");
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).expect("an entry that decompresses");
        let name = file.name().to_string();
        let unix_mode = file.unix_mode();
        assert!(entries.insert(name.clone(), Entry { bytes, unix_mode }).is_none(), "{name} is in the archive twice");
    }
    entries
}

#[test]
fn the_same_sources_give_the_same_bytes() {
    for entry in MODELS {
        let first = fmu_bytes(entry, FAKE_BINARY).unwrap();
        let second = fmu_bytes(entry, FAKE_BINARY).unwrap();
        assert!(first == second, "{}: two packings differ", entry.identifier);
        let other = fmu_bytes(entry, b"another binary").unwrap();
        assert!(first != other, "{}: the archive does not depend on the binary", entry.identifier);
    }
}

#[test]
fn pack_all_twice_into_two_folders_writes_identical_archives() {
    let (work, a, b) = (TempDir::new("binary"), TempDir::new("a"), TempDir::new("b"));
    let binary = work.0.join("libsegway_fmu.so");
    fs::write(&binary, FAKE_BINARY).unwrap();
    let written_a = pack_all(MODELS, &binary, &a.0).unwrap();
    let written_b = pack_all(MODELS, &binary, &b.0).unwrap();
    let names = |written: &[PathBuf], dir: &Path| -> Vec<String> {
        written
            .iter()
            .map(|p| {
                assert_eq!(p.parent(), Some(dir));
                p.file_name().unwrap().to_string_lossy().into_owned()
            })
            .collect()
    };
    let expected: Vec<String> = MODELS.iter().map(|m| format!("{}.fmu", m.identifier)).collect();
    assert_eq!(names(&written_a, &a.0), expected);
    assert_eq!(names(&written_b, &b.0), expected);
    for name in &expected {
        let (x, y) = (fs::read(a.0.join(name)).unwrap(), fs::read(b.0.join(name)).unwrap());
        assert!(x == y, "{name}: the two packings differ");
        assert!(x == fmu_bytes(fmus::entry(name.trim_end_matches(".fmu")).unwrap(), FAKE_BINARY).unwrap());
    }
    // Nothing else is written.
    let mut present: Vec<String> = fs::read_dir(&a.0).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    present.sort();
    let mut sorted = expected.clone();
    sorted.sort();
    assert_eq!(present, sorted);
}

#[test]
fn archives_hold_exactly_description_binary_and_documentation() {
    for entry in MODELS {
        let archive = entries(&fmu_bytes(entry, FAKE_BINARY).unwrap());
        let binary_path = format!("binaries/{}/{}{}", platform_folder(), entry.identifier, std::env::consts::DLL_SUFFIX);
        let names: Vec<&str> = archive.keys().map(String::as_str).collect();
        let mut expected = vec!["documentation/index.html", "modelDescription.xml", binary_path.as_str()];
        expected.sort();
        assert_eq!(names, expected, "{}: the archive's entries", entry.identifier);

        assert_eq!(archive["modelDescription.xml"].bytes, (entry.description)().as_bytes());
        assert_eq!(archive[&binary_path].bytes, FAKE_BINARY);
        assert_eq!(archive[&binary_path].unix_mode.map(|m| m & 0o777), Some(0o755), "the binary is executable");

        let page = String::from_utf8(archive["documentation/index.html"].bytes.clone()).expect("UTF-8 documentation");
        assert!(page.starts_with("<!DOCTYPE html>") && page.trim_end().ends_with("</html>"));
        assert!(page.contains(entry.identifier), "{}: the page names the model", entry.identifier);
        let description = (entry.description)();
        for name in description.split("<ScalarVariable name=\"").skip(1).map(|rest| &rest[..rest.find('"').unwrap()]) {
            assert!(page.contains(&format!("<code>{name}</code>")), "{}: the page documents {name}", entry.identifier);
        }
    }
}

#[test]
fn segway_plant_archive_layout() {
    let plant = fmus::entry("SegwayPlant").expect("SegwayPlant is registered");
    let archive = entries(&fmu_bytes(plant, FAKE_BINARY).unwrap());
    if cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        assert!(archive.contains_key("binaries/linux64/SegwayPlant.so"));
    }
    assert_eq!(archive.len(), 3);
}
