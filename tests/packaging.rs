//! The `.fmu` archives: packing the same sources twice gives the same bytes, and each archive holds exactly the
//! description, the binary of each platform at hand under the model's identifier (the host's, and the cached
//! cross-built ones of the same sources only), the model's icon (FMI 3.0: with the terminals that wire the plant
//! and the controller), the documentation page and the licence.

use std::collections::BTreeMap;
use std::fs;
use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};

use segway_fmu::registry::{self, MODELS};
use segway_fmu::package::{dated_description, fmu3_bytes, fmu_bytes, pack_all, ICON_PNG, LICENSE_ENTRY};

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
        assert!(x == fmu_bytes(registry::entry(name.trim_end_matches(".fmu")).unwrap(), FAKE_BINARY).unwrap());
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
        let mut expected = vec!["documentation/index.html", LICENSE_ENTRY, "model.png", "modelDescription.xml", binary_path.as_str()];
        expected.sort();
        assert_eq!(names, expected, "{}: the archive's entries", entry.identifier);

        assert_eq!(archive["modelDescription.xml"].bytes, dated_description(&(entry.description)()).unwrap().as_bytes());
        assert_eq!(archive[&binary_path].bytes, FAKE_BINARY);
        assert_eq!(archive["model.png"].bytes, ICON_PNG, "{}: the model's drawing as its icon", entry.identifier);
        let license = fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/LICENSE")).expect("LICENSE at the root");
        assert_eq!(archive[LICENSE_ENTRY].bytes, license, "{}: the archive carries the root LICENSE", entry.identifier);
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
    let plant = registry::entry("SegwayPlant").expect("SegwayPlant is registered");
    let archive = entries(&fmu_bytes(plant, FAKE_BINARY).unwrap());
    if cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        assert!(archive.contains_key("binaries/linux64/SegwayPlant.so"));
    }
    assert_eq!(archive.len(), 5, "the description, the icon, the binary, the documentation page and the licence");
}

/// Every platform's binary, each a distinct fake so that a binary put into the wrong folder shows.
fn every_platform() -> segway_fmu::package::Binaries {
    use segway_fmu::package::{Binaries, DARWIN64, PLATFORMS};
    let mut binaries = Binaries::host(FAKE_BINARY);
    for platform in PLATFORMS {
        binaries.add(platform.tuple, format!("binary of {}", platform.tuple).into_bytes());
    }
    binaries.add(DARWIN64, b"universal binary of both darwin tuples".to_vec());
    binaries
}

#[test]
fn an_all_platforms_archive_holds_each_binary_once_under_its_folder_and_is_reproducible() {
    use segway_fmu::package::{fmu3_bytes_for, fmu_bytes_for};
    let binaries = every_platform();
    assert!(binaries.missing().is_empty(), "{:?}", binaries.missing());
    for entry in MODELS {
        let id = entry.identifier;
        let fmi2 = fmu_bytes_for(entry, &binaries).unwrap();
        assert!(fmi2 == fmu_bytes_for(entry, &every_platform()).unwrap(), "{id}: packing twice differs");
        let archive = entries(&fmi2);
        let host = format!("binaries/{}/{id}{}", platform_folder(), std::env::consts::DLL_SUFFIX);
        let mut expected = vec![
            format!("binaries/aarch64-linux/{id}.so"),
            format!("binaries/darwin64/{id}.dylib"),
            host.clone(),
            format!("binaries/win64/{id}.dll"),
            "documentation/index.html".into(),
            LICENSE_ENTRY.into(),
            "model.png".into(),
            "modelDescription.xml".into(),
        ];
        expected.sort();
        expected.dedup();
        assert_eq!(archive.keys().cloned().collect::<Vec<_>>(), expected, "{id}: FMI 2.0 entries");
        assert_eq!(archive[&host].bytes, FAKE_BINARY, "the host's own binary wins over a cached one");
        assert_eq!(archive[&format!("binaries/win64/{id}.dll")].bytes, b"binary of x86_64-windows");
        assert_eq!(archive[&format!("binaries/darwin64/{id}.dylib")].bytes, b"universal binary of both darwin tuples");
        let dated = dated_description(&(entry.description)()).unwrap();
        assert_eq!(archive["modelDescription.xml"].bytes, dated.as_bytes(), "the same description");

        let archive = entries(&fmu3_bytes_for(entry, &binaries).unwrap());
        let names: Vec<&str> = archive.keys().map(String::as_str).filter(|n| n.starts_with("binaries/")).collect();
        let tuples = ["aarch64-darwin", "aarch64-linux", "x86_64-darwin", "x86_64-linux", "x86_64-windows"];
        assert_eq!(names.len(), tuples.len(), "{id}: FMI 3.0 entries {names:?}");
        for tuple in tuples {
            assert!(names.iter().any(|n| n.starts_with(&format!("binaries/{tuple}/{id}."))), "{id}: no {tuple}");
        }
        assert_eq!(archive[&format!("binaries/aarch64-darwin/{id}.dylib")].bytes, b"binary of aarch64-darwin");
        assert_eq!(archive["modelDescription.xml"].bytes, dated_description(&(entry.description3)()).unwrap().as_bytes());
        assert!(archive.contains_key(LICENSE_ENTRY), "{id}: the FMI 3.0 archive carries the licence");
    }
}

