"""A tiny Zenoh pub/sub pair for the namespace tests (run as a script inside a namespace).

``pubsub_probe.py pub ENDPOINT SECONDS HZ BYTES`` publishes numbered payloads that carry
their send time; ``pubsub_probe.py sub ENDPOINT SECONDS OUTFILE`` writes one line
``seq send_s recv_s bytes`` per message received. Both stop after SECONDS (bounded) and
close their session.
"""

from __future__ import annotations

import json
import struct
import sys
import threading
import time

KEY = "v2v/test/probe"


def _session(endpoint: str):
    import zenoh

    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("connect/endpoints", json.dumps([endpoint]))
    c.insert_json5("connect/timeout_ms", "-1")
    c.insert_json5("connect/exit_on_failure", "false")
    c.insert_json5("connect/retry", '{"period_init_ms": 100, "period_max_ms": 300}')
    c.insert_json5("transport/link/tx/lease", "500")
    c.insert_json5("transport/shared_memory/enabled", "false")
    return zenoh.open(c)


def pub(endpoint: str, seconds: float, hz: float, size: int) -> int:
    s = _session(endpoint)
    try:
        p = s.declare_publisher(KEY)
        pad = b"\0" * max(0, size - 12)
        t_end = time.monotonic() + seconds
        for seq in range(int(seconds * hz) + 1):
            if time.monotonic() >= t_end:
                break
            p.put(struct.pack(">Id", seq, time.time()) + pad)
            time.sleep(1.0 / hz)
    finally:
        s.close()
    return 0


def sub(endpoint: str, seconds: float, out: str) -> int:
    lines: list[str] = []
    lock = threading.Lock()

    def on(sample) -> None:
        b = sample.payload.to_bytes()
        seq, sent = struct.unpack(">Id", b[:12])
        with lock:
            lines.append(f"{seq} {sent:.6f} {time.time():.6f} {len(b)}")

    s = _session(endpoint)
    try:
        s.declare_subscriber(KEY, on)
        print("ready", flush=True)
        time.sleep(seconds)
    finally:
        s.close()
    with lock, open(out, "w") as f:
        f.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    a = sys.argv[1:]
    if a and a[0] == "pub" and len(a) == 5:
        sys.exit(pub(a[1], float(a[2]), float(a[3]), int(a[4])))
    if a and a[0] == "sub" and len(a) == 4:
        sys.exit(sub(a[1], float(a[2]), a[3]))
    sys.exit(__doc__)
