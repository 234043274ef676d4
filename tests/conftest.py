"""Shared fixtures for the repository-level tests (workspace, interfaces, ROS integration).

Every ROS process a test starts gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a
ROS_DOMAIN_ID of its own, so tests never talk to another host or to each other.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/node_procs.py, shared helpers

from domains import fresh_domain_id  # noqa: E402  (needs the path above)


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture
def ros_env() -> dict[str, str]:
    """Environment for child ROS processes: localhost discovery, a fresh domain id, unbuffered output."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(fresh_domain_id())
    env["PYTHONUNBUFFERED"] = "1"
    return env
