#!/usr/bin/env bash
# The benchmark suite, one command: `cargo bench --bench segway` (the native cost of a step against the no-FMI
# limit and against plain C built here with the machine's cc, work against precision, many instances), the fmpy
# comparison of SegwayPlant with the same plant written
# in Python (pythonfmu, built here), and the report with its plots.
#
#   bash scripts/bench.sh           the full run (several minutes) of the committed sources: writes
#                                   docs/dev/benchmark-report.md, with its plots and the raw figures (rust.json,
#                                   fmpy.json) in benches/results/, all committed so that later changes can be
#                                   judged against them (git diff of the report shows what changed)
#   bash scripts/bench.sh --quick   the same code paths with tiny counts (seconds once built), into
#                                   target/bench/quick/; the test suite runs it once so that the benchmark cannot rot
#
# Timings are never asserted; the run fails only if a benchmark cannot run or its two paths disagree.
# Uses the test suite's virtualenv (.venv; made here if missing) with benches/python/requirements.txt added.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
ROOT=$PWD
VENV=$ROOT/.venv
REQUIREMENTS=benches/python/requirements.txt

case "${1:-}" in
    --quick) mode=quick ;;
    "") mode=full ;;
    *)
        echo "usage: bash scripts/bench.sh [--quick]" >&2
        exit 2
        ;;
esac

# The report names the commit it measured: a full run measures committed sources only, so that the commit is
# what was measured (the quick run, a check that the benchmark still runs, measures whatever is there).
commit=$(git rev-parse --short HEAD 2>/dev/null || true)
if [[ $mode == full && -n $(git status --porcelain --untracked-files=no 2>/dev/null) ]]; then
    echo "bash scripts/bench.sh: the working tree has uncommitted changes; commit them first, so that the report's" >&2
    echo "figures are those of commit $commit (git status lists them)" >&2
    exit 2
fi

if [[ $mode == quick ]]; then
    results=target/bench/quick
    report=$results/report.md
    plots=$results
    repeats=1
    quick_flag=(--quick)
else
    results=target/bench/full
    report=docs/dev/benchmark-report.md
    plots=benches/results
    repeats=5
    quick_flag=()
fi
mkdir -p "$results" "$plots"

echo "==> system packages"
source scripts/prerequisites.sh
# cargo bench builds the dev-dependencies too: libclang for bindgen (the `fmi` crate) and a C compiler to link.
require libclang c-compiler

echo "==> python virtualenv ($VENV, $REQUIREMENTS)"
ensure_venv "$VENV" bench "$REQUIREMENTS" tests/python/requirements.txt

echo "==> pack the FMUs (cargo run --release -- pack)"
cargo run --release --quiet -- pack

echo "==> the C programs the benchmark compares against (benches/c, cc -O2)"
c_dir=$results/c
mkdir -p "$c_dir"
for program in segway_rk4 controller_fmu; do
    cc -O2 -Wall -Wextra -Werror -shared -fPIC -o "$c_dir/lib$program.so" "benches/c/$program.c" -lm
done
command -v valgrind >/dev/null || echo "   (valgrind is not installed: the instruction counts are left out)"

echo "==> cargo bench --bench segway ($mode)"
cargo bench --quiet --bench segway -- "${quick_flag[@]}" --out "$results" --c-dir "$c_dir"

echo "==> the Python plant (pythonfmu build)"
"$VENV/bin/pythonfmu" build -f benches/python/python_segway_plant.py -d "$results" --no-external-tool >/dev/null

echo "==> fmpy: SegwayPlant against the pythonfmu plant"
"$VENV/bin/python" benches/python/fmpy_bench.py --rust-fmu target/fmu/SegwayPlant.fmu \
    --python-fmu "$results/PythonSegwayPlant.fmu" --rust-json "$results/rust.json" --repeats "$repeats" \
    --out "$results/fmpy.json"

echo "==> report"
if [[ $mode == full ]]; then
    cp "$results/rust.json" "$results/fmpy.json" "$plots/"
fi
"$VENV/bin/python" benches/python/report.py --results "$results" --report "$report" --plots "$plots" \
    --commit "$commit"
echo "benchmarks done: $report"
