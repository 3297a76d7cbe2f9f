"""Network and process faults for isolated hosts (see :mod:`deploy.netns`).

Each fault is a start/stop pair and a context manager; ``stop`` is idempotent and undoes
exactly what ``start`` did, so a fault never outlives its test. What works on these
machines (the ``netem`` qdisc does not): ``iptables`` in a namespace (random loss with the
``statistic`` match, full drop for a partition), the ``tbf`` qdisc for a bandwidth cap,
``ip link set down``, and signals.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from dataclasses import dataclass, field

from deploy.netns import NetnsError, ns_exec, sh


class Fault:
    """Base: ``start()`` injects, ``stop()`` heals (idempotent); usable as ``with fault:``."""

    active: bool = False

    def start(self) -> None:
        if not self.active:
            self._start()
            self.active = True

    def stop(self) -> None:
        if self.active:
            self.active = False
            self._stop()

    def _start(self) -> None:
        raise NotImplementedError

    def _stop(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> "Fault":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _iptables(ns: str, op: str, rule: list[str]) -> None:
    ns_exec(ns, ["iptables", "-w", "2", op, *rule])


class _IptablesFault(Fault):
    """A fault made of iptables rules in namespace ``self.ns``: inserted on start, deleted on stop."""

    ns: str

    def _rules(self) -> list[list[str]]:
        raise NotImplementedError

    def _start(self) -> None:
        for r in self._rules():
            _iptables(self.ns, "-I", r)

    def _stop(self) -> None:
        for r in self._rules():
            _iptables(self.ns, "-D", r)


@dataclass
class Loss(_IptablesFault):
    """Random packet loss ``probability`` in both directions of ``dev`` in namespace ``ns``."""

    ns: str
    probability: float
    dev: str = "eth0"

    def __post_init__(self) -> None:
        if not 0.0 < self.probability <= 1.0:
            raise ValueError(f"loss probability must be in (0, 1], got {self.probability}")

    def _rules(self) -> list[list[str]]:
        stat = ["-m", "statistic", "--mode", "random", "--probability", f"{self.probability:.4f}",
                "-j", "DROP"]
        return [["INPUT", "-i", self.dev, *stat], ["OUTPUT", "-o", self.dev, *stat]]



@dataclass
class Partition(_IptablesFault):
    """Drop every packet between namespace ``ns`` and each address in ``peers`` (only on
    interface ``dev`` when given: the V2V link, while the sensor-bus link keeps working)."""

    ns: str
    peers: tuple[str, ...]
    dev: str | None = None

    def __post_init__(self) -> None:
        if not self.peers:
            raise ValueError("a partition needs at least one peer address")

    def _rules(self) -> list[list[str]]:
        rules = []
        i_dev = ["-i", self.dev] if self.dev else []
        o_dev = ["-o", self.dev] if self.dev else []
        for addr in self.peers:
            rules += [["INPUT", *i_dev, "-s", addr, "-j", "DROP"], ["OUTPUT", *o_dev, "-d", addr, "-j", "DROP"]]
        return rules



@dataclass
class BandwidthCap(Fault):
    """A ``tbf`` rate cap on the egress of each ``(ns or None for this machine, dev)``.

    Cap both ends of a veth pair to cap a link in both directions.
    """

    links: tuple[tuple[str | None, str], ...]
    rate_mbit: float = 6.0
    burst_kbit: int = 64
    latency_ms: int = 200

    def _cmd(self, ns: str | None, argv: list[str]) -> None:
        if ns is None:
            sh(argv)
        else:
            ns_exec(ns, argv)

    def _start(self) -> None:
        done: list[tuple[str | None, str]] = []
        try:
            for ns, dev in self.links:
                self._cmd(ns, ["tc", "qdisc", "add", "dev", dev, "root", "tbf",
                               "rate", f"{self.rate_mbit}mbit", "burst", f"{self.burst_kbit}kbit",
                               "latency", f"{self.latency_ms}ms"])
                done.append((ns, dev))
        except NetnsError:
            for ns, dev in done:
                self._cmd(ns, ["tc", "qdisc", "del", "dev", dev, "root"])
            raise

    def _stop(self) -> None:
        for ns, dev in self.links:
            self._cmd(ns, ["tc", "qdisc", "del", "dev", dev, "root"])


@dataclass
class LinkDown(Fault):
    """``ip link set dev down`` in namespace ``ns`` (addresses are kept; ``up`` restores)."""

    ns: str
    dev: str = "eth0"

    def _start(self) -> None:
        ns_exec(self.ns, ["ip", "link", "set", self.dev, "down"])

    def _stop(self) -> None:
        ns_exec(self.ns, ["ip", "link", "set", self.dev, "up"])


@dataclass
class Freeze(Fault):
    """SIGSTOP the process ``pid``; ``stop`` sends SIGCONT."""

    pid: int

    def _start(self) -> None:
        os.kill(self.pid, signal.SIGSTOP)

    def _stop(self) -> None:
        try:
            os.kill(self.pid, signal.SIGCONT)
        except ProcessLookupError:
            pass


@dataclass
class Kill(Fault):
    """SIGKILL the process ``pid`` (``stop`` has nothing to undo: a restart policy may)."""

    pid: int

    def _start(self) -> None:
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass

    def _stop(self) -> None:
        return None


@dataclass
class Restart(Fault):
    """Kill a service (``kill()``) at start and bring it back (``restart()``) at stop.

    The runner passes its own callables, so the restarted process is tracked like the first.
    """

    kill: Callable[[], None]
    restart: Callable[[], None]
    log: list[str] = field(default_factory=list)

    def _start(self) -> None:
        self.kill()
        self.log.append("killed")

    def _stop(self) -> None:
        self.restart()
        self.log.append("restarted")
