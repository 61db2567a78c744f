"""Draws the Segway model with the signs every equation of docs/model.md depends on: the wheel at position x, the rod
tilted by θ (positive toward +x), the wheel torque T (positive drives the wheel toward +x) and its reaction −K·T on
the rod, and the rider's hold. It writes the same drawing twice, as docs/model.svg (shown by the README and
docs/model.md) and as docs/model.png (the archives' icon: FMI 2.0's model.png, FMI 3.0's terminalsAndIcons/icon.png,
which tools display and which must be a PNG). Both are committed; run this after changing the drawing:

    .venv/bin/python scripts/draw_model.py

Matplotlib (pinned in tests/python/requirements.txt) makes both files, with their dates left out so that the
same drawing gives the same bytes."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
INK, ACCENT, TORQUE, MUTED = "#1f2933", "#1565c0", "#c62828", "#7b8794"
THETA = math.radians(20)  # the drawn tilt (not to scale: the model's rod is 40 wheel radii long)


def arc_arrow(ax, centre, radius, start_deg, end_deg, colour):
    """An arrow along a circle about `centre` from start_deg to end_deg (degrees counter-clockwise from +x; the
    arrow turns clockwise when end_deg < start_deg), its head at end_deg."""
    steps = 40
    angles = [math.radians(start_deg + (end_deg - start_deg) * i / steps) for i in range(steps + 1)]
    xs = [centre[0] + radius * math.cos(a) for a in angles]
    ys = [centre[1] + radius * math.sin(a) for a in angles]
    ax.plot(xs[:-2], ys[:-2], color=colour, lw=2, solid_capstyle="round")
    ax.annotate("", xy=(xs[-1], ys[-1]), xytext=(xs[-4], ys[-4]),
                arrowprops=dict(arrowstyle="-|>,head_length=0.7,head_width=0.35", color=colour, lw=2))


def draw(ax):
    ax.set_xlim(-1.75, 2.45)
    ax.set_ylim(-0.55, 2.6)
    ax.set_aspect("equal")
    ax.axis("off")
    radius, axle = 0.42, (0.0, 0.42)
    rod = 1.75
    top = (axle[0] + rod * math.sin(THETA), axle[1] + rod * math.cos(THETA))

    # The ground and the position x of the axle, measured from where it started.
    ax.plot([-1.7, 2.4], [0, 0], color=INK, lw=1.5)
    for i in range(17):
        u = -1.65 + 0.25 * i
        ax.plot([u, u - 0.12], [0, -0.1], color=MUTED, lw=0.8)
    ax.plot([-1.35, -1.35], [-0.05, -0.33], color=INK, lw=1)
    ax.annotate("", xy=(axle[0], -0.27), xytext=(-1.35, -0.27),
                arrowprops=dict(arrowstyle="-|>,head_length=0.6,head_width=0.3", color=ACCENT, lw=1.6))
    ax.text(-0.68, -0.48, "x > 0", color=ACCENT, ha="center", va="center", fontsize=13)
    ax.plot([axle[0], axle[0]], [-0.05, -0.33], color=INK, lw=1)

    # The wheel, its radius, and the torque T on it: positive turns it clockwise, rolling it toward +x.
    ax.add_patch(Circle(axle, radius, fill=False, color=INK, lw=2.2))
    ax.plot([axle[0], axle[0] - radius * math.sin(math.radians(50))],
            [axle[1], axle[1] - radius * math.cos(math.radians(50))], color=MUTED, lw=1)
    ax.text(-0.27, 0.33, "R", color=MUTED, fontsize=11, ha="center", va="center")
    ax.add_patch(Circle(axle, 0.035, color=INK))
    arc_arrow(ax, axle, radius + 0.13, 225, 115, TORQUE)  # clockwise: the wheel rolls toward +x
    ax.text(-0.95, 0.72, "T > 0", color=TORQUE, fontsize=13, ha="center", va="center")

    # The rod, tilted by θ from the vertical toward +x, and the reaction −K·T that turns it back.
    ax.plot([axle[0], axle[0]], [axle[1], axle[1] + rod * 1.02], color=MUTED, lw=1, ls=(0, (4, 3)))
    ax.plot([axle[0], top[0]], [axle[1], top[1]], color=INK, lw=5, solid_capstyle="round")
    arc_arrow(ax, axle, 0.95, 90, 90 - math.degrees(THETA), ACCENT)  # from the vertical to the rod
    ax.text(0.48, 1.42, "θ > 0", color=ACCENT, fontsize=13, ha="left", va="center")
    arc_arrow(ax, axle, 0.68, 25, 62, TORQUE)  # counter-clockwise: the reaction turns the rod back
    ax.text(0.74, 0.78, "−K·T", color=TORQUE, fontsize=13, ha="left", va="center")
    ax.text(top[0] - 0.32, top[1] - 0.38, "l", color=MUTED, fontsize=12, style="italic")

    # The rider's hold: while `hold` is true θ stays at θ_i and ω = 0.
    ax.add_patch(Circle(top, 0.1, color=ACCENT, alpha=0.85))
    ax.text(top[0] + 0.17, top[1] + 0.02, "rider holds\nθ = θ_i until t_hold", color=INK, fontsize=11,
            ha="left", va="center", linespacing=1.2)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs", help="folder for model.svg and model.png")
    args = parser.parse_args()
    if not args.out.is_dir():
        parser.error(f"--out {args.out}: no such folder")
    plt.rcParams.update({"svg.fonttype": "none", "svg.hashsalt": "segway-model", "font.family": "DejaVu Sans"})
    fig = plt.figure(figsize=(4.2, 3.15))
    ax = fig.add_axes((0, 0, 1, 1))
    draw(ax)
    fig.savefig(args.out / "model.svg", metadata={"Date": None, "Creator": None})
    fig.savefig(args.out / "model.png", dpi=80, metadata={"Software": None})
    plt.close(fig)
    print(f"wrote {args.out / 'model.svg'} and {args.out / 'model.png'}")


if __name__ == "__main__":
    main()
