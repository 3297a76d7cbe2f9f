"""msgpack envelope and strict field readers shared by every message family.

Every message crosses the wire as one msgpack map, the *envelope*::

    {"v": SCHEMA_VERSION, "k": kind, "b": body_bytes, "id": signer_id, "s": signature}

``b`` is itself the msgpack encoding of the message body, so a signature (issue 8,
:mod:`proto.auth`) covers exactly the bytes that were sent. ``id``/``s`` are empty when the
message is not signed.

Decoding is strict: any deviation from the contract raises :class:`proto.errors.WireError`
with a message naming the field and the problem. :class:`Reader` is the one place where
types, shapes, finiteness and limits are checked, so every message family reads the same
way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, TypeVar

import msgpack
import numpy as np

from proto.errors import WireError

#: Version of the wire contract; also appears in every key expression (``v2v/v1/...``).
SCHEMA_VERSION = 1

T = TypeVar("T")


@dataclass(frozen=True)
class WireLimits:
    """Upper bounds enforced while decoding (a hostile sender cannot make us allocate more)."""

    max_message_bytes: int = 8 * 2**20
    """Largest accepted envelope [bytes]; a 20 MB scan is refused."""
    max_array_elements: int = 4 * 2**20
    """Largest number of elements in one array field."""
    max_list_items: int = 4096
    """Largest number of items in one list field (polygons, verdicts, ...)."""
    max_string_chars: int = 256
    """Longest string field."""

    def __post_init__(self) -> None:
        for name in ("max_message_bytes", "max_array_elements", "max_list_items", "max_string_chars"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"WireLimits.{name} must be positive")


DEFAULT_LIMITS = WireLimits()

_ALLOWED_DTYPES = {"<f4": np.float32, "<f8": np.float64, "<i4": np.int32, "<i8": np.int64,
                   "|u1": np.uint8, "<u2": np.uint16, "<u4": np.uint32}


def pack_array(a: np.ndarray) -> dict[str, Any]:
    """An ndarray as a msgpack-friendly map: little-endian dtype string, shape, raw bytes."""
    a = np.ascontiguousarray(a)
    dt = a.dtype.newbyteorder("<") if a.dtype.byteorder == ">" else a.dtype
    a = a.astype(dt, copy=False)
    return {"dt": dt.str, "sh": list(a.shape), "d": a.tobytes()}


def packb(obj: Any) -> bytes:
    return msgpack.packb(obj, use_bin_type=True)


def unpackb(data: bytes, limits: WireLimits = DEFAULT_LIMITS) -> Any:
    """msgpack bytes -> Python objects, any failure as WireError."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise WireError(f"expected bytes, got {type(data).__name__}", "type")
    if len(data) > limits.max_message_bytes:
        raise WireError(f"message of {len(data)} bytes exceeds the limit of "
                        f"{limits.max_message_bytes}", "size")
    try:
        return msgpack.unpackb(
            bytes(data), raw=False, strict_map_key=True, use_list=True,
            max_bin_len=limits.max_message_bytes, max_str_len=limits.max_message_bytes,
            max_array_len=limits.max_array_elements, max_map_len=limits.max_list_items * 4,
            max_ext_len=0,
        )
    except (msgpack.ExtraData, msgpack.FormatError, msgpack.StackError, ValueError,
            TypeError, UnicodeDecodeError, OverflowError) as e:
        raise WireError(f"malformed msgpack: {e}", "malformed") from None


