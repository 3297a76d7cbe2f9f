"""Which vehicle am I? A vehicle's id from the command line, its environment or its hostname.

Order: an explicit ``--id``; else ``V2V_VEHICLE_ID``; else the replica index in the
hostname, mapped to the scenario's vehicle ids in order (replica 1 -> the first vehicle).
``docker compose up --scale vehicle=3`` names the replicas ``<project>-vehicle-1`` ..
``-3`` (older compose: ``<project>_vehicle_1``); the namespace runner (``v2v swarm``) gives
each replica exactly that hostname.

Docker itself sets a container's hostname to its container id, not its name. Inside a
container the replica name is then found by a reverse DNS (PTR) lookup of the container's
own address at Docker's embedded DNS server (``<project>-vehicle-2.<network>``):
:func:`resolve_vehicle_id` tries that when the hostname has no replica index and the file
``/.dockerenv`` exists.
"""

from __future__ import annotations

import os
import re
import secrets
import socket
import struct
from collections.abc import Mapping, Sequence
from pathlib import Path

ENV_ID = "V2V_VEHICLE_ID"
REPLICA_RE = re.compile(r"(?:^|[-_])vehicle[-_](\d+)(?:\.|$)")
"""``deploy-vehicle-2``, ``v2v_vehicle_2``, ``deploy-vehicle-2.deploy_v2v`` -> 2."""


def replica_index(hostname: str) -> int | None:
    """The 1-based replica index in a compose-style name, or None if it has none."""
    m = REPLICA_RE.search(hostname.strip().lower())
    return int(m.group(1)) if m else None


def id_for_replica(index: int, scenario_vehicle_ids: Sequence[str]) -> str:
    """The scenario's ``index``-th (1-based) vehicle id; ValueError naming the choices."""
    if not scenario_vehicle_ids:
        raise ValueError(f"replica {index}: no scenario vehicle ids given "
                         "(pass --vehicles A,B,C or set V2V_VEHICLES)")
    if not 1 <= index <= len(scenario_vehicle_ids):
        raise ValueError(f"replica {index} has no vehicle: the scenario has "
                         f"{len(scenario_vehicle_ids)} ({', '.join(scenario_vehicle_ids)})")
    return scenario_vehicle_ids[index - 1]


def resolve_vehicle_id(explicit: str | None, env: Mapping[str, str] = os.environ,
                       hostname: str | None = None,
                       scenario_vehicle_ids: Sequence[str] = (),
                       reverse_lookup: bool | None = None) -> str:
    """The vehicle id: ``explicit``, else ``env[V2V_VEHICLE_ID]``, else from the hostname.

    Raises ValueError with the hostname and what was tried when no rule gives an id.
    ``reverse_lookup`` (default: inside Docker) allows the PTR lookup described above.
    """
    if explicit:
        return explicit
    if env.get(ENV_ID):
        return env[ENV_ID]
    hostname = socket.gethostname() if hostname is None else hostname
    index = replica_index(hostname)
    if index is None and (Path("/.dockerenv").exists() if reverse_lookup is None else reverse_lookup):
        name = own_ptr_name()
        index = replica_index(name) if name else None
    if index is None:
        raise ValueError(f"no vehicle id: pass --id, set {ENV_ID}, or run on a host named "
                         f"like <project>-vehicle-N (hostname is {hostname!r})")
    return id_for_replica(index, list(scenario_vehicle_ids))


# --- reverse DNS at the resolver of /etc/resolv.conf (Docker: 127.0.0.11) -------------

def ptr_query(ip: str, txid: int) -> bytes:
    """A DNS query packet for the PTR record of IPv4 address ``ip``."""
    labels = [*reversed(ip.split(".")), "in-addr", "arpa"]
    qname = b"".join(bytes([len(x)]) + x.encode() for x in labels) + b"\0"
    return struct.pack(">HHHHHH", txid, 0x0100, 1, 0, 0, 0) + qname + struct.pack(">HH", 12, 1)


def _read_name(msg: bytes, pos: int, depth: int = 0) -> tuple[str, int]:
    labels: list[str] = []
    while True:
        if pos >= len(msg) or depth > 10:
            raise ValueError("truncated DNS name")
        n = msg[pos]
        if n == 0:
            return ".".join(labels), pos + 1
        if n & 0xC0 == 0xC0:
            ptr = struct.unpack(">H", msg[pos:pos + 2])[0] & 0x3FFF
            tail, _ = _read_name(msg, ptr, depth + 1)
            return ".".join([*labels, tail]) if tail else ".".join(labels), pos + 2
        labels.append(msg[pos + 1:pos + 1 + n].decode("ascii", "replace"))
        pos += 1 + n


def parse_ptr_answer(msg: bytes, txid: int) -> str | None:
    """The first PTR name in a DNS response ``msg`` to query ``txid``, or None."""
    if len(msg) < 12:
        return None
    rid, _flags, qd, an, _ns, _ar = struct.unpack(">HHHHHH", msg[:12])
    if rid != txid or an == 0:
        return None
    pos = 12
    for _ in range(qd):
        _, pos = _read_name(msg, pos)
        pos += 4
    for _ in range(an):
        _, pos = _read_name(msg, pos)
        rtype, _cls, _ttl, rdlen = struct.unpack(">HHIH", msg[pos:pos + 10])
        pos += 10
        if rtype == 12:
            return _read_name(msg, pos)[0]
        pos += rdlen
    return None


def own_ptr_name(timeout_s: float = 1.0) -> str | None:
    """This host's name by reverse DNS of its own address, or None if nothing answers."""
    try:
        ip = socket.gethostbyname(socket.gethostname())
        servers = [line.split()[1] for line in Path("/etc/resolv.conf").read_text().splitlines()
                   if line.startswith("nameserver") and len(line.split()) > 1]
    except OSError:
        return None
    txid = secrets.randbelow(0xFFFF)
    for server in servers[:2]:
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.settimeout(timeout_s)
                s.sendto(ptr_query(ip, txid), (server, 53))
                name = parse_ptr_answer(s.recv(1500), txid)
        except (OSError, ValueError, struct.error):
            continue
        if name:
            return name
    return None
