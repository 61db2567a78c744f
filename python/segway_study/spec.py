"""What a study runs, checked against the FMU's own description before any run starts: the grid's ranges, the
Monte Carlo's distributions, the fixed values, and the list of runs they make. Every problem is collected and
reported at once, each naming the argument it is about (`StudyInputError`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

# The eight physical parameters of the plant; the Segway FMU has each again as design_<name>, the plant the
# controller is designed for when design_for_plant is false.
PHYSICAL = ("wheel_mass", "rod_mass", "wheel_radius", "wheel_inertia", "rod_inertia", "rod_length", "gravity",
            "torque_ratio")

# The Monte Carlo's defaults, after the paper's limitations (its section V): the rider's weight changes the rod's
# mass and the torque ratio K; the real rod's length differs from its design value. The controller stays
# designed for the nominal values.
DEFAULT_DISTRIBUTIONS = ("rod_mass=normal:2:0.3", "torque_ratio=normal:6:0.6", "rod_length=normal:2:0.1")

DISTRIBUTIONS = ("normal", "uniform")


class StudyInputError(ValueError):
    """Arguments that make no study; the message lists every problem, each naming its argument."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems


@dataclass(frozen=True)
class Parameter:
    name: str
    type: str  # Real, Integer, Enumeration or Boolean
    start: float

    def convert(self, value: float) -> float | int | bool | None:
        """The value as the FMU takes it, or None when this type cannot hold it."""
        if not math.isfinite(value):
            return None
        if self.type == "Real":
            return float(value)
        if value != round(value):
            return None
        if self.type == "Boolean":
            return bool(value) if value in (0, 1) else None
        return int(value)


def parameters(description) -> dict[str, Parameter]:
    """The parameters a study may set: those of causality `parameter` in the FMU's description (fmpy's)."""
    found = {}
    for v in description.modelVariables:
        if v.causality != "parameter":
            continue
        if v.type == "Boolean":
            start = 1.0 if str(v.start).lower() in ("true", "1") else 0.0
        else:
            start = float(v.start)
        found[v.name] = Parameter(v.name, v.type, start)
    return found


def _number(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def _split(argument: str, what: str, problems: list[str]) -> tuple[str, str] | None:
    name, sep, rest = argument.partition("=")
    if not sep or not name or not rest:
        problems.append(f"{argument!r}: expected {what}")
        return None
    return name.strip(), rest.strip()


def _known(name: str, known: dict[str, Parameter], argument: str, problems: list[str]) -> bool:
    if name in known:
        return True
    close = [k for k in known if name.lower() in k.lower() or k.lower() in name.lower()]
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    problems.append(f"{argument!r}: unknown parameter {name!r}{hint}; the Segway FMU's parameters are "
                    + ", ".join(known))
    return False


def _entries(arguments: list[str], what: str, known: dict[str, Parameter], problems: list[str]):
    """(argument, name, text) for each NAME=TEXT argument naming a known parameter, each name once; the rest
    are problems."""
    seen = set()
    for argument in arguments:
        split = _split(argument, what, problems)
        if split is None:
            continue
        name, text = split
        if not _known(name, known, argument, problems):
            continue
        if name in seen:
            problems.append(f"{argument!r}: {name} is given twice")
            continue
        seen.add(name)
        yield argument, name, text


def _converted(p: Parameter, values, argument: str, problems: list[str]) -> list | None:
    converted = [p.convert(float(v)) for v in values]
    if any(c is None for c in converted):
        bad = next(float(v) for v, c in zip(values, converted) if c is None)
        problems.append(f"{argument!r}: {p.name} is {p.type}; {bad!r} is not one of its values")
        return None
    return converted


class Points(Sequence):
    """The varied values of each run, made when asked for (a study of millions of runs holds its axes or its
    drawn vectors, not a dict per run): `points[i]` is {name: value} of run i."""

    def __init__(self, names: list[str], columns: list, product: bool):
        # product: every combination of the columns' values, the last varying fastest (as itertools.product);
        # otherwise the columns are parallel vectors, one value per run.
        self.names, self.columns, self.product = names, columns, product
        if product:
            self.length = math.prod(len(c) for c in columns)
        else:
            self.length = len(columns[0]) if columns else 0

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, i: int) -> dict:
        if not 0 <= i < self.length:
            raise IndexError(i)
        if not self.product:
            return {name: float(column[i]) for name, column in zip(self.names, self.columns)}
        point = {}
        for name, column in reversed(list(zip(self.names, self.columns))):
            i, k = divmod(i, len(column))
            point[name] = column[k]
        return {name: point[name] for name in self.names}


