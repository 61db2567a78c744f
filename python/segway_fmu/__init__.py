"""The Segway FMUs of segway-fmu, installed: every FMI 2.0 and FMI 3.0 archive (each with every platform's
binary) and the two SSP systems, as files to hand to an FMI importer.

    import fmpy, segway_fmu
    result = fmpy.simulate_fmu(segway_fmu.path("Segway"), stop_time=20.0, output=["x"])
    result["x"][-1]                               # 14.2773299408 m

`path(model, fmi=3)` gives the FMI 3.0 archive; `ssp("Segway")` and `ssp("SegwayME")` the system files;
`models()` the models there are. The archives are the release bundle's, byte for byte (its SHA256SUMS holds for
them). The wheel was made by the project's release command (scripts/release.sh)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["path", "ssp", "models", "FOLDER"]

#: Where the archives are: FMI 2.0 in this folder, FMI 3.0 in its fmi3/ (the layout of the release bundle).
FOLDER = Path(__file__).resolve().parent / "fmus"


def models() -> list[str]:
    """The model identifiers there are archives of (FMI 2.0's; FMI 3.0 has the same)."""
    return sorted(p.stem for p in FOLDER.glob("*.fmu"))


def path(model: str = "Segway", fmi: int = 2) -> str:
    """The archive of `model` (Segway, SegwayController or SegwayPlant) for FMI `fmi` (2 or 3), as a path string
    fmpy, FMPy's GUI or any importer takes. Refuses an unknown model or standard, naming what there is."""
    if fmi not in (2, 3):
        raise ValueError(f"fmi={fmi!r}: the archives are FMI 2 or FMI 3")
    folder = FOLDER if fmi == 2 else FOLDER / "fmi3"
    archive = folder / f"{model}.fmu"
    if not archive.is_file():
        raise ValueError(f"model={model!r}: no such archive; the models are {', '.join(models())}")
    return str(archive)


def ssp(system: str = "Segway") -> str:
    """The SSP file `system` (Segway: the controller wired to the plant in Co-Simulation; SegwayME: the same
    system for a Model Exchange master)."""
    file = FOLDER / f"{system}.ssp"
    if not file.is_file():
        names = ", ".join(sorted(p.stem for p in FOLDER.glob("*.ssp")))
        raise ValueError(f"system={system!r}: no such SSP file; the systems are {names}")
    return str(file)
