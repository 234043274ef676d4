"""Hosts on one machine for multi-host tests and benchmarks: Linux network namespaces on a private switch.

Each host is a network namespace with its own interfaces, routes and sockets (``ip netns``); a switch
namespace holds a Linux bridge, and every host is wired to it by a veth pair, so hosts reach each other
only through the bridge, on a private IPv4 /24 of 10.77.0.0/16 that exists nowhere outside them. The
bridge floods multicast (no IGMP snooping) and every host routes 224.0.0.0/4 to its wire, so DDS
multicast discovery (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET) works as on one LAN segment. Nothing is
routed to the machine's own network, which stays unreachable from inside.

Needs root and iproute2. A process runs on a host under ``ip netns exec <host>`` (``VirtualHosts.wrap``).
``traffic`` reads a host's wire counters, so a test can check that its data crossed the wire and did
not take a shortcut: the namespaces still share /dev/shm, a channel a DDS shared-memory transport could
use. (Fast DDS 2.14 offers shared memory only to participants it takes for its own host, and it told
these namespaces apart: tests/test_multihost.py measured the same bytes on the wire with its default
transports as with the UDP-only config/fastdds_multihost.xml.)
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Sequence
from types import TracebackType


class HostsUnavailableError(RuntimeError):
    """This process cannot make network namespaces (not root, or no iproute2)."""


def can_make_hosts() -> bool:
    return hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("ip") is not None


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=30)
    if check and done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip() or done.returncode}")
    return done


class VirtualHosts:
    """``with VirtualHosts(["trainer", "sim0"]) as hosts:`` makes one namespace per name (as
    ``<prefix><name>``) plus a switch, all removed on exit, even after an error.

    ``tag`` (1-250, default from the pid) picks the subnet 10.77.<tag>.0/24 and keeps the names of
    concurrent runs apart; host i gets the address 10.77.<tag>.<i + 1>."""

    def __init__(self, names: Sequence[str], tag: int | None = None, prefix: str = "dacsac_") -> None:
        if not names or len(set(names)) != len(names):
            raise ValueError(f"host names must be distinct and at least one, got {list(names)}")
        if len(names) > 200:
            raise ValueError("at most 200 hosts")
        self.tag = int(tag if tag is not None else os.getpid() % 250 + 1)
        if not 1 <= self.tag <= 250:
            raise ValueError(f"tag must be in 1..250, got {self.tag}")
        self.names = list(names)
        self.prefix = prefix
        self.switch = f"{prefix}sw{self.tag}"
        self.subnet = f"10.77.{self.tag}"
        self._made: list[str] = []

    def namespace(self, name: str) -> str:
        """The network namespace of host ``name``."""
        if name not in self.names:
            raise KeyError(f"no host {name!r}; hosts: {self.names}")
        return f"{self.prefix}{name}{self.tag}"

    def address(self, name: str) -> str:
        """Host ``name``'s IPv4 address on the switch."""
        return f"{self.subnet}.{self.names.index(name) + 1}"

    def wrap(self, name: str, argv: Sequence[str]) -> list[str]:
        """``argv`` run on host ``name``."""
        return ["ip", "netns", "exec", self.namespace(name), *argv]

    def traffic(self, name: str) -> tuple[int, int]:
        """(received, sent) bytes of host ``name``'s wire so far, from the kernel's counters."""
        stats = "/sys/class/net/eth0/statistics"
        done = subprocess.run(self.wrap(name, ["cat", f"{stats}/rx_bytes", f"{stats}/tx_bytes"]),
                              capture_output=True, text=True, timeout=30, check=True)
        received, sent = (int(v) for v in done.stdout.split())
        return received, sent

    def __enter__(self) -> VirtualHosts:
        if not can_make_hosts():
            raise HostsUnavailableError("network namespaces need root and iproute2 (ip)")
        namespaces = [self.switch, *(self.namespace(n) for n in self.names)]
        for ns in namespaces:
            _ip("netns", "del", ns, check=False)  # a leftover of a killed run with the same tag
        try:
            self._build(namespaces)
        except BaseException:
            self.close()
            raise
        return self

    def _build(self, namespaces: list[str]) -> None:
        for ns in namespaces:
            _ip("netns", "add", ns)
            self._made.append(ns)
        sw = self.switch
        _ip("-n", sw, "link", "add", "br0", "type", "bridge", "mcast_snooping", "0")
        _ip("-n", sw, "link", "set", "br0", "up")
        for i, name in enumerate(self.names):
            ns, host_dev, port = self.namespace(name), f"h{self.tag}x{i}", f"p{self.tag}x{i}"
            _ip("link", "add", host_dev, "type", "veth", "peer", "name", port)
            _ip("link", "set", host_dev, "netns", ns)
            _ip("link", "set", port, "netns", sw)
            _ip("-n", sw, "link", "set", port, "master", "br0")
            _ip("-n", sw, "link", "set", port, "up")
            _ip("-n", ns, "link", "set", host_dev, "name", "eth0")
            _ip("-n", ns, "addr", "add", f"{self.address(name)}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", "eth0")

    def close(self) -> None:
        """Remove every namespace made (their veth ends go with them)."""
        for ns in reversed(self._made):
            _ip("netns", "del", ns, check=False)
        self._made = []

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
