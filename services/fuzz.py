"""``v2v fuzz --minutes N [--seed S]``: mutation fuzzing of every decoder of the wire contract.

Targets: ``open_envelope``; ``decode`` of every registered kind (with ``expect=``) and
without; ``decode_authenticated`` (signed corpus); ``decode_scan`` (if
:mod:`proto.scan_codec` exists; mutations also re-seal its CRC so they reach the
parser behind it); ``parse_scan_query``. A finding ("crash") is any exception other than
:class:`proto.errors.WireError`, an accepted message that cannot be re-encoded and decoded
again, or one input taking longer than ``stall_s``. Exit 0 only with zero findings.

The seed corpus is valid messages of every kind; mutations are byte-level (flips,
interesting bytes, insert/delete/duplicate, truncate, splice) and structural (a random
field of the decoded msgpack tree replaced by a hostile value - NaN, inf, huge ints,
wrong types, absurd shapes - then re-packed inside a valid envelope, so the message
decoders, not only msgpack, see it). The same engine backs tests/proto/test_fuzz_decoders.py.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import time
import zlib
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable

import msgpack
import numpy as np

import proto.control  # noqa: F401  - import every message module so every kind is registered,
import proto.fdii  # noqa: F401      even when ``proto`` was imported as a namespace package
import proto.occupied  # noqa: F401  (an editable install seen from outside the checkout does that)
import proto.scan  # noqa: F401
import proto.sim  # noqa: F401
from proto.envelope import decode, encode, open_envelope, registered_kinds
from proto.errors import WireError
from proto.keys import parse_scan_query

HELP = "fuzz every decoder for N minutes (mutation + structural); exit 0 iff no crash"

_HOSTILE: tuple[Any, ...] = (None, True, -1, 0, 2**63, 2**64 - 1, -(2**63) - 1, float("nan"), float("inf"),
                             -float("inf"), 1e308, "", "x" * 300, "../../etc", b"", b"\x00" * 64, [],
                             [0] * 70, {}, {"dt": "<f8", "sh": [2**31, 2**31], "d": b""},
                             {"dt": "|O", "sh": [1], "d": b"\x00" * 8}, [[[[[]]]]], 1.5, "ScanFrame")
_BYTES = (0x00, 0x01, 0x7F, 0x80, 0xFF, 0xC0, 0xC1, 0xC2, 0xC4, 0xCC, 0xCF, 0xD3, 0xDC, 0xDD, 0xDE, 0xDF, 0x90,
          0x80, 0xA0, 0xCB)


def sample_messages(rng: np.random.Generator) -> list[Any]:
    """One valid instance of each message family member (random values, small sizes)."""
    from proto.control import ControlCommand
    from proto.fdii import FdiiReport, UnsafePolygon, Verdict
    from proto.occupied import OccupiedArea, OccupiedAreas
    from proto.scan import BodySize, Pose, ScanFrame, SensorModel
    from proto.sim import SimClock, SimLidar, SimMap, SimState, Wall

    ch, cols = int(rng.integers(1, 5)), int(rng.integers(4, 33))
    sensor = SensorModel(np.sort(rng.uniform(-0.4, 0.3, ch)), -math.pi, 2 * math.pi / cols, cols, 120.0, 0.02)
    ranges = rng.uniform(1.0, 100.0, (ch, cols)).astype(np.float32)
    ranges[rng.random((ch, cols)) < 0.2] = np.nan
    pose = Pose(*rng.uniform(-100, 100, 2), 1.8, float(rng.uniform(-3, 3)))
    stamp = int(rng.integers(0, 10**12))
    scan = scan_bytes(ranges)
    poly = rng.uniform(-10, 10, (4, 2))
    up = UnsafePolygon(poly, rng.normal(size=(4, 2)), rng.normal(size=4), "verified")
    return [
        ScanFrame("A", 3, stamp, pose, pose, BodySize(), sensor, scan, 0, cols),
        OccupiedAreas("A", 3, stamp, pose, (OccupiedArea(poly, "B", "obstacle", 0.3),)),
        FdiiReport("A", 3, stamp, "NEO", (Verdict("box", 0, "FAKE", "NEO", poly, ("B",), {"points_outside": 12.0}),),
                   (up,), ("B",), ("C",), False, {"fdii": 1.5}),
        ControlCommand("A", 7, stamp, "bicycle", np.array([3.0, 0.1]), False, "", 2.0, 3, 3),
        SimMap((Wall((0.0, 0.0), (10.0, 0.0)),), "street"),
        SimLidar("A", 3, stamp, pose, pose, BodySize(), sensor, ranges, rng.uniform(-5, 5, (2, 3))),
        SimLidar("A", 4, stamp, pose, pose, BodySize(), sensor, ranges, rng.uniform(-5, 5, (2, 3)), 10**8,
                 (1.0, 0.0, 0.1), (0.1, 0.0, 0.01), pose),
        SimState("A", 7, stamp, "double_integrator", rng.normal(size=4), np.array([50.0, 0.0]), 3),
        SimClock(7, stamp, True),
    ]


def scan_bytes(ranges: np.ndarray) -> bytes:
    """``encode_scan(ranges)`` if the scan codec exists, else opaque bytes."""
    try:
        from proto.scan_codec import encode_scan
    except ImportError:
        return ranges.tobytes()
    return encode_scan(ranges)


def _walk_replace(obj: Any, rnd: random.Random, depth: int = 0) -> Any:
    """Replace one random node of a msgpack tree (maps, lists, leaves) by a hostile value."""
    if isinstance(obj, dict) and obj and depth < 8:
        key = rnd.choice(list(obj))
        out = dict(obj)
        r = rnd.random()
        if r < 0.1:
            del out[key]
        elif r < 0.15:
            out[rnd.choice(("zz", "v", "k", "b", 1))] = rnd.choice(_HOSTILE)
        else:
            out[key] = _walk_replace(obj[key], rnd, depth + 1)
        return out
    if isinstance(obj, list) and obj and depth < 8:
        i = rnd.randrange(len(obj))
        return [*obj[:i], _walk_replace(obj[i], rnd, depth + 1), *obj[i + 1:]]
    if isinstance(obj, (bytes, bytearray)) and obj and rnd.random() < 0.5:
        return mutate_bytes(bytes(obj), rnd)
    if isinstance(obj, (int, float)) and not isinstance(obj, bool) and rnd.random() < 0.3:
        return obj * rnd.choice((-1, 10**6, 1e300, 0.5)) if math.isfinite(obj) else 0
    return rnd.choice(_HOSTILE)


def mutate_structure(data: bytes, rnd: random.Random) -> bytes:
    """Decode an envelope, replace one field of the envelope or (mostly) of its body, re-pack."""
    try:
        outer = msgpack.unpackb(data, raw=False, strict_map_key=False)
        if isinstance(outer, dict) and isinstance(outer.get("b"), bytes) and rnd.random() < 0.8:
            body = msgpack.unpackb(outer["b"], raw=False, strict_map_key=False)
            outer = {**outer, "b": msgpack.packb(_walk_replace(body, rnd), use_bin_type=True)}
        else:
            outer = _walk_replace(outer, rnd)
        return msgpack.packb(outer, use_bin_type=True)
    except (ValueError, TypeError, OverflowError, msgpack.ExtraData, msgpack.FormatError,
            msgpack.StackError, RecursionError):
        return mutate_bytes(data, rnd)


def mutate_bytes(data: bytes, rnd: random.Random, other: bytes = b"") -> bytes:
    b = bytearray(data)
    for _ in range(rnd.choice((1, 1, 2, 4, 8))):
        op = rnd.randrange(8)
        i = rnd.randrange(len(b) + 1)
        if op == 0 and b:
            b[min(i, len(b) - 1)] ^= 1 << rnd.randrange(8)
        elif op == 1 and b:
            b[min(i, len(b) - 1)] = rnd.choice(_BYTES)
        elif op == 2:
            b[i:i] = bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 9)))
        elif op == 3 and b:
            del b[i:i + rnd.randrange(1, 17)]
        elif op == 4:
            del b[i:]
        elif op == 5 and b:
            j = rnd.randrange(len(b))
            b[i:i] = b[j:j + rnd.randrange(1, 33)]
        elif op == 6 and other:
            j = rnd.randrange(len(other))
            b[i:] = other[j:]
        elif op == 7 and len(b) >= 4:
            j = rnd.randrange(len(b) - 3)
            b[j:j + 4] = rnd.choice((b"\xff\xff\xff\x7f", b"\x00\x00\x00\x80", b"\xff\xff\xff\xff"))
    return bytes(b)


def reseal_crc(data: bytes) -> bytes:
    """Recompute a trailing CRC-32 (little-endian) so a mutation passes the scan codec's check."""
    if len(data) < 4:
        return data
    return data[:-4] + zlib.crc32(data[:-4]).to_bytes(4, "little")


