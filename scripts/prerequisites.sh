# Sourced by the project's scripts: the system prerequisites they need, each checked by doing what its consumer
# does (not by looking for a file that merely resembles it), and installed from Debian's packages when missing.
#
#   require libclang c-compiler python-venv valgrind    check each, install what is missing, check again
#
# chromium (headless) loads the study report in its test.
#
# The cross toolchains of scripts/platforms.sh and the platform tests: rust-cross (Debian's rustc and cargo with
# their standard library's source, which -Zbuild-std compiles for each target), mingw-w64 (the Windows linker),
# aarch64-gcc (the Linux ARM linker and libc), wine (runs the Windows binaries), qemu-aarch64 (runs the ARM ones),
# llvm-tools (llvm-objdump, llvm-nm and llvm-lipo: the Mach-O checks and the universal darwin64 binary);
# qt-runtime (the system libraries Qt needs for fmpy's GUI in the tests). The
# macOS linker (zig, through cargo-zigbuild) comes from PyPI: `ensure_zig` puts it in a virtualenv of the cache.
#
# After `require python-venv`, $PYTHON names a Python whose `-m venv` gives a working pip.

# --- the checks -------------------------------------------------------------------------------------------------

# The files clang-sys would load, one per line. clang-sys (bindgen's libclang loader; the `fmi` crate's build runs
# bindgen) looks for libclang.so, libclang-*.so, libclang.so.* and libclang-*.so.*, leaving out every name with
# "-cpp." in it (libclang-cpp is the C++ library, which Debian installs on its own), and keeps 64-bit ELF files
# only. It searches LIBCLANG_PATH alone when that is set; otherwise `llvm-config --prefix`'s bin/lib/lib64,
# LD_LIBRARY_PATH, LIBRARY_PATH, then the directory patterns below (its DIRECTORIES_LINUX).
libclang_candidates() {
    local directories=() directory file prefix
    if [[ -n ${LIBCLANG_PATH:-} ]]; then
        if [[ -f $LIBCLANG_PATH ]]; then
            directories=("$(dirname "$LIBCLANG_PATH")")
        else
            directories=("$LIBCLANG_PATH")
        fi
    else
        if command -v llvm-config >/dev/null && prefix=$(llvm-config --prefix 2>/dev/null); then
            directories+=("$prefix/bin" "$prefix/lib" "$prefix/lib64")
        fi
        local IFS=:
        # shellcheck disable=SC2206 # split on ':' on purpose
        directories+=(${LD_LIBRARY_PATH:-} ${LIBRARY_PATH:-})
        unset IFS
        local nullglob_was_set=0
        shopt -q nullglob && nullglob_was_set=1
        shopt -s nullglob
        directories+=(/usr/local/llvm*/lib* /usr/local/lib*/*/* /usr/local/lib*/* /usr/local/lib* /usr/lib*/*/* /usr/lib*/* /usr/lib*)
        [[ $nullglob_was_set -eq 1 ]] || shopt -u nullglob
    fi
    for directory in "${directories[@]}"; do
        [[ -d $directory ]] || continue
        for file in "$directory"/libclang.so "$directory"/libclang-*.so "$directory"/libclang.so.* "$directory"/libclang-*.so.*; do
            [[ $(basename "$file") == *-cpp.* ]] && continue
            [[ -f $file ]] || continue
            # ELF magic and class 2 (64-bit), as clang-sys's validate_library reads them.
            [[ $(head -c 5 "$file" 2>/dev/null | od -An -tx1 | tr -d ' \n') == 7f454c4602 ]] || continue
            echo "$file"
        done
    done
}

# libclang as clang-sys finds it, and one that loads and has the C API bindgen calls.
check_libclang() {
    local file
    while IFS= read -r file; do
        if ! command -v python3 >/dev/null; then
            echo "libclang: $file (not loaded to check it: no python3)"
            return 0
        fi
        if python3 -c 'import ctypes, sys; ctypes.CDLL(sys.argv[1]).clang_createIndex' "$file" 2>/dev/null; then
            echo "libclang: $file"
            return 0
        fi
    done < <(libclang_candidates)
    return 1
}

# A C compiler that compiles and links a program that runs: what the `cc` crate (${CC:-cc}) and rustc's linker do.
check_c_compiler() {
    local work status=1
    work=$(mktemp -d)
    printf '#include <stdio.h>\nint main(void) { return puts("ok") < 0; }\n' >"$work/probe.c"
    if "${CC:-cc}" "$work/probe.c" -o "$work/probe" 2>/dev/null && [[ $("$work/probe") == ok ]]; then
        echo "C compiler: $(command -v "${CC:-cc}")"
        status=0
    fi
    rm -rf "$work"
    return $status
}

