#!/usr/bin/env bash
# fmi-sim, the simulator of the rust-fmi project (crates.io), built for the platforms the archives are tested on:
# natively for x86_64 Linux, and with the cross toolchain of scripts/platforms.sh for Windows (x86_64-pc-windows-gnu,
# run under wine) and Linux ARM (aarch64-unknown-linux-gnu, run under qemu-user). It is the master nobody on this
# project wrote that the platform tests run every archive through.
#
#   bash scripts/fmi-sim.sh            build what is not in the cache yet, then print the three executables' paths
#
# The executables are cached outside the clone, like the cross builds, under the version and a key of the toolchain
# that built them (the compilers' and linkers' versions and this script), so a second run builds nothing:
#   ${XDG_CACHE_HOME:-~/.cache}/segway-fmu/fmi-sim/<version>-<toolchain key>/<tuple>/fmi-sim[.exe]
# The cross builds use Debian's rustc and cargo (RUSTC_BOOTSTRAP=1, -Zbuild-std=std,panic_unwind), as the FMUs'
# own do. fmi-sim's fmi-sys crate runs bindgen over the FMI headers with the host's libclang: for Windows its clang
# must see MinGW's headers (whose malloc.h includes clang's own mm_malloc.h, so clang's resource folder goes on the
# include path), and for ARM the ARM libc's headers (--sysroot).
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
[[ $# -eq 0 ]] || { echo "usage: bash scripts/fmi-sim.sh (no arguments; got: $*)" >&2; exit 2; }

FMI_SIM_VERSION=0.7.0
source scripts/prerequisites.sh
require c-compiler libclang rust-cross mingw-w64 aarch64-gcc >&2

CACHE=$SEGWAY_CACHE

# clang's resource include folder (stddef.h, mm_malloc.h, ...) beside a libclang that bindgen may load: a libclang
# at <prefix>/lib keeps its headers in <prefix>/lib/clang/<version>/include.
clang_include() {
    local library folder
    while IFS= read -r library; do
        for folder in "$(dirname "$library")"/clang/*/include; do
            if [[ -f $folder/mm_malloc.h ]]; then
                echo "$folder"
                return 0
            fi
        done
    done < <(libclang_candidates)
    echo "error: no clang include folder with mm_malloc.h beside any libclang (Debian's libclang-common-*-dev has it)" >&2
    exit 1
}
CLANG_INCLUDE=$(clang_include)


# `build TUPLE EXECUTABLE CARGO [ARGS...]`: cargo install fmi-sim for TUPLE into the cache, unless it is there. The
# executable is installed beside, then renamed: a folder holds a whole executable or none.
build() {
    local tuple=$1 executable=$2 cargo=$3
    shift 3
    local folder=$ROOT/$tuple start
    [[ -x $folder/$executable ]] && return 0
    echo "==> fmi-sim $FMI_SIM_VERSION for $tuple (into $folder)" >&2
    start=$(date +%s)
    rm -rf "$folder.partial"
    # A cargo folder per platform, so that the three builds run at once (cargo locks its folder), and a second
    # build after a toolchain change reuses what did not change.
    "$cargo" "$@" install --quiet --locked fmi-sim --version "$FMI_SIM_VERSION" --root "$folder.partial" \
        --target-dir "$CACHE/fmi-sim/target-$tuple" >&2
    mkdir -p "$folder"
    mv "$folder.partial/bin/$executable" "$folder/$executable"
    rm -rf "$folder.partial"
    echo "fmi-sim for $tuple: built in $(( $(date +%s) - start ))s" >&2
}

cross() {
    local tuple=$1
    shift
    env RUSTC_BOOTSTRAP=1 RUSTC="$DEBIAN_RUSTC" \
        CARGO_TARGET_X86_64_PC_WINDOWS_GNU_LINKER=x86_64-w64-mingw32-gcc \
        CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc \
        BINDGEN_EXTRA_CLANG_ARGS_x86_64_pc_windows_gnu="-I$CLANG_INCLUDE" \
        BINDGEN_EXTRA_CLANG_ARGS_aarch64_unknown_linux_gnu="--sysroot=/usr/aarch64-linux-gnu -I$CLANG_INCLUDE" \
        "$DEBIAN_CARGO" "$@" --target "$tuple" -Zbuild-std=std,panic_unwind
}
key=$( {
    echo "fmi-sim $FMI_SIM_VERSION"
    cargo --version; rustc -vV
    "$DEBIAN_CARGO" --version; "$DEBIAN_RUSTC" -vV
    "${CC:-cc}" --version | sed -n 1p
    x86_64-w64-mingw32-gcc --version | sed -n 1p
    aarch64-linux-gnu-gcc --version | sed -n 1p
    echo "$CLANG_INCLUDE"
    declare -f build cross
} | sha256sum | cut -c1-16)
ROOT=$CACHE/fmi-sim/$FMI_SIM_VERSION-$key

start=$(date +%s)
build x86_64-linux fmi-sim cargo &
native=$!
build x86_64-windows fmi-sim.exe cross x86_64-pc-windows-gnu &
windows=$!
build aarch64-linux fmi-sim cross aarch64-unknown-linux-gnu &
arm=$!
failed=()
wait $native || failed+=(x86_64-linux)
wait $windows || failed+=(x86_64-windows)
wait $arm || failed+=(aarch64-linux)
if [[ ${#failed[@]} -gt 0 ]]; then
    echo "error: fmi-sim $FMI_SIM_VERSION did not build for ${failed[*]} (the messages above say why)" >&2
    exit 1
fi
echo "fmi-sim $FMI_SIM_VERSION for three platforms: $(( $(date +%s) - start ))s" >&2

for tuple in x86_64-linux x86_64-windows aarch64-linux; do
    ls "$ROOT/$tuple"/fmi-sim*
done
