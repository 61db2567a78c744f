"""The FMUs as a person sees them in fmpy's GUI (PySide6 on Qt's offscreen platform): what can be checked
without eyes. fmpy_gui_probe.py opens each FMI 2.0 archive in fmpy's main window, as File > Open does, presses
Simulate and reports what the window shows: the model's picture (the archive's model.png, the drawing of the
model), the variables table's units and descriptions (against the description fmpy reads), and the simulated
values (the Segway's x(20) against the reference of docs/model.md, 14.27733 m)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import read_model_description, simulate_fmu

from conftest import fmu_path

PROBE = Path(__file__).with_name("fmpy_gui_probe.py")


def shown_in_the_gui(identifier: str, tmp_path: Path) -> dict:
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", QTWEBENGINE_CHROMIUM_FLAGS="--no-sandbox")
    run = subprocess.run([sys.executable, str(PROBE), str(fmu_path(identifier))], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, f"fmpy's GUI failed ({run.returncode}):\n{run.stderr[-3000:]}"
    return json.loads(run.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("identifier", ["Segway", "SegwayPlant"])
def test_fmpys_gui_shows_the_picture_the_variables_with_units_and_descriptions_and_simulates(identifier, tmp_path):
    shown = shown_in_the_gui(identifier, tmp_path)
    width, height = shown["picture"] or (0, 0)
    assert width >= 100 and height >= 100, f"the model picture is missing or tiny: {shown['picture']}"
    description = read_model_description(str(fmu_path(identifier)))
    listed = shown["variables"]
    assert set(listed) == {v.name for v in description.modelVariables}
    for variable in description.modelVariables:
        assert listed[variable.name]["description"] == variable.description, variable.name
        assert (listed[variable.name]["unit"] or None) == variable.unit, variable.name
    assert listed["x"]["unit"] == "m" and listed["theta"]["unit"] == "rad"
    assert shown["simulated"] != "timed out" and shown["stop_time"] == 20.0, shown.get("simulated")
    if identifier == "Segway":
        assert abs(shown["simulated"]["x"] - 14.27733) < 5e-6, shown["simulated"]["x"]
    else:
        # The plant alone, no input: the GUI's run (500 samples over 20 s) is fmpy's simulate_fmu at those settings.
        direct = simulate_fmu(str(fmu_path(identifier)), stop_time=20.0, output_interval=20.0 / 500,
                              output=["x", "theta"])
        for name in ("x", "theta"):
            assert abs(shown["simulated"][name] - direct[name][-1]) <= 1e-9 * max(1.0, abs(direct[name][-1])), name
