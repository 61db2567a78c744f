"""Run inside the bundle test's clean virtualenv (tests/bundle/check_bundle.py): every archive of an unpacked
bundle validated by fmpy and simulated in both interfaces against the exporter's cross-check references and the
figures README.txt states; both SSP files under fmpy.ssp; after the wheel is installed, the archives from
segway_fmu.path() and the segway-study command. One line per check, PASS or FAIL.

    python simulate_bundle.py archives BUNDLE_FOLDER
    python simulate_bundle.py wheel BUNDLE_FOLDER
"""

from __future__ import annotations

import hashlib
import platform
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

import fmpy
import numpy as np
from fmpy.cross_check import validate_result
from fmpy.cross_check.validate_vendor_repo import read_csv as read_reference
from fmpy.util import read_csv, read_ref_opt_file
from fmpy.validation import validate_fmu

#: The continuous closed loop's x(20) (docs/model.md), which Segway.fmu's Co-Simulation gives to 2.1e-11.
X20 = 14.2773299408
MODELS = ("Segway", "SegwayController", "SegwayPlant")
INTERFACES = {"CoSimulation": "cs", "ModelExchange": "me"}


def check(name: str, test) -> None:
    try:
        detail = test()
        print(f"PASS {name}" + (f": {detail}" if detail else ""), flush=True)
    except Exception as e:  # a check's failure of any kind is reported, and the others still run
        print(f"FAIL {name}: {type(e).__name__}: {e}", flush=True)
        traceback.print_exc(file=sys.stdout)


def on_linux_arm() -> bool:
    return sys.platform.startswith("linux") and platform.machine().lower() in ("aarch64", "arm64")


def archives_of(tree: Path) -> list[tuple[int, Path]]:
    """(FMI version, archive) of every archive a master on this platform takes: FMI 3.0's in fmi3/; FMI 2.0's at
    the top level, or on Linux ARM those of a folder of FMI 2.0 archives for it when the bundle has one (FMI 2.0
    importers look in linux64 there, which the top-level archives give the x86_64 binary)."""
    fmi2 = sorted(tree.glob("*.fmu"))
    if on_linux_arm():
        arm = [p for p in sorted(tree.glob("*/*.fmu")) if p.parent.name not in ("fmi3",)]
        fmi2 = arm
        if not arm:
            print("SKIP FMI 2.0 on Linux ARM: this bundle has no FMI 2.0 archives for Linux ARM")
    return [(2, p) for p in fmi2] + [(3, p) for p in sorted(tree.glob("fmi3/*.fmu"))]


def reference_folder(tree: Path, model: str, interface: str) -> Path:
    """The cross-check folder of `model` in `interface` (the references are the exporter's, one per model and
    interface, alike in every platform's folder)."""
    folders = sorted((tree / "cross-check" / "fmus" / "2.0" / INTERFACES[interface]).glob(f"*/*/*/{model}"))
    if not folders:
        raise FileNotFoundError(f"no cross-check folder of {model} ({interface})")
    return folders[0]


def against_reference(tree: Path, fmu: Path, model: str, interface: str) -> str:
    folder = reference_folder(tree, model, interface)
    options = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    inputs = folder / f"{model}_in.csv"
    result = fmpy.simulate_fmu(
        str(fmu), fmi_type=interface, start_time=options["StartTime"], stop_time=options["StopTime"],
        output_interval=options["StepSize"], relative_tolerance=options["RelTol"],
        input=read_csv(str(inputs)) if inputs.is_file() else None)
    reference = read_reference(str(folder / f"{model}_ref.csv"))
    problem = validate_result(result=result, reference=reference, t_start=options["StartTime"],
                              t_stop=options["StopTime"])
    if problem:
        raise AssertionError(f"against {folder.name}_ref.csv: {problem}")
    end = ", ".join(f"{n}={result[n][-1]:.6g}" for n in reference.dtype.names[1:3])
    return f"within fmpy's cross-check bounds of the reference ({end} at t={result['time'][-1]:g})"


def segway_x20(fmu: str, interface: str) -> str:
    if interface == "CoSimulation":
        x20, bound = fmpy.simulate_fmu(fmu, stop_time=20.0, output=["x"])["x"][-1], 1e-9
    else:
        x20 = fmpy.simulate_fmu(fmu, fmi_type=interface, stop_time=20.0, relative_tolerance=1e-10,
                                output_interval=0.01, output=["x"])["x"][-1]
        bound = 1e-7  # README: 3.6e-9 at relative_tolerance 1e-10
    assert abs(x20 - X20) < bound, f"x(20) = {x20!r}, {abs(x20 - X20):.2e} from {X20} (bound {bound:g})"
    return f"x(20) = {x20:.10f} m, {abs(x20 - X20):.1e} from {X20}"


def plant_x25(tree: Path, fmu: Path) -> str:
    # README.txt: SegwayPlant with its cross-check inputs (held, released at 1.5 s) gives x(2.5) = 3.97815 m.
    folder = reference_folder(tree, "SegwayPlant", "CoSimulation")
    result = fmpy.simulate_fmu(str(fmu), stop_time=2.5, output_interval=0.01,
                               input=read_csv(str(folder / "SegwayPlant_in.csv")), output=["x"])
    x = result["x"][-1]
    assert abs(x - 3.97815) < 5e-6, f"x(2.5) = {x!r}, README.txt says 3.97815"
    return f"x(2.5) = {x:.6f} m"


