"""SegwayPlant written in Python as a pythonfmu FMU: the benchmark's stand-in for what a user would build instead.

It is the same plant as the Rust SegwayPlant, computed the same way, so that the comparison under fmpy measures
the implementation and not the method:

- the same variables that matter in a step: the eight physical parameters, the inputs `torque` and `hold`, the
  outputs `x`, `v`, `theta`, `omega` (the `dynamics` choice is left out: this plant is always the nonlinear one);
- the same equations of motion (docs/model.md, "Plant equations"), with the terms in the same order;
- the same stepper: a line-by-line port of the crate's (src/integrate.rs): the RK4 probe with its embedded
  third-order estimate on the first macro step, then Gragg-Bulirsch-Stoer extrapolation (step numbers 2, 4, 6,
  ..., Aitken-Neville in h^2, the same error norm, order and step-size control, default relative tolerance
  1e-12), and the plant's memo of the last derivative (split as drift + gain * torque), which gives the next
  step its first evaluation when it starts where the last one ended. Python's floats and `math` functions are the same IEEE doubles and C library the
  Rust code uses, so both FMUs compute the same trajectory to the last bit or nearly; the benchmark prints the
  difference.

Written as a careful Python programmer would write it: plain floats and tuples (numpy's per-call overhead is
larger than the arithmetic on four numbers), no compiled extensions.

Built by scripts/bench.sh with `pythonfmu build -f benches/python/python_segway_plant.py`.
"""

import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real

# ---------------------------------------------------------------------------------------------------------------
# The stepper: src/integrate.rs, ported

MAX_COLUMNS = 9
MIN_TARGET = 3
MAX_TARGET = MAX_COLUMNS - 2
TIGHTEST_TOLERANCE = 1e-13
LOOSEST_TOLERANCE = 1e-3
ABSOLUTE_PER_RELATIVE = 1e-3
DEFAULT_TOLERANCE = 1e-12
LOCAL_SAFETY = 0.1
PROBE_RELAXATION = 100.0
MAX_ATTEMPTS = 100_000
MIN_STEP_FRACTION = 1e-12
INF = math.inf


def step_number(k):
    return 2 * (k + 1)


def cost(k):
    return float(1 + (k + 1) * (k + 1))


def is_finite(y):
    return all(math.isfinite(c) for c in y)


def midpoint(rhs, t, y, slope, step, n):
    """Gragg's modified midpoint rule over `step` in `n` substeps, given slope = f(t, y)."""
    h = step / n
    h2 = 2.0 * h
    p0, p1, p2, p3 = y
    c0, c1, c2, c3 = p0 + slope[0] * h, p1 + slope[1] * h, p2 + slope[2] * h, p3 + slope[3] * h
    for m in range(1, n):
        d0, d1, d2, d3 = rhs(t + m * h, (c0, c1, c2, c3))
        p0, p1, p2, p3, c0, c1, c2, c3 = c0, c1, c2, c3, p0 + d0 * h2, p1 + d1 * h2, p2 + d2 * h2, p3 + d3 * h2
    return (c0, c1, c2, c3)


def scaled_error(tolerance, y, a, b):
    rtol, atol = tolerance
    worst = 0.0
    for yi, ai, bi in zip(y, a, b):
        if not (math.isfinite(ai) and math.isfinite(bi)):
            return INF
        scale = atol + rtol * max(abs(yi), abs(ai))
        worst = max(worst, abs(ai - bi) / scale)
    return worst


def rk4_probe(rhs, t, y, slope, step, tolerance):
    """RK4 over the step with its embedded third-order companion: (True, y_rk4) or (False, first column)."""
    half = 0.5 * step
    k2 = rhs(t + half, tuple(yi + si * half for yi, si in zip(y, slope)))
    k3 = rhs(t + half, tuple(yi + ki * half for yi, ki in zip(y, k2)))
    k4 = rhs(t + step, tuple(yi + ki * step for yi, ki in zip(y, k3)))
    sixth = step / 6.0
    nxt = tuple(yi + (s1 + (s2 + s3) * 2.0 + s4) * sixth for yi, s1, s2, s3, s4 in zip(y, slope, k2, k3, k4))
    k5 = rhs(t + step, nxt)
    companion = tuple(n + (s5 - s4) * sixth for n, s4, s5 in zip(nxt, k4, k5))
    if scaled_error(tolerance, y, nxt, companion) <= 1.0:
        return True, nxt
    return False, tuple(yi + ki * step for yi, ki in zip(y, k2))


