//! Writes `.fmu` archives: the generated model description, the shared binary of every platform at hand under the
//! model's identifier (the host's, and the cross-built ones of the same sources from the cache outside the clone,
//! see `scripts/platforms.sh`), and the documentation. Entries are written in a fixed order with fixed timestamps and permissions, so that packing
//! the same sources twice gives byte-identical archives.

use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, ZipWriter};

use crate::registry::ModelEntry;

/// The FMI platform folder of the target the crate is built for (set by `build.rs`).
pub const PLATFORM: &str = env!("FMI_PLATFORM");

/// The FMI 3.0 platform tuple of the target (`<arch>-<os>`, section 2.5.1.1 of FMI 3.0): FMI 3.0 names its
/// binary folders differently from FMI 2.0 (`x86_64-linux` where FMI 2.0 has `linux64`).
pub fn platform_tuple() -> String {
    let os = match std::env::consts::OS {
        "macos" => "darwin",
        other => other,
    };
    format!("{}-{os}", std::env::consts::ARCH)
}

/// The file name of the FMU binary for `identifier` on this platform.
pub fn binary_name(identifier: &str) -> String {
    format!("{identifier}{}", std::env::consts::DLL_SUFFIX)
}

/// The crate's cdylib built with an executable of the same build, if it is there. Cargo leaves it in
/// `target/<profile>/deps/` when only the executable was asked for, and beside it after `cargo build`; the newest
/// of the two is the one this build made.
pub fn find_cdylib(beside: &Path) -> Option<PathBuf> {
    let name = format!("{}segway_fmu{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX);
    let mut dir = beside.parent()?;
    if dir.ends_with("deps") {
        dir = dir.parent()?;
    }
    let candidates = [dir.join(&name), dir.join("deps").join(&name)];
    candidates
        .into_iter()
        .filter_map(|p| Some((fs::metadata(&p).ok()?.modified().ok()?, p)))
        .max_by_key(|(modified, _)| *modified)
        .map(|(_, p)| p)
}

/// A page that wraps a model's documentation fragment.
fn documentation_page(entry: &ModelEntry) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head><meta charset=\"utf-8\"><title>{id}</title>\n\
         <style>body{{font-family:sans-serif;max-width:60em;margin:2em auto;line-height:1.4}}\
         table{{border-collapse:collapse}}td,th{{border:1px solid #aaa;padding:0.2em 0.5em}}\
         code,pre{{background:#f4f4f4}}</style></head>\n<body>\n{body}\n</body>\n</html>\n",
        id = entry.identifier,
        body = (entry.documentation)()
    )
}

/// A zip archive of `files` (name, bytes, unix permissions), in the given order, with fixed timestamps: the same
/// files always give the same bytes. Serves the `.fmu` archives and the `.ssp` system file alike.
pub fn archive_bytes<N: AsRef<str>>(files: &[(N, &[u8], u32)]) -> io::Result<Vec<u8>> {
    let mut zip = ZipWriter::new(io::Cursor::new(Vec::new()));
    let options = SimpleFileOptions::default()
        .compression_method(CompressionMethod::Deflated)
        .last_modified_time(DateTime::default());
    for (name, bytes, mode) in files {
        zip.start_file(name.as_ref(), options.unix_permissions(*mode))?;
        zip.write_all(bytes)?;
    }
    Ok(zip.finish()?.into_inner())
}

/// One platform an archive can carry a binary for: its FMI 3.0 platform tuple (section 2.5.1.1 of FMI 3.0), the
/// FMI 2.0 folder that serves it (section 2.4 of FMI 2.0), the Rust target that builds it, and the file suffix of
/// a shared library there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Platform {
    pub tuple: &'static str,
    /// The FMI 2.0 folder, when this platform has one of its own. Both macOS architectures share `darwin64`:
    /// fmpy and the FMI Library look there on Intel and on Apple silicon alike, so it holds one universal binary
    /// of the two (see [`DARWIN64`]).
    pub fmi2: Option<&'static str>,
    pub rust_target: &'static str,
    pub suffix: &'static str,
}

