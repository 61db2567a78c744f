"""The benchmark report: the tables of one run (rust.json from `cargo bench --bench segway`, fmpy.json from
fmpy_bench.py) as Markdown, and the plots as SVG.

    python report.py --results DIR --report REPORT.md --plots PLOT_DIR [--commit HASH]

The report gives the figures of this one run only; an earlier run's are in the history of the committed report.
"""

import argparse
import json
import math
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Plots that do not change when the figures do not: no date, a fixed id salt.
plt.rcParams["svg.hashsalt"] = "segway-fmu"
SVG_METADATA = {"Date": None}


def med(s, digits=0):
    return f"{s['median']:.{digits}f}"


def spread(s, digits=0):
    """'median [q1, q3]'."""
    return f"{s['median']:.{digits}f} [{s['q1']:.{digits}f}, {s['q3']:.{digits}f}]"


def sci(x, digits=1):
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}e}"


def relpath(path, start):
    return os.path.relpath(path, start).replace(os.sep, "/")


# ---------------------------------------------------------------------------------------------------------------
# Plots


def finite_points(points):
    return [(p["work"], p["error"]) for p in points if p["error"] is not None and p["error"] > 0]


def plot_curve(ax, points, style, label):
    xy = finite_points(points)
    if xy:
        ax.loglog([w for w, _ in xy], [e for _, e in xy], style, label=label, markersize=4)


def plot_one_step(precision, path):
    rows = precision["one_step"]["rows"]
    columns = min(3, len(rows))
    lines = math.ceil(len(rows) / columns)
    fig, axes = plt.subplots(lines, columns, figsize=(4.2 * columns, 3.4 * lines), squeeze=False)
    for ax, row in zip(axes.flat, rows):
        plot_curve(ax, row["stepper_curve"], "o-", "extrapolation stepper, rtol 1e-3 … 1e-13")
        plot_curve(ax, row["rk4_curve"], "s--", "RK4, 1 … 2^k substeps")
        ours = row["stepper"][0]
        if ours["error"]:
            ax.loglog([ours["work"]], [ours["error"]], "r*", markersize=12, label="the plant (rtol 1e-12)")
        ax.axhline(1e-9, color="grey", lw=0.8, ls=":", label="the plant's bar (1e-9)")
        if row["reference_uncertainty"]:
            ax.axhline(row["reference_uncertainty"], color="k", lw=0.6, ls="-.", label="reference uncertainty")
        ax.set_title(f"one step of h = {row['h']:g} s")
        ax.set_xlabel("right-hand-side evaluations")
        ax.set_ylabel("error")
        ax.grid(True, which="major", alpha=0.3)
    for ax in list(axes.flat)[len(rows):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle("SegwayPlant, one communication step: error against work (worst of three start states)")
    fig.tight_layout()
    fig.savefig(path, metadata=SVG_METADATA)
    plt.close(fig)


def plot_closed_loop(precision, path):
    loop = precision["closed_loop"]
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    plot_curve(ax, loop["stepper_curve"], "o-", "extrapolation stepper over each mode's span, rtol 1e-3 … 1e-13")
    plot_curve(ax, loop["rk4_curve"], "s--", "RK4, fixed steps 1 s … 2^-16 s")
    xy = finite_points(loop["per_communication_step"])
    ax.loglog([w for w, _ in xy], [e for _, e in xy], "r*", markersize=12,
              label="stepper per communication step h (as the closed-loop FMU), rtol 1e-12")
    for p in loop["per_communication_step"]:
        if p["error"]:
            ax.annotate(f"h = {p['setting']:g}", (p["work"], p["error"]), textcoords="offset points", xytext=(6, 4),
                        fontsize=7)
    if loop["reference_uncertainty"]:
        ax.axhline(loop["reference_uncertainty"], color="k", lw=0.6, ls="-.", label="reference uncertainty")
    ax.set_xlabel("right-hand-side evaluations over 20 s")
    ax.set_ylabel("|x(20) − reference| [m]")
    ax.set_title("20 s closed-loop scenario: error in x(20) against work")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, metadata=SVG_METADATA)
    plt.close(fig)


