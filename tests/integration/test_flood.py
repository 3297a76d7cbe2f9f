"""A flooding sender (50x a vehicle's rate) is rate-limited per sender and changes nothing.

The latency figure (flood vs no flood) is measured by ``v2v bench e2e --flood``; here the
behaviour: the excess is dropped before decoding and counted, the victim keeps running and
keeps its correct verdict.
"""

from __future__ import annotations

import json
import threading
import time

import pytest

from proto import keys
from services.bench.e2e import _flood

from .test_service_interop import _get, deployment  # noqa: F401  (fixture)

pytestmark = pytest.mark.integration


def test_flood_is_rate_limited_and_harmless(deployment):  # noqa: F811
    endpoint, session, _ = deployment
    stop = threading.Event()
    t = threading.Thread(target=_flood, args=(endpoint, "A", stop), daemon=True)
    t.start()
    time.sleep(3.0)
    stop.set()
    t.join(timeout=5)
    status = json.loads(_get(session, keys.vehicle_key("A", "status"))[0].ok.payload.to_bytes())
    c = status["counters"]
    assert c.get("rate_limited_occupied", 0) > 100, c
    assert c.get("rate_limited_query", 0) > 100, c
    # the verdict: PRA2. A frame whose neighbour answered late (a loaded CI machine) reads
    # UNVERIFIED, which is fail-safe, so look at the next few frames; never NONE (fooled)
    seen = [status["last_class"]]
    deadline = time.monotonic() + 3.0
    while seen[-1] != "PRA2" and time.monotonic() < deadline:
        time.sleep(0.1)
        st = json.loads(_get(session, keys.vehicle_key("A", "status"))[0].ok.payload.to_bytes())
        seen.append(st["last_class"])
    assert "NONE" not in seen and seen[-1] == "PRA2", (seen, status)