# A Python whose `-m venv` makes a virtualenv with a working pip, as the scripts make .venv. Sets $PYTHON.
check_python_venv() {
    local python work
    for python in python3 /usr/bin/python3; do
        command -v "$python" >/dev/null || continue
        work=$(mktemp -d)
        if "$python" -m venv "$work/venv" >/dev/null 2>&1 && "$work/venv/bin/python" -m pip --version >/dev/null 2>&1; then
            rm -rf "$work"
            PYTHON=$(command -v "$python")
            echo "python with venv and pip: $PYTHON ($("$PYTHON" --version 2>&1))"
            return 0
        fi
        rm -rf "$work"
    done
    return 1
}

# valgrind that runs a program under memcheck and callgrind, as scripts/valgrind.sh and the benchmark run it.
check_valgrind() {
    command -v valgrind >/dev/null || return 1
    valgrind -q --error-exitcode=1 true 2>/dev/null || return 1
    valgrind -q --tool=callgrind --callgrind-out-file=/dev/null true 2>/dev/null || return 1
    echo "valgrind: $(valgrind --version)"
}

# Headless Chromium that renders a page and saves its screenshot, as the study report's test loads report.html.
check_chromium() {
    local work status=1
    command -v chromium >/dev/null || return 1
    work=$(mktemp -d)
    echo '<html><body style="background:#f00"></body></html>' >"$work/page.html"
    if timeout 60 chromium --headless --no-sandbox --disable-gpu --no-first-run --disable-background-networking \
        --disable-component-update --disable-sync --user-data-dir="$work/profile" --window-size=64,64 \
        --screenshot="$work/page.png" "file://$work/page.html" >/dev/null 2>&1 && [[ -s $work/page.png ]]; then
        status=0
    fi
    rm -rf "$work"
    [[ $status -eq 0 ]] && echo "chromium: $(command -v chromium) ($(chromium --version 2>/dev/null))"
    return $status
}

# The shared libraries that Qt (PySide6's wheels, for fmpy's GUI under the tests) loads on its offscreen platform
# and in QtWebEngine, which the wheels do not bundle: each must resolve as the dynamic loader would find it.
QT_RUNTIME_LIBRARIES=(libEGL.so.1 libGL.so.1 libOpenGL.so.0 libfontconfig.so.1 libfreetype.so.6 libxkbcommon.so.0
    libxkbfile.so.1 libnss3.so libnssutil3.so libsmime3.so libnspr4.so libasound.so.2 libgbm.so.1 libdrm.so.2
    libX11.so.6 libxcb.so.1 libXcomposite.so.1 libXdamage.so.1 libXrandr.so.2 libXtst.so.6 libxshmfence.so.1
    libglib-2.0.so.0 libdbus-1.so.3)
check_qt_runtime() {
    local library found
    found=$(ldconfig -p 2>/dev/null | awk '{print $1}') || return 1
    for library in "${QT_RUNTIME_LIBRARIES[@]}"; do
        grep -qxF "$library" <<<"$found" || return 1
    done
    echo "Qt's runtime libraries: all ${#QT_RUNTIME_LIBRARIES[@]} found"
}

# The cache the cross builds and fmi-sim's builds share, outside every clone: ${XDG_CACHE_HOME:-~/.cache}/segway-fmu
# (the packer's `segway-fmu cache-folder` reads the same variables).
SEGWAY_CACHE=${XDG_CACHE_HOME:-${HOME:+$HOME/.cache}}
SEGWAY_CACHE=${SEGWAY_CACHE:-/tmp}/segway-fmu

# Debian's rustc 1.96 and cargo (rustup's stable toolchain stays the default: these are called by their full
# path, for the cross builds only) with the standard library's source and its vendored crates, which
# `-Zbuild-std=std,panic_unwind` compiles for each target.
DEBIAN_RUSTC=/usr/bin/rustc
DEBIAN_CARGO=/usr/bin/cargo
check_rust_cross() {
    [[ -x $DEBIAN_RUSTC && -x $DEBIAN_CARGO ]] || return 1
    local sysroot targets
    sysroot=$("$DEBIAN_RUSTC" --print sysroot 2>/dev/null) || return 1
    [[ -f $sysroot/lib/rustlib/src/rust/library/Cargo.lock && -d $sysroot/lib/rustlib/src/rust/library/std ]] || return 1
    targets=$("$DEBIAN_RUSTC" --print target-list 2>/dev/null) || return 1
    local target
    for target in x86_64-pc-windows-gnu aarch64-unknown-linux-gnu x86_64-apple-darwin aarch64-apple-darwin; do
        grep -qx "$target" <<<"$targets" || return 1
    done
    echo "rust for cross builds: $("$DEBIAN_RUSTC" --version), $("$DEBIAN_CARGO" --version), std source in $sysroot/lib/rustlib/src"
}

