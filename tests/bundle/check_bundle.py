"""The release bundle tested as a user meets it, outside the repository: only the zip is copied into an empty
folder and unpacked there, SHA256SUMS is checked (a file that differs fails, named), a virtualenv is made with
PyPI packages only (fmpy, numpy and scipy at the pins given, nothing of this project), and in it
tests/bundle/simulate_bundle.py validates and simulates every archive and SSP file of the bundle; then the
bundle's wheel is installed there and simulated from. Needs only Python's standard library and a network or
pip cache that has the pinned packages.

    python tests/bundle/check_bundle.py BUNDLE.zip --pins tests/python/requirements.txt python/requirements.txt
    python tests/bundle/check_bundle.py BUNDLE.zip --checksums-only

Ends with "N passed, N failed" and exits 1 when a check failed, 2 when an argument is refused."""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import venv
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: What the clean virtualenv gets from PyPI: fmpy, numpy and scipy (fmpy's cross-check validator interpolates
#: with it) for the archives; the study tool's other requirements for the wheel's [study] extra. Each at the
#: version the pins name.
PACKAGES = ("fmpy", "numpy", "scipy", "matplotlib", "dask[distributed]", "pyarrow")
FOR_THE_ARCHIVES = 3


def pins(files: list[Path]) -> list[str]:
    """`name==version` of each of PACKAGES, as the requirement files pin them; refused when one is not pinned."""
    found = {}
    for file in files:
        for line in file.read_text().splitlines():
            m = re.fullmatch(r"\s*([A-Za-z0-9_.\-]+(?:\[[a-z,]+\])?)==([^\s#]+).*", line)
            if m:
                found[m.group(1).lower()] = f"{m.group(1)}=={m.group(2)}"
    missing = [p for p in PACKAGES if p not in found]
    if missing:
        raise SystemExit(f"--pins: no pinned version of {', '.join(missing)} in {', '.join(map(str, files))}")
    return [found[p] for p in PACKAGES]


def check_sums(tree: Path) -> list[str]:
    """Each problem of SHA256SUMS against the tree: a file whose hash differs, a listed file that is missing, a
    file that is not listed."""
    sums = tree / "SHA256SUMS"
    if not sums.is_file():
        return ["SHA256SUMS is missing"]
    problems, listed = [], set()
    for line in sums.read_text().splitlines():
        digest, name = line.split("  ", 1)
        listed.add(name)
        path = tree / name
        if not path.is_file():
            problems.append(f"{name}: listed in SHA256SUMS, missing")
        elif hashlib.sha256(path.read_bytes()).hexdigest() != digest:
            problems.append(f"{name}: FAILED, its SHA-256 is not the one SHA256SUMS states")
    for path in sorted(tree.rglob("*")):
        name = path.relative_to(tree).as_posix()
        if path.is_file() and name != "SHA256SUMS" and name not in listed:
            problems.append(f"{name}: not listed in SHA256SUMS")
    return problems


def unpack(zip_path: Path, into: Path) -> Path:
    """Copy the zip alone into `into`, unpack it there, and give the bundle's folder."""
    copy = into / zip_path.name
    shutil.copyfile(zip_path, copy)
    with zipfile.ZipFile(copy) as z:
        z.extractall(into)
    folders = [p for p in into.iterdir() if p.is_dir()]
    if len(folders) != 1:
        raise SystemExit(f"{zip_path.name}: holds {len(folders)} top folders, not one")
    return folders[0]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="check_bundle.py", description=__doc__.splitlines()[0])
    p.add_argument("zip", type=Path, help="the bundle, segway-fmu-<version>[...].zip")
    p.add_argument("--pins", type=Path, nargs="+", default=[], help="requirement files that pin fmpy, numpy, ...")
    p.add_argument("--checksums-only", action="store_true", help="unpack and check SHA256SUMS only")
    args = p.parse_args(argv)
    if not args.zip.is_file() or args.zip.suffix != ".zip":
        p.error(f"{args.zip}: not a .zip file")
    if not zipfile.is_zipfile(args.zip):
        p.error(f"{args.zip}: not a zip archive")
    if not args.checksums_only and not args.pins:
        p.error("--pins: the requirement files that pin fmpy and numpy are needed (or --checksums-only)")
    for file in args.pins:
        if not file.is_file():
            p.error(f"--pins {file}: no such file")
    wanted = [] if args.checksums_only else pins(args.pins)

    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="segway-fmu-bundle-") as scratch:
        scratch = Path(scratch)
        user = scratch / "user"
        user.mkdir()
        tree = unpack(args.zip.resolve(), user)
        problems = check_sums(tree)
        for problem in problems:
            print(f"FAIL SHA256SUMS: {problem}")
        if problems:
            print(f"0 passed, {len(problems)} failed")
            return 1
        print(f"PASS SHA256SUMS: every file of {tree.name}/ as listed")
        if args.checksums_only:
            print("1 passed, 0 failed")
            return 0
        env_dir = scratch / "venv"
        venv.EnvBuilder(with_pip=True, clear=True).create(env_dir)
        python = env_dir / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
        pip = [str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check"]
        subprocess.run([*pip, *wanted[:FOR_THE_ARCHIVES]], check=True)
        print(f"virtualenv: {', '.join(wanted[:FOR_THE_ARCHIVES])} from PyPI ({time.monotonic() - start:.0f} s so far)", flush=True)
        checker = shutil.copy(HERE / "simulate_bundle.py", scratch / "simulate_bundle.py")
        wheel = next(tree.glob("segway_fmu-*-py3-none-any.whl"))
        # The checker runs from the scratch folder, with the wheel's install between its two parts.
        counts = [1, 0]  # SHA256SUMS passed
        counted(counts, [str(python), checker, "archives", str(tree)], user)
        subprocess.run([*pip, f"{wheel}[study]", *wanted[FOR_THE_ARCHIVES:]], check=True)
        print(f"virtualenv: + {wheel.name}[study] ({time.monotonic() - start:.0f} s so far)", flush=True)
        counted(counts, [str(python), checker, "wheel", str(tree)], user)
        print(f"bundle test: {time.monotonic() - start:.0f} s")
        print(f"{counts[0]} passed, {counts[1]} failed")
        return 1 if counts[1] else 0


def counted(counts: list[int], command: list[str], cwd: Path) -> None:
    """Run the checker, echo its lines and add its PASS and FAIL lines to `counts`; a checker that ends
    otherwise than with status 0 counts as one failure more (a crash is never a pass)."""
    process = subprocess.Popen(command, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    failed_before = counts[1]
    for line in process.stdout:
        print(line, end="", flush=True)
        counts[0] += line.startswith("PASS ")
        counts[1] += line.startswith("FAIL ")
    if process.wait() != 0 and counts[1] == failed_before:
        print(f"FAIL {command[2]}: the checker ended with status {process.returncode}")
        counts[1] += 1


if __name__ == "__main__":
    sys.exit(main())
