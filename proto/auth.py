"""Message authentication on top of the transport: Ed25519 signatures and freshness.

Every V2V message is signed by its sender over the exact body bytes of the envelope
(``encode(msg, signer=name, sign=signer.sign)``); a receiver verifies the signature against
the sender's CA-issued signing certificate (:func:`deploy.certs.load_verifier`), checks the
signer is allowed to speak for the message, and checks freshness::

    signer = Signer("A", ed25519_private_key)
    data = encode(frame, signer=signer.name, sign=signer.sign)
    msg = decode_authenticated(data, ScanFrame, verifier, guard, now_ns)

Who may sign what (:meth:`Verifier.authorize`): the simulator family (``Sim*`` kinds) only
the harness; any other message that has a ``vehicle_id`` only that vehicle (a vehicle can
only speak for itself); a kind with neither rule is refused (fail closed).

Failures are :class:`proto.errors.WireError` with cause ``"signature"`` (unsigned, unknown
signer, bad signature, signer not allowed for this message), ``"mismatch"`` (valid, but not
from the vehicle the caller expected: the key it arrived on, the neighbour it queried),
``"stale"`` / ``"future"`` (stamp outside the window around ``now_ns``) and ``"replay"``
(not newer than the last accepted message of that sender and kind).

Defended: forged or altered messages from anyone without the sender's signing key,
including a compromised or malicious router, a relaying peer, or a vehicle with a valid TLS
certificate publishing in another vehicle's name; replay of an old signed message
(outside the window: stale; inside it: not newer than the last one: replay).
Not defended: a stolen signing key; a sender lying in a correctly signed message (that is
what FDII is for); suppression or delay of messages within the window; replay of a
query reply inside the window when the caller disables the ordering check (replies are
older frames by design: bind them to the request with ``expect_vehicle`` and the stamp).
No Zenoh import here; ``cryptography`` only.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Mapping

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives.asymmetric import ed25519

from proto.envelope import Envelope, decode_body, open_envelope
from proto.errors import WireError
from proto.wire import DEFAULT_LIMITS, WireLimits

SIGNATURE_BYTES = 64
#: Kinds only the simulator harness may sign (it plays the world and the sensors).
HARNESS_KINDS = frozenset({"SimMap", "SimLidar", "SimState", "SimClock"})
HARNESS_NAME = "harness"


@dataclass(frozen=True)
class Signer:
    """Signs envelope bodies as ``name`` with an Ed25519 private key."""

    name: str
    private_key: ed25519.Ed25519PrivateKey = field(repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.private_key, ed25519.Ed25519PrivateKey):
            raise TypeError("Signer needs an Ed25519PrivateKey")
        if not self.name:
            raise ValueError("Signer needs a name")

    def sign(self, body: bytes) -> bytes:
        return self.private_key.sign(bytes(body))

    def public_key(self) -> ed25519.Ed25519PublicKey:
        return self.private_key.public_key()


class Verifier:
    """Checks signatures against a fixed trust map ``{signer name: Ed25519PublicKey}``.

    ``harness_kinds``/``harness_names`` say which kinds only the harness may sign. Build it
    from CA-verified certificates with :func:`deploy.certs.load_verifier`.
    """

    def __init__(self, trusted: Mapping[str, ed25519.Ed25519PublicKey],
                 harness_kinds: frozenset[str] = HARNESS_KINDS,
                 harness_names: frozenset[str] = frozenset({HARNESS_NAME})) -> None:
        for name, key in trusted.items():
            if not isinstance(key, ed25519.Ed25519PublicKey):
                raise TypeError(f"trusted key of {name!r} is not an Ed25519 public key")
        self._trusted = dict(trusted)
        self.harness_kinds = frozenset(harness_kinds)
        self.harness_names = frozenset(harness_names)

    @property
    def names(self) -> frozenset[str]:
        return frozenset(self._trusted)

    def verify(self, env: Envelope) -> None:
        """The envelope's body is signed by a trusted signer; WireError("signature") if not."""
        if not env.signer or not env.signature:
            raise WireError(f"{env.kind}: unsigned message", "signature")
        key = self._trusted.get(env.signer)
        if key is None:
            raise WireError(f"{env.kind}: unknown signer {env.signer[:40]!r}", "signature")
        if len(env.signature) != SIGNATURE_BYTES:
            raise WireError(f"{env.kind}: signature of {len(env.signature)} bytes", "signature")
        try:
            key.verify(env.signature, env.body)
        except InvalidSignature:
            raise WireError(f"{env.kind}: bad signature from {env.signer!r}", "signature") from None

    def authorize(self, env: Envelope, msg: Any) -> None:
        """The (verified) signer may speak for this message; WireError("signature") if not."""
        if env.kind in self.harness_kinds:
            if env.signer not in self.harness_names:
                raise WireError(f"{env.kind} signed by {env.signer!r}, only the harness may", "signature")
            return
        vid = getattr(msg, "vehicle_id", None)
        if not isinstance(vid, str):
            raise WireError(f"{env.kind}: no rule says who may sign it", "signature")
        if vid != env.signer:
            raise WireError(f"{env.kind} of vehicle {vid!r} signed by {env.signer!r}", "signature")


