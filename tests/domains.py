"""ROS_DOMAIN_IDs for tests, from the same mechanism every dacsac stack uses (dacsac_ros.domains, over
domain_coordinator): a test holds a domain that no other process on this host holds, whether it is
another pytest-xdist worker, another test run or a ``make train`` beside the suite, for as long as its
processes live.

- ``ros_child_env()``: a context manager giving the environment for child ROS processes on a reserved
  domain (localhost discovery, unbuffered output); the domain is free again when the block ends, after
  the test has stopped what it started.
- ``self_choosing_env()``: the environment for a ``dacsac`` command that starts a stack of its own:
  ROS_DOMAIN_ID unset, so that the command reserves its own domain as it does for a user.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from dacsac_ros.domains import ENV_VAR, RESERVED_BY_PARENT_ENV, reserve_free_domain


def _base_env() -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


@contextlib.contextmanager
def ros_child_env() -> Iterator[dict[str, str]]:
    """Environment for child ROS processes on a domain reserved while the block runs."""
    with reserve_free_domain() as domain:
        env = _base_env()
        env[ENV_VAR] = str(domain)
        env[RESERVED_BY_PARENT_ENV] = str(domain)  # a dacsac command run with it takes it as its own
        yield env


def self_choosing_env() -> dict[str, str]:
    """Environment for a stack-starting ``dacsac`` command: localhost discovery, no ROS_DOMAIN_ID."""
    env = _base_env()
    env.pop(ENV_VAR, None)
    env.pop(RESERVED_BY_PARENT_ENV, None)
    return env
