"""The study's pictures (PNG, matplotlib's Agg backend: no display needed): heat maps over a two-parameter grid,
curves over a one-parameter grid (scatter plots for more), histograms and scatter plots of a Monte Carlo, and the
trajectories of the best and worst runs. They are drawn from the results as columns (`results.read_columns`, of
runs.csv or of the Parquet dataset alike)."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .runner import OUTPUTS, Trajectory  # noqa: E402

DPI = 72

# What each figure shows, with its unit.
LABELS = {
    "stop_error": "stop error x_final - x_target (m)",
    "x_final": "x_final (m)",
    "x_target": "x_target (m)",
    "settling_time": "settling time (s)",
    "peak_torque": "peak |torque| (N.m)",
    "peak_jerk": "peak |jerk| after the release (m/s^3)",
    "max_abs_theta": "max |theta| (rad)",
    "toppled": "toppled or not at rest",
}
SHOWN = ("stop_error", "settling_time", "peak_torque", "peak_jerk", "max_abs_theta", "toppled")
# In a heat map max |theta| is mostly theta_i, held by the rider: show how far the Segway went instead.
HEATMAPS = ("x_final", "stop_error", "settling_time", "peak_torque", "peak_jerk", "toppled")


# The most ticks an axis of the values run carries; beyond it, every k-th value is labelled.
MAX_TICKS = 6


def parameter_units(description) -> dict[str, str]:
    """{parameter: unit} of the FMU's parameters that have a unit, from its description (fmpy's), for the axes."""
    units = {}
    for v in description.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        if v.causality == "parameter" and unit:
            units[v.name] = unit
    return units


def _axis_label(name: str, units: dict[str, str] | None) -> str:
    unit = (units or {}).get(name)
    return f"{name} ({unit})" if unit else name


def _title(ax, text: str, width: int, fontsize: int):
    """A panel's title, wrapped to lines of at most `width` characters so that it fits above its panel."""
    ax.set_title("\n".join(textwrap.wrap(text, width)), fontsize=fontsize)


def _ticks_at(values: np.ndarray) -> np.ndarray:
    """The values run, or every k-th of them (the first and the last among them) when there are many."""
    if len(values) <= MAX_TICKS:
        return values
    every = math.ceil((len(values) - 1) / (MAX_TICKS - 1))
    return values[::every]


def _nothing_to_show(ax, text: str):
    """A panel with no value to draw says so in words, instead of an empty square."""
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", fontsize=11, wrap=True)
    ax.set_xticks([])
    ax.set_yticks([])


def _failed(results: dict) -> np.ndarray:
    return np.array([bool(e) for e in results["error"]], dtype=bool)


def _values(results: dict, metric: str) -> np.ndarray:
    """The metric per run as floats, NaN for a failed run (toppled: 1 or 0)."""
    values = np.asarray(results[metric], dtype=float)
    return values if metric == "toppled" else np.where(_failed(results), math.nan, values)


def heatmaps(path: Path, varied: list[str], results: dict, units: dict[str, str] | None = None):
    """One panel per figure over the grid of the two varied parameters; `units` ({parameter: unit}, see
    `parameter_units`) labels the axes, whose ticks are at the values run."""
    fig = heatmap_figure(varied, results, units)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def heatmap_figure(varied: list[str], results: dict, units: dict[str, str] | None = None):
    """The figure `heatmaps` writes."""
    a, b = varied
    xs, x_at = np.unique(np.asarray(results[a], dtype=float), return_inverse=True)
    ys, y_at = np.unique(np.asarray(results[b], dtype=float), return_inverse=True)
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    for ax, metric in zip(axes.flat, HEATMAPS):
        grid = np.full((len(ys), len(xs)), math.nan)
        grid[y_at, x_at] = _values(results, metric)
        _title(ax, LABELS[metric], 48, 10)
        ax.set_xlabel(_axis_label(a, units))
        ax.set_ylabel(_axis_label(b, units))
        if metric == "toppled" and not np.nansum(grid):
            _nothing_to_show(ax, "no run toppled:\nevery run came to rest")
            continue
        if not np.isfinite(grid).any():
            _nothing_to_show(ax, "no run gave a value")
            continue
        cmap = "Reds" if metric == "toppled" else ("coolwarm" if metric == "stop_error" else "viridis")
        kwargs = {}
        if metric == "stop_error" and np.isfinite(grid).any():
            span = np.nanmax(np.abs(grid)) or 1.0
            kwargs = {"vmin": -span, "vmax": span}
        if metric == "toppled":
            kwargs = {"vmin": 0, "vmax": 1}
        mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(grid), cmap=cmap, shading="flat",
                             **kwargs)
        fig.colorbar(mesh, ax=ax)
        ax.set_xticks(_ticks_at(xs), [f"{x:.3g}" for x in _ticks_at(xs)])
        ax.set_yticks(_ticks_at(ys), [f"{y:.3g}" for y in _ticks_at(ys)])
    failed = int(_failed(results).sum())
    fig.suptitle(f"{len(results['run'])} runs over {a} x {b}" + (f" ({failed} failed: blank)" if failed else ""))
    return fig


