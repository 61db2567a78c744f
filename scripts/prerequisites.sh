# Sourced by the project's scripts: the system prerequisites they need, each checked by doing what its consumer
# does (not by looking for a file that merely resembles it), and installed from Debian's packages when missing.
#
#   require libclang c-compiler python-venv valgrind    check each, install what is missing, check again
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

# --- installing -------------------------------------------------------------------------------------------------

# The Debian packages that provide each prerequisite.
packages_for() {
    case $1 in
        libclang) echo libclang-dev ;;
        c-compiler) echo gcc libc6-dev ;;
        python-venv) echo python3 python3-venv python3-pip ;;
        valgrind) echo valgrind ;;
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
