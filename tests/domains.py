"""ROS_DOMAIN_IDs for tests: every call gives the next id of this pytest process's own range, and the
environment a test's child ROS processes run with (ros_child_env).

Ids stay in 1-100 (the range ROS 2 documents as safe on Linux: higher ids can reach the ephemeral
port range). A serial run cycles through all 100; under pytest-xdist each worker (PYTEST_XDIST_WORKER
gw0, gw1, ...) gets a disjoint block of 100 // PYTEST_XDIST_WORKER_COUNT ids, so two tests running
at once never share a domain. An id comes back only after a block's worth of later tests, and every
test stops the processes it started.
"""

from __future__ import annotations

import itertools
import os

FIRST, LAST = 1, 100
_counter = itertools.count()


def _worker() -> tuple[int, int]:
    """(index, count) of this pytest-xdist worker; (0, 1) outside xdist."""
    name = os.environ.get("PYTEST_XDIST_WORKER", "")
    count = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1)
    index = int(name[2:]) if name.startswith("gw") and name[2:].isdigit() else 0
    return index, max(1, count)


def fresh_domain_id() -> int:
    """The next ROS_DOMAIN_ID of this process's block."""
    index, count = _worker()
    block = (LAST - FIRST + 1) // count
    if block < 1 or index >= count:
        raise RuntimeError(f"cannot give xdist worker {index} of {count} its own ROS domain")
    return FIRST + index * block + next(_counter) % block


def ros_child_env() -> dict[str, str]:
    """Environment for child ROS processes: localhost discovery, a fresh domain id, unbuffered output."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    env["PYTHONUNBUFFERED"] = "1"
    return env
