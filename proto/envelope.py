"""Message registry and the envelope: ``encode(msg) -> bytes``, ``decode(bytes) -> msg``.

A message class registers itself with :func:`message`; it has a ``KIND`` string, a
``to_body()`` returning a msgpack-able map, and a classmethod ``from_body(Reader)``. The
envelope carries the schema version and the kind, so decoding rejects unknown versions and
unknown kinds with a clear :class:`WireError`, and ``expect=`` rejects a message of the
wrong kind on a key.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from proto.errors import WireError
from proto.wire import DEFAULT_LIMITS, SCHEMA_VERSION, Reader, WireLimits, packb, unpackb

_REGISTRY: dict[str, type] = {}

M = TypeVar("M")


class Message(Protocol):
    KIND: str

    def to_body(self) -> dict[str, Any]: ...


def message(cls: type[M]) -> type[M]:
    """Class decorator: register a message family member under its ``KIND``."""
    kind = getattr(cls, "KIND", None)
    if not isinstance(kind, str) or kind in _REGISTRY:
        raise TypeError(f"message kind {kind!r} missing or registered twice")
    _REGISTRY[kind] = cls
    return cls


def registered_kinds() -> dict[str, type]:
    return dict(_REGISTRY)


@dataclass(frozen=True)
class Envelope:
    """The decoded outer layer: version, kind, the exact body bytes and the signature."""

    version: int
    kind: str
    body: bytes
    signer: str
    signature: bytes


def encode(msg: Any, signer: str = "", sign: Any = None) -> bytes:
    """Serialise a registered message. ``sign(body_bytes) -> signature`` signs the body."""
    if type(msg).KIND not in _REGISTRY:
        raise TypeError(f"{type(msg).__name__} is not a registered message")
    body = packb(msg.to_body())
    sig = sign(body) if sign is not None else b""
    return packb({"v": SCHEMA_VERSION, "k": msg.KIND, "b": body, "id": signer, "s": sig})


def open_envelope(data: bytes, limits: WireLimits = DEFAULT_LIMITS) -> Envelope:
    """Check the outer layer only (version, kind, sizes); WireError on anything wrong."""
    outer = Reader(unpackb(data, limits), "envelope", limits)
    v = outer.int("v")
    if v != SCHEMA_VERSION:
        raise WireError(f"unknown schema version {v} (this build speaks v{SCHEMA_VERSION})", "schema")
    kind = outer.str("k")
    if kind not in _REGISTRY:
        raise WireError(f"unknown message kind {kind!r}", "kind")
    return Envelope(v, kind, outer.bytes("b"), outer.str("id", default=""), outer.bytes("s"))


def decode_body(env: Envelope, expect: type[M] | None = None,
                limits: WireLimits = DEFAULT_LIMITS) -> Any:
    cls = _REGISTRY[env.kind]
    if expect is not None and cls is not expect:
        raise WireError(f"expected {expect.KIND}, got {env.kind}", "kind")  # type: ignore[attr-defined]
    r = Reader(unpackb(env.body, limits), env.kind, limits)
    try:
        return cls.from_body(r)
    except WireError:
        raise
    except (ValueError, TypeError) as e:  # a dataclass invariant failed on decoded values
        raise WireError(f"{env.kind}: {e}", "range") from None


def decode(data: bytes, expect: type[M] | None = None, limits: WireLimits = DEFAULT_LIMITS) -> Any:
    """Bytes -> message; only ever raises WireError on bad input."""
    return decode_body(open_envelope(data, limits), expect, limits)