def ssp(tree: Path, name: str) -> str:
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd

    path = tree / f"{name}.ssp"
    ssd = read_ssd(str(path))  # against the SSP 1.0 schema
    # simulate_ssp applies only the parameter set it is given: the one the system file binds.
    (binding,) = ssd.system.parameterBindings
    (parameters,) = binding.parameterValues
    end = simulate_ssp(str(path), stop_time=20.0, step_size=0.01, parameter_set=parameters)[-1]
    # README.txt: fmpy's SSP master passes values with a one-step delay: x(20) 5.7e-2 from the continuous loop
    # at 10 ms; the Segway comes to rest at the target its controller latched.
    assert end["Controller.mode"] == 2 and abs(end["Plant.x"] - end["Controller.x_target"]) < 0.01
    assert 0.052 < abs(end["Plant.x"] - X20) < 0.062, f"x(20) = {end['Plant.x']}, README.txt: 5.7e-2 from {X20}"
    return f"x(20) = {end['Plant.x']:.5f} m, {abs(end['Plant.x'] - X20):.1e} from {X20}"


def validated(fmu: Path) -> str:
    problems = validate_fmu(str(fmu))  # the description against the standard's schema, and fmpy's own rules
    assert not problems, "; ".join(problems)
    return "no problem"


def archives(tree: Path) -> None:
    every = archives_of(tree)
    for fmi, fmu in every:
        model = fmu.stem
        where = fmu.relative_to(tree).as_posix()
        check(f"fmpy validate {where}", lambda: validated(fmu))
        for interface in INTERFACES:
            check(f"{where} FMI {fmi} {interface} against the cross-check reference",
                  lambda: against_reference(tree, fmu, model, interface))
            if model == "Segway":
                check(f"{where} FMI {fmi} {interface} x(20)", lambda: segway_x20(str(fmu), interface))
        if model == "SegwayPlant":
            check(f"{where} FMI {fmi} x(2.5) with its cross-check inputs", lambda: plant_x25(tree, fmu))
    # The cross-check tree's archives (one platform each) are validated too; test_cross_check runs them.
    for fmu in sorted((tree / "cross-check").rglob("*.fmu")):
        check(f"fmpy validate {fmu.relative_to(tree).as_posix()}", lambda: validated(fmu))
    if not on_linux_arm():
        for name in ("Segway", "SegwayME"):
            check(f"{name}.ssp in fmpy.ssp.simulate_ssp at 10 ms", lambda: ssp(tree, name))


def wheel(tree: Path) -> None:
    import segway_fmu

    def same_bytes() -> str:
        for fmi, name in ((2, "Segway"), (3, "Segway"), (2, "SegwayPlant"), (3, "SegwayController")):
            installed = Path(segway_fmu.path(name, fmi=fmi)).read_bytes()
            shipped = (tree / ("fmi3" if fmi == 3 else "") / f"{name}.fmu").read_bytes()
            assert hashlib.sha256(installed).digest() == hashlib.sha256(shipped).digest(), f"{name} FMI {fmi}"
        return f"the installed archives are the bundle's: {', '.join(segway_fmu.models())}"

    def refuses() -> str:
        for bad in (dict(model="Segway", fmi=4), dict(model="Segwy")):
            try:
                segway_fmu.path(**bad)
            except ValueError as e:
                assert str(bad.get("fmi", bad["model"])) in str(e), e
            else:
                raise AssertionError(f"path(**{bad}) did not refuse")
        return "path() refuses fmi=4 and an unknown model, naming them"

    check("wheel: segway_fmu.path() gives the bundle's archives", same_bytes)
    check("wheel: bad arguments refused", refuses)
    if not on_linux_arm():
        check("wheel: segway_fmu.path('Segway') Co-Simulation x(20)", lambda: segway_x20(segway_fmu.path("Segway"), "CoSimulation"))
    check("wheel: segway_fmu.path('Segway', fmi=3) Model Exchange x(20)",
          lambda: segway_x20(segway_fmu.path("Segway", fmi=3), "ModelExchange"))
    check("wheel: segway-study grid (fmpy engine, the installed Segway.fmu)", study)


def study() -> str:
    with tempfile.TemporaryDirectory() as out:
        command = ["segway-study", "grid", "--engine", "fmpy", "--workers", "1", "--no-plots", "--quiet",
                   "--out", out, "t_hold=2:3:2"]
        if on_linux_arm():  # the default, the installed FMI 2.0 Segway.fmu, has no binary an ARM loader takes
            command += ["--fmu", __import__("segway_fmu").path("Segway", fmi=3)]
        scripts = Path(sys.executable).parent
        command[0] = str(scripts / ("segway-study.exe" if sys.platform == "win32" else "segway-study"))
        subprocess.run(command, check=True, timeout=600)
        rows = (Path(out) / "runs.csv").read_text().splitlines()
        assert len(rows) == 3, f"runs.csv has {len(rows) - 1} rows, the grid 2"
        return f"runs.csv: {rows[0][:60]}... and 2 rows"


if __name__ == "__main__":
    mode, folder = sys.argv[1], Path(sys.argv[2])
    {"archives": archives, "wheel": wheel}[mode](folder)
