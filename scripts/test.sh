#!/usr/bin/env bash
# The whole test suite, from nothing: system packages the build needs, the Python virtualenv, the release build,
# the packed FMUs in target/fmu/, every Rust test, and the fmpy tests. Safe to re-run: each step only does what is
# not done yet (a re-run rebuilds nothing that is up to date and reuses .venv).
#
#   bash scripts/test.sh                  everything
#   bash scripts/test.sh -k plant         extra arguments go to pytest
#   SEGWAY_PLATFORMS=host bash scripts/test.sh   the host platform only: no cross builds, no platform tests
#                                                (the hosted CI runners, which test their own platform natively)
#
# Every platform: scripts/platforms.sh builds the Windows, Linux ARM and macOS binaries (cached outside the clone,
# in ${XDG_CACHE_HOME:-~/.cache}/segway-fmu) and packs them all; tests/python/test_platforms.py runs the Windows
# binary under wine and the ARM one under qemu-user, and checks the macOS ones by structure; scripts/fmi-sim.sh
# builds fmi-sim (a master from crates.io) for the same three platforms, and tests/python/test_fmi_sim.py runs
# every archive through it on each.
#
# Exit status: that of the first step that fails. The fmpy suite fails too when pytest collects no test (5), or
# when a full run (no extra arguments) passes fewer tests than the floor kept in tests/python/MIN_TESTS (1): the
# accuracy figures of docs/accuracy.md rest on that suite, so it must not be able to vanish quietly.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
ROOT=$PWD
VENV=$ROOT/.venv
REQUIREMENTS=tests/python/requirements.txt
LOG_DIR=$ROOT/target/test-logs

suite_start=$(date +%s)
section_name=""
section_start=0

now() { date +%s; }

end_section() {
    if [[ -n $section_name ]]; then
        printf '==> %s: done in %ss\n' "$section_name" "$(( $(now) - section_start ))"
    fi
    section_name=""
}

section() {
    end_section
    section_name=$1
    section_start=$(now)
    printf '\n==> %s\n' "$section_name"
}

on_exit() {
    local status=$?
    if [[ $status -ne 0 && -n $section_name ]]; then
        printf '\n==> FAILED in section "%s" (exit status %s) after %ss\n' \
            "$section_name" "$status" "$(( $(now) - suite_start ))" >&2
    fi
}
trap on_exit EXIT

# --- system packages --------------------------------------------------------------------------------------------

source scripts/prerequisites.sh
section "system packages"
# libclang for bindgen (the `fmi` crate, a native FMI master of the tests, runs it at build time) and a C compiler
# that links; the libraries Qt loads (fmpy's GUI, PySide6, in the fmpy tests); a Python with venv and pip is checked
# (and installed) when .venv has to be made. Headless Chromium loads the study report in its test: Debian's, where
# packages come from apt (the hosted macOS and Windows runners have Google Chrome, which the test takes).
require libclang c-compiler qt-runtime
if command -v apt-get >/dev/null; then
    require chromium
fi
PLATFORMS=${SEGWAY_PLATFORMS:-all}
if [[ $PLATFORMS != host ]]; then
    # The cross toolchains (scripts/platforms.sh checks its own again), and what runs the binaries they make.
    require rust-cross mingw-w64 aarch64-gcc llvm-tools wine qemu-aarch64
fi

# --- Python virtualenv ------------------------------------------------------------------------------------------

section "python virtualenv (.venv, $REQUIREMENTS, the study tool python/)"
ensure_venv "$VENV" test "$REQUIREMENTS" python/requirements.txt
"$VENV/bin/python" -c 'import fmpy, numpy, scipy, pytest; print("fmpy", fmpy.__version__, "| numpy", numpy.__version__, "| scipy", scipy.__version__, "| pytest", pytest.__version__)'

# --- Rust -------------------------------------------------------------------------------------------------------

mkdir -p "$LOG_DIR"
: >"$LOG_DIR/cargo-test.log"

section "cargo build --release"
cargo build --release

if [[ $PLATFORMS != host ]]; then
    section "every platform's binary (scripts/platforms.sh; cached in ${XDG_CACHE_HOME:-~/.cache}/segway-fmu)"
    bash scripts/platforms.sh
    section "fmi-sim 0.7.0 for x86_64 Linux, Windows and Linux ARM (scripts/fmi-sim.sh; cached beside them)"
    bash scripts/fmi-sim.sh
fi

