"""Isolated hosts on one machine: Linux network namespaces on a bridge, joined by veth pairs.

A :class:`Topology` is what ``docker compose`` gives a project: one network (a bridge with
the subnet ``10.77.X.0/24``), one host per service replica with its own address, its own
hostname (a UTS namespace made with ``unshare --uts``) and name resolution of every other
service (``/etc/netns/NS/hosts``, which ``ip netns exec`` bind-mounts over ``/etc/hosts``).
The machine itself keeps the bridge address ``10.77.X.1`` so a runner can reach the hosts.

Every name carries a short random suffix (``v2v-<6 hex>``), so parallel runs never collide,
and :meth:`Topology.destroy` removes exactly what :meth:`Topology.create` made. Needs root.
"""

from __future__ import annotations

import os
import secrets
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

IFNAME_MAX = 15
"""Linux interface names are at most 15 characters."""

NETNS_ETC = Path("/etc/netns")


class NetnsError(RuntimeError):
    """A namespace, link or address command failed (the message names the command)."""


def sh(argv: list[str], check: bool = True, timeout_s: float = 10.0) -> subprocess.CompletedProcess:
    """Run one system command (no shell), capture its output; raise NetnsError on failure."""
    try:
        cp = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s, check=False)
    except (OSError, subprocess.TimeoutExpired) as e:
        raise NetnsError(f"{' '.join(argv)}: {e}") from e
    if check and cp.returncode != 0:
        raise NetnsError(f"{' '.join(argv)} -> {cp.returncode}: {cp.stderr.strip()}")
    return cp


def ns_exec(ns: str, argv: list[str], check: bool = True) -> subprocess.CompletedProcess:
    """Run ``argv`` inside namespace ``ns`` (``ip netns exec``)."""
    return sh(["ip", "netns", "exec", ns, *argv], check=check)


def is_root() -> bool:
    """True when this process may create namespaces (effective uid 0)."""
    return os.geteuid() == 0


def tools_missing() -> list[str]:
    """Which of the system tools the runner needs are absent from PATH."""
    return [t for t in ("ip", "iptables", "tc", "unshare") if shutil.which(t) is None]


@dataclass(frozen=True)
class Host:
    """One isolated host: a namespace with ``eth0`` on the bridge at ``addr``."""

    name: str
    """Hostname inside the host (what ``socket.gethostname()`` returns there)."""
    ns: str
    addr: str
    veth_host: str
    """Bridge-side end of the veth pair (its egress is the traffic *into* the host)."""
    aliases: tuple[str, ...] = ()
    """Other names resolving to this host (the compose service name)."""
    dev: str = "eth0"


