"""The release bundle from what the packer wrote: `python scripts/release/bundle.py --pack DIR --out DIR --name
NAME --version V` copies every file the pack step wrote (the FMI 2.0 and FMI 3.0 archives, in whatever folders the
packer put them, the SSP files and the cross-check tree), adds LICENSE, CHANGELOG.md, a text for users
(README.txt), the wheel (scripts/release/wheel.py) and SHA256SUMS over every other file, and zips the tree as
NAME.zip with everything under NAME/. scripts/release.sh runs it; every byte follows from the packed files, the
repository's files and SOURCE_DATE_EPOCH."""

from __future__ import annotations

import argparse
import hashlib
import shutil
import sys
import zipfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import reproducible_zip  # noqa: E402
import wheel  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SUMS = "SHA256SUMS"
#: What each model is, for the user text.
MODELS = {
    "Segway": "the closed loop in one FMU (plant and controller, the mode switch exact at t_hold): take it for "
              "the paper's scenario in any master",
    "SegwayPlant": "the wheel and rod alone, driven by a wheel torque, with the rider's hold: take it to embed "
                   "the plant in a system of your own",
    "SegwayController": "the two-mode state-feedback controller: wire it to SegwayPlant (as Segway.ssp does)",
}


def platforms_of(archive: Path) -> list[str]:
    """The binary folders an archive carries, read from the archive."""
    with zipfile.ZipFile(archive) as z:
        return sorted({n.split("/")[1] for n in z.namelist() if n.startswith("binaries/") and n.count("/") >= 2})


def user_text(tree: Path, name: str, version: str, not_packed: str) -> str:
    """README.txt: what each file is, which to take for what, the first fmpy lines, and which tool gives which
    answer (the figures of docs/tools-and-interfaces.md and docs/model.md)."""
    fmi2 = sorted(tree.glob("*.fmu"))
    fmi3 = sorted(tree.glob("fmi3/*.fmu"))
    other = sorted(p for p in tree.glob("*/*.fmu") if p.parent.name not in ("fmi3",))
    lines = [
        f"{name}: the Segway FMUs of segway-fmu {version}",
        "",
        "A planar two-wheeled Segway, its two-mode controller and their closed loop as FMI 2.0 and FMI 3.0 FMUs.",
        "Every archive serves Co-Simulation and Model Exchange from one binary per platform. MIT licence",
        "(LICENSE; every archive carries it in documentation/licenses/license.txt). Check the files first:",
        "    sha256sum -c SHA256SUMS",
        "",
        "FILES",
        "",
    ]
    def listing(archives: list[Path]) -> None:
        for a in archives:
            lines.append(f"  {a.relative_to(tree).as_posix():34} {', '.join(platforms_of(a))}")
    lines.append("FMI 2.0 archives (binaries/ folders: win64 Windows x86_64, linux64 Linux x86_64, darwin64 macOS")
    lines.append("Intel and Apple silicon in one universal binary, aarch64-linux Linux ARM for FMI 3.0-style loaders):")
    listing(fmi2)
    lines.append("FMI 3.0 archives (binaries/<arch>-<os>, FMI 3.0's platform tuples):")
    listing(fmi3)
    if other:
        lines.append("FMI 2.0 archives for Linux ARM (their linux64 holds the aarch64 binary, where FMI 2.0")
        lines.append("importers on ARM look):")
        listing(other)
    lines += [
        "",
        "  " + ", ".join(f"{m}.fmu" for m in MODELS) + ":",
        *(f"    {m}: {text}" for m, text in MODELS.items()),
        "  Segway.ssp     SegwayController wired to SegwayPlant, the paper's parameters (SSP 1.0, Co-Simulation)",
        "  SegwayME.ssp   the same system for a Model Exchange master (OMSimulator's strongly coupled annotation)",
        "  cross-check/   the FMI cross-check tree: each FMU with its inputs, options and the exporter's results",
        f"  {wheel.wheel_name(version)}",
        "                 the archives and the study tool for Python: pip install it, then",
        "                 segway_fmu.path(\"Segway\") (FMI 2.0) or segway_fmu.path(\"Segway\", fmi=3) gives the",
        "                 archive's path; pip install it with [study] for the segway-study command (Dask)",
        "  CHANGELOG.md   what each version holds;  LICENSE  the MIT licence;  SHA256SUMS  every file's hash",
        "",
        "WHICH ARCHIVE",
        "",
        "  FMI 2.0 importers (fmpy, OMSimulator, Simulink, Dymola): the top-level .fmu files. On Linux ARM an FMI",
        "  2.0 importer looks in linux64, which holds the x86_64 binary: take the FMI 2.0 archives of the folder",
        "  named for Linux ARM if present in this bundle (see FILES), or the FMI 3.0 archives.",
        "  FMI 3.0 importers: fmi3/*.fmu, which carry every platform under FMI 3.0's own names.",
        "",
        "FIRST LINES WITH FMPY (pip install fmpy)",
        "",
        "    import fmpy",
        "    result = fmpy.simulate_fmu(\"Segway.fmu\", stop_time=20.0, output=[\"x\"])",
        "    print(result[\"x\"][-1])        # 14.2773299408 m, the continuous closed loop's x(20)",
        "    me = fmpy.simulate_fmu(\"Segway.fmu\", fmi_type=\"ModelExchange\", relative_tolerance=1e-10,",
        "                            stop_time=20.0, output_interval=0.01, output=[\"x\"])",
        "",
        "WHAT EACH TOOL GIVES (x(20) of Segway.fmu against 14.2773299408 m)",
        "",
        "  fmpy simulate_fmu, Co-Simulation, any step:           2.1e-11   the reference answer",
        "  fmpy, Model Exchange, CVode at relative_tolerance 1e-8: 1.1e-7 (fmpy's default 1e-5: 1.0e-4)",
        "  fmpy, Model Exchange, Euler at 1 ms:                   6.4e-6   (first order)",
        "  fmpy.ssp.simulate_ssp, Segway.ssp at 10 ms / 1 ms:     5.7e-2 / 7.7e-3 (its one-step delay)",
        "  fmusim (Reference-FMUs), Co-Simulation:                3.5e-11; its Model Exchange CVODE integrates",
        "                                                         across the rider letting go: take --solver euler",
        "  fmi-sim 0.7.0, Co-Simulation / Model Exchange (Euler): 2.1e-11 / 6.2e-5",
        "  SegwayPlant.fmu with cross-check/.../SegwayPlant_in.csv: x(2.5) = 3.97815 m",
        "",
        "The project's documentation (docs/tools-and-interfaces.md, docs/model.md) gives every figure and how it was measured.",
    ]
    if not_packed:
        lines += ["", f"LOCAL BUNDLE, NOT A RELEASE: {not_packed}"]
    return "\n".join(lines) + "\n"