/// Every platform the archives carry, in the order of their folders in an archive.
pub const PLATFORMS: [Platform; 5] = [
    Platform { tuple: "aarch64-darwin", fmi2: None, rust_target: "aarch64-apple-darwin", suffix: ".dylib" },
    // FMI 2.0 names no folder for Linux on ARM (fmpy and the FMI Library look for `linux64` there too, which holds
    // the x86_64 binary): FMI 3.0's tuple is the one name that cannot clash with an FMI 2.0 folder.
    Platform { tuple: "aarch64-linux", fmi2: Some("aarch64-linux"), rust_target: "aarch64-unknown-linux-gnu", suffix: ".so" },
    Platform { tuple: "x86_64-darwin", fmi2: None, rust_target: "x86_64-apple-darwin", suffix: ".dylib" },
    Platform { tuple: "x86_64-linux", fmi2: Some("linux64"), rust_target: "x86_64-unknown-linux-gnu", suffix: ".so" },
    Platform { tuple: "x86_64-windows", fmi2: Some("win64"), rust_target: "x86_64-pc-windows-gnu", suffix: ".dll" },
];

/// The FMI 2.0 macOS folder: one universal (fat) Mach-O binary of `x86_64-darwin` and `aarch64-darwin`.
pub const DARWIN64: &str = "darwin64";

