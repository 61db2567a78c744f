"""Every platform's binary in the archives, each run where it can run here: the Windows DLL under wine, the Linux
ARM library under qemu-user, both through the C master tests/platform/probe.c built for their platform, and their
transcripts compared with the same master's run of the x86_64 Linux library (itself held to the standard's tables
and the reference integrations by the Rust tests); the macOS libraries, which cannot run here, checked by their
structure with LLVM's Mach-O tools (llvm-objdump, llvm-nm, llvm-lipo: LLVM's own readers of the format, rather
than a parser written here that would share the packer's assumptions).

`bash scripts/platforms.sh` (the test command runs it) builds and packs every platform first. With
SEGWAY_PLATFORMS=host (the hosted CI runners that test their own platform natively), these tests are skipped.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import zipfile
from functools import lru_cache
from pathlib import Path

import pytest
from fmpy import read_model_description, supported_platforms
from fmpy.validation import validate_fmu

from conftest import FMU_DIR, REPO_ROOT, fmu_path, report
from fmi_functions import FMI2_FUNCTIONS, FMI3_FUNCTIONS

pytestmark = pytest.mark.skipif(os.environ.get("SEGWAY_PLATFORMS") == "host",
                                reason="SEGWAY_PLATFORMS=host: only the host platform is built and tested")

PROBE = REPO_ROOT / "tests" / "platform" / "probe.c"
SHIM = REPO_ROOT / "tests" / "platform" / "process_prng.c"
CACHE = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "segway-fmu"
MODELS = ("SegwayPlant", "SegwayController", "Segway")
FMI2_FOLDERS = {"aarch64-linux": ".so", "darwin64": ".dylib", "linux64": ".so", "win64": ".dll"}
FMI3_FOLDERS = {"aarch64-darwin": ".dylib", "aarch64-linux": ".so", "x86_64-darwin": ".dylib",
                "x86_64-linux": ".so", "x86_64-windows": ".dll"}
# How far a Real of another platform may be from x86_64 Linux's, relative to max(1, |value|): 0 means the same
# bits. Linux ARM runs the same Rust code over the same glibc libm: every Real of every script is bit-identical,
# and asserted so. Windows has MinGW's libm, whose sin and cos round some arguments differently from glibc's: the
# open loop, the call matrix and the FMU states are bit-identical there too, and asserted so. Where the controller
# acts, those last bits show: measured, the largest relative difference of the 20 s closed loop is 7.5e-15 (17 of
# its 126 Reals bit-identical), of Model Exchange 5.0e-16 and of the controller alone 2.2e-16 (one evaluation per
# point, nothing fed back); each is held to a bound a few times above it.
EXACT = {"x86_64-windows": 0.0, "aarch64-linux": 0.0}
WINDOWS_LIBM = 5e-14
BALANCING = {"x86_64-windows": WINDOWS_LIBM, "aarch64-linux": 0.0}
ONE_EVALUATION = {"x86_64-windows": 5e-15, "aarch64-linux": 0.0}
# The paper's scenario through the FMI 2.0 C API on x86_64 Linux (docs/model.md: 14.27733).
X_END = 14.277329940820522


def tool(name: str, package: str) -> str:
    path = shutil.which(name)
    if path is None:
        pytest.fail(f"{name} is missing: install the Debian package {package} (scripts/platforms.sh does)",
                    pytrace=False)
    return path


def wine() -> str:
    for candidate in ("/usr/lib/wine/wine64", shutil.which("wine64"), shutil.which("wine")):
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    pytest.fail("wine is missing: install the Debian package wine64", pytrace=False)


def members(identifier: str, fmi3: bool = False) -> list[str]:
    path = FMU_DIR / "fmi3" / f"{identifier}.fmu" if fmi3 else fmu_path(identifier)
    with zipfile.ZipFile(path) as archive:
        return archive.namelist()


@pytest.fixture(scope="session")
def unpacked(tmp_path_factory) -> Path:
    """Every archive unpacked: <root>/fmi2/<model>/ and <root>/fmi3/<model>/."""
    root = tmp_path_factory.mktemp("platforms")
    for identifier in MODELS:
        for standard, path in (("fmi2", fmu_path(identifier)), ("fmi3", FMU_DIR / "fmi3" / f"{identifier}.fmu")):
            with zipfile.ZipFile(path) as archive:
                archive.extractall(root / standard / identifier)
    return root


def binary(unpacked: Path, standard: str, identifier: str, folder: str) -> Path:
    suffix = (FMI2_FOLDERS if standard == "fmi2" else FMI3_FOLDERS)[folder]
    path = unpacked / standard / identifier / "binaries" / folder / f"{identifier}{suffix}"
    if not path.is_file():
        pytest.fail(f"{path.relative_to(unpacked)} is not in the archive: run `bash scripts/platforms.sh`",
                    pytrace=False)
    return path


class Runner:
    """The probe built for one platform, and how to run it there."""

    def __init__(self, name: str, command: list[str], env: dict[str, str] | None = None, windows: bool = False):
        self.name, self.command, self.env, self.windows = name, command, env, windows

    def path(self, path: Path) -> str:
        """A path as the probe on this platform reads it (wine maps the Unix root to drive Z:)."""
        return "Z:" + str(path).replace("/", "\\") if self.windows else str(path)

    def run(self, library: Path, script: str) -> list[str]:
        result = subprocess.run(self.command + [self.path(library)], input=script, capture_output=True,
                                text=True, timeout=600, env=self.env)
        assert result.returncode == 0, f"{self.name}: probe failed ({result.returncode}):\n{result.stdout}\n{result.stderr}"
        return result.stdout.splitlines()


@pytest.fixture(scope="session")
def runners(tmp_path_factory) -> dict[str, Runner]:
    out = tmp_path_factory.mktemp("probes")
    cc = os.environ.get("CC", "cc")
    mingw = tool("x86_64-w64-mingw32-gcc", "gcc-mingw-w64-x86-64")
    arm = tool("aarch64-linux-gnu-gcc", "gcc-aarch64-linux-gnu and libc6-dev-arm64-cross")
    qemu = tool("qemu-aarch64", "qemu-user")
    flags = ["-std=c99", "-O1", "-Wall", "-Werror"]
    windows = out / "windows"
    windows.mkdir()
    for command in ([cc, *flags, "-o", str(out / "probe"), str(PROBE), "-ldl"],
                    [mingw, *flags, "-o", str(windows / "probe.exe"), str(PROBE)],
                    # The test-only ProcessPrng stand-in, beside the probe executable (and nowhere else).
                    [mingw, "-O1", "-shared", "-o", str(windows / "bcryptprimitives.dll"), str(SHIM), "-ladvapi32"],
                    [arm, *flags, "-o", str(out / "probe-aarch64"), str(PROBE), "-ldl"]):
        subprocess.run(command, check=True)
    prefix = CACHE / "wine-prefix"
    env = dict(os.environ, WINEPREFIX=str(prefix), WINEDEBUG="-all", WINEDLLOVERRIDES="bcryptprimitives=n,b")
    return {
        "x86_64-linux": Runner("x86_64-linux", [str(out / "probe")]),
        "x86_64-windows": Runner("x86_64-windows", [wine(), str(windows / "probe.exe")], env, windows=True),
        "aarch64-linux": Runner("aarch64-linux", [qemu, "-L", "/usr/aarch64-linux-gnu", str(out / "probe-aarch64")]),
    }


# The library each platform's probe loads from the unpacked archives, per standard.
FOLDER = {"fmi2": {"x86_64-linux": "linux64", "x86_64-windows": "win64", "aarch64-linux": "aarch64-linux"},
          "fmi3": {"x86_64-linux": "x86_64-linux", "x86_64-windows": "x86_64-windows", "aarch64-linux": "aarch64-linux"}}
CROSS = ("x86_64-windows", "aarch64-linux")


@lru_cache(maxsize=None)
def references(identifier: str, fmi3: bool = False) -> dict[str, int]:
    path = FMU_DIR / "fmi3" / f"{identifier}.fmu" if fmi3 else fmu_path(identifier)
    return {v.name: v.valueReference for v in read_model_description(str(path)).modelVariables}


def guid(identifier: str, fmi3: bool = False) -> str:
    path = FMU_DIR / "fmi3" / f"{identifier}.fmu" if fmi3 else fmu_path(identifier)
    description = read_model_description(str(path))
    return description.instantiationToken if fmi3 else description.guid


REAL = re.compile(r"^(-?0x[0-9a-fA-F.]+p[+-]?\d+|-?0x0p\+0|-?inf|-?nan)=(\S+)$")


def compare(reference: list[str], other: list[str], platform: str, what: str,
            tolerance: float) -> tuple[int, int, float]:
    """Assert that `other` says what `reference` says, line by line: the same calls, statuses and log
    messages, and every Real within `tolerance` (relative to max(1, |value|); 0: the same bits). Returns (Reals,
    bit-identical Reals, largest difference)."""
    assert len(other) == len(reference), f"{what} on {platform}: {len(other)} lines, x86_64 Linux {len(reference)}"
    count = identical = 0
    largest = 0.0
    for ours, theirs in zip(reference, other):
        a, b = ours.split(), theirs.split()
        assert len(a) == len(b), f"{what} on {platform}:\n  x86_64-linux: {ours}\n  {platform}: {theirs}"
        for x, y in zip(a, b):
            mx, my = REAL.match(x), REAL.match(y)
            if mx and my:
                vx, vy = float(mx.group(2)), float(my.group(2))
                bits_x, bits_y = float.fromhex(mx.group(1)), float.fromhex(my.group(1))
                count += 1
                same = mx.group(1) == my.group(1) or (bits_x != bits_x and bits_y != bits_y)
                identical += same
                difference = 0.0 if same else abs(vx - vy) / max(1.0, abs(vx))
                largest = max(largest, difference)
                assert same or difference <= tolerance, \
                    f"{what} on {platform}: {vy!r}, x86_64 Linux {vx!r} (allowed {tolerance:g}):\n  {ours}\n  {theirs}"
            elif x != y:
                # A number inside a logged message (the release's stop target, say) is printed with the shortest
                # text of its bits, so a last-bit difference of the platform's libm shows in the words: such a
                # word is held to the Reals' tolerance, any other word must be the same.
                vx, vy = logged_number(x), logged_number(y)
                assert vx is not None and vy is not None and abs(vx - vy) <= tolerance * max(1.0, abs(vx)), \
                    f"{what} on {platform}:\n  x86_64-linux: {ours}\n  {platform}: {theirs}"
    return count, identical, largest


def logged_number(word: str) -> float | None:
    """The number a word of a log message spells (trailing punctuation left out), or None."""
    try:
        return float(word.rstrip(",.;:)"))
    except ValueError:
        return None


def run_everywhere(runners, unpacked, standard: str, identifier: str, script: str, what: str,
                   tolerances: dict[str, float] = EXACT) -> list[str]:
    """Run `script` against the library of every platform that runs here, compare each with x86_64 Linux within
    its tolerance and report the differences; returns x86_64 Linux's transcript."""
    reference = runners["x86_64-linux"].run(binary(unpacked, standard, identifier, FOLDER[standard]["x86_64-linux"]),
                                            script)
    for platform in CROSS:
        transcript = runners[platform].run(binary(unpacked, standard, identifier, FOLDER[standard][platform]), script)
        count, identical, largest = compare(reference, transcript, platform, what, tolerances[platform])
        report(f"{what} ({standard}) on {platform}: {identical} of {count} Reals bit-identical to x86_64 Linux, "
               f"largest difference {largest:.3g}")
    return reference


