#!/usr/bin/env bash
# Every platform's binary, and the archives that carry them all: builds the crate's shared library for Windows
# (x86_64-pc-windows-gnu), Linux on ARM (aarch64-unknown-linux-gnu) and macOS (x86_64-apple-darwin and
# aarch64-apple-darwin, and the universal darwin64 of the two), files them in the cache under the key of the
# sources, then packs every archive with every platform (`cargo run --release -- pack --all-platforms`).
#
#   bash scripts/platforms.sh                  build what is not built yet, pack into target/fmu/
#   bash scripts/platforms.sh --out DIR        pack into DIR
#
# The toolchains are installed when missing (Debian's rustc-web, cargo-web, rust-web-src, gcc-mingw-w64-x86-64,
# gcc-aarch64-linux-gnu, libc6-dev-arm64-cross, llvm; zig and cargo-zigbuild from PyPI into a virtualenv of the
# cache). Debian's rustc builds the standard library for each target from its source (RUSTC_BOOTSTRAP=1,
# -Zbuild-std=std,panic_unwind) with the crate's own release profile; rustup's toolchain stays the default and
# builds the host.
#
# The cache lives outside the clone, so every clone on the machine shares it (${XDG_CACHE_HOME:-~/.cache}/segway-fmu):
#   cross-target/                  cargo's target folder of the cross builds (std and the dependencies, per target)
#   binaries/<source key>/<tuple>/ the stripped binaries of the sources with that key, which the packer takes
#   zig-venv/, tools/              zig and cargo-zigbuild; rust-objcopy (LLVM's objcopy, for rustc's strip)
# A second run rebuilds nothing that is up to date; a changed source gives a new key, so no stale binary is ever
# packed.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT=target/fmu
while [[ $# -gt 0 ]]; do
    case $1 in
        --out) OUT=$2; shift 2 ;;
        *) echo "usage: bash scripts/platforms.sh [--out DIR]" >&2; exit 2 ;;
    esac
done

source scripts/prerequisites.sh
require c-compiler python-venv rust-cross mingw-w64 aarch64-gcc llvm-tools

CACHE=$SEGWAY_CACHE
ensure_zig "$CACHE/zig-venv"

# The host build gives the key of these sources (and the folder of their cross-built binaries).
cargo build --release --quiet
host=target/release/segway-fmu
folder=$("$host" cache-folder)
echo "binaries of these sources: $folder"

export RUSTC_BOOTSTRAP=1 RUSTC=$DEBIAN_RUSTC CARGO_TARGET_DIR=$CACHE/cross-target
# A host command of this clone, without the cross builds' settings.
own_target() { env -u RUSTC_BOOTSTRAP -u RUSTC -u CARGO_TARGET_DIR "$@"; }
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
# The install name of a macOS library is by default the path it was linked at (here, the cache's); an archive
# must not ship that: it names the library by its own folder instead.
for darwin in X86_64_APPLE_DARWIN AARCH64_APPLE_DARWIN; do
    export "CARGO_TARGET_${darwin}_RUSTFLAGS=-C link-arg=-Wl,-install_name,@rpath/libsegway_fmu.dylib"
done
BUILD_STD=(-Zbuild-std=std,panic_unwind)
# rustc strips a macOS library (the release profile's strip = "symbols") with `rust-objcopy -x`, the LLVM objcopy
# that rustup ships and Debian's rustc does not: LLVM's own llvm-objcopy under that name does the same (and keeps
# the ad-hoc code signature valid: the platform tests check every page's hash).
mkdir -p "$CACHE/tools"
printf '#!/bin/sh\nexec llvm-objcopy "$@"\n' >"$CACHE/tools/rust-objcopy"
# MinGW's linker stamps a DLL with the time it was linked (twice, and the checksum with it): without the stamp the
# same sources give the same DLL, and so the same archives, whenever they are built.
printf '#!/bin/sh\nexec x86_64-w64-mingw32-gcc "$@" -Wl,--no-insert-timestamp\n' >"$CACHE/tools/mingw-gcc-reproducible"
chmod +x "$CACHE/tools/rust-objcopy" "$CACHE/tools/mingw-gcc-reproducible"
export CARGO_TARGET_X86_64_PC_WINDOWS_GNU_LINKER=$CACHE/tools/mingw-gcc-reproducible