#[test]
fn the_cache_gives_only_binaries_of_these_sources_and_what_is_missing_is_named() {
    use segway_fmu::package::{binaries_with_cache, cached_binaries_folder, Binaries};
    let cache = TempDir::new("cache");
    // A binary of other sources (another key) is never taken.
    let stale = cache.0.join("binaries").join("0123456789abcdef").join("x86_64-windows");
    fs::create_dir_all(&stale).unwrap();
    fs::write(stale.join("segway_fmu.dll"), b"stale").unwrap();
    let found = binaries_with_cache(FAKE_BINARY, Some(&cache.0)).unwrap();
    assert_eq!(found, Binaries::host(FAKE_BINARY));
    let missing = found.missing();
    assert!(missing.contains(&"FMI 2.0 win64".to_string()) && missing.contains(&"FMI 3.0 aarch64-darwin".to_string()), "{missing:?}");
    // One of these sources is.
    let fresh = cached_binaries_folder(&cache.0).join("x86_64-windows");
    fs::create_dir_all(&fresh).unwrap();
    fs::write(fresh.join("segway_fmu.dll"), b"fresh").unwrap();
    let found = binaries_with_cache(FAKE_BINARY, Some(&cache.0)).unwrap();
    assert!(found.fmi2.iter().any(|(f, b, s)| f == "win64" && b == b"fresh" && *s == ".dll"));
    assert!(found.fmi3.iter().any(|(f, b, _)| f == "x86_64-windows" && b == b"fresh"));
    let missing = found.missing();
    assert!(!missing.iter().any(|m| m.ends_with(" win64") || m.ends_with(" x86_64-windows")), "{missing:?}");
    assert_eq!(missing.len(), 5, "{missing:?}");
    assert_eq!(binaries_with_cache(FAKE_BINARY, None).unwrap(), Binaries::host(FAKE_BINARY));
}

/// The width and height of a PNG, from its IHDR chunk, or `None` if `bytes` is not a PNG.
fn png_size(bytes: &[u8]) -> Option<(u32, u32)> {
    let signature: &[u8] = b"\x89PNG\r\n\x1a\n";
    if bytes.len() < 24 || &bytes[..8] != signature || &bytes[12..16] != b"IHDR" {
        return None;
    }
    let word = |at: usize| u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap());
    Some((word(16), word(20)))
}

/// The value of `attribute` in the first element of `xml` that starts with `start` (`<Tag name="x"`).
fn attribute_of<'a>(xml: &'a str, start: &str, attribute: &str) -> Option<&'a str> {
    let element = &xml[xml.find(start)?..];
    let element = &element[..element.find('>')?];
    let value = &element[element.find(&format!(" {attribute}=\""))? + attribute.len() + 3..];
    Some(&value[..value.find('"')?])
}

/// The (name, kind, members) of each terminal of a `terminalsAndIcons.xml`.
fn terminals(xml: &str) -> Vec<(String, String, Vec<String>)> {
    xml.split("<Terminal ").skip(1).map(|terminal| {
        let terminal = &terminal[..terminal.find("</Terminal>").expect("a closed Terminal")];
        let head = format!("<Terminal {terminal}");
        let members = terminal.split("<TerminalMemberVariable ").skip(1).map(|member| {
            let member = format!("<M {member}");
            let name = attribute_of(&member, "<M", "variableName").expect("a variableName");
            assert_eq!(attribute_of(&member, "<M", "memberName"), Some(name), "members are named as their variables");
            name.to_string()
        });
        let attribute = |name| attribute_of(&head, "<Terminal", name).expect("a terminal attribute").to_string();
        assert_eq!(attribute("matchingRule"), "plug");
        (attribute("name"), attribute("terminalKind"), members.collect())
    }).collect()
}

/// A terminal's name, kind, and members with their causality in the model's description.
type WiredTerminal = (String, String, Vec<(String, String)>);