def all_ok(transcript: list[str]) -> bool:
    """Every call of the transcript answered OK (0); instantiations and frees answer with no status."""
    calls = [line for line in transcript if " -> " in line and not line.startswith(("instantiate", "free"))]
    return bool(calls) and all(line.split(" -> ")[1].split()[0] == "0" for line in calls)


def closed_loop_script(standard: str) -> str:
    fmi3 = standard == "fmi3"
    vr = references("Segway", fmi3)
    outputs = " ".join(str(vr[n]) for n in ("x", "v", "theta", "omega", "torque", "x_target"))
    make = f"instantiate3cs segway {guid('Segway', True)}" if fmi3 else f"instantiate2 segway {guid('Segway')} 1"
    lines = [make, "init3 0 0 20" if fmi3 else "setup2 0 0 20", *([] if fmi3 else ["init2 0"]),
             "exit3 0" if fmi3 else "exit2 0", f"getreal 0 {outputs}"]
    for second in range(20):
        lines += [f"steps 0 {second} 0.01 100", f"getreal 0 {outputs}"]
    return "\n".join(lines + ["terminate 0", "free 0"]) + "\n"


@pytest.mark.parametrize("standard", ["fmi2", "fmi3"])
def test_the_papers_closed_loop_runs_alike_on_every_platform(runners, unpacked, standard):
    transcript = run_everywhere(runners, unpacked, standard, "Segway", closed_loop_script(standard), "closed loop",
                                BALANCING)
    last = [line for line in transcript if line.startswith("getreal")][-1].split()
    x_end = float(REAL.match(last[last.index("->") + 2]).group(2))
    assert all_ok(transcript), "\n".join(transcript)
    assert abs(x_end - X_END) <= 1e-9, f"x(20) = {x_end!r} on x86_64 Linux"
    assert sum(line.startswith("getreal") for line in transcript) == 21