class Runs(Sequence):
    """Every value set on the FMU for each run: the fixed values and the design, then the run's varied values."""

    def __init__(self, base: dict, points: Points):
        self.base, self.points = base, points

    def __len__(self) -> int:
        return len(self.points)

    def __getitem__(self, i: int) -> dict:
        return {**self.base, **self.points[i]}


@dataclass
class Study:
    """The runs of one study and what they were made from."""

    kind: str  # "grid" or "montecarlo"
    varied: list[str]  # the columns of runs.csv before the figures
    runs: Runs  # per run: every value set on the FMU
    rows: Points  # per run: the varied values, as runs.csv shows them
    fixed: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)  # the arguments as given, which study.json records
    # What the runs are made from, parsed (values, not their spelling): the grid's axes or the Monte Carlo's
    # samples, distributions and seed; the fixed values and the design. Two studies with the same definition
    # (and scenario and FMU) make the same runs; a study is resumed only into a folder that records the same.
    definition: dict = field(default_factory=dict)


def parse_fixed(arguments: list[str], known: dict[str, Parameter], problems: list[str]) -> dict:
    fixed = {}
    for argument, name, text in _entries(arguments, "NAME=VALUE", known, problems):
        p = known[name]
        if p.type == "Boolean" and text.lower() in ("true", "false"):
            text = "1" if text.lower() == "true" else "0"
        value = _number(text)
        if value is None:
            problems.append(f"{argument!r}: {text!r} is not a finite number")
            continue
        converted = _converted(p, [value], argument, problems)
        if converted is not None:
            fixed[name] = converted[0]
    return fixed


def parse_ranges(arguments: list[str], known: dict[str, Parameter], problems: list[str]) -> dict[str, list]:
    """NAME=START:STOP:COUNT, COUNT evenly spaced values from START to STOP inclusive (COUNT = 1: START, which
    must then equal STOP)."""
    axes = {}
    for argument, name, text in _entries(arguments, "NAME=START:STOP:COUNT", known, problems):
        parts = text.split(":")
        if len(parts) != 3:
            problems.append(f"{argument!r}: the range must be START:STOP:COUNT, e.g. {name}=0:1:11")
            continue
        start, stop = _number(parts[0]), _number(parts[1])
        count = _number(parts[2])
        if start is None or stop is None:
            problems.append(f"{argument!r}: START and STOP must be finite numbers")
            continue
        if count is None or count != int(count) or count < 1:
            problems.append(f"{argument!r}: COUNT must be a whole number >= 1, not {parts[2]!r}")
            continue
        if count == 1 and start != stop:
            problems.append(f"{argument!r}: COUNT = 1 makes one value: START and STOP must be equal")
            continue
        values = _converted(known[name], np.linspace(start, stop, int(count)), argument, problems)
        if values is not None:
            axes[name] = values
    return axes


