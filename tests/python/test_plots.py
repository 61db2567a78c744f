"""The study's pictures as a person reads them: every axis of a varied parameter labelled with the unit the FMU's
description gives it, ticks at the values run (not at values that were never run), and a panel with nothing to
show saying so in words. Drawn from a small grid run through the Segway FMU with fmpy, the figure inspected."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from conftest import fmu_path
from segway_study import plots


@pytest.fixture(scope="module")
def units():
    return plots.parameter_units(read_model_description(str(fmu_path("Segway"))))


def test_the_units_are_the_descriptions(units):
    description = {v.name: v for v in read_model_description(str(fmu_path("Segway"))).modelVariables}
    assert units["theta_i"] == "rad" and units["t_hold"] == "s" and units["rod_mass"] == "kg"
    assert all(description[name].causality == "parameter" for name in units)
    assert "dynamics" not in units, "an enumeration has no unit"


def grid_results(theta_is, t_holds) -> dict:
    """The columns of a study over theta_i x t_hold, from fmpy's runs of the Segway FMU (the paper's 20 s)."""
    columns = {"run": [], "theta_i": [], "t_hold": [], "x_final": [], "x_target": [], "stop_error": [],
               "settling_time": [], "peak_torque": [], "peak_jerk": [], "max_abs_theta": [], "toppled": [],
               "error": []}
    for theta_i in theta_is:
        for t_hold in t_holds:
            r = simulate_fmu(str(fmu_path("Segway")), start_values={"theta_i": theta_i, "t_hold": t_hold},
                             stop_time=20.0, output_interval=0.05, output=["x", "x_target", "torque", "theta"])
            columns["run"].append(len(columns["run"]))
            columns["theta_i"].append(theta_i)
            columns["t_hold"].append(t_hold)
            columns["x_final"].append(r["x"][-1])
            columns["x_target"].append(r["x_target"][-1])
            columns["stop_error"].append(r["x"][-1] - r["x_target"][-1])
            columns["settling_time"].append(math.nan)
            columns["peak_torque"].append(float(np.abs(r["torque"]).max()))
            columns["peak_jerk"].append(math.nan)
            columns["max_abs_theta"].append(float(np.abs(r["theta"]).max()))
            columns["toppled"].append(False)
            columns["error"].append("")
    return columns


def test_heatmaps_label_units_tick_the_values_run_and_say_when_nothing_toppled(units):
    theta_is, t_holds = (0.1, 0.2, 0.3, 0.4), (1.0, 3.5, 6.0)
    fig = plots.heatmap_figure(["theta_i", "t_hold"], grid_results(theta_is, t_holds), units)
    panels = {ax.get_title().replace("\n", " "): ax for ax in fig.axes if ax.get_title()}
    for title, ax in panels.items():
        assert ax.get_xlabel() == "theta_i (rad)" and ax.get_ylabel() == "t_hold (s)", title
    shown = panels[plots.LABELS["x_final"]]
    assert np.allclose(shown.get_xticks(), theta_is) and np.allclose(shown.get_yticks(), t_holds)
    # The 3-point axis spans its cells only (from 1 - 1.25 to 6 + 1.25), with no tick between the values run.
    low, high = shown.get_ylim()
    assert math.isclose(low, -0.25) and math.isclose(high, 7.25), (low, high)
    toppled = panels[plots.LABELS["toppled"]]
    assert not toppled.collections, "no colour mesh where nothing toppled"
    assert any("no run toppled" in text.get_text() for text in toppled.texts)
    # No settling time is given here: that panel says so too.
    settling = panels[plots.LABELS["settling_time"]]
    assert any("no run gave a value" in text.get_text() for text in settling.texts)
    assert len(shown.collections) == 1, "a drawn panel has its mesh"
    plots.plt.close(fig)


def test_ticks_at_keeps_the_values_run_or_every_kth_of_them():
    values = np.linspace(0.0, 0.61, 36)
    ticks = plots._ticks_at(values)
    assert len(ticks) <= plots.MAX_TICKS and ticks[0] == values[0] and set(ticks) <= set(values)
    assert list(plots._ticks_at(np.array([1.0, 3.5, 6.0]))) == [1.0, 3.5, 6.0]