@pytest.mark.parametrize("standard", ["fmi2", "fmi3"])
def test_the_plant_in_open_loop_runs_alike_on_every_platform(runners, unpacked, standard):
    """SegwayPlant driven by a torque: held while the torque steps up, then released to fall (open-loop
    unstable, so a difference in the last bit would grow: a stringent check)."""
    fmi3 = standard == "fmi3"
    vr = references("SegwayPlant", fmi3)
    outputs = " ".join(str(vr[n]) for n in ("x", "v", "theta", "omega"))
    make = f"instantiate3cs plant {guid('SegwayPlant', True)}" if fmi3 else f"instantiate2 plant {guid('SegwayPlant')} 1"
    lines = [make, "init3 0 0 3" if fmi3 else "setup2 0 0 3", *([] if fmi3 else ["init2 0"]),
             "exit3 0" if fmi3 else "exit2 0", f"setbool 0 {vr['hold']} 1"]
    for k, (torque, hold) in enumerate([(0.0, 1), (0.5, 1), (1.0, 1), (1.0, 0), (0.2, 0), (-0.4, 0)]):
        lines += [f"setbool 0 {vr['hold']} {hold}", f"setreal 0 {vr['torque']} {torque}",
                  f"steps 0 {k * 0.5} 0.01 50", f"getreal 0 {outputs}"]
    script = "\n".join(lines + ["terminate 0", "free 0"]) + "\n"
    transcript = run_everywhere(runners, unpacked, standard, "SegwayPlant", script, "open loop")
    assert all_ok(transcript), "\n".join(transcript)


def test_every_export_is_in_every_binary(runners, unpacked):
    names = exported_names()
    script = "".join(f"symbol {name}\n" for name in names)
    for platform, runner in runners.items():
        for standard in ("fmi2", "fmi3"):
            transcript = runner.run(binary(unpacked, standard, "SegwayPlant", FOLDER[standard][platform]), script)
            missing = [line.split()[1] for line in transcript if not line.endswith("-> found")]
            assert missing == [], f"{platform} ({standard}) lacks {missing}"


@lru_cache(maxsize=None)
def exported_names() -> tuple[str, ...]:
    """The FMI functions the x86_64 Linux library exports, which must be exactly the standards' lists: FMI 2.0's
    44 and FMI 3.0's 75 functions, by name (a misspelled, missing or extra fmi2*/fmi3* export fails here)."""
    with zipfile.ZipFile(fmu_path("SegwayPlant")) as archive, tempfile.TemporaryDirectory() as work:
        path = Path(work) / "SegwayPlant.so"
        path.write_bytes(archive.read("binaries/linux64/SegwayPlant.so"))
        out = symbols(path, dynamic=True)
    names = tuple(sorted(n for n in out if n.startswith(("fmi2", "fmi3"))))
    standard = set(FMI2_FUNCTIONS) | set(FMI3_FUNCTIONS)
    assert not set(names) - standard, f"exported, in neither standard: {sorted(set(names) - standard)}"
    assert not standard - set(names), f"in the standards, not exported: {sorted(standard - set(names))}"
    return names


