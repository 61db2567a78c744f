"""SegwayPlant under fmpy: the Rust FMU against the same plant written in Python with pythonfmu, in one run.

Both FMUs are extracted once and their descriptions read once, so that each timed `fmpy.simulate_fmu` call is
fmpy's co-simulation loop (instantiate, initialize, `steps` communication steps of 1 ms with the outputs recorded
after each, terminate). The plant is released from its start state (theta = pi/12, at rest) with no torque: the
rod falls and swings through the bottom, a trajectory on which both FMUs compute the same numbers (the difference
is printed). The runs alternate between the two FMUs; the ratio is taken per pair.

    python fmpy_bench.py --rust-fmu SegwayPlant.fmu --python-fmu PythonSegwayPlant.fmu --rust-json rust.json \
        --repeats 5 --out fmpy.json
"""

import argparse
import json
import sys
import time

import fmpy
import numpy as np
from fmpy import extract, read_model_description, simulate_fmu

H = 1e-3
OUTPUTS = ["x", "v", "theta", "omega"]


def summary(values):
    """Median, quartiles, range and count, as the Rust side reports them."""
    v = np.asarray(values, dtype=float)
    q1, median, q3 = np.percentile(v, [25, 50, 75])
    return {"median": median, "q1": q1, "q3": q3, "min": v.min(), "max": v.max(), "n": len(v)}


class Prepared:
    """An FMU extracted once, with its description, ready for repeated simulations."""

    def __init__(self, path):
        self.directory = extract(path)
        self.description = read_model_description(self.directory, validate=False)

    def simulate(self, steps):
        start = time.perf_counter()
        result = simulate_fmu(
            self.directory,
            validate=False,
            model_description=self.description,
            fmi_type="CoSimulation",
            stop_time=steps * H,
            step_size=H,
            output_interval=H,
            output=OUTPUTS,
        )
        return time.perf_counter() - start, result


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rust-fmu", required=True)
    parser.add_argument("--python-fmu", required=True)
    parser.add_argument("--rust-json", required=True,
                        help="the Rust benchmark's results: the step count of its free-plant timing is used here")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()

    with open(args.rust_json) as f:
        steps = int(json.load(f)["fmpy_steps"])
    rust, python = Prepared(args.rust_fmu), Prepared(args.python_fmu)
    # Warm-up (first load of each binary and, for pythonfmu, of the interpreter's modules).
    rust.simulate(10)
    python.simulate(10)
    rust_seconds, python_seconds, ratio = [], [], []
    for repeat in range(args.repeats):
        if repeat % 2 == 0:
            r, rust_result = rust.simulate(steps)
            p, python_result = python.simulate(steps)
        else:
            p, python_result = python.simulate(steps)
            r, rust_result = rust.simulate(steps)
        rust_seconds.append(r)
        python_seconds.append(p)
        ratio.append(p / r)
        print(f"  run {repeat + 1}/{args.repeats}: Rust FMU {r:.3f} s, Python FMU {p:.3f} s, ratio {p / r:.1f}",
              flush=True)

    assert len(rust_result) == len(python_result) == steps + 1, (len(rust_result), len(python_result))
    difference = max(float(np.max(np.abs(rust_result[n] - python_result[n]))) for n in OUTPUTS)
    final = {n: float(rust_result[n][-1]) for n in OUTPUTS}
    report = {
        "steps": steps,
        "step_size": H,
        "repeats": args.repeats,
        "rust_seconds": summary(rust_seconds),
        "python_seconds": summary(python_seconds),
        "ratio": summary(ratio),
        "max_difference": difference,
        "final_state": final,
        "versions": {
            "python": sys.version.split()[0],
            "fmpy": fmpy.__version__,
            "pythonfmu": _pythonfmu_version(),
            "numpy": np.__version__,
        },
    }
    with open(args.out, "w") as f:
        json.dump(report, f, indent=1)
        f.write("\n")
    print(f"  largest difference between the two FMUs' outputs over the run: {difference:.1e}")


def _pythonfmu_version():
    try:
        from importlib.metadata import version

        return version("pythonfmu")
    except Exception:  # the version is only a label in the report
        return "unknown"


if __name__ == "__main__":
    main()
