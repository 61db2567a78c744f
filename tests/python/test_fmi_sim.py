"""Every archive through a master nobody on this project wrote, on every platform it runs on here: fmi-sim 0.7.0
(rust-fmi's simulator, from crates.io; `bash scripts/fmi-sim.sh` builds it natively and with the cross toolchain,
cached outside the clone) on x86_64 Linux, under wine for Windows and under qemu-user for Linux ARM. Each of the
twelve cases (three models, two standards, Co-Simulation and Model Exchange) gives on Windows and on ARM the answer
fmi-sim gives on x86_64 Linux: the same bits on ARM, and on Windows within what MinGW's libm gives (see
test_platforms.py). The x86_64 Linux answer of `Segway.fmu` is held to the tight integration's x(20).

On Linux ARM, fmi-sim (like fmpy and the FMI Library) loads FMI 2.0 from `linux64` on any 64-bit Linux: it takes
the FMI 2.0 archives for Linux ARM (`target/fmu/fmi2-linux-aarch64/`), whose `linux64` holds the ARM binary, and
the main FMI 2.0 archives fail to load there, as checked below.

fmi-sim 0.7.0 panics on a Boolean input column ("Unsupported datatype Boolean"), so the plant is driven by its
torque alone (its `hold` stays at its start value, false: the rod falls, open-loop unstable, so a difference in a
last bit would grow) and the controller by its four Real inputs.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
from functools import lru_cache
from pathlib import Path

import pytest

from conftest import FMU_DIR, REPO_ROOT, fmu_path, report
from test_platforms import CACHE, SHIM, X_END, Runner, tool, wine

pytestmark = pytest.mark.skipif(os.environ.get("SEGWAY_PLATFORMS") == "host",
                                reason="SEGWAY_PLATFORMS=host: only the host platform is built and tested")

ARM_FMI2 = FMU_DIR / "fmi2-linux-aarch64"
# fmi-sim's answer on each platform against its answer on x86_64 Linux, relative to max(1, |value|): the same bits
# on ARM (the same glibc libm), and on Windows within what MinGW's libm gives: measured, the plant's every number
# bit-identical, the controller's within 3.0e-16, Segway.fmu's within 2.7e-15 (Model Exchange) and 4.6e-14
# (Co-Simulation, FMI 2.0; 2.2e-14 in FMI 3.0), held to 1e-13.
TOLERANCE = {"aarch64-linux": 0.0, "x86_64-windows": 1e-13}
# What fmi-sim is given per model: its stop time, and the input file's columns (None: no input file).
STOP_TIME = {"Segway": 20.0, "SegwayController": 6.0, "SegwayPlant": 2.5}
# fmi-sim's communication step, and in Model Exchange its forward Euler's (which steps at the description's 10 ms
# whatever --step says: docs/tools-and-interfaces.md).
STEP = 0.01
CASES = [(identifier, standard, interface) for identifier in STOP_TIME for standard in ("fmi2", "fmi3")
         for interface in ("cs", "me")]


@lru_cache(maxsize=None)
def executables() -> dict[str, Path]:
    """fmi-sim for each platform, from the cache (scripts/fmi-sim.sh builds what is missing and prints the paths)."""
    result = subprocess.run(["bash", str(REPO_ROOT / "scripts" / "fmi-sim.sh")], capture_output=True, text=True,
                            timeout=3600)
    assert result.returncode == 0, f"scripts/fmi-sim.sh failed:\n{result.stdout}\n{result.stderr}"
    paths = [Path(line) for line in result.stdout.splitlines() if line.strip()]
    found = {path.parent.name: path for path in paths}
    assert sorted(found) == ["aarch64-linux", "x86_64-linux", "x86_64-windows"], result.stdout
    return found


@pytest.fixture(scope="module")
def masters(tmp_path_factory) -> dict[str, Runner]:
    built = executables()
    windows = tmp_path_factory.mktemp("fmi-sim-windows")
    # fmi-sim is Rust too: under wine 8 it needs the test-only ProcessPrng stand-in beside its executable.
    shutil.copy(built["x86_64-windows"], windows / "fmi-sim.exe")
    subprocess.run([tool("x86_64-w64-mingw32-gcc", "gcc-mingw-w64-x86-64"), "-O1", "-shared", "-o",
                    str(windows / "bcryptprimitives.dll"), str(SHIM), "-ladvapi32"], check=True)
    env = dict(os.environ, WINEPREFIX=str(CACHE / "wine-prefix"), WINEDEBUG="-all",
               WINEDLLOVERRIDES="bcryptprimitives=n,b")
    qemu = tool("qemu-aarch64", "qemu-user")
    return {
        "x86_64-linux": Runner("x86_64-linux", [str(built["x86_64-linux"])]),
        "x86_64-windows": Runner("x86_64-windows", [wine(), str(windows / "fmi-sim.exe")], env, windows=True),
        "aarch64-linux": Runner("aarch64-linux", [qemu, "-L", "/usr/aarch64-linux-gnu", str(built["aarch64-linux"])]),
    }


def archive(identifier: str, standard: str, platform: str) -> Path:
    """The archive a user on `platform` takes: FMI 3.0's serves all; FMI 2.0 on Linux ARM has archives of its own."""
    if standard == "fmi3":
        return FMU_DIR / "fmi3" / f"{identifier}.fmu"
    if platform == "aarch64-linux":
        path = ARM_FMI2 / f"{identifier}.fmu"
        if not path.is_file():
            pytest.fail(f"{path} is missing: `bash scripts/platforms.sh` packs it", pytrace=False)
        return path
    return fmu_path(identifier)


