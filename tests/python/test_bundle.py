"""The release bundle that the test command makes (scripts/release.sh --local, into target/release-bundle/): run
as a user meets it by tests/bundle/check_bundle.py (outside the repository, in a clean virtualenv of PyPI
packages); a flipped byte in any archive fails SHA256SUMS with the file's name; the wheel and the zips are written
reproducibly and the wheel passes `twine check`; the release command refuses a dirty work tree and bad arguments
before it builds anything. Skipped in host mode, which builds no bundle (the bundle carries every platform)."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BUNDLES = ROOT / "target" / "release-bundle"
sys.path.insert(0, str(ROOT / "scripts" / "release"))
sys.path.insert(0, str(ROOT / "tests" / "bundle"))
import check_bundle  # noqa: E402
import reproducible_zip  # noqa: E402
import wheel  # noqa: E402

pytestmark = pytest.mark.skipif(os.environ.get("SEGWAY_PLATFORMS") == "host",
                                reason="SEGWAY_PLATFORMS=host: no release bundle is built (it carries every platform)")
PINS = [ROOT / "tests" / "python" / "requirements.txt", ROOT / "python" / "requirements.txt"]


@pytest.fixture(scope="module")
def bundle() -> Path:
    found = sorted(BUNDLES.glob("segway-fmu-*.zip"), key=lambda p: p.stat().st_mtime)
    if not found:
        pytest.fail(f"no bundle in {BUNDLES}: bash scripts/release.sh --local makes it (scripts/test.sh does)",
                    pytrace=False)
    return found[-1]


@pytest.fixture(scope="module")
def tree(bundle) -> Path:
    folder = BUNDLES / bundle.stem
    assert folder.is_dir(), f"the unpacked tree {folder} is written beside the zip"
    return folder


def test_the_bundle_as_a_user_meets_it(bundle):
    run = subprocess.run([sys.executable, str(ROOT / "tests" / "bundle" / "check_bundle.py"), str(bundle),
                          "--pins", *map(str, PINS)], capture_output=True, text=True, timeout=1200)
    print(run.stdout[-4000:])
    last = run.stdout.strip().splitlines()[-1]
    passed, failed = (int(w) for w in last.replace(",", "").split()[::2])
    assert run.returncode == 0 and failed == 0, f"{last}\n{run.stdout[-3000:]}{run.stderr[-2000:]}"
    # 3 models x 2 standards: validate, 2 interfaces against the references; Segway's x(20) in both; the plant's
    # x(2.5); the cross-check tree's 18 archives validated; 2 SSP files; SHA256SUMS; the wheel's 5.
    assert passed >= 6 * 3 + 4 + 2 + 18 + 2 + 1 + 5, last


def test_the_zip_holds_the_tree_under_one_folder_with_fixed_stamps(bundle, tree):
    with zipfile.ZipFile(bundle) as z:
        infos = z.infolist()
    names = [i.filename for i in infos]
    assert names == sorted(names) and all(n.startswith(f"{tree.name}/") for n in names)
    assert len({i.date_time for i in infos}) == 1 and {i.external_attr >> 16 for i in infos} == {0o100644}
    on_disk = sorted(f"{tree.name}/{p.relative_to(tree).as_posix()}" for p in tree.rglob("*") if p.is_file())
    assert names == on_disk
    for required in ("LICENSE", "CHANGELOG.md", "README.txt", "SHA256SUMS", "Segway.ssp", "SegwayME.ssp",
                     "fmi3/Segway.fmu", "SegwayPlant.fmu", wheel.wheel_name(tree.name.split("-")[2])):
        assert f"{tree.name}/{required}" in names, required
    assert any(n.startswith(f"{tree.name}/cross-check/fmus/2.0/") for n in names)


def test_a_flipped_byte_in_any_archive_fails_sha256sums_naming_it(tree):
    archives = sorted(p for p in tree.rglob("*") if p.suffix in (".fmu", ".ssp", ".whl"))
    assert len(archives) >= 9
    assert check_bundle.check_sums(tree) == []
    for archive in archives:
        data = bytearray(archive.read_bytes())
        original = bytes(data)
        data[len(data) // 2] ^= 0x01
        try:
            archive.write_bytes(data)
            name = archive.relative_to(tree).as_posix()
            assert check_bundle.check_sums(tree) == [
                f"{name}: FAILED, its SHA-256 is not the one SHA256SUMS states"], name
        finally:
            archive.write_bytes(original)
    assert check_bundle.check_sums(tree) == []


def test_a_flipped_byte_in_the_zip_fails_the_bundle_test_naming_the_file(bundle, tmp_path):
    corrupt = tmp_path / bundle.name
    target = "fmi3/SegwayPlant.fmu"
    with zipfile.ZipFile(bundle) as source, zipfile.ZipFile(corrupt, "w") as out:
        for info in source.infolist():
            data = source.read(info)
            if info.filename.endswith("/" + target):
                data = data[:100] + bytes([data[100] ^ 0x80]) + data[101:]
            out.writestr(info, data)
    run = subprocess.run([sys.executable, str(ROOT / "tests" / "bundle" / "check_bundle.py"), str(corrupt),
                          "--checksums-only"], capture_output=True, text=True, timeout=600)
    assert run.returncode == 1, run.stdout
    assert f"FAIL SHA256SUMS: {target}: FAILED" in run.stdout and run.stdout.strip().endswith("0 passed, 1 failed")


def test_the_wheel_passes_twine_check(tree):
    (whl,) = tree.glob("segway_fmu-*-py3-none-any.whl")
    run = subprocess.run([str(Path(sys.executable).parent / "twine"), "check", "--strict", str(whl)],
                         capture_output=True, text=True)
    assert run.returncode == 0 and "PASSED" in run.stdout, run.stdout + run.stderr


def test_the_wheel_records_every_file_with_its_hash(tree):
    (whl,) = tree.glob("segway_fmu-*-py3-none-any.whl")
    with zipfile.ZipFile(whl) as z:
        names = z.namelist()
        record = next(n for n in names if n.endswith(".dist-info/RECORD"))
        rows = [line.split(",") for line in z.read(record).decode().splitlines()]
        assert sorted(r[0] for r in rows) == sorted(names)
        for name, digest, size in rows:
            if name != record:
                assert (name, digest, size) == tuple(wheel.record_line(name, z.read(name)).split(","))
        for archive in ("Segway.fmu", "fmi3/Segway.fmu", "Segway.ssp"):
            assert z.read(f"segway_fmu/fmus/{archive}") == (tree / archive).read_bytes(), archive
    assert "segway_study/cli.py" in names and "segway_study/plain_loop.c" in names


def test_the_wheel_and_the_zip_are_the_same_bytes_when_written_twice(tree, tmp_path):
    # A small tree, so that the test is quick: the writers take nothing but their inputs and the epoch.
    small = tmp_path / "tree"
    (small / "fmi3").mkdir(parents=True)
    shutil.copyfile(tree / "Segway.fmu", small / "Segway.fmu")
    shutil.copyfile(tree / "fmi3" / "Segway.fmu", small / "fmi3" / "Segway.fmu")
    built = []
    for attempt in ("a", "b"):
        out = tmp_path / attempt
        out.mkdir()
        w = wheel.build(out, "0.1.0", small, ROOT / "python", b"licence", "text", 1_797_827_710)
        reproducible_zip.write(out / "tree.zip", reproducible_zip.tree_entries(small, "tree/"), 1_797_827_710)
        built.append((hashlib.sha256(w.read_bytes()).hexdigest(), hashlib.sha256((out / "tree.zip").read_bytes()).hexdigest()))
    assert built[0] == built[1]
    with zipfile.ZipFile(tmp_path / "a" / "tree.zip") as z:
        assert {i.date_time for i in z.infolist()} == {(2026, 12, 21, 4, 35, 10)}


def release(args, cwd):
    return subprocess.run(["bash", "scripts/release.sh", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120)


def test_the_release_command_refuses_a_dirty_tree_and_bad_arguments_before_building(tmp_path):
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
    (clone / "stray.txt").write_text("not committed")
    run = release([], clone)
    assert run.returncode == 1 and "dirty" in run.stderr and "stray.txt" in run.stderr, run.stderr
    run = release(["--bogus"], clone)
    assert run.returncode == 2 and "--bogus" in run.stderr
    run = release(["--out"], clone)
    assert run.returncode == 2 and "--out needs a folder" in run.stderr
    assert not (clone / "target").exists(), "nothing was built"
