#!/usr/bin/env bash
# Studies at scale of the Segway FMU's closed loop (parameter grids, Monte Carlo) on Dask:
#
#   bash scripts/study.sh grid theta_i=0:0.61:36 t_hold=1:6:11 --out out/tilt-hold
#   bash scripts/study.sh montecarlo --samples 1000 --out out/rider
#   bash scripts/study.sh status out/rider            # complete, or how much is written (--resume finishes it)
#   bash scripts/study.sh grid --help
#
# runs `python -m segway_study ARGS` in the project's virtualenv (.venv at the repository root, the one
# scripts/test.sh uses), first creating it and installing the study tool (python/requirements.txt: the package
# and its pinned requirements) when they are missing or their pins changed, and packing the FMUs into target/fmu/
# when Segway.fmu or the native engine's program (target/release/segway-fmu, which packs them) is not there. Its
# own messages go to stderr.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
VENV=$PWD/.venv

source scripts/prerequisites.sh
ensure_venv "$VENV" study python/requirements.txt >&2
if ! [[ -f target/fmu/Segway.fmu && -x target/release/segway-fmu ]]; then
    echo "study.sh: packing the FMUs (cargo run --release -- pack)" >&2
    cargo run --release --quiet -- pack >&2
fi
exec "$VENV/bin/python" -m segway_study "$@"