# `probe_c_program CC OUT [FLAGS...]`: compile the probe program with CC into OUT, as the cross builds link.
probe_c_program() {
    local cc=$1 out=$2
    shift 2
    printf '#include <stdio.h>\nint main(void) { return puts("ok") < 0; }\n' >"$out.c"
    "$cc" "$out.c" -o "$out" "$@" 2>/dev/null
}

# The MinGW-w64 gcc that links Windows DLLs and programs (rustc's linker for x86_64-pc-windows-gnu).
check_mingw_w64() {
    local work status=1
    command -v x86_64-w64-mingw32-gcc >/dev/null || return 1
    work=$(mktemp -d)
    if probe_c_program x86_64-w64-mingw32-gcc "$work/probe.exe" && printf 'int f(void) { return 1; }\n' >"$work/f.c" \
        && x86_64-w64-mingw32-gcc -shared "$work/f.c" -o "$work/f.dll" 2>/dev/null; then
        echo "MinGW-w64: $(command -v x86_64-w64-mingw32-gcc)"
        status=0
    fi
    rm -rf "$work"
    return $status
}

# The aarch64 Linux gcc with its libc (rustc's linker for aarch64-unknown-linux-gnu, and the ARM probe's compiler).
check_aarch64_gcc() {
    local work status=1
    command -v aarch64-linux-gnu-gcc >/dev/null || return 1
    work=$(mktemp -d)
    if probe_c_program aarch64-linux-gnu-gcc "$work/probe" -ldl; then
        echo "aarch64 gcc: $(command -v aarch64-linux-gnu-gcc)"
        status=0
    fi
    rm -rf "$work"
    return $status
}

# wine's 64-bit loader, which runs a Windows program (the platform tests run theirs with it). Sets $WINE64.
check_wine() {
    local candidate
    for candidate in /usr/lib/wine/wine64 "$(command -v wine64 2>/dev/null)" "$(command -v wine 2>/dev/null)"; do
        [[ -n $candidate && -x $candidate ]] || continue
        if "$candidate" --version >/dev/null 2>&1; then
            WINE64=$candidate
            echo "wine: $WINE64 ($("$WINE64" --version))"
            return 0
        fi
    done
    return 1
}

# qemu-user's aarch64 emulator, which runs an aarch64 Linux program (with the ARM libc of aarch64-gcc).
check_qemu_aarch64() {
    local work status=1
    command -v qemu-aarch64 >/dev/null || return 1
    work=$(mktemp -d)
    if ! command -v aarch64-linux-gnu-gcc >/dev/null; then
        qemu-aarch64 -version >/dev/null 2>&1 && status=0
    elif probe_c_program aarch64-linux-gnu-gcc "$work/probe" \
        && [[ $(qemu-aarch64 -L /usr/aarch64-linux-gnu "$work/probe" 2>/dev/null) == ok ]]; then
        status=0
    fi
    rm -rf "$work"
    [[ $status -eq 0 ]] && echo "qemu-user: $(command -v qemu-aarch64) ($(qemu-aarch64 -version | sed -n 1p))"
    return $status
}

# LLVM's object tools: llvm-objdump and llvm-nm read Mach-O files (the macOS checks), llvm-lipo makes the
# universal darwin64 binary, llvm-objcopy strips the macOS libraries (as rustc's rust-objcopy). Sets $LLVM_LIPO.
check_llvm_tools() {
    local lipo
    command -v llvm-objdump >/dev/null && command -v llvm-nm >/dev/null && command -v llvm-objcopy >/dev/null || return 1
    # Read the whole help text first: `| grep -q` would close the pipe at the first match, and under the scripts'
    # pipefail llvm-objdump's SIGPIPE would then fail the check at random.
    [[ $(llvm-objdump --help 2>/dev/null) == *--macho* ]] || return 1
    for lipo in llvm-lipo llvm-lipo-{20,19,18,17,16,15,14}; do
        if command -v "$lipo" >/dev/null; then
            LLVM_LIPO=$(command -v "$lipo")
            echo "llvm tools: $(command -v llvm-objdump), $LLVM_LIPO"
            return 0
        fi
    done
    return 1
}