class Reader:
    """Typed, bounded access to one decoded msgpack map; every failure is a WireError.

    ``path`` names where we are (``"ScanFrame.pose"``) so the message says which field
    was wrong.
    """

    __slots__ = ("_d", "path", "limits")

    def __init__(self, d: Any, path: str, limits: WireLimits = DEFAULT_LIMITS) -> None:
        if not isinstance(d, dict):
            raise WireError(f"{path}: expected a map, got {type(d).__name__}", "type")
        self._d = d
        self.path = path
        self.limits = limits

    def _get(self, key: str, optional: bool = False) -> Any:
        if key not in self._d:
            if optional:
                return None
            raise WireError(f"{self.path}.{key}: missing field", "type")
        if self._d[key] is None:
            raise WireError(f"{self.path}.{key}: nil not allowed", "type")
        return self._d[key]

    def has(self, key: str) -> bool:
        return key in self._d

    def str(self, key: str, choices: tuple[str, ...] | None = None, default: str | None = None) -> str:
        v = self._get(key, optional=default is not None)
        if v is None:
            return default  # type: ignore[return-value]
        if not isinstance(v, str):
            raise WireError(f"{self.path}.{key}: expected a string, got {type(v).__name__}", "type")
        if len(v) > self.limits.max_string_chars:
            raise WireError(f"{self.path}.{key}: string of {len(v)} chars exceeds the limit", "size")
        if choices is not None and v not in choices:
            raise WireError(f"{self.path}.{key}: {v!r} is not one of {choices}", "range")
        return v

    def bytes(self, key: str, max_len: int | None = None) -> bytes:
        v = self._get(key)
        if not isinstance(v, (bytes, bytearray)):
            raise WireError(f"{self.path}.{key}: expected bytes, got {type(v).__name__}", "type")
        if max_len is not None and len(v) > max_len:
            raise WireError(f"{self.path}.{key}: {len(v)} bytes exceeds the limit {max_len}", "size")
        return bytes(v)

    def bool(self, key: str, default: bool | None = None) -> bool:
        v = self._get(key, optional=default is not None)
        if v is None:
            return bool(default)
        if not isinstance(v, bool):
            raise WireError(f"{self.path}.{key}: expected a bool, got {type(v).__name__}", "type")
        return v

    def int(self, key: str, lo: int | None = None, hi: int | None = None,
            default: int | None = None) -> int:
        v = self._get(key, optional=default is not None)
        if v is None:
            return int(default)  # type: ignore[arg-type]
        if isinstance(v, bool) or not isinstance(v, int):
            raise WireError(f"{self.path}.{key}: expected an integer, got {type(v).__name__}", "type")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise WireError(f"{self.path}.{key}: {v} outside [{lo}, {hi}]", "range")
        return v

    def float(self, key: str, lo: float | None = None, hi: float | None = None,
              default: float | None = None, allow_nan: bool = False) -> float:
        v = self._get(key, optional=default is not None)
        if v is None:
            return float(default)  # type: ignore[arg-type]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise WireError(f"{self.path}.{key}: expected a number, got {type(v).__name__}", "type")
        v = float(v)
        if math.isnan(v) and allow_nan:
            return v
        if not math.isfinite(v):
            raise WireError(f"{self.path}.{key}: non-finite value {v}", "non_finite")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise WireError(f"{self.path}.{key}: {v} outside [{lo}, {hi}]", "range")
        return v

    def array(self, key: str, dtype: type, shape: tuple[int | None, ...],
              finite: bool = True, lo: float | None = None, hi: float | None = None,
              max_elements: int | None = None) -> np.ndarray:
        """A packed ndarray; ``None`` in ``shape`` means any length on that axis.

        The result is converted to ``dtype``; ``finite`` rejects NaN/inf, ``lo``/``hi``
        bound every element.
        """
        v = self._get(key)
        where = f"{self.path}.{key}"
        r = Reader(v, where, self.limits)
        dt = r.str("dt")
        if dt not in _ALLOWED_DTYPES:
            raise WireError(f"{where}: dtype {dt!r} not allowed", "type")
        sh = r._get("sh")
        if not isinstance(sh, list) or not all(isinstance(n, int) and not isinstance(n, bool)
                                               and 0 <= n <= self.limits.max_array_elements
                                               for n in sh):
            raise WireError(f"{where}: bad shape {sh!r}", "shape")
        if len(sh) != len(shape) or any(e is not None and e != n for e, n in zip(shape, sh)):
            raise WireError(f"{where}: shape {tuple(sh)} does not match {shape}", "shape")
        count = math.prod(sh)
        limit = self.limits.max_array_elements if max_elements is None else max_elements
        if count > limit:
            raise WireError(f"{where}: {count} elements exceed the limit {limit}", "size")
        raw = r.bytes("d")
        np_dt = np.dtype(dt)
        if len(raw) != count * np_dt.itemsize:
            raise WireError(f"{where}: {len(raw)} bytes for shape {tuple(sh)} of {dt}", "shape")
        a = np.frombuffer(raw, dtype=np_dt).reshape(sh).astype(dtype, copy=True)
        if a.dtype.kind == "f" and finite and a.size and not np.isfinite(a).all():
            raise WireError(f"{where}: non-finite values", "non_finite")
        if a.size and (lo is not None or hi is not None):
            fin = a[np.isfinite(a)] if a.dtype.kind == "f" else a
            if fin.size and ((lo is not None and fin.min() < lo) or (hi is not None and fin.max() > hi)):
                raise WireError(f"{where}: values outside [{lo}, {hi}]", "range")
        return a

    def sub(self, key: str) -> "Reader":
        return Reader(self._get(key), f"{self.path}.{key}", self.limits)

    def list(self, key: str, item: Callable[["Reader"], T], max_items: int | None = None) -> list[T]:
        v = self._get(key)
        where = f"{self.path}.{key}"
        if not isinstance(v, list):
            raise WireError(f"{where}: expected a list, got {type(v).__name__}", "type")
        limit = self.limits.max_list_items if max_items is None else max_items
        if len(v) > limit:
            raise WireError(f"{where}: {len(v)} items exceed the limit {limit}", "size")
        return [item(Reader(x, f"{where}[{i}]", self.limits)) for i, x in enumerate(v)]

    def str_list(self, key: str, max_items: int | None = None) -> list[str]:
        v = self._get(key)
        where = f"{self.path}.{key}"
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise WireError(f"{where}: expected a list of strings", "type")
        limit = self.limits.max_list_items if max_items is None else max_items
        if len(v) > limit or any(len(x) > self.limits.max_string_chars for x in v):
            raise WireError(f"{where}: too many or too long strings", "size")
        return list(v)

    def float_map(self, key: str) -> dict[str, float]:
        v = self._get(key)
        where = f"{self.path}.{key}"
        if not isinstance(v, dict) or len(v) > self.limits.max_list_items:
            raise WireError(f"{where}: expected a bounded map", "type")
        out: dict[str, float] = {}
        for k in v:
            if not isinstance(k, str) or len(k) > self.limits.max_string_chars:
                raise WireError(f"{where}: bad key {k!r}", "type")
            out[k] = Reader(v, where, self.limits).float(k, allow_nan=True)
        return out