/// The binaries one packing puts into the archives: per FMI 2.0 folder and per FMI 3.0 tuple, the bytes of the
/// crate's shared library and its file suffix. Folders are kept sorted, so the archives' entry order is fixed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Binaries {
    pub fmi2: Vec<(String, Vec<u8>, &'static str)>,
    pub fmi3: Vec<(String, Vec<u8>, &'static str)>,
}

impl Binaries {
    /// The binary of the platform this crate is built for, alone (what the main command packs without a cache).
    pub fn host(binary: &[u8]) -> Binaries {
        Binaries {
            fmi2: vec![(PLATFORM.to_string(), binary.to_vec(), std::env::consts::DLL_SUFFIX)],
            fmi3: vec![(platform_tuple(), binary.to_vec(), std::env::consts::DLL_SUFFIX)],
        }
    }

    /// Add the binary of `folder` (an FMI 3.0 tuple of [`PLATFORMS`], or [`DARWIN64`]) where it belongs: the FMI
    /// 3.0 archives take every tuple, the FMI 2.0 archives the platforms that have an FMI 2.0 folder and
    /// `darwin64`. A folder already present (the host's) is kept.
    pub fn add(&mut self, folder: &str, binary: Vec<u8>) {
        let insert = |list: &mut Vec<(String, Vec<u8>, &'static str)>, name: &str, suffix: &'static str, bytes: Vec<u8>| {
            if !list.iter().any(|(present, _, _)| present == name) {
                list.push((name.to_string(), bytes, suffix));
                list.sort_by(|a, b| a.0.cmp(&b.0));
            }
        };
        if folder == DARWIN64 {
            insert(&mut self.fmi2, DARWIN64, ".dylib", binary);
        } else if let Some(platform) = PLATFORMS.iter().find(|p| p.tuple == folder) {
            if let Some(fmi2) = platform.fmi2 {
                insert(&mut self.fmi2, fmi2, platform.suffix, binary.clone());
            }
            insert(&mut self.fmi3, platform.tuple, platform.suffix, binary);
        }
    }

    /// Every folder that an all-platforms archive holds and this set lacks, FMI 2.0's and FMI 3.0's.
    pub fn missing(&self) -> Vec<String> {
        let mut wanted: Vec<&str> = PLATFORMS.iter().filter_map(|p| p.fmi2).chain([DARWIN64]).collect();
        wanted.sort();
        let mut missing: Vec<String> = wanted
            .into_iter()
            .filter(|f| !self.fmi2.iter().any(|(present, _, _)| present == f))
            .map(|f| format!("FMI 2.0 {f}"))
            .collect();
        missing.extend(
            PLATFORMS
                .iter()
                .filter(|p| !self.fmi3.iter().any(|(present, _, _)| present == p.tuple))
                .map(|p| format!("FMI 3.0 {}", p.tuple)),
        );
        missing
    }
}

/// The cache of the cross-built binaries: outside the clone, so that every clone on the machine shares it.
pub fn cache_root() -> Option<PathBuf> {
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").filter(|v| !v.is_empty()).map(|home| PathBuf::from(home).join(".cache")))?;
    Some(cache.join("segway-fmu"))
}

/// A key of the sources this crate was built from (set by `build.rs`: a hash of `Cargo.toml` with its release
/// profile, `Cargo.lock`, `build.rs` and every file under `src/`). The cross-built binaries are filed under it, so
/// a binary of other sources is never packed.
pub const SOURCE_KEY: &str = env!("SEGWAY_SOURCE_KEY");

/// The folder of the cross-built binaries of these sources: `<cache>/binaries/<source key>/<folder>/`.
pub fn cached_binaries_folder(cache: &Path) -> PathBuf {
    cache.join("binaries").join(SOURCE_KEY)
}

/// The host's binary and every cross-built binary of the same sources found under `cache`; the folders of
/// platforms that are not there are simply left out (no empty folder, no stale binary).
pub fn binaries_with_cache(host: &[u8], cache: Option<&Path>) -> io::Result<Binaries> {
    let mut binaries = Binaries::host(host);
    let Some(folder) = cache.map(cached_binaries_folder) else { return Ok(binaries) };
    let folders = PLATFORMS.iter().map(|p| (p.tuple, p.suffix)).chain([(DARWIN64, ".dylib")]);
    for (name, suffix) in folders {
        let path = folder.join(name).join(format!("segway_fmu{suffix}"));
        match fs::read(&path) {
            Ok(bytes) => binaries.add(name, bytes),
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => return Err(io::Error::new(e.kind(), format!("{}: {e}", path.display()))),
        }
    }
    Ok(binaries)
}

/// The archive of `entry` as bytes: description, the host's binary and documentation.
pub fn fmu_bytes(entry: &ModelEntry, binary: &[u8]) -> io::Result<Vec<u8>> {
    fmu_bytes_for(entry, &Binaries::host(binary))
}

/// The FMI 3.0 archive of `entry` as bytes: its FMI 3.0 description, the host's binary and documentation.
pub fn fmu3_bytes(entry: &ModelEntry, binary: &[u8]) -> io::Result<Vec<u8>> {
    fmu3_bytes_for(entry, &Binaries::host(binary))
}

/// The drawing of the model (docs/model.png, made by scripts/draw_model.py), each archive's icon: FMI 2.0's
/// `model.png`, FMI 3.0's `terminalsAndIcons/icon.png`, which importers show beside the model.
pub const ICON_PNG: &[u8] = include_bytes!("../docs/model.png");

/// The FMI 2.0 archive of `entry` with every FMI 2.0 binary of `binaries`.
pub fn fmu_bytes_for(entry: &ModelEntry, binaries: &Binaries) -> io::Result<Vec<u8>> {
    archive_with(entry, (entry.description)(), &binaries.fmi2, vec![("model.png".into(), ICON_PNG.to_vec())])
}

/// The FMI 3.0 archive of `entry` with every FMI 3.0 binary of `binaries`.
pub fn fmu3_bytes_for(entry: &ModelEntry, binaries: &Binaries) -> io::Result<Vec<u8>> {
    let mut extras = vec![("terminalsAndIcons/icon.png".to_string(), ICON_PNG.to_vec())];
    if let Some(terminals) = (entry.terminals3)() {
        extras.push(("terminalsAndIcons/terminalsAndIcons.xml".into(), terminals.into_bytes()));
    }
    archive_with(entry, (entry.description3)(), &binaries.fmi3, extras)
}

/// The licence every archive carries, the repository's `LICENSE`.
pub const LICENSE_TEXT: &str = include_str!("../LICENSE");

/// Where an archive carries the licence: FMI 3.0 (section 2.5) names `documentation/licenses/` for it, with
/// `license.{txt,html,spdx}` as the entry point; FMI 2.0.4 keeps `documentation/` free-form, so its archives carry
/// it at the same place.
pub const LICENSE_ENTRY: &str = "documentation/licenses/license.txt";

/// `description` as an archive carries it: with the packing's `generationDateAndTime` ([`crate::provenance`]).
pub fn dated_description(description: &str) -> io::Result<String> {
    let date = crate::provenance::generation_date().map_err(|e| io::Error::new(io::ErrorKind::InvalidInput, e))?;
    crate::core::xml::with_generation_date(description, &date)
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidData, "the description names no generationTool of this crate"))
}