def mutate_query(s: str, rnd: random.Random) -> str:
    pieces = ["stamp=", "roi=", ";", ",", "=", "-", ".", "e", "nan", "inf", "1e309", "٣", " ", "\x00",
              "99999999999999999999", "0", "1.5", "stamp=1", ";roi=1,2,3,4", "roi=4,3,2,1"]
    out = list(s)
    for _ in range(rnd.choice((1, 2, 4))):
        i = rnd.randrange(len(out) + 1)
        r = rnd.random()
        if r < 0.4:
            out[i:i] = list(rnd.choice(pieces))
        elif r < 0.7 and out:
            del out[i:i + rnd.randrange(1, 6)]
        elif out:
            out[min(i, len(out) - 1)] = chr(rnd.randrange(0x20, 0x3000))
    return "".join(out)


@dataclass
class FuzzReport:
    inputs: Counter = field(default_factory=Counter)
    """Inputs run per target."""
    outcomes: Counter = field(default_factory=Counter)
    """``accepted`` or the WireError cause, per (target, outcome)."""
    crashes: list[str] = field(default_factory=list)
    max_s: float = 0.0

    @property
    def total(self) -> int:
        return sum(self.inputs.values())


def targets() -> dict[str, Callable[[Any], Any]]:
    """Name -> decoder under test (each must raise only WireError)."""
    from proto.auth import FreshnessGuard, Signer, Verifier, decode_authenticated
    from cryptography.hazmat.primitives.asymmetric import ed25519

    key = ed25519.Ed25519PrivateKey.from_private_bytes(bytes(range(32)))
    verifier = Verifier({"A": key.public_key(), "harness": key.public_key()})
    t: dict[str, Callable[[Any], Any]] = {
        "envelope": open_envelope, "decode": decode, "scan_query": parse_scan_query,
        "authenticated": lambda d: decode_authenticated(d, None, verifier, FreshnessGuard(10**18), 10**12),
    }
    for kind, cls in registered_kinds().items():
        t[f"decode:{kind}"] = lambda d, cls=cls: decode(d, expect=cls)
    try:
        from proto.scan_codec import decode_scan
    except ImportError:
        pass
    else:
        t["scan_codec"] = decode_scan
    t["_signer"] = Signer("A", key)  # type: ignore[assignment]  # not a target: signs the corpus
    return t