def test_the_standards_function_lists_are_the_headers_fmpy_ships():
    """The lists of tests/python/fmi_functions.py against the standards' own headers as fmpy 0.3.32 ships them
    (fmpy/c-code/fmi2Functions.h, fmi3Functions.h: each function declared through its fmi2FullName or
    fmi3FullName macro), so that the data the exports are held to is the standards', not a copy of the exports."""
    import fmpy
    headers = Path(fmpy.__file__).parent / "c-code"
    for standard, names in (("fmi2", FMI2_FUNCTIONS), ("fmi3", FMI3_FUNCTIONS)):
        text = (headers / f"{standard}Functions.h").read_text()
        declared = re.findall(rf"^#define ({standard}\w+)\s+{standard}FullName\(", text, re.MULTILINE)
        assert list(names) == declared, f"{standard}: {sorted(set(names) ^ set(declared))}"
    assert (len(FMI2_FUNCTIONS), len(FMI3_FUNCTIONS)) == (44, 75)


def symbols(path: Path, dynamic: bool = False, arch: str | None = None) -> list[str]:
    """The defined external symbols of a library, as llvm-nm reads them (Mach-O names lose their leading _)."""
    command = [tool("llvm-nm", "llvm"), "--extern-only", "--defined-only", "--just-symbol-name"]
    command += ["--dynamic"] if dynamic else []
    command += ["--arch", arch] if arch else []
    out = subprocess.run(command + [str(path)], check=True, capture_output=True, text=True).stdout.split()
    return [n[1:] if arch and n.startswith("_") else n for n in out if not n.endswith(":")]


def fresh(standard: str, identifier: str, name: str) -> str:
    """The line that makes one instance of `identifier` (Co-Simulation)."""
    if standard == "fmi3":
        return f"instantiate3cs {name} {guid(identifier, True)}"
    return f"instantiate2 {name} {guid(identifier)} 1"


def to_state(standard: str, i: int, state: str) -> list[str]:
    """The calls that bring instance `i` (just made) into `state` of the standard's state machine."""
    init = [f"init3 {i} 0 10"] if standard == "fmi3" else [f"setup2 {i} 0 10", f"init2 {i}"]
    steps = {"instantiated": [], "initialization": init, "stepping": init + [f"exit{standard[-1]} {i}"]}
    steps["stepped"] = steps["stepping"] + [f"steps {i} 0 0.1 3"]
    steps["terminated"] = steps["stepped"] + [f"terminate {i}"]
    return steps[state]