def sha256sums(tree: Path) -> str:
    """`sha256sum -c`'s format over every file of the tree but SHA256SUMS, sorted by path."""
    files = sorted(p for p in tree.rglob("*") if p.is_file() and p.relative_to(tree).as_posix() != SUMS)
    return "".join(f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.relative_to(tree).as_posix()}\n" for p in files)


def assemble(pack: Path, out: Path, name: str, version: str, not_packed: str) -> Path:
    if not any(pack.glob("*.fmu")):
        raise SystemExit(f"--pack {pack}: no .fmu there (the pack step writes them)")
    tree = out / name
    if tree.exists():
        shutil.rmtree(tree)
    shutil.copytree(pack, tree)
    for file in ("LICENSE", "CHANGELOG.md"):
        shutil.copyfile(ROOT / file, tree / file)
    text = user_text(tree, name, version, not_packed)
    (tree / "README.txt").write_text(text)
    epoch = reproducible_zip.source_date_epoch()
    wheel.build(tree, version, tree, ROOT / "python", (ROOT / "LICENSE").read_bytes(), text, epoch)
    (tree / SUMS).write_text(sha256sums(tree))
    zip_path = out / f"{name}.zip"
    reproducible_zip.write(zip_path, reproducible_zip.tree_entries(tree, f"{name}/"), epoch)
    return zip_path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bundle.py", description=__doc__.splitlines()[0])
    p.add_argument("--pack", type=Path, required=True, help="the folder the pack step wrote")
    p.add_argument("--out", type=Path, required=True, help="where NAME/ and NAME.zip are written")
    p.add_argument("--name", required=True, help="the bundle's name, e.g. segway-fmu-0.1.0")
    p.add_argument("--version", required=True, help="the crate's version")
    p.add_argument("--not-packed", default="", help="what a local bundle lacks, stated in its README.txt")
    args = p.parse_args(argv)
    if not args.pack.is_dir():
        p.error(f"--pack {args.pack}: not a folder")
    if "/" in args.name or not args.name.startswith("segway-fmu-"):
        p.error(f"--name {args.name!r}: a bundle's name is segway-fmu-<version>[...], without a folder")
    zip_path = assemble(args.pack, args.out, args.name, args.version, args.not_packed)
    print(f"wrote {zip_path} ({zip_path.stat().st_size} bytes) and {args.out / args.name}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