def seed_corpus(rng: np.random.Generator, signer: Any) -> dict[str, list[Any]]:
    msgs = sample_messages(rng)
    enc = [encode(m) for m in msgs]
    signed = [encode(m, signer="harness" if type(m).KIND.startswith("Sim") else "A", sign=signer.sign)
              for m in msgs]
    corpus: dict[str, list[Any]] = {"envelope": enc + signed, "decode": enc, "authenticated": signed,
                                    "scan_query": ["stamp=123;roi=-1.5,2,10,20.25", "stamp=0", "roi=0,0,1,1;stamp=5"]}
    for m, e in zip(msgs, enc):
        corpus[f"decode:{type(m).KIND}"] = [e]
    for kind in registered_kinds():  # kinds without a sample: random bodies in a valid envelope
        corpus.setdefault(f"decode:{kind}", [msgpack.packb({"v": 1, "k": kind, "b": msgpack.packb({}),
                                                            "id": "", "s": b""})])
    corpus["scan_codec"] = [m.scan for m in msgs if type(m).KIND == "ScanFrame"]
    return corpus


def run_input(report: FuzzReport, name: str, fn: Callable[[Any], Any], data: Any, stall_s: float) -> None:
    report.inputs[name] += 1
    t0 = time.perf_counter()
    try:
        out = fn(data)
        outcome = "accepted"
        if name.startswith("decode") and out is not None:
            decode(encode(out))  # an accepted message is well-formed: it re-encodes and decodes
    except WireError as e:
        outcome = e.cause
    except Exception as e:  # noqa: BLE001 - a fuzz finding: any non-WireError escape is recorded
        outcome = "CRASH"
        sample = data[:200].hex() if isinstance(data, (bytes, bytearray)) else repr(data[:200])
        report.crashes.append(f"{name}: {type(e).__name__}: {str(e)[:200]} input={sample}")
    dt_s = time.perf_counter() - t0
    report.max_s = max(report.max_s, dt_s)
    if dt_s > stall_s:
        report.crashes.append(f"{name}: stall {dt_s:.2f} s")
    report.outcomes[(name, outcome)] += 1