def hopeless(k, target, error):
    if k != target:
        return False
    gain = step_number(target + 1) / step_number(0)
    return error > gain * gain


def choose_next(k, target, step, proposed, work):
    if k + 1 < target:
        return 4.0 * step, target
    if k >= 2 and work[k - 1] < 0.8 * work[k]:
        next_target = k - 1
    elif k >= target and work[k] < 0.9 * work[k - 1]:
        next_target = k + 1
    else:
        next_target = k
    next_target = min(max(next_target, MIN_TARGET), MAX_TARGET)
    if next_target <= k:
        next_step = proposed[next_target]
    else:
        next_step = proposed[k] * cost(next_target) / cost(k)
    return min(next_step, 4.0 * step), next_target


class Stepper:
    def __init__(self, rtol=DEFAULT_TOLERANCE):
        rtol = DEFAULT_TOLERANCE if math.isnan(rtol) else min(max(rtol, TIGHTEST_TOLERANCE), LOOSEST_TOLERANCE)
        self.rtol = rtol
        local = rtol * LOCAL_SAFETY
        self.local = (local, local * ABSOLUTE_PER_RELATIVE)
        probe = rtol * PROBE_RELAXATION
        self.probe = (probe, probe * ABSOLUTE_PER_RELATIVE)
        k = int(-math.log10(local) * 0.6 + 0.5)
        self.initial_target = min(max(k, MIN_TARGET), MAX_TARGET)

    def macro_step(self, rhs, t, y, slope, step, target, last, first_column):
        """One extrapolation step: ("accepted", y, next_step, next_target) or ("rejected", next_step)."""
        table = [None] * MAX_COLUMNS
        proposed = [0.0] * MAX_COLUMNS
        work = [INF] * MAX_COLUMNS
        last_column = target + 1
        k = 0
        while True:
            if k == 0 and first_column is not None:
                nxt = first_column
            else:
                nxt = midpoint(rhs, t, y, slope, step, step_number(k))
            for j in range(1, k + 1):
                ratio = step_number(k) / step_number(k - j)
                denominator = ratio * ratio - 1.0
                prev = table[j - 1]
                extrapolated = tuple(n + (n - p) / denominator for n, p in zip(nxt, prev))
                table[j - 1] = nxt
                nxt = extrapolated
            table[k] = nxt
            if k > 0:
                error = scaled_error(self.local, y, table[k], table[k - 1])
                if error <= 1.0 and last:
                    return ("accepted", table[k], step, target)
                factor = 0.94 * (0.65 / error) ** (1.0 / (2 * k + 1)) if error > 0.0 else 4.0
                proposed[k] = step * min(max(factor, 0.05), 4.0)
                work[k] = cost(k) / proposed[k]
                if error <= 1.0:
                    next_step, next_target = choose_next(k, target, step, proposed, work)
                    return ("accepted", table[k], next_step, next_target)
                if k == last_column or hopeless(k, target, error):
                    return ("rejected", min(proposed[min(k, target)], 0.9 * step))
            k += 1

    def advance(self, f, t0, y0, h):
        """y(t0 + h) of y' = f(t, y), y(t0) = y0."""
        if not (h > 0.0 and math.isfinite(h)):
            return y0
        y = y0
        done = 0.0
        slope = f(t0, y)
        step = h
        target = self.initial_target
        attempts = 0
        while True:
            if not is_finite(y):
                break
            if not is_finite(slope):
                y = tuple(yi + si * (h - done) for yi, si in zip(y, slope))
                break
            remaining = h - done
            last = step * 1.01 >= remaining
            if last:
                step = remaining
            attempts += 1
            if attempts > MAX_ATTEMPTS or step < h * MIN_STEP_FRACTION:
                y = (math.nan,) * 4
                break
            first_column = None
            if attempts == 1:
                accepted, value = rk4_probe(f, t0 + done, y, slope, step, self.probe)
                if accepted:
                    y = value
                    break
                first_column = value
            outcome = self.macro_step(f, t0 + done, y, slope, step, target, last, first_column)
            if outcome[0] == "accepted":
                _, y, next_step, next_target = outcome
                if last:
                    break
                done += step
                step = next_step
                target = next_target
                slope = f(t0 + done, y)
            else:
                step = outcome[1]
        return y