@dataclass
class _Last:
    stamp_ns: int
    seq: int


class FreshnessGuard:
    """Per-sender stamp window and ordering, per (sender, kind).

    A message is accepted if ``now - window_ns <= stamp_ns <= now + future_ns`` and its
    ``(stamp_ns, seq)`` is greater (lexicographically) than the last accepted one of the
    same sender and kind. ``seq`` is the message's ``seq`` (or ``tick``). Ordering by the
    stamp first lets a restarted sender (seq back to 0, stamps still increasing) through,
    while any message already accepted, or older than it, is a replay. Messages without a
    ``stamp_ns`` (SimMap) are not checked. Only call it after the signature is verified:
    state is kept per authenticated sender (bounded by the trust store).
    """

    def __init__(self, window_ns: int, future_ns: int | None = None) -> None:
        if window_ns <= 0 or (future_ns is not None and future_ns < 0):
            raise ValueError("FreshnessGuard needs window_ns > 0 and future_ns >= 0")
        self.window_ns = int(window_ns)
        self.future_ns = int(window_ns if future_ns is None else future_ns)
        self._last: dict[tuple[str, str], _Last] = {}
        self.restarts: Counter[str] = Counter()

    def check(self, sender: str, kind: str, stamp_ns: int, seq: int, now_ns: int,
              ordered: bool = True) -> None:
        """Raise WireError ``stale``/``future``/``replay``, else record the message."""
        if stamp_ns < now_ns - self.window_ns:
            raise WireError(f"{kind} from {sender!r} is {(now_ns - stamp_ns) / 1e9:.3f} s old", "stale")
        if stamp_ns > now_ns + self.future_ns:
            raise WireError(f"{kind} from {sender!r} is {(stamp_ns - now_ns) / 1e9:.3f} s in the future",
                            "future")
        if not ordered:
            return
        last = self._last.get((sender, kind))
        if last is not None:
            if (stamp_ns, seq) <= (last.stamp_ns, last.seq):
                raise WireError(f"{kind} from {sender!r} seq {seq} stamp {stamp_ns} is not newer than "
                                f"seq {last.seq} stamp {last.stamp_ns}", "replay")
            if seq <= last.seq:
                self.restarts[sender] += 1
        self._last[(sender, kind)] = _Last(stamp_ns, seq)

    def check_message(self, sender: str, msg: Any, now_ns: int, ordered: bool = True) -> None:
        stamp = getattr(msg, "stamp_ns", None)
        if stamp is None:
            return
        seq = getattr(msg, "seq", getattr(msg, "tick", 0))
        self.check(sender, type(msg).KIND, int(stamp), int(seq), now_ns, ordered)


def decode_authenticated(data: bytes, expect: type | None, verifier: Verifier,
                         guard: FreshnessGuard | None, now_ns: int,
                         expect_vehicle: str | None = None, ordered: bool = True,
                         limits: WireLimits = DEFAULT_LIMITS) -> Any:
    """Bytes -> message, only if signed, authorised, from ``expect_vehicle`` and fresh.

    Order: envelope limits, signature (before any body parsing), body decode, signer vs
    message, expected vehicle, freshness (``guard=None`` skips it; ``ordered=False`` keeps
    the window but skips the ordering check, for query replies). Only WireError escapes:
    a TypeError/ValueError from a decoder bug (see tests/proto/test_fuzz_decoders.py
    KNOWN_BUGS) is turned into cause ``"malformed"`` here, so a node never dies of one.
    """
    try:
        env = open_envelope(data, limits)
        verifier.verify(env)
        msg = decode_body(env, expect, limits)
    except WireError:
        raise
    except (TypeError, ValueError, OverflowError) as e:  # defence in depth: a decoder bug
        raise WireError(f"malformed input ({type(e).__name__}: {str(e)[:80]})", "malformed") from None
    verifier.authorize(env, msg)
    if expect_vehicle is not None and getattr(msg, "vehicle_id", None) != expect_vehicle:
        raise WireError(f"{env.kind} is from {getattr(msg, 'vehicle_id', None)!r}, "
                        f"expected {expect_vehicle!r}", "mismatch")
    if guard is not None:
        guard.check_message(env.signer, msg, now_ns, ordered)
    return msg