@dataclass
class Topology:
    """One bridge network and its hosts; create with :meth:`create`, always :meth:`destroy`."""

    tag: str
    subnet: int
    bridge: str
    hosts: dict[str, Host] = field(default_factory=dict)
    _created_ns: list[str] = field(default_factory=list)
    _created_links: list[str] = field(default_factory=list)

    @property
    def gateway(self) -> str:
        """The machine's own address on the bridge."""
        return f"10.77.{self.subnet}.1"

    @classmethod
    def create(cls, names: list[tuple[str, tuple[str, ...]]], tag: str | None = None) -> "Topology":
        """Make the bridge and one host per ``(hostname, aliases)``; undo everything on error."""
        if len(names) > 200:
            raise ValueError("at most 200 hosts per topology")
        tag = tag or secrets.token_hex(3)
        topo = cls(tag=tag, subnet=_free_subnet(), bridge=f"v2v-{tag}")
        try:
            topo._make_bridge()
            for i, (hostname, aliases) in enumerate(names):
                topo._add_host(i, hostname, aliases)
            topo._write_hosts_files()
        except (NetnsError, OSError):
            topo.destroy()
            raise
        return topo

    def _make_bridge(self) -> None:
        sh(["ip", "link", "add", self.bridge, "type", "bridge"])
        self._created_links.append(self.bridge)
        sh(["ip", "addr", "add", f"{self.gateway}/24", "dev", self.bridge])
        sh(["ip", "link", "set", self.bridge, "up"])

    def _add_host(self, i: int, hostname: str, aliases: tuple[str, ...]) -> None:
        ns = f"v2v-{self.tag}-{i}"
        vh, vn = f"v{self.tag}h{i}", f"v{self.tag}n{i}"
        if max(len(vh), len(vn)) > IFNAME_MAX:
            raise ValueError(f"interface name {vh!r} longer than {IFNAME_MAX}")
        addr = f"10.77.{self.subnet}.{10 + i}"
        sh(["ip", "netns", "add", ns])
        self._created_ns.append(ns)
        sh(["ip", "link", "add", vh, "type", "veth", "peer", "name", vn])
        self._created_links.append(vh)
        sh(["ip", "link", "set", vh, "master", self.bridge])
        sh(["ip", "link", "set", vh, "up"])
        sh(["ip", "link", "set", vn, "netns", ns])
        ns_exec(ns, ["ip", "link", "set", vn, "name", "eth0"])
        ns_exec(ns, ["ip", "addr", "add", f"{addr}/24", "dev", "eth0"])
        ns_exec(ns, ["ip", "link", "set", "eth0", "up"])
        ns_exec(ns, ["ip", "link", "set", "lo", "up"])
        self.hosts[hostname] = Host(hostname, ns, addr, vh, aliases)

    def _write_hosts_files(self) -> None:
        lines = ["127.0.0.1 localhost"]
        lines += [f"{h.addr} {h.name} {' '.join(h.aliases)}".rstrip() for h in self.hosts.values()]
        text = "\n".join(lines) + "\n"
        for h in self.hosts.values():
            d = NETNS_ETC / h.ns
            d.mkdir(parents=True, exist_ok=True)
            (d / "hosts").write_text(text)
            (d / "hostname").write_text(h.name + "\n")

    def host(self, name: str) -> Host:
        """The host named ``name`` (hostname or alias); KeyError with the known names."""
        for h in self.hosts.values():
            if name == h.name or name in h.aliases:
                return h
        raise KeyError(f"no host {name!r} (have {sorted(self.hosts)})")

    def destroy(self) -> list[str]:
        """Remove every namespace, link and hosts file this topology made; return problems."""
        problems: list[str] = []
        for ns in reversed(self._created_ns):
            cp = sh(["ip", "netns", "del", ns], check=False)
            if cp.returncode != 0 and "No such file" not in cp.stderr:
                problems.append(f"netns {ns}: {cp.stderr.strip()}")
            shutil.rmtree(NETNS_ETC / ns, ignore_errors=True)
        for link in reversed(self._created_links):
            if Path(f"/sys/class/net/{link}").exists():
                cp = sh(["ip", "link", "del", link], check=False)
                if cp.returncode != 0 and "Cannot find device" not in cp.stderr:
                    problems.append(f"link {link}: {cp.stderr.strip()}")
        self._created_ns.clear()
        self._created_links.clear()
        return problems

    def __enter__(self) -> "Topology":
        return self

    def __exit__(self, *exc: object) -> None:
        self.destroy()


def _free_subnet() -> int:
    """A third octet X such that no interface of the machine uses 10.77.X.0/24 yet."""
    used = sh(["ip", "-4", "-o", "addr", "show"]).stdout
    for _ in range(64):
        x = 1 + secrets.randbelow(254)
        if f"10.77.{x}." not in used:
            return x
    raise NetnsError("no free 10.77.X.0/24 subnet found in 64 tries")


def wrap_argv(host: Host, argv: list[str]) -> list[str]:
    """The command line that runs ``argv`` in ``host``: its namespace and its own hostname."""
    return ["ip", "netns", "exec", host.ns, "unshare", "--uts", "--",
            "sh", "-c", 'hostname "$0" && exec "$@"', host.name, *argv]


def run_in(host: Host, argv: list[str], env: dict[str, str] | None = None,
           log_path: Path | None = None, cwd: str | None = None) -> subprocess.Popen:
    """Start ``argv`` as a process of ``host``; stdout+stderr go to ``log_path`` (or DEVNULL).

    ``ip netns exec``, ``unshare`` and ``sh`` each ``exec`` the next, so the returned
    ``Popen.pid`` is the service process itself: signals sent to it reach the service.
    """
    full_env = dict(os.environ if env is None else env)
    full_env.setdefault("PATH", os.environ.get("PATH", "/usr/sbin:/usr/bin:/sbin:/bin"))
    full_env["HOSTNAME"] = host.name
    out = open(log_path, "ab") if log_path is not None else subprocess.DEVNULL  # noqa: SIM115
    try:
        return subprocess.Popen(wrap_argv(host, argv), env=full_env, stdout=out,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=cwd)
    finally:
        if log_path is not None:
            out.close()