/// The archive: the description, `extras` (the standard's icon and terminals), the binaries and the documentation.
fn archive_with(
    entry: &ModelEntry,
    description: String,
    binaries: &[(String, Vec<u8>, &'static str)],
    extras: Vec<(String, Vec<u8>)>,
) -> io::Result<Vec<u8>> {
    let page = documentation_page(entry);
    let description = dated_description(&description)?;
    let mut files: Vec<(String, &[u8], u32)> = vec![("modelDescription.xml".into(), description.as_bytes(), 0o644)];
    files.extend(extras.iter().map(|(name, bytes)| (name.clone(), bytes.as_slice(), 0o644)));
    for (folder, bytes, suffix) in binaries {
        files.push((format!("binaries/{folder}/{}{suffix}", entry.identifier), bytes, 0o755));
    }
    files.push(("documentation/index.html".into(), page.as_bytes(), 0o644));
    files.push((LICENSE_ENTRY.into(), LICENSE_TEXT.as_bytes(), 0o644));
    archive_bytes(&files)
}

/// The folder under the output folder that holds the FMI 3.0 archives.
pub const FMI3_FOLDER: &str = "fmi3";

/// Write `<out>/<identifier>.fmu` (FMI 2.0) for each model; returns the paths written.
pub fn pack_all(models: &[ModelEntry], binary: &Path, out: &Path) -> io::Result<Vec<PathBuf>> {
    pack_with(models, &Binaries::host(&fs::read(binary)?), out, fmu_bytes_for)
}

/// Write `<out>/fmi3/<identifier>.fmu` (FMI 3.0) for each model; returns the paths written.
pub fn pack_all_fmi3(models: &[ModelEntry], binary: &Path, out: &Path) -> io::Result<Vec<PathBuf>> {
    pack_with(models, &Binaries::host(&fs::read(binary)?), &out.join(FMI3_FOLDER), fmu3_bytes_for)
}

/// The folder under the output folder that holds the FMI 2.0 archives for Linux on ARM.
pub const FMI2_LINUX_ARM_FOLDER: &str = "fmi2-linux-aarch64";

impl Binaries {
    /// The binaries of the FMI 2.0 archives for Linux on ARM, when the ARM binary is at hand: that binary in
    /// `linux64` and nothing else. fmpy, the FMI Library and fmi-sim look for FMI 2.0 in `linux64` on any 64-bit
    /// Linux, so an archive can serve x86_64 Linux or ARM Linux but not both; the other platforms' folders stay
    /// out, so that the archive is for the one platform its folder names (a `win64` or `darwin64` beside a
    /// `linux64` that is not x86_64 would make an archive that loads everywhere but on the most common platform).
    pub fn fmi2_linux_arm(&self) -> Option<Binaries> {
        let (_, bytes, suffix) = self.fmi3.iter().find(|(tuple, _, _)| tuple == "aarch64-linux")?;
        Some(Binaries { fmi2: vec![("linux64".to_string(), bytes.clone(), suffix)], fmi3: Vec::new() })
    }
}

/// Write both standards' archives of each model with every binary of `binaries`, and, when the ARM binary is
/// among them, the FMI 2.0 archives for Linux on ARM in `<out>/fmi2-linux-aarch64/` (without it, that folder's
/// archives of an earlier packing are removed: they would be of other sources). Returns the paths written.
pub fn pack_platforms(models: &[ModelEntry], binaries: &Binaries, out: &Path) -> io::Result<Vec<PathBuf>> {
    let mut written = pack_with(models, binaries, out, fmu_bytes_for)?;
    written.extend(pack_with(models, binaries, &out.join(FMI3_FOLDER), fmu3_bytes_for)?);
    let arm = out.join(FMI2_LINUX_ARM_FOLDER);
    match binaries.fmi2_linux_arm() {
        Some(arm_binaries) => written.extend(pack_with(models, &arm_binaries, &arm, fmu_bytes_for)?),
        None => {
            for entry in models {
                match fs::remove_file(arm.join(format!("{}.fmu", entry.identifier))) {
                    Err(e) if e.kind() != io::ErrorKind::NotFound => return Err(e),
                    _ => {}
                }
            }
        }
    }
    Ok(written)
}

fn pack_with(
    models: &[ModelEntry],
    binaries: &Binaries,
    out: &Path,
    archive: fn(&ModelEntry, &Binaries) -> io::Result<Vec<u8>>,
) -> io::Result<Vec<PathBuf>> {
    fs::create_dir_all(out)?;
    let mut written = Vec::new();
    for entry in models {
        let path = out.join(format!("{}.fmu", entry.identifier));
        fs::write(&path, archive(entry, binaries)?)?;
        written.push(path);
    }
    Ok(written)
}