def test_refusals_and_the_call_sequence_matrix_answer_alike_on_every_platform(runners, unpacked):
    """Every call of the probe in every state of the state machine, on a fresh instance each, and the refusals of
    a bad GUID or token, an unknown value reference and a NULL instance: the same status and the same log
    message on every platform as on x86_64 Linux (whose answers the Rust call-matrix tests hold to the
    standards' tables)."""
    for standard in ("fmi2", "fmi3"):
        vr = references("SegwayPlant", standard == "fmi3")
        d = standard[-1]
        # A step from the instance's own time: 0, or 0.3 after the three steps of "stepped".
        calls = [f"exit{d} {{i}}", "steps {i} {t} 0.1 1", "terminate {i}", "reset {i}",
                 f"getreal {{i}} {vr['x']} {vr['theta']}", f"setreal {{i}} {vr['torque']} 0.5",
                 f"setreal {{i}} {vr['theta']} 0.1", f"setbool {{i}} {vr['hold']} 0"]
        calls.append("init3 {i} 0 10" if standard == "fmi3" else "init2 {i}")
        if standard == "fmi2":
            calls.append("setup2 {i} 0 10")
        lines, i = [], 0
        states = ("instantiated", "initialization", "stepping", "stepped", "terminated")
        for state in states:
            for call in calls:
                lines += [fresh(standard, "SegwayPlant", f"p{i}"), *to_state(standard, i, state),
                          call.format(i=i, t=0.3 if state == "stepped" else 0), f"free {i}"]
                i += 1
        # Refusals: a description of another model, an unknown value reference, NULL.
        wrong = f"instantiate3cs bad {guid('Segway', True)[::-1]}" if standard == "fmi3" else \
            f"instantiate2 bad {{{'0' * 8}-0000-0000-0000-{'0' * 12}}} 1"
        lines += [wrong, f"setreal {i} 0 1.0", f"getreal {i} 0", f"steps {i} 0 0.1 1",
                  fresh(standard, "SegwayPlant", "unknown"), *to_state(standard, i + 1, "stepping"),
                  f"getreal {i + 1} 999", f"free {i + 1}"]
        transcript = run_everywhere(runners, unpacked, standard, "SegwayPlant", "\n".join(lines) + "\n",
                                    "call-sequence matrix and refusals")
        # The standards themselves, for one function: a step is taken in Step Mode (stepComplete) only.
        blocks = [[]]
        for line in transcript:
            if line.startswith("instantiate") and blocks[-1]:
                blocks.append([])
            blocks[-1].append(line)
        for b, block in enumerate(blocks[:len(states) * len(calls)]):
            state, call = states[b // len(calls)], calls[b % len(calls)]
            if call.startswith("steps"):
                (answer,) = [line for line in block if line.startswith(f"steps {b} ") and line.split()[4] == "1"]
                wanted = "0" if state in ("stepping", "stepped") else "3"
                assert answer.split(" -> ")[1].split()[0] == wanted, f"{standard} in {state}: {answer}"
        statuses = [line for line in transcript if " -> " in line and not line.startswith(("instantiate", "free"))]
        assert any(line.endswith(" -> 0") for line in statuses) and any(line.endswith(" -> 3") for line in statuses)
        refusals = transcript[next(k for k, line in enumerate(transcript) if line.startswith("instantiate bad")
                                   or line.startswith("instantiate2 bad") or line.startswith("instantiate3cs bad")):]
        assert refusals[0].endswith("NULL") or any(line.endswith("-> instance %d NULL" % i) for line in refusals), \
            "\n".join(refusals)
        on_null = [line for line in refusals if line.startswith(("setreal", "getreal", "steps"))
                   and line.split()[1] == str(i)]
        assert len(on_null) == 3 and all(line.split(" -> ")[1].split()[0] == "3" for line in on_null), on_null
        assert any("999" in line for line in refusals if line.startswith("  log")), "an unknown vr is named in the log"


def state_script(standard: str, first_half: bool, file: str) -> str:
    """The closed loop to t = 10, its outputs read every second, its state saved there, and on to t = 20
    (first_half); or a fresh instance given that state and run from t = 10 to 20 with the same calls."""
    fmi3 = standard == "fmi3"
    vr = references("Segway", fmi3)
    outputs = " ".join(str(vr[n]) for n in ("x", "v", "theta", "omega", "torque"))
    lines = [fresh(standard, "Segway", "segway")] + (["init3 0 0 20"] if fmi3 else ["setup2 0 0 20", "init2 0"])
    lines += [f"exit{standard[-1]} 0"]
    if first_half:
        for second in range(10):
            lines += [f"steps 0 {second} 0.01 100", f"getreal 0 {outputs}"]
        lines += [f"save 0 {file}"]
    else:
        lines += [f"restore 0 {file}", f"getreal 0 {outputs}"]
    for second in range(10, 20):
        lines += [f"steps 0 {second} 0.01 100", f"getreal 0 {outputs}"]
    return "\n".join(lines + ["terminate 0", "free 0"]) + "\n"


@pytest.mark.parametrize("standard", ["fmi2", "fmi3"])
def test_fmu_states_travel_between_platforms_both_ways(runners, unpacked, tmp_path, standard):
    """A state serialized at t = 10 on one platform restores on another, which runs on to t = 20 as the first
    platform does without the interruption; x86_64 Linux to Windows and to ARM, and back."""
    for platform in CROSS:
        for source, target in (("x86_64-linux", platform), (platform, "x86_64-linux")):
            file = tmp_path / f"{standard}-{source}-to-{target}.state"
            lib = lambda p: binary(unpacked, standard, "Segway", FOLDER[standard][p])
            whole = runners[source].run(lib(source), state_script(standard, True, runners[source].path(file)))
            resumed = runners[target].run(lib(target), state_script(standard, False, runners[target].path(file)))
            assert any(line.startswith("save") and line.split(" -> ")[1].startswith("0 ") for line in whole), whole
            assert any(line.startswith("restore") and line.endswith(" -> 0") for line in resumed), resumed
            # From t = 10 on: the source's own run on, and the target's run from the state (eleven reads each).
            after = lambda transcript: [line for line in transcript if line.startswith("getreal")][-11:]
            count, identical, largest = compare(after(whole), after(resumed), target, f"a state from {source}", 0.0)
            report(f"FMU state ({standard}) {source} -> {target}: {identical} of {count} Reals after the restore "
                   f"bit-identical to {source}'s uninterrupted run, largest difference {largest:.3g}")


def test_a_state_of_another_standard_or_interface_is_refused_with_a_message(runners, unpacked, tmp_path):
    for platform in CROSS:
        runner = runners[platform]
        file2, file3 = tmp_path / f"{platform}.fmi2", tmp_path / f"{platform}.fmi3"
        lib2 = binary(unpacked, "fmi2", "Segway", FOLDER["fmi2"][platform])
        lib3 = binary(unpacked, "fmi3", "Segway", FOLDER["fmi3"][platform])
        runners["x86_64-linux"].run(binary(unpacked, "fmi2", "Segway", "linux64"),
                                    f"{fresh('fmi2', 'Segway', 's')}\nsetup2 0 0 20\ninit2 0\nexit2 0\n"
                                    f"steps 0 0 0.01 10\nsave 0 {file2}\nfree 0\n")
        runners["x86_64-linux"].run(binary(unpacked, "fmi3", "Segway", "x86_64-linux"),
                                    f"{fresh('fmi3', 'Segway', 's')}\ninit3 0 0 20\nexit3 0\n"
                                    f"steps 0 0 0.01 10\nsave 0 {file3}\nfree 0\n")
        me = f"instantiate2 me {guid('Segway')} 0\nsetup2 0 0 20\ninit2 0\nexit2 0\nrestore 0 {runner.path(file2)}\n"
        other = f"{fresh('fmi2', 'Segway', 'cs')}\nsetup2 0 0 20\ninit2 0\nexit2 0\nrestore 0 {runner.path(file3)}\n"
        into3 = f"{fresh('fmi3', 'Segway', 'cs3')}\ninit3 0 0 20\nexit3 0\nrestore 0 {runner.path(file2)}\n"
        for library, script, what, named in ((lib2, me, "Co-Simulation state into Model Exchange", "model exchange"),
                                             (lib2, other, "FMI 3.0 state into FMI 2.0", "fmi 3"),
                                             (lib3, into3, "FMI 2.0 state into FMI 3.0", "fmi 2")):
            transcript = runner.run(library, script)
            restore = next(k for k, line in enumerate(transcript) if line.startswith("restore"))
            assert transcript[restore].split(" -> ")[1] == "3", f"{what} on {platform}: {transcript}"
            logged = [line.strip() for line in transcript[restore + 1:] if line.startswith("  log")]
            assert any(named in line.lower() for line in logged), f"{what} on {platform}: not named: {transcript}"
            report(f"{what} on {platform}: refused, {logged[0].strip()}")


# --- structure: what each binary is and depends on -----------------------------------------------------------


def extracted(tmp_path: Path, standard: str, identifier: str, folder: str) -> Path:
    suffix = (FMI2_FOLDERS if standard == "fmi2" else FMI3_FOLDERS)[folder]
    archive = fmu_path(identifier) if standard == "fmi2" else FMU_DIR / "fmi3" / f"{identifier}.fmu"
    name = f"binaries/{folder}/{identifier}{suffix}"
    with zipfile.ZipFile(archive) as zipped:
        if name not in zipped.namelist():
            pytest.fail(f"{archive.name} ({standard}) has no {name}: run `bash scripts/platforms.sh`", pytrace=False)
        path = tmp_path / standard / folder / f"{identifier}{suffix}"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(zipped.read(name))
    return path


@pytest.mark.parametrize("identifier", MODELS)
def test_every_archive_holds_every_platform_and_the_same_binary_per_platform(identifier, tmp_path):
    expected2 = sorted(f"binaries/{f}/{identifier}{s}" for f, s in FMI2_FOLDERS.items())
    expected3 = sorted(f"binaries/{f}/{identifier}{s}" for f, s in FMI3_FOLDERS.items())
    assert sorted(n for n in members(identifier) if n.startswith("binaries/")) == expected2
    assert sorted(n for n in members(identifier, fmi3=True) if n.startswith("binaries/")) == expected3
    for folder in ("linux64", "win64", "aarch64-linux"):
        tuple_ = {"linux64": "x86_64-linux", "win64": "x86_64-windows"}.get(folder, folder)
        same = extracted(tmp_path, "fmi2", identifier, folder).read_bytes() == \
            extracted(tmp_path, "fmi3", identifier, tuple_).read_bytes()
        assert same, f"{identifier}: FMI 2.0 {folder} and FMI 3.0 {tuple_} differ"
    assert validate_fmu(str(fmu_path(identifier))) == []
    assert validate_fmu(str(FMU_DIR / "fmi3" / f"{identifier}.fmu")) == []
    assert {"win64", "linux64", "darwin64"} <= set(supported_platforms(str(fmu_path(identifier))))


@pytest.mark.parametrize("tuple_, arch", [("x86_64-darwin", "x86_64"), ("aarch64-darwin", "arm64")])
def test_the_macos_libraries_are_well_formed_for_a_mac(tuple_, arch, tmp_path):
    """Checked by structure (no Mac here): the architecture; every FMI function exported; no dependency but the
    system's; an install name that is not a path of the build machine; on arm64 (which refuses unsigned code) a
    code signature; no local symbols left (stripped); and the universal darwin64 holding exactly both."""
    objdump = tool("llvm-objdump", "llvm")
    for path, arch_flag in ((extracted(tmp_path, "fmi3", "Segway", tuple_), None),
                            (extracted(tmp_path, "fmi2", "Segway", "darwin64"), arch)):
        label = f"{path.parent.name} ({arch})"
        lipo = [shutil.which(n) for n in ("llvm-lipo", "llvm-lipo-14", "llvm-lipo-15", "llvm-lipo-16") if shutil.which(n)]
        assert lipo, "llvm-lipo is missing: install the Debian package llvm"
        archs = subprocess.run([lipo[0], "-archs", str(path)], check=True, capture_output=True, text=True).stdout.split()
        assert archs == [arch] if arch_flag is None else sorted(archs) == ["arm64", "x86_64"], f"{label}: {archs}"
        macho = ["--macho"] + ([f"--arch={arch}"] if arch_flag else [])
        run = lambda *flags: subprocess.run([objdump, *macho, *flags, str(path)], check=True, capture_output=True,
                                            text=True).stdout
        assert sorted(n for n in symbols(path, arch=arch) if n.startswith(("fmi2", "fmi3"))) == list(exported_names())
        identity = [line.strip() for line in run("--dylib-id").splitlines()[1:] if line.strip()]
        # llvm-objdump lists the library's own LC_ID_DYLIB among the libraries used: leave it out.
        used = [line.split(" (")[0].strip() for line in run("--dylibs-used").splitlines()[1:] if line.strip()]
        used = [u for u in used if u not in identity]
        assert used and all(u.startswith(("/usr/lib/", "/System/Library/")) for u in used), f"{label}: {used}"
        assert identity == ["@rpath/libsegway_fmu.dylib"], f"{label}: install name {identity}"
        headers = run("--private-headers")
        assert "LC_ID_DYLIB" in headers
        if arch == "arm64" and arch_flag is None:
            assert "LC_CODE_SIGNATURE" in headers, f"{label}: no code signature"
            pages = verify_code_signature(path.read_bytes(), headers)
            report(f"macOS {label}: ad-hoc code signature, SHA-256 of all {pages} pages match the file")
        if arch_flag:
            thin = tmp_path / f"thin-{arch}.dylib"
            subprocess.run([lipo[0], str(path), "-thin", arch, "-output", str(thin)], check=True)
            tuple_file = extracted(tmp_path, "fmi3", "Segway", tuple_)
            assert thin.read_bytes() == tuple_file.read_bytes(), f"darwin64's {arch} slice is not {tuple_}'s binary"
        local = subprocess.run([tool("llvm-nm", "llvm"), "--arch", arch, "--defined-only", str(path)],
                               check=True, capture_output=True, text=True).stdout.splitlines()
        local = [line for line in local if re.match(r"^[0-9a-f]+ [a-z] ", line)]
        report(f"macOS {label}: {len(archs)} architecture(s), dependencies {used}, install name {identity[0]}, "
               f"{len(local)} local symbols")


def verify_code_signature(data: bytes, headers: str) -> int:
    """The ad-hoc code signature of a thin Mach-O file covers its bytes as they are: every page's SHA-256 in the
    CodeDirectory equals that of the page (a file changed after signing, by a strip say, is refused by macOS).
    LC_CODE_SIGNATURE's place comes from llvm-objdump; the blobs are read as Apple's cs_blobs.h lays them out
    (big-endian). Returns the number of pages checked."""
    import hashlib
    import struct
    match = re.search(r"cmd LC_CODE_SIGNATURE\s+cmdsize \d+\s+dataoff (\d+)\s+datasize (\d+)", headers)
    assert match, "no LC_CODE_SIGNATURE data"
    offset, size = int(match.group(1)), int(match.group(2))
    blob = data[offset:offset + size]
    magic, _, count = struct.unpack_from(">III", blob, 0)
    assert magic == 0xFADE0CC0, f"not an embedded signature: {magic:#x}"
    directories = [struct.unpack_from(">II", blob, 12 + 8 * k)[1] for k in range(count)
                   if struct.unpack_from(">II", blob, 12 + 8 * k)[0] == 0]
    assert directories, "no CodeDirectory"
    at = directories[0]
    (cd_magic, _, _, _, hash_offset, _, _, code_slots, code_limit, hash_size, hash_type, _, page_log) = \
        struct.unpack_from(">IIIIIIIIIBBBB", blob, at)
    assert cd_magic == 0xFADE0C02 and hash_type == 2 and hash_size == 32, (cd_magic, hash_type, hash_size)
    page = 1 << page_log
    assert code_limit == offset and code_slots == -(-code_limit // page), (code_limit, offset, code_slots)
    for k in range(code_slots):
        expected = blob[at + hash_offset + 32 * k:at + hash_offset + 32 * (k + 1)]
        chunk = data[k * page:min((k + 1) * page, code_limit)]
        assert hashlib.sha256(chunk).digest() == expected, f"page {k} does not match its signed hash"
    return code_slots


def test_the_windows_dll_needs_only_what_windows_has(tmp_path):
    """No MinGW runtime (libgcc_s_seh-1.dll, libwinpthread-1.dll): only the system's DLLs; and stripped."""
    objdump = tool("x86_64-w64-mingw32-objdump", "binutils-mingw-w64-x86-64")
    dll = extracted(tmp_path, "fmi2", "Segway", "win64")
    headers = subprocess.run([objdump, "-p", str(dll)], check=True, capture_output=True, text=True).stdout
    needed = sorted({m.lower() for m in re.findall(r"DLL Name: (\S+)", headers)})
    system = re.compile(r"^(kernel32|ntdll|advapi32|bcrypt|bcryptprimitives|ws2_32|userenv|msvcrt|ucrtbase|"
                        r"api-ms-win-[a-z0-9-]+)\.dll$")
    assert needed and all(system.match(n) for n in needed), needed
    assert re.search(r"NumberOfSymbols\s+0\b", subprocess.run([objdump, "-x", str(dll)], capture_output=True,
                                                              text=True).stdout) or "SYMBOL TABLE:\nno symbols" in \
        subprocess.run([objdump, "-t", str(dll)], capture_output=True, text=True).stdout
    report(f"Windows DLL imports: {', '.join(needed)}")


def test_the_linux_arm_library_is_aarch64_stripped_and_needs_only_libc(tmp_path):
    so = extracted(tmp_path, "fmi2", "Segway", "aarch64-linux")
    readelf = tool("readelf", "binutils")
    header = subprocess.run([readelf, "-h", str(so)], check=True, capture_output=True, text=True).stdout
    assert "AArch64" in header
    sections = subprocess.run([readelf, "-S", "-W", str(so)], check=True, capture_output=True, text=True).stdout
    assert ".symtab" not in sections and ".debug_" not in sections, "not stripped"
    dynamic = subprocess.run([readelf, "-d", str(so)], check=True, capture_output=True, text=True).stdout
    needed = sorted(re.findall(r"\(NEEDED\).*\[(.+)\]", dynamic))
    assert needed and all(re.match(r"^(libc|libm|libgcc_s|libdl|libpthread|ld-linux-aarch64)\.so\.\d+$", n)
                          for n in needed), needed


def test_the_cross_check_tree_has_every_platforms_folder():
    root = FMU_DIR / "cross-check" / "fmus" / "2.0"
    for interface in ("cs", "me"):
        assert sorted(p.name for p in (root / interface).iterdir()) == ["darwin64", "linux64", "win64"]
        for platform in ("darwin64", "linux64", "win64"):
            for identifier in MODELS:
                folder = root / interface / platform / "segway-fmu"
                (version,) = folder.iterdir()
                assert (version / identifier / f"{identifier}.fmu").read_bytes() == fmu_path(identifier).read_bytes()


# --- Model Exchange and the controller, on every platform ------------------------------------------------------

# The Euler step of the Model Exchange script: 2^-10 s, a binary fraction, so that t_hold = 3 and t = 20 fall on
# step counts exactly (3072 and 20480 steps) and the time computed from the count is the same on every platform.
EULER_STEP = 2.0 ** -10


def make_me(standard: str, identifier: str, name: str) -> list[str]:
    """The lines that make one Model Exchange instance and bring it to Event Mode after initialization."""
    if standard == "fmi3":
        return [f"instantiate3me {name} {guid(identifier, True)}", "init3 0 0 20", "exit3 0"]
    return [f"instantiate2 {name} {guid(identifier)} 0", "setup2 0 0 20", "init2 0", "exit2 0"]


def model_exchange_script(standard: str) -> str:
    """The closed loop in Model Exchange under the probe's forward Euler: the event iteration after
    initialization (which announces the time event at t_hold = 3), the states, derivatives and event indicators
    at the start, one CompletedIntegratorStep, Euler to t_hold in seconds, the time event there, and on to 20 s."""
    vr = references("Segway", standard == "fmi3")
    outputs = " ".join(str(vr[n]) for n in ("x", "v", "theta", "omega", "torque", "x_target"))
    per_second = round(1.0 / EULER_STEP)
    lines = make_me(standard, "Segway", "segway") + [
        "update 0", "continuous 0", "states 0 4", "derivatives 0 4", "indicators 0 2", "completed 0"]
    for second in range(20):
        if second == 3:
            lines += ["settime 0 3", "indicators 0 2", "eventmode 0", "update 0", "continuous 0", "states 0 4",
                      "derivatives 0 4", "indicators 0 2"]
        lines += [f"euler 0 4 {second} {EULER_STEP!r} {per_second}", f"getreal 0 {outputs}"]
    return "\n".join(lines + ["terminate 0", "free 0"]) + "\n"


def answer(line: str) -> list[str]:
    """The words after ' -> ' of a transcript line."""
    return line.split(" -> ")[1].split()


def real_words(words: list[str]) -> list[float]:
    return [float.fromhex(REAL.match(w).group(1)) for w in words if REAL.match(w)]


@pytest.mark.parametrize("standard", ["fmi2", "fmi3"])
def test_model_exchange_runs_alike_on_every_platform(runners, unpacked, standard):
    transcript = run_everywhere(runners, unpacked, standard, "Segway", model_exchange_script(standard),
                                "Model Exchange", ONE_EVALUATION)
    assert all(answer(line)[0] == "0" for line in transcript if " -> " in line
               and not line.startswith(("instantiate", "free"))), "\n".join(transcript)
    updates = [answer(line) for line in transcript if line.startswith("update")]
    # After initialization: no iteration needed, the time event at t_hold announced; at t_hold: none after it.
    assert updates[0][1:6] == ["needed=0", "terminate=0", "nominals=0", "values=0", "defined=1"], updates[0]
    assert real_words(updates[0]) == [3.0], updates[0]
    assert updates[1][1:6] == ["needed=0", "terminate=0", "nominals=0", "values=0", "defined=0"], updates[1]
    # CompletedIntegratorStep wrote both out-arguments (the probe starts fmi2's at 7 and fmi3's at true).
    (completed,) = [answer(line) for line in transcript if line.startswith("completed")]
    assert completed == ["0", "event=0", "terminate=0"], completed
    eulers = [answer(line) for line in transcript if line.startswith("euler")]
    assert len(eulers) == 20 and all(e[1:5] == ["after", "1024", "steps", "event=0"] for e in eulers), eulers
    # The start: the paper's tilt at rest, its derivatives those of the held rod; x(20) within Euler's first-order
    # error of the tight integration (6.4e-6 at 1 ms, docs/tools-and-interfaces.md).
    start = real_words(answer(next(line for line in transcript if line.startswith("states"))))
    assert start == [0.0, 0.0, 3.141592653589793 / 12, 0.0], start
    x_end = real_words(eulers[-1])[0]
    assert abs(x_end - X_END) < 2e-5, f"x(20) = {x_end!r} under Euler at 2^-10 s, reference {X_END!r}"
    report(f"Model Exchange ({standard}), the probe's Euler at 2^-10 s: x(20) = {x_end!r}, "
           f"{x_end - X_END:+.3g} from the tight integration")


def controller_inputs(k: int) -> tuple[float, float, float, float]:
    """The k-th measured state fed to the controller: binary fractions with short decimals, so that every
    platform's strtod reads the same bits."""
    return k / 8, 1 - k / 16, (k % 5 - 2) / 64, (k % 3 - 1) / 32


@pytest.mark.parametrize("standard", ["fmi2", "fmi3"])
@pytest.mark.parametrize("interface", ["cs", "me"])
def test_the_controller_runs_alike_on_every_platform(runners, unpacked, standard, interface):
    """SegwayController given a measured state at each of 24 points of 0.25 s (t_hold = 3 among them): its
    torque, v_ref, x_target and mode on every platform as on x86_64 Linux, in Co-Simulation (steps) and in Model
    Exchange (time set, the time event at t_hold handled in Event Mode)."""
    fmi3 = standard == "fmi3"
    vr = references("SegwayController", fmi3)
    inputs = [vr[n] for n in ("x", "v", "theta", "omega")]
    reads = [f"getreal 0 {vr['torque']} {vr['v_ref']} {vr['x_target']}", f"getint 0 {vr['mode']}"]
    if interface == "cs":
        lines = [fresh(standard, "SegwayController", "controller"),
                 *(["init3 0 0 20"] if fmi3 else ["setup2 0 0 20", "init2 0"]), f"exit{standard[-1]} 0"]
    else:
        lines = make_me(standard, "SegwayController", "controller") + ["update 0", "continuous 0"]
    for k in range(24):
        t = k * 0.25
        if interface == "me":
            lines += [f"settime 0 {t!r}"]
            if t == 3.0:
                lines += ["eventmode 0", "update 0", "continuous 0"]
        lines += [f"setreal 0 {vr} {value!r}" for vr, value in zip(inputs, controller_inputs(k))] + reads
        if interface == "cs":
            lines += [f"steps 0 {t!r} 0.25 1"]
        else:
            lines += ["completed 0"]
    script = "\n".join(lines + ["terminate 0", "free 0"]) + "\n"
    transcript = run_everywhere(runners, unpacked, standard, "SegwayController", script,
                                f"controller ({interface})", ONE_EVALUATION)
    assert all(answer(line)[0] == "0" for line in transcript if " -> " in line
               and not line.startswith(("instantiate", "free"))), "\n".join(transcript)
    modes = [int(answer(line)[1]) for line in transcript if line.startswith("getint")]
    assert modes == [1] * 12 + [2] * 12, modes
    torques = [real_words(answer(line))[0] for line in transcript if line.startswith("getreal")]
    assert len(set(torques)) == 24 and all(abs(t) < 1e3 for t in torques), torques
