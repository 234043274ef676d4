"""Shared fixtures for the repository-level tests (workspace, interfaces, ROS integration).

Every ROS process a test starts gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a
ROS_DOMAIN_ID that no other process on this host holds while the test runs (tests/domains.py), so tests
never talk to another host, to each other or to a run beside the suite.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/node_procs.py, shared helpers

from domains import ros_child_env  # noqa: E402  (needs the path above)


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture
def ros_env() -> Iterator[dict[str, str]]:
    """Environment for child ROS processes: localhost discovery, a domain reserved for the test's
    duration, unbuffered output."""
    with ros_child_env() as env:
        yield env
