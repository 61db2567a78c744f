"""The pure-Python wheel of the release, segway_fmu-<version>-py3-none-any.whl, written by hand to the wheel
format (PEP 427, with PEP 639's licence metadata): the package segway_fmu (python/segway_fmu) with every archive
and SSP file of the bundle under segway_fmu/fmus/, the study tool segway_study (python/segway_study) and its
console command segway-study. Written with zipfile rather than pip's `build`: build runs setuptools in a fresh
isolated environment fetched at build time, whose version (and so the metadata and entry order it writes) can
change between two builds of one commit; this file alone decides every byte here."""

from __future__ import annotations

import base64
import hashlib
import re
from pathlib import Path

import reproducible_zip

SUMMARY = "The Segway FMUs (FMI 2.0 and 3.0, every platform) and their study tool, to hand to fmpy"
#: The study tool's requirements (python/pyproject.toml's), an extra: segway_fmu.path() needs none of them.
STUDY_REQUIREMENTS = ["fmpy", "numpy", "matplotlib", "dask[distributed]", "pyarrow"]
#: segway_study's files, as python/pyproject.toml packages them (its modules and the plain C loop of the bench).
STUDY_FILES = ("*.py", "plain_loop.c")


def wheel_name(version: str) -> str:
    return f"segway_fmu-{version}-py3-none-any.whl"


def metadata(version: str, readme: str) -> str:
    lines = [
        "Metadata-Version: 2.4",
        "Name: segway-fmu",
        f"Version: {version}",
        f"Summary: {SUMMARY}",
        "License-Expression: MIT",
        "License-File: LICENSE",
        "Requires-Python: >=3.11",
        "Provides-Extra: study",
        *(f'Requires-Dist: {r}; extra == "study"' for r in STUDY_REQUIREMENTS),
        "Description-Content-Type: text/plain",
    ]
    return "\n".join(lines) + "\n\n" + readme


def record_line(name: str, data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return f"{name},sha256={digest},{len(data)}"


def build(out: Path, version: str, archives: Path, python: Path, license_text: bytes, readme: str,
          epoch: int) -> Path:
    """Write the wheel into `out`: the archives are every .fmu and .ssp under `archives` (the bundle's tree, its
    folders kept), the packages come from `python`."""
    if not re.fullmatch(r"[0-9]+(\.[0-9]+)*([a-z0-9.+-]*)", version):
        raise SystemExit(f"version {version!r} is not a version a wheel can carry")
    entries: list[tuple[str, bytes]] = []
    for path in sorted(archives.rglob("*")):
        if path.suffix in (".fmu", ".ssp") and "cross-check" not in path.relative_to(archives).parts:
            entries.append((f"segway_fmu/fmus/{path.relative_to(archives).as_posix()}", path.read_bytes()))
    if not entries:
        raise SystemExit(f"no .fmu or .ssp file under {archives}")
    entries.append(("segway_fmu/__init__.py", (python / "segway_fmu" / "__init__.py").read_bytes()))
    study = python / "segway_study"
    for pattern in STUDY_FILES:
        entries.extend((f"segway_study/{p.name}", p.read_bytes()) for p in sorted(study.glob(pattern)))
    info = f"segway_fmu-{version}.dist-info"
    entries += [
        (f"{info}/METADATA", metadata(version, readme).encode()),
        (f"{info}/WHEEL", b"Wheel-Version: 1.0\nGenerator: segway-fmu scripts/release/wheel.py\n"
                          b"Root-Is-Purelib: true\nTag: py3-none-any\n"),
        (f"{info}/entry_points.txt", b"[console_scripts]\nsegway-study = segway_study.cli:main\n"),
        (f"{info}/licenses/LICENSE", license_text),
    ]
    entries.sort(key=lambda e: e[0])
    record = "\n".join([*(record_line(n, d) for n, d in entries), f"{info}/RECORD,,"]) + "\n"
    entries.append((f"{info}/RECORD", record.encode()))
    path = out / wheel_name(version)
    reproducible_zip.write(path, entries, epoch)
    return path
