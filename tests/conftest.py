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

# The files that take longest in `make test`, longest first (wall seconds of each in a 3-worker run on
# the 2-core machine, which was busy with other work: test_bags ~130, test_trainer_node ~120,
# test_policy_node ~105, test_fly_mavlink ~73, test_stack ~63, test_mavlink_bridge ~53, test_study
# ~45, test_workspace ~40, the others below 30). pytest-xdist's --dist loadfile hands whole files to
# the workers in collection order once its reordering by test count is off (--no-loadscope-reorder,
# the Makefile): the long files start first and the short ones fill in after them, instead of a long
# file that starts late running on alone at the end (test_fly_mavlink, two tests, started last).
LONGEST_FIRST = (
    "tests/test_bags.py",
    "tests/test_trainer_node.py",
    "tests/test_policy_node.py",
    "tests/test_fly_mavlink.py",
    "tests/test_stack.py",
    "tests/test_mavlink_bridge.py",
    "ros_ws/src/dacsac_trainer/test/test_study.py",
    "tests/test_workspace.py",
    "tests/test_multihost.py",
    "tests/test_isolation.py",
    "tests/test_sim_node.py",
    "ros_ws/src/dacsac_trainer/test/test_robustness.py",
    "ros_ws/src/dacsac_trainer/test/test_learning.py",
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
