"""Zenoh session configuration, built in one place for every process of the product.

Plain mode: TCP, multicast scouting off (explicit endpoints: multicast does not cross
docker networks), a short link lease so a frozen or partitioned peer is noticed within
1 s (``transport/link/tx/lease``, see notes/zenoh.md), a short open timeout so a reconnect
stuck behind a lost handshake packet is retried at once (issue 7), shared memory off unless
asked for (benchmarks must predict multi-host behaviour). Secure mode (issue 8) adds mutual TLS;
see :mod:`deploy.certs`.

Queues and congestion (issue 7, bandwidth-6mbit): zenoh runs every session of a process on
one shared set of runtime threads, with ONE transmit thread. A message with BLOCK congestion
control that finds its priority queue full waits (up to ``block_close_ms``, zenoh's default
5 s) holding that queue's lock; if its link is torn down meanwhile (lease expiry on a
saturated link), the transmit thread blocks on that lock while draining the link, and no
other session of the process transmits: a vehicle's sensor-bus session stops sending
keep-alives and the sensor router drops it one lease later. So the interactive queues get
room for bursts of express messages (:data:`INTERACTIVE_QUEUE_BATCHES`), and a session on a
link that can saturate bounds its BLOCK waits well below the lease (``block_close_ms``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

MODES = ("client", "peer", "router")
OPEN_TIMEOUT_MS = 500
"""Connecting side: a link handshake (TCP/TLS connect + zenoh open) taking longer is retried."""
INTERACTIVE_QUEUE_BATCHES = 16
"""Batches in the interactive-priority transmit queues (zenoh's default: 2). Neighbour queries
and replies are express (one batch each) and DROP: with 2 batches a busy machine whose
transmit thread is late by a millisecond already drops replies, even on loopback."""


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
    block_close_ms: int | None = None
    """How long a BLOCK message may wait for queue space before zenoh closes the transport
    (``.../congestion_control/block/wait_before_close``); None: zenoh's default (5 s). Set
    it below the lease on a link that can saturate (the V2V link), see the module notes."""
    extra_json5: tuple[tuple[str, str], ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"zenoh mode must be one of {MODES}, got {self.mode!r}")
        if not (100 <= self.lease_ms <= 60_000):
            raise ValueError(f"lease_ms must be in [100, 60000], got {self.lease_ms}")
        if self.block_close_ms is not None and not (10 <= self.block_close_ms < self.lease_ms):
            raise ValueError(f"block_close_ms must be in [10, lease_ms={self.lease_ms}), "
                             f"got {self.block_close_ms}")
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
    _queue_config(c, s)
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


def _queue_config(c, s: ZenohSettings) -> None:
    """Transmit queues: room for interactive bursts; bounded BLOCK waits when asked for."""
    for prio in ("interactive_high", "interactive_low"):
        c.insert_json5(f"transport/link/tx/queue/size/{prio}", str(INTERACTIVE_QUEUE_BATCHES))
    if s.block_close_ms is not None:
        c.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                       str(int(s.block_close_ms) * 1000))  # microseconds


def v2v_block_close_ms(lease_ms: int) -> int:
    """The V2V session's bound on BLOCK waits: half a lease, so a transmit thread stalled by
    it (module notes) resumes before any other session's lease (the same length) expires."""
    return max(10, lease_ms // 2)


def endpoint_from_env(default: str = "tcp/127.0.0.1:7447") -> str:
    """``V2V_CONNECT`` or the default (compose files pass endpoints through the environment)."""
    return os.environ.get("V2V_CONNECT", default)
