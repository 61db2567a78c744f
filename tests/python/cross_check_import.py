"""fmpy's import of the FMI cross-check FMUs that the main command writes to target/fmu/cross-check/fmus/: each
FMU simulated with fmpy.simulate_fmu from its <model>_ref.opt (start and stop time, StepSize as the output
interval, RelTol) and <model>_in.csv, the result written where the cross-check rules put an importing tool's
results (results/<FMI version>/<interface>/<platform>/fmpy/<fmpy version>/<exporting tool>/<its version>/<model>/:
<model>_out.csv, ReadMe.txt, and `passed` when fmpy's cross-check validator accepts the result against the
reference, `failed` with the reason otherwise).

    python tests/python/cross_check_import.py target/fmu/cross-check

The test suite runs it (tests/python/test_cross_check.py) and then validates the whole tree with fmpy's own
vendor-repository validator.
"""

from __future__ import annotations

import sys
from pathlib import Path

import fmpy
import numpy as np
from fmpy import simulate_fmu
from fmpy.cross_check import validate_result
from fmpy.cross_check.validate_vendor_repo import read_csv
from fmpy.util import read_ref_opt_file

INTERFACES = {"cs": "CoSimulation", "me": "ModelExchange"}
COMMAND = "python tests/python/cross_check_import.py target/fmu/cross-check"


def model_folders(root: Path, platform: str | None = None) -> list[Path]:
    """Every FMU folder of the tree: fmus/<FMI version>/<interface>/<platform>/<tool>/<version>/<model>; only
    those of `platform` when it is given."""
    return sorted(p for p in (root / "fmus").glob("*/*/*/*/*/*")
                  if (p / f"{p.name}.fmu").is_file() and platform in (None, p.parts[-4]))


def write_csv(path: Path, result: np.ndarray) -> None:
    """The result as the cross-check rules read a CSV: a header of names, then numbers (Booleans as 0 and 1),
    every real with the digits that read back as the same double."""
    names = result.dtype.names
    lines = [",".join(f'"{n}"' for n in names)]
    for row in result:
        lines.append(",".join(repr(float(row[n])) for n in names))
    path.write_text("\n".join(lines) + "\n")


def import_one(folder: Path, root: Path) -> tuple[Path, str | None]:
    """Simulate the FMU of `folder` with fmpy and write its result folder; returns it and the validator's
    objection (None when the result passed)."""
    fmi_version, interface, platform, tool, tool_version, model = folder.parts[-6:]
    options = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    reference = read_csv(str(folder / f"{model}_ref.csv"))
    inputs = folder / f"{model}_in.csv"
    result = simulate_fmu(str(folder / f"{model}.fmu"), fmi_type=INTERFACES[interface],
                          start_time=options["StartTime"], stop_time=options["StopTime"],
                          output_interval=options["StepSize"], relative_tolerance=options["RelTol"],
                          input=read_csv(str(inputs)) if inputs.is_file() else None,
                          output=list(reference.dtype.names[1:]))
    out = root / "results" / fmi_version / interface / platform / "fmpy" / fmpy.__version__ / tool / tool_version / model
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("passed", "failed"):
        (out / stale).unlink(missing_ok=True)
    write_csv(out / f"{model}_out.csv", result)
    problem = validate_result(result=read_csv(str(out / f"{model}_out.csv")), reference=reference,
                              t_start=options["StartTime"], t_stop=options["StopTime"])
    if problem is None:
        (out / "passed").write_text("")
    else:
        (out / "failed").write_text(problem + "\n")
    (out / "ReadMe.txt").write_text(
        f"{model} ({INTERFACES[interface]}) simulated with fmpy {fmpy.__version__} (fmpy.simulate_fmu, "
        f"output_interval = StepSize, relative_tolerance = RelTol, the inputs of {model}_in.csv where there are "
        f"any), on Python {sys.version.split()[0]}, with the command\n\n    {COMMAND}\n\nrun from the "
        "repository of segway-fmu after `cargo run --release` has written the FMUs' folders.\n")
    return out, problem


def import_all(root: Path) -> list[tuple[Path, str | None]]:
    """Import the FMUs of this machine's platform (fmpy.platform): an importer reports results for the platform
    it ran on, so the folders of the other platforms wait for a tool there."""
    folders = model_folders(root, fmpy.platform)
    if not folders:
        raise SystemExit(f"no cross-check FMU under {root / 'fmus'}: run `cargo run --release` first")
    return [import_one(folder, root) for folder in folders]


if __name__ == "__main__":
    if len(sys.argv) != 2:
        raise SystemExit(f"usage: {sys.argv[0]} CROSS_CHECK_DIR (e.g. target/fmu/cross-check)")
    for folder, problem in import_all(Path(sys.argv[1])):
        print(f"{'passed' if problem is None else 'FAILED: ' + problem}: {folder}")
