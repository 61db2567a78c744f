//! Build script: names the FMI 2.0 platform folder of the binary being built (`binaries/<platform>/` inside an
//! `.fmu`) from the *target* of the build, so that a cross-compiled library is packed under the platform it runs
//! on. It writes nothing at all (not even to OUT_DIR): it only sets an environment variable for the compiler.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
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
