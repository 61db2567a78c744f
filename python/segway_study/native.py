"""The native engine: the runs of a batch go to `segway-fmu runs`, the project's own master in Rust (src/runs.rs),
which loads the packed FMU's binary through the FMI C API as any master would, runs the scenario and computes
each run's figures; Python only hands it the parameter sets and reads its rows.

Why a subcommand of the project's binary and not a Python extension: the binary is what the README's main
command builds (`cargo run --release`), and it travels to the workers as bytes, like the FMU, so a worker needs
nothing but this package installed (a PyO3 extension would need maturin and a Rust toolchain on every worker, or
wheels built per platform). The FMU stays a black box: the binary sees only the archive and its C functions.

Each worker thread keeps one process per (program, FMU, scenario) and hands it batch after batch, so that its
start (loading the FMU) is paid once per worker, not per batch. A run that the process does not survive (a crash
in the FMU's code) becomes a row saying so, with the process's exit status and what it wrote on stderr; a new
process takes the batch's other runs.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import tempfile
import threading
import weakref

import numpy as np

from .runner import OUTPUTS, Scenario, Trajectory, failed

# The figures of a row, in the order the process writes them (src/runs.rs), then toppled and error.
FLOATS = ("x_final", "x_target", "stop_error", "settling_time", "peak_torque", "max_abs_theta", "peak_jerk")

_ESCAPED = re.compile(r"\\(.)")
_UNESCAPE = {"\\": "\\", "t": "\t", "n": "\n"}


def _unescape(text: str) -> str:
    return _ESCAPED.sub(lambda m: _UNESCAPE.get(m.group(1), m.group(1)), text)


def _text(value) -> str:
    """A value as the process reads it: Booleans as 0 or 1, whole numbers as they are, floats as the shortest
    text that reads back to the same bits."""
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return repr(float(value))


def encode(batch: list[tuple[int, dict]]) -> str:
    """The batch as the process's input: a `names` line whenever the set of names changes, a `run` line per run,
    `end`."""
    lines, names = [], None
    for index, values in batch:
        if names != list(values):
            names = list(values)
            lines.append("\t".join(["names", *names]))
        lines.append("\t".join(["run", str(index), *(_text(values[n]) for n in names)]))
    lines.append("end")
    return "\n".join(lines) + "\n"


def decode_row(line: str) -> tuple[int, dict]:
    fields = line.rstrip("\n").split("\t")
    row = {name: float(text) for name, text in zip(FLOATS, fields[2:9])}
    row["toppled"] = fields[9] == "true"
    row["error"] = _unescape(fields[10]) if len(fields) > 10 else ""
    return int(fields[1]), row


def _death(process: subprocess.Popen, stderr_path: str) -> str:
    status = process.wait()
    if status < 0:
        try:
            how = f"killed by signal {signal.Signals(-status).name}"
        except ValueError:
            how = f"killed by signal {-status}"
    else:
        how = f"exit status {status}"
    try:
        with open(stderr_path, errors="replace") as f:
            said = f.read()[-2000:].strip()
    except OSError:
        said = ""
    return f"the native master ({how}) stopped during this run" + (f"; it said: {said}" if said else "")


class NativeMaster:
    """One `segway-fmu runs` process over one FMU and scenario, batch after batch."""

    def __init__(self, program: str, fmu: str, scenario: Scenario, trajectory: bool = False):
        self.command = [program, "runs", "--fmu", fmu, "--step", repr(scenario.step), "--stop-time",
                        repr(scenario.stop_time), "--jerk-window", repr(scenario.jerk_window)]
        if trajectory:
            self.command.append("--trajectory")
        self.process: subprocess.Popen | None = None
        self._stderr_path = ""

    def _start(self) -> subprocess.Popen:
        if self.process is None or self.process.poll() is not None:
            fd, self._stderr_path = tempfile.mkstemp(prefix="segway-runs-", suffix=".stderr")
            with os.fdopen(fd, "w") as stderr:
                self.process = subprocess.Popen(self.command, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                                stderr=stderr, text=True, bufsize=1 << 16)
            _LIVE.add(self)
        return self.process

    def exchange(self, batch: list[tuple[int, dict]]) -> tuple[list[tuple[int, dict]], list[list[str]]]:
        """The rows of `batch` (index, figures) and, per row, the `sample` lines that came before it."""
        rows: list[tuple[int, dict]] = []
        samples: list[list[str]] = []
        remaining = list(batch)
        while remaining:
            process = self._start()
            try:
                process.stdin.write(encode(remaining))
                process.stdin.flush()
            except OSError:
                pass  # the process is gone: reading says so
            ended, points = False, []
            for line in process.stdout:
                if line.startswith("row\t"):
                    rows.append(decode_row(line))
                    samples.append(points)
                    points = []
                elif line.startswith("sample\t"):
                    points.append(line)
                elif line.rstrip("\n") == "end":
                    ended = True
                    break
            if ended:
                break
            # The process died: the first run without a row is the one it was running.
            seen = {index for index, _ in rows}
            remaining = [(i, v) for i, v in remaining if i not in seen]
            reason = _death(process, self._stderr_path)
            self.close()
            if remaining:
                rows.append((remaining[0][0], failed(reason)))
                samples.append([])
                remaining = remaining[1:]
        return rows, samples

    def run(self, batch: list[tuple[int, dict]]) -> list[tuple[int, dict]]:
        return self.exchange(batch)[0]

    def trajectory(self, values: dict, scenario: Scenario) -> Trajectory:
        """One run with every communication point (a process started with trajectory=True)."""
        [(_, row)], [points] = self.exchange([(0, values)])
        outputs = np.array([[float(v) for v in p.split("\t")[1:]] for p in points]).reshape(-1, 1 + len(OUTPUTS))
        return Trajectory(outputs[:, 0], outputs[:, 1:], np.array([]), row["x_target"],
                          float(values.get("t_hold", math.nan)))

    def close(self):
        if self.process is not None:
            for stream in (self.process.stdin, self.process.stdout):
                try:
                    stream.close()
                except OSError:
                    pass
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
            self.process = None
        if self._stderr_path:
            try:
                os.unlink(self._stderr_path)
            except OSError:
                pass
            self._stderr_path = ""

    def __del__(self):
        try:
            self.close()
        except Exception:  # at interpreter exit the modules close needs may be gone; the process ends anyway
            pass


# This thread's native masters, by what they run; and every live one of this process (the benchmark counts their
# CPU time).
_MASTERS = threading.local()
_LIVE: "weakref.WeakSet[NativeMaster]" = weakref.WeakSet()


def masters_cpu_seconds() -> float:
    """The CPU seconds (user and system) of this process's running native masters, from /proc."""
    total = 0.0
    for master in list(_LIVE):
        process = master.process
        if process is None:
            continue
        try:
            with open(f"/proc/{process.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, IndexError, ValueError):
            pass
    return total


def master_for(program: str, fmu: str, scenario: Scenario, trajectory: bool = False) -> NativeMaster:
    masters = getattr(_MASTERS, "by_key", None)
    if masters is None:
        masters = _MASTERS.by_key = {}
    key = (program, fmu, scenario, trajectory)
    master = masters.get(key)
    if master is None:
        master = masters[key] = NativeMaster(program, fmu, scenario, trajectory)
    return master