if [[ $PLATFORMS != host ]]; then
    # The release bundle of these sources, which tests/python/test_bundle.py unpacks and runs as a user would
    # (local: the work tree may be dirty while it is tested).
    section "the release bundle (scripts/release.sh --local)"
    bash scripts/release.sh --local --out target/release-bundle
fi

section "pack the FMUs (cargo run --release)"
cargo run --release --quiet
ls -l target/fmu/*.fmu

section "cargo test --release"
# The fuzzers' floors (tests/fuzz.rs, tests/fmi3_fuzz.rs) hold from their default case counts on (1500 and 600),
# so the test command never runs them with fewer; cargo's passed count over every test binary must not drop
# below the floor kept in tests/MIN_RUST_TESTS (raise it when tests are added; lower it only with the reason).
if [[ -n ${SEGWAY_FUZZ_CASES:-} ]] && ! [[ $SEGWAY_FUZZ_CASES =~ ^[0-9]+$ && $SEGWAY_FUZZ_CASES -ge 1500 ]]; then
    echo "FAILED: SEGWAY_FUZZ_CASES=$SEGWAY_FUZZ_CASES is below the fuzzers' default of 1500 (unset it, or raise it)" >&2
    exit 2
fi
cargo test --release 2>&1 | tee "$LOG_DIR/cargo-test.log"
rust_floor=$(grep -v '^#' tests/MIN_RUST_TESTS | tr -d '[:space:]')
rust_count=$(grep -Eo 'test result: ok\. [0-9]+ passed' "$LOG_DIR/cargo-test.log" | awk '{p += $4} END {print p + 0}')
if [[ $rust_count -lt $rust_floor ]]; then
    echo "FAILED: cargo test passed $rust_count tests, fewer than the floor of $rust_floor in tests/MIN_RUST_TESTS" >&2
    exit 1
fi
echo "cargo test passed $rust_count tests (floor: $rust_floor, tests/MIN_RUST_TESTS)"

# --- fmpy -------------------------------------------------------------------------------------------------------

section "pytest tests/python (fmpy)"
pytest_status=0
"$VENV/bin/python" -m pytest tests/python -q -rs -p no:cacheprovider "$@" 2>&1 | tee "$LOG_DIR/pytest.log" \
    || pytest_status=$?
# A count from pytest's last line ("N passed, N skipped, N xfailed in 1.2s"), 0 when it is not there.
pytest_count() { tail -n 1 "$LOG_DIR/pytest.log" | grep -Eo "[0-9]+ $1" | grep -Eo '[0-9]+' || echo 0; }
if [[ $pytest_status -eq 5 ]]; then
    echo "FAILED: pytest collected no test in tests/python" >&2
    exit 5
elif [[ $pytest_status -ne 0 ]]; then
    exit "$pytest_status"
fi
if [[ $# -eq 0 ]]; then
    # Only a full run is held to the floor: `-k plant` selects fewer on purpose. Host mode's floor leaves out the
    # tests it skips, counted from pytest's own summary of skip reasons (tests/python/floor.py).
    "$VENV/bin/python" tests/python/floor.py "$LOG_DIR/pytest.log" tests/python/MIN_TESTS
fi
end_section
section "benchmarks, quick mode (scripts/bench.sh --quick: the benchmark cannot rot; no timing is asserted)"; bash scripts/bench.sh --quick; end_section

# --- summary ----------------------------------------------------------------------------------------------------

# Counts from the runners' own summary lines: cargo's "test result: ok. N passed; N failed; N ignored" per test
# binary, and pytest's last line ("N passed, N skipped, N xfailed in 1.2s").
read -r rust_passed rust_failed rust_ignored < <(
    grep -Eo 'test result: [a-zA-Z]+\. [0-9]+ passed; [0-9]+ failed; [0-9]+ ignored' "$LOG_DIR/cargo-test.log" \
        | awk '{p += $4; f += $6; i += $8} END {print p + 0, f + 0, i + 0}'
)
py_passed=$(pytest_count passed)
py_skipped=$(( $(pytest_count skipped) + $(pytest_count xfailed) ))

printf '\nrust: %s passed, %s failed, %s ignored | pytest: %s passed, %s skipped or xfailed | %ss in all\n' \
    "$rust_passed" "$rust_failed" "$rust_ignored" "$py_passed" "$py_skipped" "$(( $(now) - suite_start ))"
printf 'total: %s passed, %s failed, %s skipped\n' \
    "$(( rust_passed + py_passed ))" "$rust_failed" "$(( rust_ignored + py_skipped ))"