def input_file(identifier: str, folder: Path) -> Path | None:
    """The input file of a model: the controller's four measured states and the plant's torque, one row a second,
    binary fractions with short decimals (the same bits from every platform's parser)."""
    if identifier == "SegwayController":
        rows = [["time", "x", "v", "theta", "omega"]]
        rows += [[t, t / 8, 1 - t / 16, (t % 5 - 2) / 64, (t % 3 - 1) / 32] for t in range(7)]
    elif identifier == "SegwayPlant":
        rows = [["time", "torque"]] + [[t, torque] for t, torque in enumerate((0.0, 0.5, 1.0, -0.25))]
    else:
        return None
    path = folder / f"{identifier}_in.csv"
    with path.open("w", newline="") as out:
        csv.writer(out).writerows(rows)
    return path


def simulate(master: Runner, fmu: Path, interface: str, stop: float, inputs: Path | None,
             out: Path) -> list[dict[str, str]]:
    """fmi-sim's run of `fmu` and the rows of its output file."""
    command = master.command + ["--model", master.path(fmu), "-o", master.path(out)]
    command += ["-i", master.path(inputs)] if inputs else []
    command += ["co-simulation" if interface == "cs" else "model-exchange", "--step", repr(STEP),
                "-f", repr(stop)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, env=master.env)
    assert result.returncode == 0, f"{master.name}: fmi-sim failed ({result.returncode}): {' '.join(command)}\n" \
                                   f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    with out.open(newline="") as rows:
        return list(csv.DictReader(rows))


def differences(reference: list[dict[str, str]], other: list[dict[str, str]], tolerance: float,
                what: str) -> tuple[int, int, float]:
    """Assert the same rows and columns, the same Booleans, and every number within `tolerance` of x86_64 Linux's
    (relative to max(1, |value|); 0: the same bits). Returns (numbers, bit-identical numbers, largest difference)."""
    assert len(other) == len(reference), f"{what}: {len(other)} rows, x86_64 Linux {len(reference)}"
    assert other and list(other[0]) == list(reference[0]), f"{what}: columns {list(other[0])}"
    count = identical = 0
    largest = 0.0
    for k, (ours, theirs) in enumerate(zip(reference, other)):
        for name, text in ours.items():
            if text in ("true", "false"):
                assert theirs[name] == text, f"{what}: row {k} {name} = {theirs[name]}, x86_64 Linux {text}"
                continue
            a, b = float(text), float(theirs[name])
            count += 1
            same = a == b or (a != a and b != b)
            identical += same
            difference = 0.0 if same else abs(a - b) / max(1.0, abs(a))
            largest = max(largest, difference)
            assert same or difference <= tolerance, \
                f"{what}: row {k} {name} = {theirs[name]}, x86_64 Linux {text} (allowed {tolerance:g})"
    return count, identical, largest


@pytest.mark.parametrize("identifier, standard, interface", CASES)
def test_fmi_sim_gives_every_platform_the_answer_of_x86_64_linux(masters, tmp_path, identifier, standard,
                                                                 interface):
    inputs = input_file(identifier, tmp_path)
    stop = STOP_TIME[identifier]
    runs = {platform: simulate(master, archive(identifier, standard, platform), interface, stop, inputs,
                               tmp_path / f"{platform}.csv")
            for platform, master in masters.items()}
    reference = runs["x86_64-linux"]
    assert abs(float(reference[-1]["time"]) - stop) < 1e-9, reference[-1]
    case = f"{identifier} ({standard}, {interface})"
    for platform, tolerance in TOLERANCE.items():
        count, identical, largest = differences(reference, runs[platform], tolerance, f"{case} on {platform}")
        report(f"fmi-sim {case} on {platform}: {identical} of {count} numbers bit-identical to x86_64 Linux, "
               f"largest difference {largest:.3g}")
    if identifier == "Segway":
        x_end = {platform: rows[-1]["x"] for platform, rows in runs.items()}
        # Co-Simulation: the tight integration's x(20); Model Exchange: fmi-sim's forward Euler at 10 ms, within
        # its first-order error (6.2e-5 at 10 ms in fmpy's Euler too, docs/tools-and-interfaces.md).
        bound = 1e-9 if interface == "cs" else 1e-4
        assert abs(float(x_end["x86_64-linux"]) - X_END) < bound, x_end
        report(f"fmi-sim Segway.fmu ({standard}, {interface}) x(20): " +
               ", ".join(f"{platform} {value}" for platform, value in x_end.items()))


def test_the_main_fmi2_archive_does_not_load_on_linux_arm_and_says_why(masters, tmp_path):
    """Why the FMI 2.0 archives for Linux ARM exist: fmi-sim on ARM looks for FMI 2.0 in `linux64`, which holds
    the x86_64 binary in the main archive."""
    master = masters["aarch64-linux"]
    command = master.command + ["--model", str(fmu_path("Segway")), "-o", str(tmp_path / "out.csv"),
                                "co-simulation", "--step", "0.01", "-f", "1"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert result.returncode != 0, result.stdout
    assert "linux64/Segway.so" in result.stdout + result.stderr, result.stdout + result.stderr