def fuzz(seed: int = 0, iterations: int | None = None, seconds: float | None = None,
         stall_s: float = 2.0, only: str | None = None) -> FuzzReport:
    """Run mutation fuzzing until ``iterations`` inputs or ``seconds`` elapsed."""
    rnd = random.Random(seed)
    ts = targets()
    signer = ts.pop("_signer")
    corpus = seed_corpus(np.random.default_rng(seed), signer)
    names = [n for n in ts if only is None or n.startswith(only)]
    report = FuzzReport()
    end = time.monotonic() + (seconds if seconds is not None else float("inf"))
    while (iterations is None or report.total < iterations) and time.monotonic() < end:
        if report.total % 500 == 0 and report.total:  # fresh random samples now and then
            corpus = seed_corpus(np.random.default_rng(rnd.randrange(2**32)), signer)
        name = names[report.total % len(names)]
        seeds = corpus.get(name) or [b""]
        base = rnd.choice(seeds)
        if name == "scan_query":
            data: Any = mutate_query(base, rnd)
        elif name == "scan_codec":
            data = mutate_bytes(base, rnd)
            data = reseal_crc(data) if rnd.random() < 0.7 else data
        elif rnd.random() < 0.5:
            data = mutate_structure(base, rnd)
        else:
            data = mutate_bytes(base, rnd, other=rnd.choice(corpus["envelope"]))
        run_input(report, name, ts[name], data, stall_s)
    return report


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--minutes", type=float, default=1.0, help="how long to fuzz")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--only", default=None, help="only targets whose name starts with this")


def run(args: argparse.Namespace) -> int:
    if not args.minutes > 0:
        print("v2v fuzz: --minutes must be positive", file=sys.stderr)
        return 2
    report = fuzz(seed=args.seed, seconds=60.0 * args.minutes, only=args.only)
    for name in sorted(report.inputs):
        causes = {o: n for (t, o), n in sorted(report.outcomes.items()) if t == name}
        print(f"{name:24s} {report.inputs[name]:8d}  {causes}")
    print(f"total {report.total} inputs, {len(report.crashes)} findings, slowest {report.max_s * 1e3:.1f} ms")
    for c in report.crashes[:50]:
        print(f"FINDING {c}")
    return 0 if not report.crashes else 1
