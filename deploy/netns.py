"""Isolated hosts on one machine: Linux network namespaces on a bridge, joined by veth pairs.

A :class:`Topology` is what ``docker compose`` gives a project: one bridge per network
(network n has the subnet ``10.(77 + n).X.0/24``), one host per service replica with one
interface per network it joins (``eth0``, ``eth1``, ...; a vehicle has a V2V and a sensor-bus
link), its own hostname (a UTS namespace made with ``unshare --uts``) and name resolution
of every service it shares a network with (``/etc/netns/NS/hosts``, which ``ip netns exec``
bind-mounts over ``/etc/hosts``). The machine itself keeps address ``.1`` on every bridge
so a runner can reach the hosts.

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


def ns_sysctls(ns: str, pairs: tuple[tuple[str, str], ...]) -> None:
    """Apply ``net.*`` kernel settings in namespace ``ns`` (compose ``sysctls:``; they are
    per network namespace, so the machine's own values are untouched)."""
    for key, value in pairs:
        if not key.startswith("net."):
            raise NetnsError(f"sysctl {key}: only net.* settings are per namespace")
        ns_exec(ns, ["sysctl", "-q", "-w", f"{key}={value}"])


def is_root() -> bool:
    """True when this process may create namespaces (effective uid 0)."""
    return os.geteuid() == 0


def tools_missing() -> list[str]:
    """Which of the system tools the runner needs are absent from PATH."""
    return [t for t in ("ip", "iptables", "tc", "unshare") if shutil.which(t) is None]


@dataclass(frozen=True)
class Iface:
    """A host's link to one network: ``dev`` inside the host, ``veth_host`` on the bridge."""

    network: str
    dev: str
    addr: str
    veth_host: str
    """Bridge-side end of the veth pair (its egress is the traffic *into* the host)."""


@dataclass(frozen=True)
class Host:
    """One isolated host: a namespace with one interface per network it joins
    (``eth0``, ``eth1``, ... in the order of its networks, as Docker numbers them)."""

    name: str
    """Hostname inside the host (what ``socket.gethostname()`` returns there)."""
    ns: str
    ifaces: tuple[Iface, ...]
    aliases: tuple[str, ...] = ()
    """Other names resolving to this host (the compose service name)."""

    def iface(self, network: str) -> Iface:
        """This host's interface on ``network`` (KeyError naming the host's networks)."""
        for i in self.ifaces:
            if i.network == network:
                return i
        raise KeyError(f"host {self.name} is not on network {network!r} "
                       f"(it is on {[i.network for i in self.ifaces]})")

    @property
    def addr(self) -> str:
        """The address on the host's first network."""
        return self.ifaces[0].addr

    @property
    def dev(self) -> str:
        return self.ifaces[0].dev

    @property
    def veth_host(self) -> str:
        return self.ifaces[0].veth_host


HostSpec = tuple[str, tuple[str, ...]] | tuple[str, tuple[str, ...], tuple[str, ...]]
"""``(hostname, aliases)`` (joins every network) or ``(hostname, aliases, networks)``."""
MAX_NETWORKS = 8
"""Network n of a topology is ``10.(77 + n).X.0/24``, one common X for all."""


@dataclass
class Topology:
    """Bridge networks and their hosts; create with :meth:`create`, always :meth:`destroy`."""

    tag: str
    subnet: int
    networks: tuple[str, ...] = ("default",)
    hosts: dict[str, Host] = field(default_factory=dict)
    _created_ns: list[str] = field(default_factory=list)
    _created_links: list[str] = field(default_factory=list)

    def prefix(self, network: str) -> str:
        """``10.(77 + n).X`` of network ``network``."""
        return f"10.{77 + self.networks.index(network)}.{self.subnet}"

    def bridge_of(self, network: str) -> str:
        n = self.networks.index(network)
        return f"v2v-{self.tag}" if n == 0 else f"v2v-{self.tag}-{n}"

    @property
    def bridges(self) -> tuple[str, ...]:
        return tuple(self.bridge_of(n) for n in self.networks)

    @property
    def bridge(self) -> str:
        """The first network's bridge."""
        return self.bridge_of(self.networks[0])

    def gateway_of(self, network: str) -> str:
        """The machine's own address on ``network``'s bridge."""
        return f"{self.prefix(network)}.1"

    @property
    def gateway(self) -> str:
        return self.gateway_of(self.networks[0])

    @classmethod
    def create(cls, names: list[HostSpec], tag: str | None = None,
               networks: tuple[str, ...] = ("default",)) -> "Topology":
        """Make one bridge per network and one host per spec; undo everything on error."""
        if len(names) > 200:
            raise ValueError("at most 200 hosts per topology")
        if not networks or len(networks) > MAX_NETWORKS or len(set(networks)) != len(networks):
            raise ValueError(f"need 1..{MAX_NETWORKS} distinct networks, got {networks}")
        for spec in names:
            unknown = set(spec[2] if len(spec) > 2 else ()) - set(networks)
            if unknown:
                raise ValueError(f"host {spec[0]}: unknown networks {sorted(unknown)} (have {networks})")
        tag = tag or secrets.token_hex(3)
        topo = cls(tag=tag, subnet=_free_subnet(len(networks)), networks=tuple(networks))
        try:
            for net in topo.networks:
                topo._make_bridge(net)
            for i, spec in enumerate(names):
                nets = tuple(spec[2]) if len(spec) > 2 and spec[2] else topo.networks
                topo._add_host(i, spec[0], tuple(spec[1]), nets)
            topo._write_hosts_files()
        except (NetnsError, OSError):
            topo.destroy()
            raise
        return topo

    def _make_bridge(self, network: str) -> None:
        br = self.bridge_of(network)
        sh(["ip", "link", "add", br, "type", "bridge"])
        self._created_links.append(br)
        sh(["ip", "addr", "add", f"{self.gateway_of(network)}/24", "dev", br])
        sh(["ip", "link", "set", br, "up"])

    def _add_host(self, i: int, hostname: str, aliases: tuple[str, ...], nets: tuple[str, ...]) -> None:
        ns = f"v2v-{self.tag}-{i}"
        sh(["ip", "netns", "add", ns])
        self._created_ns.append(ns)
        ns_exec(ns, ["ip", "link", "set", "lo", "up"])
        ifaces = []
        for k, net in enumerate(nets):
            n = self.networks.index(net)
            vh, vn = f"v{self.tag}{n}h{i}", f"v{self.tag}{n}n{i}"
            if max(len(vh), len(vn)) > IFNAME_MAX:
                raise ValueError(f"interface name {vh!r} longer than {IFNAME_MAX}")
            addr, dev = f"{self.prefix(net)}.{10 + i}", f"eth{k}"
            sh(["ip", "link", "add", vh, "type", "veth", "peer", "name", vn])
            self._created_links.append(vh)
            sh(["ip", "link", "set", vh, "master", self.bridge_of(net)])
            sh(["ip", "link", "set", vh, "up"])
            sh(["ip", "link", "set", vn, "netns", ns])
            ns_exec(ns, ["ip", "link", "set", vn, "name", dev])
            ns_exec(ns, ["ip", "addr", "add", f"{addr}/24", "dev", dev])
            ns_exec(ns, ["ip", "link", "set", dev, "up"])
            ifaces.append(Iface(net, dev, addr, vh))
        self.hosts[hostname] = Host(hostname, ns, tuple(ifaces), aliases)

    def _write_hosts_files(self) -> None:
        for h in self.hosts.values():
            d = NETNS_ETC / h.ns
            d.mkdir(parents=True, exist_ok=True)
            (d / "hosts").write_text(hosts_file(h, list(self.hosts.values())))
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


def hosts_file(reader: Host, hosts: list[Host]) -> str:
    """``/etc/hosts`` as ``reader`` sees it (Docker's per-network DNS): every host that shares
    a network with it, at its address on the first network they share (in ``reader``'s order)."""
    lines = ["127.0.0.1 localhost"]
    mine = [i.network for i in reader.ifaces]
    for h in hosts:
        theirs = {i.network: i.addr for i in h.ifaces}
        shared = [n for n in mine if n in theirs]
        if shared:
            lines.append(f"{theirs[shared[0]]} {h.name} {' '.join(h.aliases)}".rstrip())
    return "\n".join(lines) + "\n"


def _free_subnet(n_networks: int = 1) -> int:
    """A third octet X such that no interface uses 10.(77 + n).X.0/24 for any n < n_networks."""
    used = sh(["ip", "-4", "-o", "addr", "show"]).stdout
    for _ in range(64):
        x = 1 + secrets.randbelow(254)
        if not any(f"10.{77 + n}.{x}." in used for n in range(n_networks)):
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
