#!/usr/bin/env bash
# Coverage-guided fuzzing (cargo fuzz: libFuzzer with AddressSanitizer, on the nightly toolchain) of every parser
# that takes bytes from outside: the state deserializer through the C exports (`deserialize`), the
# resource-location URI (`uri`) and call sequences through the C exports (`calls`). The targets are one line each
# over the harness in tests/harness; their corpus is fuzz/corpus/<target>/ (committed).
#
#   bash scripts/fuzz.sh [SECONDS] [TARGET...]   run each target (all three by default) for SECONDS (default 60),
#                                               one after another, one fuzzing process at a time; prints the
#                                               executions, coverage and findings of each, and the totals
#   bash scripts/fuzz.sh --replay               replay the committed corpus through the same harness on stable Rust
#                                               (cargo test --release --test fuzz_corpus: part of the test command)
#   bash scripts/fuzz.sh --seeds                write the seed corpus again (real serialized states, URIs, calls);
#                                               a campaign does this first
#   bash scripts/fuzz.sh --cmin [TARGET...]     minimize the corpus of each target (after a long campaign)
#
# A finding (a crash, a panic, a sanitizer report, a leak, a timeout) is saved under fuzz/artifacts/<target>/ and
# makes the script exit non-zero. Logs are kept in target/fuzz-logs/.
set -euo pipefail
cd "$(dirname "$0")/.."

all_targets=(deserialize uri calls)

artifacts() {
    local files=()
    shopt -s nullglob
    files=(fuzz/artifacts/"$1"/*)
    shopt -u nullglob
    echo "${#files[@]}"
}

need_cargo_fuzz() {
    if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
        echo "== installing cargo-fuzz (cargo install cargo-fuzz)"
        cargo install cargo-fuzz
    fi
}

case "${1:-}" in
--replay)
    exec cargo test --release --test fuzz_corpus
    ;;
--seeds)
    mkdir -p fuzz/corpus/deserialize fuzz/corpus/uri fuzz/corpus/calls
    exec cargo test --release --test fuzz_corpus -- --ignored write_seeds
    ;;
--cmin)
    shift
    need_cargo_fuzz
    for t in "${@:-${all_targets[@]}}"; do
        (cd fuzz && cargo +nightly fuzz cmin "$t")
    done
    exit 0
    ;;
esac

seconds="${1:-60}"
[[ "$seconds" =~ ^[0-9]+$ && "$seconds" -gt 0 ]] || { echo "SECONDS must be a positive whole number, not '$seconds'" >&2; exit 2; }
shift || true
targets=("${@:-${all_targets[@]}}")
for t in "${targets[@]}"; do
    [[ " ${all_targets[*]} " == *" $t "* ]] || { echo "unknown target '$t' (the targets: ${all_targets[*]})" >&2; exit 2; }
done
need_cargo_fuzz
mkdir -p target/fuzz-logs fuzz/corpus/deserialize fuzz/corpus/uri fuzz/corpus/calls
# Seeds of this build: a change of a model's description changes its GUID, and older states are refused.
cargo test --release --test fuzz_corpus -- --ignored write_seeds >target/fuzz-logs/seeds.log 2>&1 \
    || { tail -30 target/fuzz-logs/seeds.log >&2; exit 1; }
(cd fuzz && cargo +nightly fuzz build >"../target/fuzz-logs/build.log" 2>&1) || { tail -30 target/fuzz-logs/build.log >&2; exit 1; }

total_execs=0
failed=0
printf '%-12s %10s %8s %14s %8s %9s %9s\n' target seconds cov features corpus executions findings
for t in "${targets[@]}"; do
    log="target/fuzz-logs/$t.log"
    mkdir -p "fuzz/corpus/$t"
    before=$(artifacts "$t")
    start=$(date +%s)
    rc=0
    # A unit slower than 30 s is a finding: the FMUs bound the work of every call (the stepper gives up after
    # 2000 substeps, a discarded step is retried in at most 64 pieces), and the slowest bounded sequences take a
    # few seconds under AddressSanitizer.
    (cd fuzz && cargo +nightly fuzz run "$t" -- -max_total_time="$seconds" -timeout=30 -print_final_stats=1) >"$log" 2>&1 || rc=$?
    elapsed=$(( $(date +%s) - start ))
    execs=$(sed -n 's/^stat::number_of_executed_units: *\([0-9]*\).*/\1/p' "$log" | tail -1)
    last=$(grep -E '^#[0-9]+' "$log" | tail -1 || true)
    cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
    ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
    corp=$(sed -n 's/.* corp: \([0-9]*\).*/\1/p' <<<"$last")
    after=$(artifacts "$t")
    findings=$(( after - before ))
    if [[ $rc -ne 0 || $findings -ne 0 ]] || grep -q 'ERROR: AddressSanitizer\|ERROR: LeakSanitizer\|panicked at' "$log"; then
        failed=1
        findings=$(( findings > 0 ? findings : 1 ))
    fi
    total_execs=$(( total_execs + ${execs:-0} ))
    printf '%-12s %10s %8s %14s %8s %9s %9s\n' "$t" "$elapsed" "${cov:-?}" "${ft:-?}" "${corp:-?}" "${execs:-0}" "$findings"
done
echo "total executions: $total_execs"
if [[ $failed -ne 0 ]]; then
    echo "FINDINGS: see fuzz/artifacts/ and target/fuzz-logs/" >&2
    exit 1
fi
echo "no crash, no sanitizer report, no finding"