# --- installing -------------------------------------------------------------------------------------------------

# The Debian packages that provide each prerequisite.
packages_for() {
    case $1 in
        libclang) echo libclang-dev ;;
        c-compiler) echo gcc libc6-dev ;;
        python-venv) echo python3 python3-venv python3-pip ;;
        valgrind) echo valgrind ;;
        rust-cross) echo rustc-web cargo-web rust-web-src ;;
        mingw-w64) echo gcc-mingw-w64-x86-64 ;;
        aarch64-gcc) echo gcc-aarch64-linux-gnu libc6-dev-arm64-cross ;;
        wine) echo wine64 ;;
        qemu-aarch64) echo qemu-user ;;
        llvm-tools) echo llvm ;;
        chromium) echo chromium ;;
        qt-runtime) echo libegl1 libgl1 libopengl0 libfontconfig1 libfreetype6 libxkbcommon0 libxkbfile1 libnss3 \
            libnspr4 libasound2 libgbm1 libdrm2 libx11-6 libxcb1 libxcomposite1 libxdamage1 libxrandr2 libxtst6 \
            libxshmfence1 libglib2.0-0 libdbus-1-3 ;;
        *) echo "unknown prerequisite $1" >&2; return 1 ;;
    esac
}

# `apt_install PACKAGE...`: install Debian packages as every script here does (as root, non-interactive, quietly),
# or say why it cannot.
apt_install() {
    echo "installing Debian packages: $*"
    if [[ $(id -u) -ne 0 ]]; then
        echo "error: installing them needs root (apt-get); install $* and re-run" >&2
        exit 1
    fi
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "$@" >/dev/null
}

# `require NAME...`: check each prerequisite, install the packages of those missing, and check them again: a
# package that installed but did not give what the check needs is an error here, not a puzzle later.
require() {
    local name missing=() packages=()
    for name in "$@"; do
        if ! "check_${name//-/_}"; then
            missing+=("$name")
            # shellcheck disable=SC2207 # package names have no spaces
            packages+=($(packages_for "$name"))
        fi
    done
    [[ ${#missing[@]} -eq 0 ]] && return 0
    echo "missing: ${missing[*]}"
    apt_install "${packages[@]}"
    for name in "${missing[@]}"; do
        if ! "check_${name//-/_}"; then
            echo "error: $name is still missing after installing $(packages_for "$name")" >&2
            exit 1
        fi
    done
}

# --- the project's virtualenv -----------------------------------------------------------------------------------

# `ensure_venv VENV NAME REQUIREMENTS...`: the virtualenv VENV with the pinned REQUIREMENTS files installed (pip -r
# each), made with a Python that has venv and pip when VENV is missing or broken, and installed into again only
# when those files changed since the last install under NAME (test, bench, study: each keeps its own stamp, so
# one script's install does not hide another's).
ensure_venv() {
    local venv=$1 name=$2
    shift 2
    local stamp=$venv/.requirements-$name.sha256 wanted file
    wanted=$(cat "$@" | sha256sum | cut -d' ' -f1)
    if [[ -x $venv/bin/python && -f $stamp && $(cat "$stamp") == "$wanted" ]] \
        && "$venv/bin/python" -m pip --version >/dev/null 2>&1; then
        echo "up to date: $venv ($*)"
        return 0
    fi
    if ! [[ -x $venv/bin/python ]] || ! "$venv/bin/python" -m pip --version >/dev/null 2>&1; then
        require python-venv
        rm -rf "$venv"
        "$PYTHON" -m venv "$venv"
    fi
    for file in "$@"; do
        "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$file"
    done
    echo "$wanted" >"$stamp"
    echo "installed into $venv: $*"
}

# --- the macOS linker ---------------------------------------------------------------------------------------------

# `ensure_zig VENV`: zig and cargo-zigbuild (pinned in scripts/zig-requirements.txt) in the virtualenv VENV, which
# the cross builds put first on their PATH. No Apple SDK is needed: zig links against its own stubs of libSystem.
ensure_zig() {
    local venv=$1
    ensure_venv "$venv" zig scripts/zig-requirements.txt
    if ! "$venv/bin/python" -m ziglang version >/dev/null 2>&1 || ! [[ -x $venv/bin/cargo-zigbuild ]]; then
        echo "error: zig or cargo-zigbuild does not run from $venv (pip install -r scripts/zig-requirements.txt)" >&2
        exit 1
    fi
    echo "zig $("$venv/bin/python" -m ziglang version), $("$venv/bin/cargo-zigbuild" --version 2>/dev/null | sed -n 1p) in $venv"
}