# ---------------------------------------------------------------------------------------------------------------
# The plant

PARAMETERS = [
    ("wheel_mass", 3.5, "M: mass of the wheel and base"),
    ("rod_mass", 2.0, "m: mass of the rod"),
    ("wheel_radius", 0.05, "R: wheel radius"),
    ("wheel_inertia", 0.004375, "I_w: moment of inertia of the wheel"),
    ("rod_inertia", 0.02667, "I_r: moment of inertia of the rod about its centre of mass"),
    ("rod_length", 2.0, "l: distance from the axle to the rod's centre of mass"),
    ("gravity", 9.81, "g: gravitational acceleration"),
    ("torque_ratio", 6.0, "K: the rod receives -K*T when the wheel receives the torque T"),
]


class PythonSegwayPlant(Fmi2Slave):
    description = "SegwayPlant in Python (pythonfmu), for the benchmark: same equations, same stepper"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, start, description in PARAMETERS:
            setattr(self, name, start)
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, description=description))
        self.torque = 0.0
        self._hold = False
        self.x, self.v, self.theta, self.omega = 0.0, 0.0, math.pi / 12.0, 0.0
        self.register_variable(Real("torque", causality=Fmi2Causality.input, description="T: wheel torque"))
        self.register_variable(Boolean("hold", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete,
                                       description="While true the rider holds the rod",
                                       getter=lambda: self._hold, setter=self._set_hold))
        for name in ("x", "v", "theta", "omega"):
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        self.stepper = Stepper()
        self._memo = None
        self.exit_initialization_mode()

    def _set_hold(self, hold):
        # The rider takes the rod where it is and stops it turning.
        if hold and not self._hold:
            self.omega = 0.0
        self._hold = bool(hold)

    def exit_initialization_mode(self):
        big_m, m, r, i_w = self.wheel_mass, self.rod_mass, self.wheel_radius, self.wheel_inertia
        i_r, l, g = self.rod_inertia, self.rod_length, self.gravity
        self.k1 = (big_m + m) * r + i_w / r
        self.k2 = m * l * r
        self.k3 = m * l
        self.k4 = i_r + m * l * l
        self.k5 = m * g * l
        self.k6 = big_m * l * r
        self._memo = None

    def accelerations(self, theta, omega):
        """((v' drift, omega' drift), (v' gain, omega' gain)): the accelerations are drift + gain * torque."""
        k1, k2, k3, k4, k5, k6, k = self.k1, self.k2, self.k3, self.k4, self.k5, self.k6, self.torque_ratio
        s, cos, omega_sq = math.sin(theta), math.cos(theta), omega * omega
        det = k1 * k4 - k2 * k3 * cos * cos
        drift = ((k4 * k6 * s * omega_sq - k2 * k5 * s * cos) / det,
                 (k1 * k5 * s - k3 * k6 * cos * s * omega_sq) / det)
        gain = ((k4 + k * k2 * cos) / det, -(k * k1 + k3 * cos) / det)
        return drift, gain

    def split_rate(self, y, held):
        """(drift, gain) of the state derivative at y, from the memo when it holds that state."""
        memo = self._memo
        if memo is not None and memo[0] == y and memo[1] == held:
            return memo[2]
        if held:
            (v_drift, _), (v_gain, _) = self.accelerations(y[2], 0.0)
            rate = ((y[1], v_drift, 0.0, 0.0), (0.0, v_gain, 0.0, 0.0))
        else:
            (v_drift, omega_drift), (v_gain, omega_gain) = self.accelerations(y[2], y[3])
            rate = ((y[1], v_drift, y[3], omega_drift), (0.0, v_gain, 0.0, omega_gain))
        self._memo = (y, held, rate)
        return rate

    def do_step(self, current_time, step_size):
        torque = self.torque
        held = self._hold
        if held:
            self.omega = 0.0

        def rhs(_, y):
            drift, gain = self.split_rate(y, held)
            return tuple(d + g * torque for d, g in zip(drift, gain))
        state = (self.x, self.v, self.theta, self.omega)
        nxt = self.stepper.advance(rhs, current_time, state, step_size)
        if not is_finite(nxt):
            return False
        self.x, self.v, self.theta, self.omega = nxt
        return True