def parse_distributions(arguments: list[str], known: dict[str, Parameter], problems: list[str]) -> dict:
    """NAME=normal:MEAN:SD or NAME=uniform:LOW:HIGH."""
    dists = {}
    for argument, name, text in _entries(arguments, "NAME=normal:MEAN:SD or NAME=uniform:LOW:HIGH", known, problems):
        parts = text.split(":")
        if len(parts) != 3 or parts[0] not in DISTRIBUTIONS:
            problems.append(f"{argument!r}: the distribution must be normal:MEAN:SD or uniform:LOW:HIGH")
            continue
        a, b = _number(parts[1]), _number(parts[2])
        if a is None or b is None:
            problems.append(f"{argument!r}: its two numbers must be finite")
            continue
        if parts[0] == "normal" and b < 0:
            problems.append(f"{argument!r}: the standard deviation must be >= 0")
            continue
        if parts[0] == "uniform" and b < a:
            problems.append(f"{argument!r}: LOW must not exceed HIGH")
            continue
        if known[name].type != "Real":
            problems.append(f"{argument!r}: {name} is {known[name].type}; only Real parameters can be drawn")
            continue
        dists[name] = (parts[0], a, b)
    return dists


def _design(mode: str, nominal: dict, known: dict[str, Parameter], explicit: set[str]) -> dict:
    """The values that make the controller's design: nothing for "plant" (the FMU's default); for "nominal",
    design_for_plant = false and each design_<name> the nominal value of <name> (unless given explicitly)."""
    if mode == "plant":
        return {}
    design = {"design_for_plant": False}
    for name in PHYSICAL:
        if f"design_{name}" in known and f"design_{name}" not in explicit:
            design[f"design_{name}"] = nominal.get(name, known[name].start)
    return design


def _check_overlap(varied: list[str], fixed: dict, problems: list[str]):
    for name in varied:
        if name in fixed:
            problems.append(f"--set {name}: {name} is also varied by the study")


def grid(ranges: list[str], fixed_args: list[str], design: str, known: dict[str, Parameter]) -> Study:
    problems: list[str] = []
    if not ranges:
        problems.append("grid: give at least one NAME=START:STOP:COUNT")
    axes = parse_ranges(ranges, known, problems)
    fixed = parse_fixed(fixed_args, known, problems)
    _check_overlap(list(axes), fixed, problems)
    if problems:
        raise StudyInputError(problems)
    varied = list(axes)
    rows = Points(varied, list(axes.values()), product=True)
    # The design follows the nominal plant: fixed values over the FMU's starts (a varied physical parameter does
    # not move the design: that is what "nominal" means).
    design_values = _design(design, fixed, known, set(fixed) | set(varied))
    runs = Runs({**fixed, **design_values}, rows)
    settings = {"ranges": ranges, "set": fixed_args, "design": design}
    definition = {"axes": axes, "set": fixed, "design": design}
    return Study("grid", varied, runs, rows, fixed, settings, definition)


def montecarlo(samples: int, dist_args: list[str], seed: int, fixed_args: list[str], design: str,
               known: dict[str, Parameter]) -> Study:
    problems: list[str] = []
    if samples < 1:
        problems.append(f"--samples {samples}: must be >= 1")
    dists = parse_distributions(dist_args or list(DEFAULT_DISTRIBUTIONS), known, problems)
    fixed = parse_fixed(fixed_args, known, problems)
    _check_overlap(list(dists), fixed, problems)
    if problems:
        raise StudyInputError(problems)
    rng = np.random.default_rng(seed)
    # One vector per parameter, drawn in the order given: the same seed and arguments draw the same values.
    drawn = {}
    for name, (kind, a, b) in dists.items():
        drawn[name] = rng.normal(a, b, samples) if kind == "normal" else rng.uniform(a, b, samples)
    varied = list(dists)
    rows = Points(varied, [drawn[name] for name in varied], product=False)
    design_values = _design(design, fixed, known, set(fixed) | set(varied))
    runs = Runs({**fixed, **design_values}, rows)
    settings = {"samples": samples, "distributions": dist_args or list(DEFAULT_DISTRIBUTIONS), "seed": seed,
                "set": fixed_args, "design": design}
    definition = {"samples": samples, "distributions": {name: list(d) for name, d in dists.items()}, "seed": seed,
                  "set": fixed, "design": design}
    return Study("montecarlo", varied, runs, rows, fixed, settings, definition)