def plot_scale(scale, path):
    rows = scale["rows"]
    n = [r["instances"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for key, label, style in [("single_ns", "1 thread", "o-"), ("parallel_ns", f"{scale['threads']:.0f} threads", "s-")]:
        med_ = [r[key]["median"] for r in rows]
        lo = [r[key]["median"] - r[key]["q1"] for r in rows]
        hi = [r[key]["q3"] - r[key]["median"] for r in rows]
        ax.errorbar(n, med_, yerr=[lo, hi], fmt=style, capsize=3, label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("instances of SegwayPlant")
    ax.set_ylabel("wall time per instance-step [ns]")
    ax.set_title(f"Many instances, {scale['steps']:.0f} steps of 1 ms each")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, metadata=SVG_METADATA)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------------------------
# The Markdown


def step_cost_section(rust):
    out = [
        "## 1. Cost of one co-simulation step (native, in process)",
        "",
        "Each FMU through its exported C functions, called in process as a master calls them after `dlsym`, against",
        "the same domain code called directly in Rust with no FMI layer (the limit). Both paths compute the same",
        "trajectory (checked bit for bit) and are timed alternately; the ratio is taken per pair.",
        "Median [interquartile range] over the runs.",
        "",
        "| FMU | one step | runs × steps | FMU ns/step | direct ns/step | ratio FMU/direct | FMU steps/s | "
        "rhs evals/step | heap allocations/step |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in rust["step_cost"]:
        changed = [spread(c["fmu_ns"]), spread(c["direct_ns"]), spread(c["ratio"], 3),
                   f"{1e9 / c['fmu_ns']['median']:,.0f}", f"{c['evaluations_per_step']:.1f}"]
        out.append(
            f"| {c['name']} | {c['calls']} | {c['ratio']['n']} × {c['steps']:.0f} | " + " | ".join(changed)
            + f" | {c['allocations_per_step']:.4g} |"
        )
    out += [
        "",
        "The aim for the ratio is below 1.3. The controller's own work is a dot product, so its ratio measures the",
        "FMI layer's fixed cost per step (three calls) against almost nothing. The rhs evaluations are the direct",
        "path's; the FMUs keep the last derivative of a step for the next one (`segway::RateMemo`), so where the",
        "RK4 probe ends a step (ending at the state the next one starts from) they make one fewer.",
        "",
    ]
    return out


def against_c_section(rust):
    rows = rust.get("against_c") or []
    out = [
        "### Against plain C doing the same job",
        "",
    ]
    if not rows:
        return out + ["Not measured in this run (the C programs of benches/c are built by scripts/bench.sh).", ""]
    out += [
        "The same run, the same alternation: SegwayPlant against a plain C program (`cc -O2`) that advances the same",
        "equations by one classical RK4 step per communication step, and SegwayController against a minimal C FMU of",
        "the same law (the standard's checks, in the manner of the Reference-FMUs), through its FMI 2.0 exports and",
        "through its FMI 3.0 ones (fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64; the bar is the FMI 2.0 calls'",
        "alone). Each pair is first checked to",
        "compute the same trajectory (the largest difference in the error measure of section 2 is given with the",
        "bound it was checked against). Instructions per step are counted with `valgrind --tool=callgrind`",
        "(deterministic: the timed run less a run of no steps, over its steps, so that the counts cover the same",
        "mix of paths as the times, SegwayController's two modes in their proportions; the three calls split by",
        "leaving one out).",
        "The timed pairs are spread over about five seconds, in groups of two 100 ms apart (each after an untimed",
        "run of both): on a shared machine a neighbour busy on the other hyperthread of the core slows the FMUs'",
        "code, which has more instructions to issue, far more than the C programs', which wait on their arithmetic;",
        "the interquartile range shows how much of the time that happened.",
        "",
        "| FMU | against | runs × steps | FMU ns/step | C ns/step | ratio FMU/C | bar | trajectories agree to |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        changed = [spread(r["fmu_ns"]), spread(r["c_ns"]), spread(r["ratio"], 3)]
        out.append(
            f"| {r['name']}: {r['calls']} | {r['c_side']} | {r['ratio']['n']} × {r['steps']:.0f} | "
            + " | ".join(changed)
            + f" | {'—' if r['bar'] is None else format(r['bar'], 'g')} | {sci(r['difference'])} (bound {sci(r['difference_bound'])}) |"
        )
    counted = [(r["name"], i) for r in rows for i in r["instructions"]]
    if counted:
        out += ["", "| FMU | calls | FMU instructions | C instructions | ratio |", "|---|---|---|---|---|"]
        for name, i in counted:
            changed = [f"{i['fmu']:.0f}", f"{i['c']:.0f}", f"{i['fmu'] / i['c']:.2f}"]
            out.append(f"| {name} | {i['calls']} | " + " | ".join(changed) + " |")
    else:
        out += ["", "Instruction counts: not measured (valgrind is not installed)."]
    return out + [""]


def precision_section(precision, plots, report_dir):
    one = precision["one_step"]
    out = [
        "## 2. Work against precision",
        "",
        "Error measure: the largest `|error| / (|reference| + 1e-3)` over x, v, θ, ω — relative for large",
        "components, absolute near zero; the plant promises 1e-9 on this scale (1e-9 relative + 1e-12 absolute).",
        "Reference: DOP853 (the `ode_solvers` crate, a different method) at rtol 1e-15; its uncertainty is its",
        "change from rtol 1e-14. Work: right-hand-side evaluations. The baseline is classical RK4 at fixed",
        "substeps, what a user would write.",
        "",
        f"### One communication step (T = {one['torque']:g} N·m, worst of three states along the falling rod)",
        "",
        "The plant's stepper at its default tolerance (1e-12) against RK4; \"in the bar\": the fewest evaluations",
        "whose error is within 1e-9 (RK4: the fewest substeps; the stepper: the cheapest point of its tolerance",
        "sweep). An error below 2e-15 (about ten units in the last place) or twice the reference's uncertainty is",
        "at the floor of double precision and has no RK4 equivalent to name.",
        "",
        "| h [s] | stepper evals | stepper error | RK4 error at the same work | RK4 evals for the stepper's error | "
        "RK4 evals in the bar | stepper evals in the bar | reference uncertainty |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in one["rows"]:
        ours = row["stepper"][0]
        rk4 = row["rk4_same_work"][0]
        need = row["rk4_work_for_stepper_error"]
        if not row["resolved"]:
            need_text = "— (at the floor)"
        elif need is None:
            need_text = "not reached by 2^16 substeps"
        else:
            need_text = f"{need:.0f} ({need / ours['work']:.2g}×)"
        bar = row["rk4_work_for_bar"]
        work, error = f"{ours['work']:.0f}", sci(ours["error"])
        out.append(
            f"| {row['h']:g} | {work} | {error} | {sci(rk4['error'])} "
            f"({rk4['setting']:.0f} substeps) | {need_text} | {'n/a' if bar is None else f'{bar:.0f}'} | "
            f"{row['stepper_work_for_bar']:.0f} | {sci(row['reference_uncertainty'])} |"
        )
    out += ["", f"![one step]({relpath(plots['one_step'], report_dir)})", ""]

    loop = precision["closed_loop"]
    best_rk4 = min((p for p in loop["rk4_curve"] if p["error"] is not None), key=lambda p: p["error"])
    out += [
        "### The 20 s closed-loop scenario (θ_i = π/12, t_h = 3 s, exact switch), error in x(20)",
        "",
        f"Reference x(20) = {loop['x20']:.9f} m (uncertainty {sci(loop['reference_uncertainty'])} m).",
        "",
        "The stepper driven as the Segway FMU drives it: one `ClosedLoop::advance` per communication step h, at the",
        "default tolerance (1e-12).",
        "",
        "| communication step h [s] | evals over 20 s | error in x(20) [m] | RK4 for the same error |",
        "|---|---|---|---|",
    ]
    for p, rk4_work in zip(loop["per_communication_step"], loop["rk4_work_for_per_communication_step"]):
        if p["error"] <= loop["floor"]:
            rk4_text = "— (at the floor of double precision)"
        elif rk4_work is None:
            rk4_text = "not reached by 2^16 steps per second"
        else:
            rk4_text = f"{rk4_work:.0f} evals ({rk4_work / p['work']:.2g}×)"
        out.append(f"| {p['setting']:g} | {p['work']:.0f} | {sci(p['error'])} | {rk4_text} |")

    def curve_table(title, setting_name, points, setting_format):
        rows = [f"| {title} | " + " | ".join(setting_format(p["setting"]) for p in points) + " |",
                "|---|" + "---|" * len(points),
                f"| evals | " + " | ".join(f"{p['work']:.0f}" for p in points) + " |",
                f"| error [m] | " + " | ".join("diverges" if p["error"] is None else sci(p["error"]) for p in points)
                + " |"]
        return ["", setting_name, ""] + rows

    out += curve_table("rtol", "The stepper over each mode's span (one `advance(20 s)`, split at t_h), by tolerance:",
                       loop["stepper_curve"], lambda x: f"{x:.0e}")
    out += curve_table("step [s]", "RK4 at fixed steps (the switch on a step boundary), by step size:",
                       loop["rk4_curve"], lambda x: f"2^{math.log2(x):.0f}")
    out += [
        "",
        f"RK4's best over the sweep: {sci(best_rk4['error'])} m at {best_rk4['work']:.0f} evaluations.",
        "",
        f"![closed loop]({relpath(plots['closed_loop'], report_dir)})",
        "",
    ]
    return out


def fmpy_section(rust, fmpy):
    free = next(c for c in rust["step_cost"] if c["name"] == "SegwayPlant, free")
    rust_s, python_s = spread(fmpy["rust_seconds"], 3) + " s", spread(fmpy["python_seconds"], 3) + " s"
    ratio = spread(fmpy["ratio"], 1)
    steps = fmpy["steps"]
    inside = steps * free["fmu_ns"]["median"] * 1e-9
    share = inside / fmpy["rust_seconds"]["median"]
    v = fmpy["versions"]
    return [
        "## 3. Under fmpy",
        "",
        f"`fmpy.simulate_fmu` (fmpy {v['fmpy']}, Python {v['python']}) of SegwayPlant for {steps} steps of 1 ms,",
        f"against the same plant written in Python with pythonfmu {v['pythonfmu']}",
        "(`benches/python/python_segway_plant.py`: the same equations and a line-by-line port of the same",
        "stepper and derivative memo, so both do the same work). No input; the rod falls from π/12 and swings.",
        f"{fmpy['repeats']} runs of each, alternating; the FMUs were extracted once.",
        "",
        "| | |",
        "|---|---|",
        f"| Rust SegwayPlant | {rust_s} |",
        f"| pythonfmu plant | {python_s} |",
        f"| ratio, Python / Rust | {ratio} |",
        f"| fmpy's loop with the Rust FMU, per step | {fmpy['rust_seconds']['median'] / steps * 1e6:.2f} µs |",
        f"| the Python plant's extra time per step (difference of the medians) | "
        f"{(fmpy['python_seconds']['median'] - fmpy['rust_seconds']['median']) / steps * 1e6:.2f} µs |",
        f"| time inside SegwayPlant (native cost of the same run: {steps} × {free['fmu_ns']['median']:.0f} ns) | "
        f"{inside:.4f} s |",
        f"| share of fmpy's loop time spent inside SegwayPlant | {100 * share:.1f} % |",
        "",
        f"Largest difference between the two FMUs' outputs over the run: {sci(fmpy['max_difference'])}.",
        "",
    ]


def scale_section(scale, plots, report_dir):
    threads = f"{scale['threads']:.0f}"
    out = [
        "## 4. Scale",
        "",
        f"N instances of SegwayPlant in one process, each stepped {scale['steps']:.0f} times by 1 ms (set torque",
        "from the balancing feedback, fmi2DoStep, get the four outputs), on one thread and on every core",
        f"({threads} threads, `std::thread::scope`, each thread stepping its share with no synchronisation).",
        "Heap per instance: bytes live after fmi2Instantiate and initialization, counted by the benchmark's global",
        "allocator.",
        "",
        f"| instances | heap per instance [B] | runs | ns per instance-step, 1 thread | {threads} threads | speed-up |",
        "|---|---|---|---|---|---|",
    ]
    for r in scale["rows"]:
        out.append(
            f"| {r['instances']:.0f} | {r['heap_bytes_per_instance']:.0f} | {r['runs']:.0f} | {spread(r['single_ns'])} | "
            f"{spread(r['parallel_ns'])} | {spread(r['speedup'], 2)} |"
        )
    out += ["", f"![scale]({relpath(plots['scale'], report_dir)})", ""]
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", required=True, help="directory with rust.json and fmpy.json")
    parser.add_argument("--report", required=True)
    parser.add_argument("--plots", required=True)
    parser.add_argument("--commit", default="", help="the commit measured (scripts/bench.sh gives HEAD)")
    args = parser.parse_args()
    with open(os.path.join(args.results, "rust.json")) as f:
        rust = json.load(f)
    with open(os.path.join(args.results, "fmpy.json")) as f:
        fmpy = json.load(f)

    os.makedirs(args.plots, exist_ok=True)
    plots = {name: os.path.join(args.plots, f"{name}.svg") for name in ("one_step", "closed_loop", "scale")}
    plot_one_step(rust["precision"], plots["one_step"])
    plot_closed_loop(rust["precision"], plots["closed_loop"])
    plot_scale(rust["scale"], plots["scale"])

    report_dir = os.path.dirname(os.path.abspath(args.report))
    commit = f" at commit {args.commit}" if args.commit else ""
    lines = [
        "# Benchmarks",
        "",
        f"Written by `scripts/bench.sh` ({rust['mode']} mode){commit} on a machine with {rust['cores']:.0f} cores"
        f"{' (' + rust['cpu'] + ')' if rust['cpu'] else ''}, shared with other work: absolute times are noisy,",
        "the ratios of figures measured alternately in the same run are what count. Timings are never asserted.",
        f"The Rust side took {rust['seconds']:.0f} s; the machine's 1-minute load average was "
        f"{rust['load_average'][0]:.1f} when it began and {rust['load_average'][1]:.1f} when it ended. Regenerate with `bash scripts/bench.sh`; the raw figures are in",
        f"{relpath(os.path.join(args.plots, 'rust.json'), report_dir)} and fmpy.json beside it.",
        "",
    ]
    lines += step_cost_section(rust)
    lines += against_c_section(rust)
    lines += precision_section(rust["precision"], plots, report_dir)
    lines += fmpy_section(rust, fmpy)
    lines += scale_section(rust["scale"], plots, report_dir)
    with open(args.report, "w") as f:
        f.write("\n".join(lines))
    print(f"  wrote {args.report} and {', '.join(plots.values())}")


if __name__ == "__main__":
    main()
