"""The FMI cross-check tree of target/fmu/cross-check/: the folders the main command writes for every FMU
(fmus/...), fmpy's import of each (results/..., written here by cross_check_import.py), both checked by fmpy's
own cross-check validator, and fmpy's results against the exporter's reference results far tighter than that
validator's 10 % band."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy.cross_check.validate_vendor_repo import read_csv, validate_repo

from conftest import FMU_DIR, PACK_HINT, fmu_path, report
from cross_check_import import import_all, model_folders

# fmpy's validator imports from a SciPy namespace that SciPy deprecated; that is fmpy's to mend.
pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

ROOT = FMU_DIR / "cross-check"
MODELS = {"SegwayPlant", "SegwayController", "Segway"}
# The cross-check platforms an archive's FMI 2.0 folders can have (the only ones fmpy's validator accepts).
PLATFORMS = {"darwin64", "linux64", "win64"}
# fmpy's CVode at RelTol = 1e-8 against the references, ten times what was measured (the controller has no
# states: its outputs are its inputs' law, exact).
ME_BAR = {"SegwayPlant": 5e-6, "SegwayController": 1e-12, "Segway": 5e-6}


@pytest.fixture(scope="module")
def imported():
    if not (ROOT / "fmus").is_dir():
        pytest.fail(f"{ROOT / 'fmus'} is missing: {PACK_HINT}", pytrace=False)
    return import_all(ROOT)


def test_every_fmu_has_its_folders_with_the_packed_fmu():
    folders = model_folders(ROOT, "linux64")
    assert sorted((f.parts[-5], f.name) for f in folders) == sorted((i, m) for i in ("cs", "me") for m in MODELS)
    for folder in model_folders(ROOT):
        assert folder.parts[-6:-1] == ("2.0", folder.parts[-5], folder.parts[-4], "segway-fmu", folder.parts[-2])
        assert folder.parts[-4] in PLATFORMS
        assert (folder / f"{folder.name}.fmu").read_bytes() == fmu_path(folder.name).read_bytes()
        assert (folder / "ReadMe.txt").read_text().strip()
        # A model with inputs ships them; the closed loop has none.
        assert (folder / f"{folder.name}_in.csv").is_file() == (folder.name != "Segway")


def test_fmpy_reproduces_every_reference(imported):
    for out, problem in imported:
        assert problem is None, f"{out}: {problem}"
        assert (out / "passed").is_file() and (out / "ReadMe.txt").is_file()


def test_the_tree_validates_under_fmpys_cross_check_rules(imported):
    fmu_count, result_count, problems = validate_repo(str(ROOT))
    assert problems == []
    # Six FMU folders per platform packed (see test_platforms.py for which), fmpy's six results of linux64.
    platforms = {f.parts[-4] for f in model_folders(ROOT)}
    assert (fmu_count, result_count) == (6 * len(platforms), 6)


def test_fmpy_results_equal_the_exporters_own_references(imported):
    # The references are the exporter's own runs of these FMUs: this checks that fmpy and the exporter agree,
    # and is no independent reference; test_the_references_are_the_papers_scenario holds them to docs/model.md.
    for out, _ in imported:
        model, interface = out.name, out.parts[-7]
        (folder,) = [f for f in model_folders(ROOT, "linux64") if f.name == model and f.parts[-5] == interface]
        reference = read_csv(str(folder / f"{model}_ref.csv"))
        result = read_csv(str(out / f"{model}_out.csv"))
        if interface == "me":
            # fmpy records an event's time twice (before and after it): compare the row after.
            result = result[np.searchsorted(result["time"], reference["time"], side="right") - 1]
        assert np.array_equal(result["time"], reference["time"]), f"{model}: the time grids differ"
        worst = 0.0
        for name in reference.dtype.names[1:]:
            ref, res = reference[name], result[name]
            scale = np.maximum(np.abs(ref), 1.0)
            worst = max(worst, float(np.max(np.abs(res - ref) / scale)))
        report(f"cross-check {model} ({interface.upper()}): fmpy's result against the exporter's reference, worst "
               f"|difference|/max(|ref|, 1) = {worst:.1e} over {reference.size} rows")
        if interface == "cs":
            # The reference applies the inputs as fmpy reads them (interpolated with fmpy's weights) and runs the
            # same code in-process, so through fmpy and the C ABI the FMU gives the same bits.
            assert worst == 0.0, model
        else:
            # fmpy's CVode at RelTol = 1e-8 integrates the same right-hand side.
            assert worst <= ME_BAR[model], model


def test_the_references_are_the_papers_scenario():
    folders = {f.name: f for f in model_folders(ROOT, "linux64") if f.parts[-5] == "cs"}
    segway = read_csv(str(folders["Segway"] / "Segway_ref.csv"))
    at = lambda t: segway[np.argmin(np.abs(segway["time"] - t))]
    # docs/model.md's reference table (tight-tolerance integration, exact switch).
    assert abs(at(3.0)["x"] - 6.544749) < 1e-6 and abs(at(3.0)["v"] - 2.416747) < 1e-6
    assert abs(at(20.0)["x"] - 14.27733) < 1e-5 and abs(at(20.0)["x_target"] - 14.27834) < 1e-5
    plant = read_csv(str(folders["SegwayPlant"] / "SegwayPlant_ref.csv"))
    held = plant[plant["time"] <= 1.5]
    # While the rider holds it the rod stays at its start tilt and does not turn; free, the torque turns it back.
    assert np.all(held["theta"] == np.pi / 12) and np.all(held["omega"] == 0.0)
    assert plant["theta"][-1] < 0.0
    controller = read_csv(str(folders["SegwayController"] / "SegwayController_ref.csv"))
    assert set(controller["mode"][controller["time"] < 3.0]) == {1} and set(controller["mode"][controller["time"] > 3.0]) == {2}
