"""The ROS 2 domain (``ROS_DOMAIN_ID``) a dacsac stack runs on: the user's, or one that no other live
run on this host holds.

Every command that starts a stack of its own (``dacsac ros-train`` and ``make train``, ``bench ros``,
``bench drone``, ``collect``, the tests) enters ``stack_domain`` and runs its processes on the domain
it gives, in this order of precedence:

1. the domain the command was given (``--domain-id``);
2. ``ROS_DOMAIN_ID`` from the environment, ROS 2's own variable (an empty value counts as unset);
3. with SUBNET discovery, ROS 2's default domain 0: a stack spread over several hosts, or a real
   drone's nodes started by hand, meet on the domain every ROS 2 process uses unless told otherwise;
4. else a domain from ``domain_coordinator`` (the ``ros-jazzy-domain-coordinator`` package that
   ament's ``run_test_isolated`` uses to isolate parallel ROS 2 tests): it reserves id N in 1-100 by
   binding TCP port 32768 + N on this host for as long as the context is open, so two live runs never
   get the same id, whoever started them, and an id is free again the moment its run ends. The ids
   are tried from a random start, so that a run seldom gets the id a run just before it had.

A domain that the parent process reserved for its children (``RESERVED_BY_PARENT_ENV`` names it
beside ROS_DOMAIN_ID) counts as this run's own. Any other named domain (1, 2 or 3) is reserved the
same way (port 32768 + N) when it is free, so that an automatic choice of another run never lands on
it and two runs that name the same id notice: when another process already holds it,
``StackDomain.shared`` is true and the caller warns that the stacks will share their topics (shared on
purpose stays possible).

Valid ids: 0-232, the range rmw accepts on Linux; the ROS 2 documentation ("The ROS_DOMAIN_ID",
docs.ros.org, Concepts) recommends 0-101, as above that the DDS ports can reach the ephemeral range.
This module needs no rclpy.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import random
import socket
import sys
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import domain_coordinator
import domain_coordinator.impl

ENV_VAR = "ROS_DOMAIN_ID"
MAX_DOMAIN_ID = 232
DEFAULT_DOMAIN_ID = 0  # ROS 2's default when ROS_DOMAIN_ID is unset

# Set beside ROS_DOMAIN_ID by a process that reserved the id for the children it starts (run_stack,
# tests/domains.py): a child that starts a stack of its own on that id finds it held by its parent,
# which is not another run.
RESERVED_BY_PARENT_ENV = "DACSAC_ROS_DOMAIN_RESERVED"

SOURCE_ARGUMENT = "--domain-id"
SOURCE_PARENT = "ROS_DOMAIN_ID reserved by the parent process"
SOURCE_ENVIRONMENT = "ROS_DOMAIN_ID"
SOURCE_SUBNET_DEFAULT = "ROS 2 default for SUBNET discovery"
SOURCE_COORDINATOR = "domain_coordinator"


class NoFreeDomainError(RuntimeError):
    """Every domain id 1-100 is held by another live process on this host."""


@dataclass(frozen=True)
class StackDomain:
    """The domain a stack runs on and where it came from.

    ``reserved``: this process holds domain_coordinator's reservation of the id (released when the
    ``stack_domain`` context ends). ``shared``: the id was named and another live process on this host
    holds its reservation, i.e. another run is (or may be) on the same domain.
    """

    domain_id: int
    source: str
    reserved: bool
    shared: bool = False

    def describe(self) -> str:
        """One line for logs and reports, e.g. ``ROS_DOMAIN_ID=7 (domain_coordinator, reserved)``."""
        notes = [self.source]
        if self.reserved:
            notes.append("reserved on this host")
        if self.shared:
            notes.append("SHARED: another run on this host holds it")
        return f"ROS_DOMAIN_ID={self.domain_id} ({', '.join(notes)})"

    def warning(self) -> str | None:
        """The warning to print when the domain is shared with another live run, else None."""
        if not self.shared:
            return None
        return (f"ROS_DOMAIN_ID={self.domain_id} is held by another run on this host: both stacks will "
                "see each other's topics and services; leave --domain-id and ROS_DOMAIN_ID unset to get "
                "a domain of your own")


def is_reserved(domain: int) -> bool:
    """Whether some process on this host holds domain_coordinator's reservation of ``domain`` now."""
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.bind(("", domain_coordinator.impl.PORT_BASE + int(domain)))
        return False
    except OSError:
        return True
    finally:
        s.close()


