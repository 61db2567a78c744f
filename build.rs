//! Build script: names the FMI 2.0 platform folder of the binary being built (`binaries/<platform>/` inside an
//! `.fmu`) from the *target* of the build, so that a cross-compiled library is packed under the platform it runs
//! on, and computes the key of the sources the crate is built from, under which `scripts/platforms.sh` files the
//! cross-built binaries (so that the packer never takes a binary of other sources). It writes nothing at all (not
//! even to OUT_DIR): it only sets environment variables for the compiler.

use std::fs;
use std::path::{Path, PathBuf};

/// The files whose content decides the binary: the manifest (with its release profile), the lock file, this
/// script and every file under `src/`.
fn source_files(root: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, files: &mut Vec<PathBuf>) {
        let Ok(entries) = fs::read_dir(dir) else { return };
        for entry in entries.flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, files);
            } else {
                files.push(path);
            }
        }
    }
    let mut files: Vec<PathBuf> = ["Cargo.toml", "Cargo.lock", "build.rs"].iter().map(|f| root.join(f)).collect();
    walk(&root.join("src"), &mut files);
    files.sort();
    files
}

/// 64-bit FNV-1a over each file's path (relative, `/`-separated), its length and its bytes: a cache key, not a
/// signature (what it guards against is a stale binary, not an adversary), and no dependency to build.
fn source_key(root: &Path) -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut feed = |bytes: &[u8]| {
        for &b in bytes {
            hash ^= u64::from(b);
            hash = hash.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    for file in source_files(root) {
        let relative = file.strip_prefix(root).unwrap_or(&file);
        let name: Vec<String> = relative.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
        let bytes = fs::read(&file).unwrap_or_default();
        feed(name.join("/").as_bytes());
        feed(&(bytes.len() as u64).to_le_bytes());
        feed(&bytes);
    }
    format!("{hash:016x}")
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap_or_default());
    for watched in ["build.rs", "Cargo.toml", "Cargo.lock", "src"] {
        println!("cargo:rerun-if-changed={watched}");
    }
    println!("cargo:rustc-env=SEGWAY_SOURCE_KEY={}", source_key(&root));
    let os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    let bits = std::env::var("CARGO_CFG_TARGET_POINTER_WIDTH").unwrap_or_default();
    // The platform names of the FMI 2.0 standard, section 2.3.
    let platform = match (os.as_str(), bits.as_str()) {
        ("windows", "64") => "win64",
        ("windows", _) => "win32",
        ("macos", "64") => "darwin64",
        ("macos", _) => "darwin32",
        (_, "64") => "linux64",
        _ => "linux32",
    };
    if !matches!(os.as_str(), "linux" | "windows" | "macos") {
        println!("cargo:warning=FMI 2.0 names no platform for target OS '{os}'; packing under '{platform}'");
    }
    println!("cargo:rustc-env=FMI_PLATFORM={platform}");
}
