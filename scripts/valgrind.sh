#!/usr/bin/env bash
# The C-ABI test binaries under valgrind's memcheck: every leak ("definitely" or "indirectly lost") and every
# invalid read, write or free fails the run. Not part of scripts/test.sh: under memcheck the binaries run 10 to
# 50 times slower (about a minute in all with the defaults below).
#
#   bash scripts/valgrind.sh                 c_abi, capabilities, call_matrix, conformance, concurrency, fuzz (300 sequences),
#                                            model_exchange, fmi3_call_matrix, fmi3_fuzz (300 sequences)
#   bash scripts/valgrind.sh fuzz            only the named test binaries
#   SEGWAY_FUZZ_CASES=2000 bash scripts/valgrind.sh fuzz
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."

source scripts/prerequisites.sh
# cargo builds the test binaries with the dev-dependencies: libclang for bindgen (the `fmi` crate) and a linker.
require libclang c-compiler valgrind

binaries=("$@")
if [[ ${#binaries[@]} -eq 0 ]]; then
    binaries=(c_abi capabilities call_matrix conformance concurrency fuzz model_exchange fmi3_call_matrix fmi3_fuzz)
fi
export SEGWAY_FUZZ_CASES=${SEGWAY_FUZZ_CASES:-300}

# Build the test binaries; cargo names each one's path on its "Executable tests/NAME.rs (PATH)" line.
args=()
for name in "${binaries[@]}"; do
    args+=(--test "$name")
done
mapfile -t paths < <(
    cargo test --release --no-run "${args[@]}" 2>&1 | sed -n 's/^ *Executable tests\/.*(\(.*\))$/\1/p'
)
if [[ ${#paths[@]} -ne ${#binaries[@]} ]]; then
    echo "error: expected ${#binaries[@]} test binaries, cargo built ${#paths[@]}" >&2
    exit 1
fi

failed=0
for path in "${paths[@]}"; do
    name=$(basename "$path")
    log=target/valgrind-${name%%-*}.log
    printf '==> valgrind %s\n' "$name"
    # One test thread: memcheck serializes threads anyway, and the log reads in order.
    if valgrind --leak-check=full --show-leak-kinds=definite,indirect --errors-for-leak-kinds=definite,indirect \
        --error-exitcode=1 --log-file="$log" "$path" --test-threads=1 -q; then
        grep -E "ERROR SUMMARY|definitely lost|indirectly lost|All heap blocks" "$log" | sed 's/^==[0-9]*== /    /'
    else
        failed=1
        echo "    FAILED: see $log" >&2
        grep -E "ERROR SUMMARY|definitely lost|indirectly lost|Invalid" "$log" | head -20 | sed 's/^==[0-9]*== /    /' >&2
    fi
done
exit $failed
