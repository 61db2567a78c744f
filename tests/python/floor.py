"""The floor a full pytest run of tests/python is held to (scripts/test.sh runs this on pytest's log):

    python tests/python/floor.py LOG tests/python/MIN_TESTS

The floor is MIN_TESTS less the tests that SEGWAY_PLATFORMS=host skips, counted from pytest's own summary of skip
reasons (`-rs`: "SKIPPED [N] file: SEGWAY_PLATFORMS=host: ..."): host mode leaves out the platform tests and the
bundle's, and nothing else may be missing. A suite that vanishes is not skipped with that reason, so it still
falls below the floor. Exit status 1 below the floor, 0 at or above it."""

from __future__ import annotations

import re
import sys
from pathlib import Path

#: The skip reason's prefix of every test that host mode leaves out (tests/python/test_platforms.py, test_bundle.py).
HOST_REASON = "SEGWAY_PLATFORMS=host:"


def count(log: str, what: str) -> int:
    """A count from pytest's last line ("N passed, N skipped in 1.2s"), 0 when it is not there."""
    lines = log.strip().splitlines()
    m = re.search(rf"(\d+) {what}\b", lines[-1]) if lines else None
    return int(m.group(1)) if m else 0


def host_skipped(log: str) -> int:
    """The tests skipped for host mode, from the short summary's SKIPPED lines."""
    return sum(int(m.group(1)) for m in re.finditer(rf"^SKIPPED \[(\d+)\] [^\n]*?{re.escape(HOST_REASON)}", log, re.M))


def floor_of(log: str, minimum: int) -> tuple[int, int, int]:
    """(passed, floor, host-skipped) of the run whose log is `log`."""
    skipped = host_skipped(log)
    return count(log, "passed"), minimum - skipped, skipped


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python tests/python/floor.py PYTEST_LOG MIN_TESTS_FILE", file=sys.stderr)
        return 2
    log = Path(argv[0]).read_text()
    text = "".join(line for line in Path(argv[1]).read_text().splitlines(True) if not line.startswith("#"))
    minimum = int(text.strip())
    passed, floor, skipped = floor_of(log, minimum)
    rule = f"{minimum} in {argv[1]}" + (f", less {skipped} skipped by SEGWAY_PLATFORMS=host" if skipped else "")
    if passed < floor:
        print(f"FAILED: pytest passed {passed} tests, fewer than the floor of {floor} ({rule})", file=sys.stderr)
        return 1
    print(f"pytest passed {passed} tests (floor: {floor}, {rule})")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
