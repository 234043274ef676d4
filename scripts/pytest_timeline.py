"""Where `make test`'s time goes: a pytest plugin that records, per xdist worker, when each test starts
and ends and the CPU it used (the worker's own and its reaped children's), and a summary of those
records per file (docs/results/test_suite_speed.json was made this way).

    source env.sh
    PYTHONPATH=scripts:$PYTHONPATH TIMELINE_DIR=/tmp/tl python -m pytest -p pytest_timeline \\
        -n 3 --dist loadfile --no-loadscope-reorder
    python scripts/pytest_timeline.py /tmp/tl

A file's wall seconds are the sum of its tests' setup, call and teardown (module fixtures count in the
first test that uses them); its CPU seconds are what those tests used, child processes included once
they have been waited for.
"""

from __future__ import annotations

import collections
import json
import os
import resource
import sys
import time
from pathlib import Path
from typing import Any

_out = None


def _cpu() -> tuple[float, float]:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime, kids.ru_utime + kids.ru_stime


def _record(kind: str, nodeid: str) -> None:
    global _out
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker is None:  # the xdist controller sees every test too: only the workers record
        return
    if _out is None:
        folder = Path(os.environ.get("TIMELINE_DIR", "pytest-timeline"))
        folder.mkdir(parents=True, exist_ok=True)
        _out = (folder / f"{worker}.jsonl").open("a")
    _out.write(json.dumps([kind, nodeid, time.time(), *_cpu()]) + "\n")
    _out.flush()


def pytest_runtest_logstart(nodeid: str, location: Any) -> None:
    _record("start", nodeid)


def pytest_runtest_logfinish(nodeid: str, location: Any) -> None:
    _record("end", nodeid)


def summarize(folder: Path) -> dict[str, Any]:
    """Per file wall and CPU seconds, and when each worker's last test ended (s after the first start)."""
    rows = {p.stem: [json.loads(line) for line in p.open()] for p in sorted(folder.glob("gw*.jsonl"))}
    t0 = min(r[0][2] for r in rows.values())
    wall: collections.Counter[str] = collections.Counter()
    cpu: collections.Counter[str] = collections.Counter()
    for records in rows.values():
        started: dict[str, tuple[float, float]] = {}
        for kind, nodeid, t, own, kids in records:
            if kind == "start":
                started[nodeid] = (t, own + kids)
            else:
                name = nodeid.split("::", 1)[0]
                wall[name] += t - started[nodeid][0]
                cpu[name] += own + kids - started[nodeid][1]
    per_file = {f: {"wall_s": round(w, 1), "cpu_s": round(cpu[f], 1)} for f, w in wall.most_common()}
    return {"per_file": per_file,
            "test_cpu_s": round(sum(cpu.values()), 1),
            "worker_last_test_end_s": {w: round(r[-1][2] - t0, 1) for w, r in rows.items()}}


if __name__ == "__main__":
    print(json.dumps(summarize(Path(sys.argv[1])), indent=1))