def _edges(values: list[float]) -> np.ndarray:
    """Cell edges around sorted centres (one cell of width 1 for a single value)."""
    v = np.asarray(values, dtype=float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def varying(results: dict, metrics) -> list[str]:
    """The metrics that take more than one value over the runs (max |theta| is theta_i while the rider holds
    the rod, unless the rod swings farther after the release: often one value for a whole study)."""
    kept = []
    for metric in metrics:
        y = _values(results, metric)
        y = y[np.isfinite(y)]
        if y.size and np.ptp(y) > 0:
            kept.append(metric)
    return kept or list(metrics[:1])


def curves(path: Path, kind: str, varied: list[str], results: dict, units: dict[str, str] | None = None):
    """Each figure against each varied parameter: a line for a one-parameter grid, points otherwise; `units`
    ({parameter: unit}, see `parameter_units`) labels the x axes."""
    # x_target is x_final less the stop error: not shown again.
    metrics = varying(results, ("x_final", *SHOWN))
    fig, axes = plt.subplots(len(varied), len(metrics), figsize=(3.1 * len(metrics), 2.6 * len(varied)),
                             constrained_layout=True, squeeze=False)
    line = kind == "grid" and len(varied) == 1
    for i, name in enumerate(varied):
        x = np.asarray(results[name], dtype=float)
        for ax, metric in zip(axes[i], metrics):
            y = _values(results, metric)
            if line:
                ax.plot(x, y, "-o", markersize=3)
                values = np.unique(x)
                ax.set_xticks(_ticks_at(values), [f"{v:.3g}" for v in _ticks_at(values)])
            else:
                ax.plot(x, y, ".", markersize=2, antialiased=False)
            ax.set_xlabel(_axis_label(name, units), fontsize=10)
            _title(ax, LABELS[metric], 30, 10)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def histograms(path: Path, results: dict):
    metrics = varying(results, ("x_final", "x_target", *SHOWN[:-1]))
    rows = math.ceil(len(metrics) / 3)
    fig, axes = plt.subplots(rows, 3, figsize=(12, 3 * rows), constrained_layout=True, squeeze=False)
    for ax in axes.flat[len(metrics):]:
        ax.axis("off")
    for ax, metric in zip(axes.flat, metrics):
        y = _values(results, metric)
        y = y[np.isfinite(y)]
        if y.size:
            ax.hist(y, bins=min(40, max(5, y.size // 10)))
        _title(ax, LABELS[metric], 48, 10)
        ax.set_ylabel("runs")
    toppled = int(np.asarray(results["toppled"], dtype=bool).sum())
    failed = int(_failed(results).sum())
    fig.suptitle(f"{len(results['run'])} runs: {toppled} toppled or not at rest, {failed} failed")
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def trajectories(path: Path, picked: list[tuple[str, Trajectory]]):
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), constrained_layout=True)
    units = {"x": "m", "v": "m/s", "theta": "rad", "torque": "N.m"}
    for ax, name in zip(axes.flat, ("x", "v", "theta", "torque")):
        for label, trajectory in picked:
            ax.plot(trajectory.t, trajectory.column(name), label=label, linewidth=1)
        ax.set_title(f"{name} ({units[name]})", fontsize=10)
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    # Below the panels, where a label that says why its run was picked has the figure's whole width.
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", fontsize=9)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


__all__ = ["heatmaps", "curves", "histograms", "trajectories", "parameter_units", "OUTPUTS"]
