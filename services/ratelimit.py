"""Per-sender token-bucket rate limiting against floods (pure; the clock is injected).

    limiter = RateLimiter(rate_hz=20.0, burst=10)
    if not limiter.allow(sender, now_ns):   # before decoding or verifying anything
        drop (counted in limiter.dropped[sender])

Each sender has a bucket of ``burst`` tokens refilled at ``rate_hz`` tokens per second; a
message costs one token (or ``cost``). Call it with the sender derived from the key the
sample arrived on (the ACL binds ``v2v/v1/veh/X/**`` to X's certificate), *before* the
signature check, so a flood costs one dict lookup per message, not an Ed25519 verify.

Defended: one sender (or a few) flooding at many times its normal rate cannot make the
receiver spend more than ``rate_hz`` decodes per second on it; the state is bounded
(``max_senders``, least recently seen evicted) so many fake sender names cannot exhaust
memory. Not defended: the cost of receiving the bytes (the transport still delivers them:
Zenoh's queues and the OS do that work), and a flood spread over many senders each within
its rate; a legitimate sender over its rate loses messages (by design: newest wins
on the next token).
"""

from __future__ import annotations

from collections import Counter, OrderedDict
from dataclasses import dataclass


@dataclass
class _Bucket:
    tokens: float
    last_ns: int


class RateLimiter:
    """Token bucket per sender: ``rate_hz`` sustained, ``burst`` at once."""

    def __init__(self, rate_hz: float, burst: float, max_senders: int = 1024) -> None:
        if not (rate_hz > 0 and burst >= 1 and max_senders >= 1):
            raise ValueError("RateLimiter needs rate_hz > 0, burst >= 1, max_senders >= 1")
        self.rate_hz = float(rate_hz)
        self.burst = float(burst)
        self.max_senders = int(max_senders)
        self._buckets: OrderedDict[str, _Bucket] = OrderedDict()
        self.allowed: Counter[str] = Counter()
        self.dropped: Counter[str] = Counter()

    def allow(self, sender: str, now_ns: int, cost: float = 1.0) -> bool:
        """True if ``sender`` may have one more message at ``now_ns`` (and take its token)."""
        b = self._buckets.get(sender)
        if b is None:
            if len(self._buckets) >= self.max_senders:
                self._buckets.popitem(last=False)
            b = _Bucket(self.burst, now_ns)
            self._buckets[sender] = b
        else:
            self._buckets.move_to_end(sender)
            elapsed_s = max(0, now_ns - b.last_ns) / 1e9  # a clock going backwards refills nothing
            b.tokens = min(self.burst, b.tokens + elapsed_s * self.rate_hz)
            b.last_ns = max(b.last_ns, now_ns)
        if b.tokens >= cost:
            b.tokens -= cost
            self._count(self.allowed, sender)
            return True
        self._count(self.dropped, sender)
        return False

    def _count(self, counter: Counter[str], sender: str) -> None:
        # bounded like the buckets: senders beyond max_senders share one "*" counter
        key = sender if sender in counter or len(counter) < self.max_senders else "*"
        counter[key] += 1

    def stats(self) -> dict[str, dict[str, int]]:
        """``{"allowed": {...}, "dropped": {...}}`` per sender (for the vehicle's status)."""
        return {"allowed": dict(self.allowed), "dropped": dict(self.dropped)}
