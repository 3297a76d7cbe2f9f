"""Zenoh session configuration, built in one place for every process of the product.

Plain mode: TCP, multicast scouting off (explicit endpoints: multicast does not cross
docker networks), a short link lease so a frozen or partitioned peer is noticed within
1 s (``transport/link/tx/lease``, see notes/zenoh.md), a short open timeout so a reconnect
stuck behind a lost handshake packet is retried at once (issue 7), shared memory off unless
asked for (benchmarks must predict multi-host behaviour). Secure mode (issue 8) adds mutual TLS;
see :mod:`deploy.certs`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

MODES = ("client", "peer", "router")
OPEN_TIMEOUT_MS = 500
"""Connecting side: a link handshake (TCP/TLS connect + zenoh open) taking longer is retried."""


@dataclass(frozen=True)
class TlsFiles:
    """PEM files for mutual TLS: the CA that signs every party, and this party's pair."""

    root_ca_certificate: str
    certificate: str
    private_key: str

    def __post_init__(self) -> None:
        for name in ("root_ca_certificate", "certificate", "private_key"):
            p = getattr(self, name)
            if not Path(p).is_file():
                raise ValueError(f"TLS file {name}={p!r} does not exist")


@dataclass(frozen=True)
class ZenohSettings:
    """What a process needs to open its session (validated at start-up)."""

    mode: str = "client"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    lease_ms: int = 500
    """Link lease [ms]: a silent peer is dropped after this (keep-alive at lease/4)."""
    shared_memory: bool = False
    tls: TlsFiles | None = None
    acl_file: str | None = None
    """Router only: a JSON5 file with the ``access_control`` section (secure mode)."""
    extra_json5: tuple[tuple[str, str], ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"zenoh mode must be one of {MODES}, got {self.mode!r}")
        if not (100 <= self.lease_ms <= 60_000):
            raise ValueError(f"lease_ms must be in [100, 60000], got {self.lease_ms}")
        for ep in (*self.connect, *self.listen):
            if not isinstance(ep, str) or "/" not in ep:
                raise ValueError(f"bad zenoh endpoint {ep!r} (expected e.g. tcp/127.0.0.1:7447)")
            if self.tls is None and ep.startswith("tls/"):
                raise ValueError(f"endpoint {ep} needs TLS files (use --secure)")
        if self.mode == "client" and not self.connect:
            raise ValueError("a client needs at least one connect endpoint")
        if self.acl_file is not None and not Path(self.acl_file).is_file():
            raise ValueError(f"ACL file {self.acl_file!r} does not exist")


def build_config(s: ZenohSettings):
    """A ``zenoh.Config`` for these settings (zenoh is imported here, not at module load)."""
    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(s.mode))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "true")
    if s.connect:
        c.insert_json5("connect/endpoints", json.dumps(list(s.connect)))
        # keep retrying the router forever (router restart test), quickly (at most 200 ms
        # between attempts: after a lossy spell the next attempt must not be far off)
        # do not block start-up on a missing router: retry in the background
        c.insert_json5("connect/timeout_ms", "2000")
        c.insert_json5("connect/exit_on_failure", "false")
        c.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": 100, "period_max_ms": 200, "period_increase_factor": 2}))
        # give up on a link handshake after OPEN_TIMEOUT_MS and retry on a fresh socket: under
        # loss a lost SYN waits the kernel's 1 s SYN timeout, and a handshake whose SYN was
        # retransmitted gets a ~1 s RTT sample, a 3 s RTO, and stalls 3 s on its next loss
        c.insert_json5("transport/unicast/open_timeout", str(OPEN_TIMEOUT_MS))
    if s.listen:
        c.insert_json5("listen/endpoints", json.dumps(list(s.listen)))
    c.insert_json5("transport/link/tx/lease", str(int(s.lease_ms)))
    c.insert_json5("transport/link/tx/keep_alive", "4")
    c.insert_json5("transport/shared_memory/enabled", "true" if s.shared_memory else "false")
    if s.tls is not None:
        tls = {"root_ca_certificate": s.tls.root_ca_certificate, "enable_mtls": True,
               "verify_name_on_connect": False}
        if s.listen:
            tls["listen_certificate"] = s.tls.certificate
            tls["listen_private_key"] = s.tls.private_key
        if s.connect:
            tls["connect_certificate"] = s.tls.certificate
            tls["connect_private_key"] = s.tls.private_key
        c.insert_json5("transport/link/tls", json.dumps(tls))
    if s.acl_file is not None:
        import json5

        acl = json5.loads(Path(s.acl_file).read_text())
        c.insert_json5("access_control", json.dumps(acl.get("access_control", acl)))
    for key, value in s.extra_json5:
        c.insert_json5(key, value)
    return c


def endpoint_from_env(default: str = "tcp/127.0.0.1:7447") -> str:
    """``V2V_CONNECT`` or the default (compose files pass endpoints through the environment)."""
    return os.environ.get("V2V_CONNECT", default)
