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

# The files that take longest in `make test`, started first (their wall seconds in a 3-worker run on the
# 2-core machine, 2026-12-18 17:30 UTC, docs/results/test_suite_speed.json: test_trainer_node 83,
# test_policy_node 74, test_fly_mavlink 71, test_bags 61, test_stack 53, test_mavlink_bridge 44,
# test_study 27, test_workspace 26, the others below 25). pytest-xdist's --dist loadfile hands whole
# files to the workers in collection order once its reordering by test count is off
# (--no-loadscope-reorder, the Makefile): the long files start first and the short ones fill in after
# them, instead of a long file that starts late running on alone at the end (test_fly_mavlink, two
# tests, started last). test_fly_mavlink starts at once beside the first two, and the files that keep
# both cores busy by themselves (test_stack's two stacks, test_study's two trainings, test_isolation)
# come after it: its chain flies against real time (no policy answer for 0.3 s holds the bridge), and
# it failed that way in two of four runs, both times with test_stack running beside it.
LONGEST_FIRST = (
    "tests/test_fly_mavlink.py",
    "tests/test_trainer_node.py",
    "tests/test_bags.py",
    "tests/test_policy_node.py",
    "tests/test_mavlink_bridge.py",
    "tests/test_stack.py",
    "ros_ws/src/dacsac_trainer/test/test_study.py",
    "tests/test_workspace.py",
    "tests/test_sim_node.py",
    "ros_ws/src/dacsac_trainer/test/test_learning.py",
    "tests/test_multihost.py",
    "tests/test_isolation.py",
    "ros_ws/src/dacsac_trainer/test/test_robustness.py",
    "ros_ws/src/dacsac_trainer/test/test_commands.py",
    "ros_ws/src/uav_sim/test/test_generator.py",
    "tests/test_drone_profile.py",
    "ros_ws/src/uav_sim/test/test_flyable.py",
    "ros_ws/src/dacsac_trainer/test/test_perturb_args.py",
    "ros_ws/src/dacsac_trainer/test/test_learner.py",
    "ros_ws/src/dacsac_drone/test/test_vehicle.py",
    "tests/test_policy_node_hostile.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The files of LONGEST_FIRST first, in its order; every other file after them, as collected
    (a stable sort: the tests of a file keep their order)."""
    rank = {path: k for k, path in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid.split("::", 1)[0], len(rank)))


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture
def ros_env() -> Iterator[dict[str, str]]:
    """Environment for child ROS processes: localhost discovery, a domain reserved for the test's
    duration, unbuffered output."""
    with ros_child_env() as env:
        yield env
