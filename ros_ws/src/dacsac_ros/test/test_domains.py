"""dacsac_ros.domains: which ROS_DOMAIN_ID a stack runs on, reserved through domain_coordinator."""

from __future__ import annotations

import itertools
import socket
import subprocess
import sys
import textwrap

import domain_coordinator.impl as coordinator
import pytest
from dacsac_ros import domains


def _port_free(domain: int) -> bool:
    return not domains.is_reserved(domain)


def test_precedence_argument_environment_subnet_then_coordinator() -> None:
    env = {"ROS_DOMAIN_ID": "12"}
    assert domains.requested_domain(5, env) == (5, domains.SOURCE_ARGUMENT)
    assert domains.requested_domain(None, env) == (12, domains.SOURCE_ENVIRONMENT)
    assert domains.requested_domain(None, {"ROS_DOMAIN_ID": " "}, "LOCALHOST") == (
        None, domains.SOURCE_COORDINATOR)
    assert domains.requested_domain(None, {}, "subnet") == (0, domains.SOURCE_SUBNET_DEFAULT)
    assert domains.requested_domain(None, {**env, domains.RESERVED_BY_PARENT_ENV: "12"}) == (
        12, domains.SOURCE_PARENT)
    assert domains.requested_domain(None, {**env, domains.RESERVED_BY_PARENT_ENV: "13"}) == (
        12, domains.SOURCE_ENVIRONMENT)


@pytest.mark.parametrize("bad", ["-1", "233", "seven", "1.5"])
def test_invalid_domain_ids_are_refused_by_name(bad: str) -> None:
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID must be an integer in 0-232"):
        domains.requested_domain(None, {"ROS_DOMAIN_ID": bad})
    with pytest.raises(ValueError, match="--domain-id must be an integer in 0-232"):
        domains.requested_domain(bad, {})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID must be"):
        domains.parse_domain_id(True)


def test_two_automatic_choices_differ_and_free_their_ids_on_exit() -> None:
    with domains.stack_domain(environ={}) as a, domains.stack_domain(environ={}) as b:
        assert a.domain_id != b.domain_id
        assert 1 <= a.domain_id <= 100 and 1 <= b.domain_id <= 100
        assert a.reserved and b.reserved and not a.shared
        assert not _port_free(a.domain_id) and not _port_free(b.domain_id)
        assert "domain_coordinator" in a.describe() and a.warning() is None
    assert _port_free(a.domain_id) and _port_free(b.domain_id)


def test_the_ids_tried_cover_1_to_100_once_from_a_random_start() -> None:
    starts = set()
    for _ in range(20):
        selector = domains._RotatingSelector()
        ids = [selector() for _ in range(100)]
        assert sorted(ids) == list(range(1, 101))
        assert all(b == a % 100 + 1 for a, b in itertools.pairwise(ids))
        starts.add(ids[0])
    assert len(starts) > 1, "the start is not fixed"


def test_another_process_holding_a_domain_is_never_given_it() -> None:
    """The reservation holds across processes: a child that holds an id keeps it from this one."""
    child = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent("""
            import sys
            from dacsac_ros.domains import reserve_free_domain
            with reserve_free_domain() as d:
                print(d, flush=True)
                sys.stdin.readline()
        """)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        held = int(child.stdout.readline())
        with domains.stack_domain(environ={}) as mine:
            assert mine.domain_id != held
        with domains.stack_domain(held, environ={}) as named:  # named on purpose: allowed, and said
            assert named.shared and not named.reserved
            assert "held by another run" in named.warning()
            assert "SHARED" in named.describe()
    finally:
        child.communicate("\n", timeout=30)
    with domains.stack_domain(held, environ={}) as named:
        assert named.reserved and not named.shared


def test_a_domain_reserved_by_the_parent_is_the_childs_own() -> None:
    with domains.stack_domain(environ={}) as parent:
        env = domains.child_domain_environment(parent, {})
        assert env == {"ROS_DOMAIN_ID": str(parent.domain_id),
                       domains.RESERVED_BY_PARENT_ENV: str(parent.domain_id)}
        with domains.stack_domain(environ=env) as child:
            assert child.domain_id == parent.domain_id
            assert child.source == domains.SOURCE_PARENT and not child.shared
        with domains.stack_domain(environ={"ROS_DOMAIN_ID": str(parent.domain_id)}) as unmarked:
            assert unmarked.shared  # the same id, not handed down: another run's
    unreserved = domains.StackDomain(7, domains.SOURCE_ENVIRONMENT, reserved=False, shared=True)
    assert domains.RESERVED_BY_PARENT_ENV not in domains.child_domain_environment(
        unreserved, {domains.RESERVED_BY_PARENT_ENV: "7"})


def test_an_error_inside_the_block_is_kept_as_it_was() -> None:
    """domain_coordinator's generator swallows OSError at its yield; stack_domain must not."""
    with pytest.raises(FileNotFoundError, match="no such run folder"), domains.stack_domain(environ={}):
        raise FileNotFoundError("no such run folder")
    with pytest.raises(ConnectionRefusedError), domains.stack_domain(3, environ={}):
        raise ConnectionRefusedError


def test_all_domains_held_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every id taken: NoFreeDomainError that says what to do. Played on a port range of its own
    (domain_coordinator reads PORT_BASE at each call), so that no test beside this one is starved."""
    base = 45100
    monkeypatch.setattr(coordinator, "PORT_BASE", base)
    sockets = []
    try:
        for domain in range(1, 101):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            try:
                s.bind(("", base + domain))
                sockets.append(s)
            except OSError:  # held by some other process: held all the same
                s.close()
        with pytest.raises(domains.NoFreeDomainError, match="every ROS_DOMAIN_ID in 1-100 is held"), \
                domains.stack_domain(environ={}):
            pass
        with domains.stack_domain(0, environ={}) as named:  # a named id still works, and is said shared
            assert named.domain_id == 0
    finally:
        for s in sockets:
            s.close()


def test_enter_domain_guards_the_choice_only(capsys: pytest.CaptureFixture[str]) -> None:
    import contextlib

    with contextlib.ExitStack() as stack:
        assert domains.enter_domain(stack, "prog", None, {"ROS_DOMAIN_ID": "seven"}) is None
    assert "prog: ROS_DOMAIN_ID must be an integer" in capsys.readouterr().err
    with pytest.raises(ValueError, match="the run's own"), contextlib.ExitStack() as stack:
        domain = domains.enter_domain(stack, "prog", None, {})
        assert domain is not None and domains.is_reserved(domain.domain_id)
        assert f"prog: ROS_DOMAIN_ID={domain.domain_id}" in capsys.readouterr().err
        raise ValueError("the run's own")  # not swallowed as a bad domain
    assert not domains.is_reserved(domain.domain_id)