def child_domain_environment(domain: StackDomain, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default os.environ) with ROS_DOMAIN_ID set to ``domain``, marked as reserved for the
    children when this process holds the reservation."""
    env = dict(os.environ if base is None else base)
    env[ENV_VAR] = str(domain.domain_id)
    if domain.reserved:
        env[RESERVED_BY_PARENT_ENV] = str(domain.domain_id)
    else:
        env.pop(RESERVED_BY_PARENT_ENV, None)
    return env


def parse_domain_id(value: object, what: str = ENV_VAR) -> int:
    """``value`` as a domain id (an int or a decimal string in 0-232); ValueError naming ``what``."""
    text = str(value).strip()
    if isinstance(value, bool) or not text.isdigit():
        raise ValueError(f"{what} must be an integer in 0-{MAX_DOMAIN_ID}, got {value!r}")
    domain = int(text)
    if domain > MAX_DOMAIN_ID:
        raise ValueError(f"{what} must be an integer in 0-{MAX_DOMAIN_ID}, got {domain}")
    return domain


def requested_domain(requested: int | None = None, environ: Mapping[str, str] | None = None,
                     discovery: str | None = None) -> tuple[int | None, str]:
    """The domain fixed by the caller, the environment or SUBNET discovery, with its source; (None,
    SOURCE_COORDINATOR) when none is fixed and one must be reserved."""
    environ = os.environ if environ is None else environ
    if requested is not None:
        return parse_domain_id(requested, "--domain-id"), SOURCE_ARGUMENT
    value = environ.get(ENV_VAR, "").strip()
    if value:
        domain = parse_domain_id(value)
        parent = environ.get(RESERVED_BY_PARENT_ENV, "").strip()
        return domain, SOURCE_PARENT if parent == str(domain) else SOURCE_ENVIRONMENT
    if str(discovery or "").upper() == "SUBNET":
        return DEFAULT_DOMAIN_ID, SOURCE_SUBNET_DEFAULT
    return None, SOURCE_COORDINATOR


class _RotatingSelector:
    """The ids domain_coordinator tries, 1-100 in turn from a random start.

    Its default selector starts at 1 every time, so a run started just after another one ended gets
    that run's id back at once. A fresh id per run keeps a new stack clear of whatever the last one
    left on its domain (a participant that DDS discovery still lists until its lease ends, shared-
    memory port files of a killed process); the reservation, not the start, is what keeps two live
    runs apart."""

    def __init__(self) -> None:
        self._next = random.SystemRandom().randrange(100)

    def __call__(self) -> int:
        domain = self._next % 100 + 1
        self._next += 1
        return domain


class _Reservation:
    """domain_coordinator's context, entered and left by hand.

    Its generator catches OSError around its ``yield``: an OSError raised inside a ``with
    domain_coordinator.domain_id()`` block (a missing file, a refused port) would make it try the next
    id and end in "generator didn't stop after throw()". Leaving it with no exception keeps the
    caller's error as it was.
    """

    def __init__(self, only: int | None = None) -> None:
        selector = _RotatingSelector() if only is None else (lambda: only)
        self._cm = domain_coordinator.domain_id(selector)

    def __enter__(self) -> int:
        return self._cm.__enter__()

    def __exit__(self, *exc: object) -> None:
        self._cm.__exit__(None, None, None)


@contextlib.contextmanager
def reserve_free_domain() -> Iterator[int]:
    """A domain id in 1-100 that no other process on this host holds, reserved while the block runs.
    NoFreeDomainError when all 100 are held."""
    reservation = _Reservation()
    try:
        domain = reservation.__enter__()
    except RuntimeError as exc:
        raise NoFreeDomainError(
            "every ROS_DOMAIN_ID in 1-100 is held by another process on this host "
            f"(domain_coordinator: {exc}); name one with --domain-id or ROS_DOMAIN_ID") from exc
    try:
        yield domain
    finally:
        reservation.__exit__()


@contextlib.contextmanager
def stack_domain(requested: int | None = None, environ: Mapping[str, str] | None = None,
                 discovery: str | None = None) -> Iterator[StackDomain]:
    """The domain a stack runs on (module docstring for the order), reserved while the block runs."""
    fixed, source = requested_domain(requested, environ, discovery)
    if fixed is None:
        with reserve_free_domain() as domain:
            yield StackDomain(domain, source, reserved=True)
        return
    if source == SOURCE_PARENT:  # held for us: another reservation attempt would only find the parent
        yield StackDomain(fixed, source, reserved=True)
        return
    reservation = _Reservation(only=fixed)
    try:
        reservation.__enter__()
    except RuntimeError:  # another live process holds it
        yield StackDomain(fixed, source, reserved=False, shared=True)
        return
    try:
        yield StackDomain(fixed, source, reserved=True)
    finally:
        reservation.__exit__()


def add_domain_argument(parser: argparse.ArgumentParser) -> None:
    """``--domain-id`` of every command that starts a stack (dest ``domain_id``, default None)."""
    parser.add_argument("--domain-id", dest="domain_id", type=int,
                        help="ROS_DOMAIN_ID of the stack (default: ROS_DOMAIN_ID if set, 0 with SUBNET "
                             "discovery, else a domain no other live run on this host holds)")


def enter_domain(stack: contextlib.ExitStack, prog: str, requested: int | None = None,
                 environ: Mapping[str, str] | None = None) -> StackDomain | None:
    """The stack's domain, reserved until ``stack`` closes and announced; None (the reason printed on
    stderr) for an invalid id or when every id is held. Only the choice is guarded: an error of the
    run inside the ``stack`` block stays the caller's."""
    try:
        domain = stack.enter_context(stack_domain(requested, environ))
    except (ValueError, NoFreeDomainError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return None
    announce_domain(prog, domain)
    return domain


def announce_domain(prog: str, domain: StackDomain, detail: str = "") -> None:
    """Print on stderr which domain ``prog``'s stack runs on, and the warning when it is shared."""
    print(f"{prog}: {detail}{domain.describe()}", file=sys.stderr, flush=True)
    if domain.warning():
        print(f"{prog}: WARNING: {domain.warning()}", file=sys.stderr, flush=True)