#[test]
fn fmi3_archives_carry_the_icon_and_terminals_that_wire_plant_and_controller_in_one_connection_each() {
    let size = png_size(ICON_PNG).expect("the icon is a PNG");
    assert!(size.0 >= 100 && size.1 >= 100 && size.0 <= 1024 && size.1 <= 1024, "an icon's size, not {size:?}");
    // Each terminal's members with their causality in the FMI 3.0 description, per model.
    let mut wired: BTreeMap<&str, Vec<WiredTerminal>> = BTreeMap::new();
    for entry in MODELS {
        let id = entry.identifier;
        let archive = entries(&fmu3_bytes(entry, FAKE_BINARY).unwrap());
        assert_eq!(archive["terminalsAndIcons/icon.png"].bytes, ICON_PNG, "{id}: the model's drawing as its icon");
        assert!(!archive.contains_key("model.png"), "{id}: FMI 3.0 keeps its icon under terminalsAndIcons/");
        let xml = String::from_utf8(archive["terminalsAndIcons/terminalsAndIcons.xml"].bytes.clone()).unwrap();
        assert_eq!(Some(xml.as_str()), (entry.terminals3)().as_deref());
        assert_eq!(attribute_of(&xml, "<fmiTerminalsAndIcons", "fmiVersion"), Some("3.0"));
        let description = (entry.description3)();
        let with_causality = terminals(&xml).into_iter().map(|(name, kind, members)| {
            let members = members.into_iter().map(|member| {
                let causality = ["Float64", "Boolean"].iter()
                    .find_map(|tag| attribute_of(&description, &format!("<{tag} name=\"{member}\""), "causality"))
                    .unwrap_or_else(|| panic!("{id}: terminal {name} names {member}, no variable of the model"));
                (member, causality.to_string())
            });
            let members = members.collect();
            (name, kind, members)
        });
        wired.insert(id, with_causality.collect());
    }
    let causalities = |id: &str, terminal: &str| -> Vec<(String, String)> {
        wired[id].iter().find(|(name, _, _)| name == terminal).unwrap_or_else(|| panic!("{id}: no {terminal}")).2.clone()
    };
    let flipped = |members: Vec<(String, String)>| -> Vec<(String, String)> {
        members.into_iter().map(|(m, c)| (m, if c == "input" { "output".into() } else { "input".into() })).collect()
    };
    // One connection each: the plant's state (outputs) into the controller's state (inputs), member for member,
    // and the controller's actuation (outputs) into the plant's (inputs).
    let plant_state = causalities("SegwayPlant", "state");
    assert_eq!(plant_state.iter().map(|(m, _)| m.as_str()).collect::<Vec<_>>(), ["x", "v", "theta", "omega"]);
    assert!(plant_state.iter().all(|(_, c)| c == "output"), "{plant_state:?}");
    assert_eq!(flipped(plant_state), causalities("SegwayController", "state"));
    let actuation = causalities("SegwayController", "actuation");
    assert_eq!(actuation.iter().map(|(m, _)| m.as_str()).collect::<Vec<_>>(), ["torque", "hold"]);
    assert!(actuation.iter().all(|(_, c)| c == "output"), "{actuation:?}");
    assert_eq!(flipped(actuation), causalities("SegwayPlant", "actuation"));
    // Terminals of the same name share a kind, so that a tool offers exactly these connections.
    let kinds: BTreeMap<&str, Vec<&str>> = wired.values().flatten().fold(BTreeMap::new(), |mut kinds, (n, k, _)| {
        kinds.entry(n.as_str()).or_default().push(k.as_str());
        kinds
    });
    for (name, of_name) in kinds {
        assert!(of_name.windows(2).all(|w| w[0] == w[1]), "terminal {name}: kinds {of_name:?}");
    }
    assert_eq!(causalities("Segway", "state"), causalities("SegwayPlant", "state"), "the closed loop's state, out");
}

#[test]
fn the_fmi2_archives_for_linux_arm_carry_the_arm_binary_in_linux64_alone_and_go_only_where_it_is() {
    use segway_fmu::package::{pack_platforms, Binaries, FMI2_LINUX_ARM_FOLDER, FMI3_FOLDER};
    let out = TempDir::new("arm");
    let written = pack_platforms(MODELS, &every_platform(), &out.0).unwrap();
    let arm = out.0.join(FMI2_LINUX_ARM_FOLDER);
    for entry in MODELS {
        let id = entry.identifier;
        let path = arm.join(format!("{id}.fmu"));
        assert!(written.contains(&path), "{id}: {} not among {written:?}", path.display());
        let archive = entries(&fs::read(&path).unwrap());
        let names: Vec<String> = archive.keys().cloned().collect();
        let binary = format!("binaries/linux64/{id}.so");
        let mut expected = vec![binary.clone(), "documentation/index.html".into(), LICENSE_ENTRY.into(),
                                "model.png".into(), "modelDescription.xml".into()];
        expected.sort();
        assert_eq!(names, expected, "{id}: the ARM archive's entries");
        assert_eq!(archive[&binary].bytes, b"binary of aarch64-linux", "{id}: linux64 holds the ARM binary");
        let dated = dated_description(&(entry.description)()).unwrap();
        assert_eq!(archive["modelDescription.xml"].bytes, dated.as_bytes(), "the same description");
        // The main FMI 2.0 archive keeps the x86_64 binary in linux64.
        let main = entries(&fs::read(out.0.join(format!("{id}.fmu"))).unwrap());
        assert_ne!(main[&binary].bytes, archive[&binary].bytes, "{id}: the main archive's linux64");
        assert!(out.0.join(FMI3_FOLDER).join(format!("{id}.fmu")).is_file());
    }
    // Packed again without the ARM binary (host only): the ARM archives of the earlier packing are removed, not
    // left beside archives of other sources.
    let written = pack_platforms(MODELS, &Binaries::host(FAKE_BINARY), &out.0).unwrap();
    assert_eq!(written.len(), 2 * MODELS.len(), "{written:?}");
    assert_eq!(fs::read_dir(&arm).unwrap().count(), 0, "stale ARM archives left in {}", arm.display());
    assert!(Binaries::host(FAKE_BINARY).fmi2_linux_arm().is_none());
}