# The cross builds' target folder is shared by every clone on the machine, and a cdylib's file there has one
# name whatever clone built it: cargo can call this clone's build fresh while the file is another clone's. So
# the binaries of a key are built only when the cache lacks one, one clone at a time, and the crate itself is
# rebuilt from these sources (std and the dependencies stay built).
cached=true
for name in x86_64-windows/segway_fmu.dll aarch64-linux/segway_fmu.so x86_64-darwin/segway_fmu.dylib \
    aarch64-darwin/segway_fmu.dylib darwin64/segway_fmu.dylib; do
    [[ -f $folder/$name ]] || cached=false
done
exec 9>"$CACHE/cross-build.lock"
flock 9
if [[ $cached == true ]]; then
    echo "every cross-built binary of these sources is cached"
else
    start=$(date +%s)
    for tuple in x86_64-pc-windows-gnu aarch64-unknown-linux-gnu x86_64-apple-darwin aarch64-apple-darwin; do
        "$DEBIAN_CARGO" clean --quiet --release --target "$tuple" -p segway-fmu
    done
    echo "==> Windows and Linux ARM (Debian's cargo, -Zbuild-std)"
    "$DEBIAN_CARGO" build --release --lib --target x86_64-pc-windows-gnu --target aarch64-unknown-linux-gnu "${BUILD_STD[@]}"
    echo "==> macOS, Intel and Apple silicon (cargo-zigbuild: zig links without Apple's SDK)"
    PATH="$CACHE/tools:$CACHE/zig-venv/bin:$(dirname "$DEBIAN_CARGO"):$PATH" CARGO=$DEBIAN_CARGO \
        "$CACHE/zig-venv/bin/cargo-zigbuild" build --release --lib --target x86_64-apple-darwin \
        --target aarch64-apple-darwin "${BUILD_STD[@]}"
    echo "cross builds: $(( $(date +%s) - start ))s"

    # The sources must not have changed under the builds: the binaries are filed under the key read before them.
    if [[ $("$host" cache-folder) != "$folder" ]]; then
        own_target cargo build --release --quiet
        if [[ $(target/release/segway-fmu cache-folder) != "$folder" ]]; then
            echo "error: the sources changed during the cross builds; run scripts/platforms.sh again" >&2
            exit 1
        fi
    fi

    # File each binary (written beside, then renamed: a folder holds a whole binary or none).
    file_binary() {
        local from=$1 tuple=$2 name=$3
        mkdir -p "$folder/$tuple"
        cp "$from" "$folder/$tuple/.$name.partial"
        mv "$folder/$tuple/.$name.partial" "$folder/$tuple/$name"
    }
    release=$CARGO_TARGET_DIR
    file_binary "$release/x86_64-pc-windows-gnu/release/segway_fmu.dll" x86_64-windows segway_fmu.dll
    file_binary "$release/aarch64-unknown-linux-gnu/release/libsegway_fmu.so" aarch64-linux segway_fmu.so
    file_binary "$release/x86_64-apple-darwin/release/libsegway_fmu.dylib" x86_64-darwin segway_fmu.dylib
    file_binary "$release/aarch64-apple-darwin/release/libsegway_fmu.dylib" aarch64-darwin segway_fmu.dylib
    # FMI 2.0's darwin64 serves Intel and Apple silicon alike: one universal binary of both, each slice as linked (the
    # arm64 slice keeps its ad-hoc code signature).
    "$LLVM_LIPO" -create "$folder/x86_64-darwin/segway_fmu.dylib" "$folder/aarch64-darwin/segway_fmu.dylib" \
        -output "$folder/.darwin64.partial"
    mkdir -p "$folder/darwin64"
    mv "$folder/.darwin64.partial" "$folder/darwin64/segway_fmu.dylib"
fi
flock -u 9
ls -l "$folder"/*/

# The packer is this clone's own host build (its target/, rustup's rustc): in the shared cross-target folder the
# program and the host binary it packs could be another clone's.
own_target cargo run --release --quiet -- pack --all-platforms --out "$OUT"
