"""The study's pictures (PNG, matplotlib's Agg backend: no display needed): heat maps over a two-parameter grid,
curves over a one-parameter grid (scatter plots for more), histograms and scatter plots of a Monte Carlo, and the
trajectories of the best and worst runs."""

from __future__ import annotations

import math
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


def _values(results: list[dict], metric: str) -> np.ndarray:
    """The metric per run as floats, NaN for a failed run (toppled: 1 or 0)."""
    out = []
    for r in results:
        v = r[metric]
        out.append(math.nan if r["error"] and metric != "toppled" else float(v))
    return np.array(out)


def heatmaps(path: Path, study, results: list[dict]):
    a, b = study.varied
    xs = sorted({row[a] for row in study.rows})
    ys = sorted({row[b] for row in study.rows})
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    for ax, metric in zip(axes.flat, HEATMAPS):
        grid = np.full((len(ys), len(xs)), math.nan)
        for row, value in zip(study.rows, _values(results, metric)):
            grid[ys.index(row[b]), xs.index(row[a])] = value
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
        ax.set_title(LABELS[metric], fontsize=10)
        ax.set_xlabel(a)
        ax.set_ylabel(b)
    failed = sum(1 for r in results if r["error"])
    fig.suptitle(f"{len(results)} runs over {a} x {b}" + (f" ({failed} failed: blank)" if failed else ""))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _edges(values: list[float]) -> np.ndarray:
    """Cell edges around sorted centres (one cell of width 1 for a single value)."""
    v = np.asarray(values, dtype=float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def varying(results: list[dict], metrics) -> list[str]:
    """The metrics that take more than one value over the runs (max |theta| is theta_i while the rider holds
    the rod, unless the rod swings farther after the release: often one value for a whole study)."""
    kept = []
    for metric in metrics:
        y = _values(results, metric)
        y = y[np.isfinite(y)]
        if y.size and np.ptp(y) > 0:
            kept.append(metric)
    return kept or list(metrics[:1])


def curves(path: Path, study, results: list[dict]):
    """Each figure against each varied parameter: a line for a one-parameter grid, points otherwise."""
    # x_target is x_final less the stop error: not shown again.
    metrics = varying(results, ("x_final", *SHOWN))
    fig, axes = plt.subplots(len(study.varied), len(metrics), figsize=(2.4 * len(metrics), 2.2 * len(study.varied)),
                             constrained_layout=True, squeeze=False)
    line = study.kind == "grid" and len(study.varied) == 1
    for i, name in enumerate(study.varied):
        x = np.array([row[name] for row in study.rows], dtype=float)
        for ax, metric in zip(axes[i], metrics):
            y = _values(results, metric)
            if line:
                ax.plot(x, y, "-o", markersize=3)
            else:
                ax.plot(x, y, ".", markersize=2, antialiased=False)
            ax.set_xlabel(name)
            ax.set_title(LABELS[metric], fontsize=8)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def histograms(path: Path, results: list[dict]):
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
        ax.set_title(LABELS[metric], fontsize=10)
        ax.set_ylabel("runs")
    toppled = sum(1 for r in results if r["toppled"])
    failed = sum(1 for r in results if r["error"])
    fig.suptitle(f"{len(results)} runs: {toppled} toppled or not at rest, {failed} failed")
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
    axes.flat[0].legend(fontsize=8)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def best_and_worst(results: list[dict]) -> tuple[int | None, int | None]:
    """The completed run that stops closest to its target among those that move and come to rest, and the
    worst: a toppled one (the largest tilt) or else the one that stops farthest from its target."""
    done = [i for i, r in enumerate(results) if not r["error"]]
    if not done:
        return None, None
    error = lambda i: abs(results[i]["stop_error"]) if math.isfinite(results[i]["stop_error"]) else math.inf
    # A run that never moves (theta_i = 0) stops exactly where it is: no example of the controller's work.
    resting = [i for i in done if not results[i]["toppled"] and results[i]["peak_torque"] > 0] or done
    best = min(resting, key=error)
    worst = max(done, key=lambda i: (results[i]["toppled"], results[i]["max_abs_theta"] if results[i]["toppled"]
                                     else error(i)))
    return best, worst


__all__ = ["heatmaps", "curves", "histograms", "trajectories", "best_and_worst", "OUTPUTS"]
