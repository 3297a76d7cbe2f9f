"""LiDAR scan codec: an organised range image in, a few bits per point out.

Issue 2, "Scan codec": a neighbour's scan crosses the V2V link at 10 Hz per vehicle, and raw
float32 x,y,z of a 64x1024 scan is about 780 kB. This codec works on the scan's own
structure (DESIGN.md section 4, step 1: channels x columns of ranges, NaN = no return):

1. **Quantise** each range to ``step_m`` (default 1 cm: at most 5 mm of added error, far
   below the 2 cm sensor noise); ``round(range / step)`` must be below ``2**22``.
2. **Mask**: the no-return mask, bit-packed and zstd-compressed (exact).
3. **Predict and residuals**: :mod:`proto.scan_codec_transform` (hierarchical
   interpolation along the azimuth, context-routed residual streams).
4. **Entropy-code**: :mod:`proto.scan_codec_entropy` (zig-zag bytes + zstd).
5. **Off-grid returns** (points a spoofer injects that sit on no beam) travel as a side list
   of raw float32 x,y,z in the sensor frame, bit-exact, never dropped.

Wire layout (little-endian): a fixed header (magic, version, grid, step, counts), one
``(compressed, raw)`` length pair per section, the sections (mask, coarse, one per context,
escapes), the extra points, and a CRC-32 of everything before it. A column window of a scan
(``ranges[:, a:b]``) is just a smaller grid and encodes on its own.

Decoding is strict: any inconsistency raises :class:`proto.errors.WireError`, and nothing
is allocated beyond what the header's checked sizes allow.

Speed (a 64x1024 frame: about 1.3 ms to encode and 1.2 ms to decode on one core, measured):
every step is a few whole-array numpy operations on contiguous int32/bool data, and the
work buffers live in a per-thread :class:`proto.scan_codec_transform.Workspace`, because
fresh temporaries of a few hundred kB cost as much in page faults as the arithmetic.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

import numpy as np

from proto import scan_codec_entropy as ent
from proto import scan_codec_transform as tr
from proto.errors import WireError

MAGIC = b"V2SC"
VERSION = 1
#: ``round(range / step)`` must be below this (the predictor's int32 arithmetic needs it)
Q_LIMIT = 1 << 22
#: accepted quantisation steps [m]
STEP_MIN_M = 1e-5
STEP_MAX_M = 10.0
#: largest grid the format can describe (uint16 sizes)
MAX_SIDE = 65535
#: cells per float64 block while quantising
_BLOCK_CELLS = 1 << 16

_HEADER = struct.Struct("<4sBBBBHHdI")  # magic ver coarse_log2 coarse_mode n_sec C W step n_extra
_N_SECTIONS = 3 + tr.N_CONTEXTS  # mask, coarse, contexts..., escapes
_LENGTHS = struct.Struct("<" + "II" * _N_SECTIONS)
_CRC = struct.Struct("<I")


@dataclass(frozen=True)
class DecodedScan:
    """A decoded scan.

    ``ranges_m``: float32 (channels, columns) [m], NaN exactly where the encoded scan had no
    return, within ``step_m / 2`` (plus float32 rounding) elsewhere.
    ``extra_points_m``: float32 (N, 3) off-grid returns, x,y,z in the sensor frame [m].
    ``step_m``: the quantisation step the scan was encoded with [m].
    """

    ranges_m: np.ndarray
    extra_points_m: np.ndarray
    step_m: float


def _check_ranges(ranges_m: object, step_m: float
                  ) -> tuple[np.ndarray, np.ndarray, tr.Workspace]:
    """Validate the range image and quantise it: returns ``(q int32, valid mask,
    workspace)``, the arrays in the workspace the rest of the encoder uses."""
    if isinstance(step_m, bool) or not isinstance(step_m, (int, float, np.floating)) or not (
            math.isfinite(step_m) and STEP_MIN_M <= step_m <= STEP_MAX_M):
        raise ValueError(f"step_m must be a finite number in [{STEP_MIN_M}, {STEP_MAX_M}] m, "
                         f"got {step_m!r}")
    r = np.asarray(ranges_m)
    if r.ndim != 2 or not (1 <= r.shape[0] <= MAX_SIDE and 1 <= r.shape[1] <= MAX_SIDE):
        raise ValueError(f"ranges_m must be a 2-D (channels, columns) array with sides in "
                         f"1..{MAX_SIDE}, got shape {r.shape}")
    if not np.issubdtype(r.dtype, np.floating):
        raise ValueError(f"ranges_m must be a float array, got dtype {r.dtype}")
    ws = tr.workspace(r.size)
    valid = ws.get("valid", r.size, np.bool_).reshape(r.shape)
    np.isnan(r, out=valid)
    np.logical_not(valid, out=valid)
    # rint(r / step) is monotonic in r, so the bounds are checked on the NaN-ignoring extremes
    hi, lo = np.fmax.reduce(r, axis=None), np.fmin.reduce(r, axis=None)
    if np.isinf(hi) or np.isinf(lo):
        raise ValueError("ranges_m must be finite or NaN (no return); found infinity")
    hi_q, lo_q = np.rint(np.float64(hi) / step_m), np.rint(np.float64(lo) / step_m)
    if lo_q < 0:
        raise ValueError("ranges_m must be >= 0")
    if hi_q >= Q_LIMIT:
        raise ValueError(f"ranges_m must be below {Q_LIMIT} steps ({Q_LIMIT * step_m:g} m at "
                         f"step {step_m:g} m), got {hi_q * step_m:g} m")
    # round(r / step) in float64, in blocks of rows
    q = ws.get("q", r.size, np.int32).reshape(r.shape)
    rows = max(1, _BLOCK_CELLS // r.shape[1])
    buf = ws.get("qbuf", rows * r.shape[1], np.float64).reshape(rows, r.shape[1])
    with np.errstate(invalid="ignore"):  # NaN cells: any value, zeroed below
        for i in range(0, r.shape[0], rows):
            b = buf[:min(rows, r.shape[0] - i)]
            np.divide(r[i:i + rows], step_m, out=b, dtype=np.float64)
            np.rint(b, out=b)
            q[i:i + rows] = b
    q *= valid
    return q, valid, ws


def _check_extras(extra_points_m: object) -> np.ndarray:
    """Validate the off-grid returns: (N, 3) finite floats, returned as float32."""
    if extra_points_m is None:
        return np.zeros((0, 3), np.float32)
    p = np.asarray(extra_points_m)
    if p.size == 0:
        return np.zeros((0, 3), np.float32)
    if p.ndim != 2 or p.shape[1] != 3 or not np.issubdtype(p.dtype, np.floating):
        raise ValueError(f"extra_points_m must be a float (N, 3) array, got {p.dtype} {p.shape}")
    p = np.ascontiguousarray(p, dtype=np.float32)
    if not np.isfinite(p).all():
        raise ValueError("extra_points_m must be finite")
    if p.shape[0] >= 2**32:
        raise ValueError("too many extra points")
    return p


def encode_scan(ranges_m: np.ndarray, extra_points_m: np.ndarray | None = None,
                step_m: float = 0.01) -> bytes:
    """Encode an organised scan (and its off-grid returns) to bytes; see the module doc.

    Raises ``ValueError`` on a bad input: not 2-D, an infinite or negative range, a range of
    ``2**22`` steps or more, a step outside ``[STEP_MIN_M, STEP_MAX_M]``, bad extra points.
    """
    q, valid, ws = _check_ranges(ranges_m, step_m)
    extras = _check_extras(extra_points_m)
    channels, columns = q.shape
    coarse_log2 = tr.DEFAULT_COARSE_LOG2
    coarse_mode, coarse, res, route = tr.forward_routed(q, valid, coarse_log2, ws)
    coarse_sym, coarse_esc = ent.to_symbols(coarse)
    symbols, escapes = ent.split_symbols(res, route, tr.N_CONTEXTS, ws)
    payloads = [np.packbits(valid).tobytes(), coarse_sym.tobytes(),
                *[sym.tobytes() for sym in symbols],
                ent.escapes_to_planes(np.concatenate([coarse_esc, *escapes]))]
    frames = ent.compress_frames(payloads)
    lengths = [n for frame, raw in zip(frames, payloads) for n in (len(frame), len(raw))]
    body = b"".join([
        _HEADER.pack(MAGIC, VERSION, coarse_log2, coarse_mode, _N_SECTIONS, channels,
                     columns, float(step_m), extras.shape[0]),
        _LENGTHS.pack(*lengths), *frames, extras.astype("<f4").tobytes()])
    return body + _CRC.pack(zlib.crc32(body))


def _parse(data: bytes, max_channels: int, max_columns: int, max_extra_points: int,
           max_bytes: int) -> tuple:
    """Check framing, header and limits; return the header fields and section frames."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise WireError(f"scan must be bytes, got {type(data).__name__}", cause="type")
    data = bytes(data)
    if len(data) > max_bytes:
        raise WireError(f"scan of {len(data)} bytes exceeds the {max_bytes} byte limit",
                        cause="size")
    fixed = _HEADER.size + _LENGTHS.size + _CRC.size
    if len(data) < fixed:
        raise WireError(f"scan truncated: {len(data)} bytes", cause="malformed")
    magic, version, coarse_log2, coarse_mode, n_sec, channels, columns, step, n_extra = \
        _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise WireError("not an encoded scan (bad magic)", cause="malformed")
    if version != VERSION:
        raise WireError(f"unknown scan codec version {version}", cause="schema")
    if _CRC.unpack_from(data, len(data) - _CRC.size)[0] != zlib.crc32(data[:-_CRC.size]):
        raise WireError("scan checksum mismatch (corrupted bytes)", cause="malformed")
    if n_sec != _N_SECTIONS or coarse_mode not in (0, 1) or coarse_log2 > 13:
        raise WireError("bad scan codec parameters", cause="params")
    if not (1 <= channels <= max_channels and 1 <= columns <= max_columns):
        raise WireError(f"scan grid {channels}x{columns} outside the limits "
                        f"{max_channels}x{max_columns}", cause="size")
    if not (math.isfinite(step) and STEP_MIN_M <= step <= STEP_MAX_M):
        raise WireError(f"bad quantisation step {step!r}", cause="range")
    if n_extra > max_extra_points:
        raise WireError(f"{n_extra} extra points exceed the limit {max_extra_points}",
                        cause="size")
    lengths = _LENGTHS.unpack_from(data, _HEADER.size)
    comp, raw = lengths[0::2], lengths[1::2]
    if _HEADER.size + _LENGTHS.size + sum(comp) + 12 * n_extra + _CRC.size != len(data):
        raise WireError("section lengths do not add up to the message size", cause="size")
    cells = channels * columns
    n_coarse = channels * ((columns + (1 << coarse_log2) - 1) >> coarse_log2)
    if raw[0] != (cells + 7) // 8 or raw[1] != n_coarse:
        raise WireError("mask or coarse section has the wrong size", cause="size")
    if sum(raw[2:-1]) > cells or raw[-1] > 4 * cells or raw[-1] % 4:
        raise WireError("residual sections are too large", cause="size")
    frames, pos = [], _HEADER.size + _LENGTHS.size
    for n in comp:
        frames.append(data[pos:pos + n])
        pos += n
    extras = np.frombuffer(data, "<f4", count=3 * n_extra, offset=pos).reshape(n_extra, 3)
    return channels, columns, step, coarse_log2, coarse_mode, frames, raw, extras


def decode_scan(data: bytes, max_channels: int = 256, max_columns: int = 8192,
                max_extra_points: int = 100_000, max_bytes: int = 16 * 2**20) -> DecodedScan:
    """Decode :func:`encode_scan` bytes; raises :class:`WireError` (only) on bad bytes."""
    channels, columns, step, coarse_log2, coarse_mode, frames, raw, extras = _parse(
        data, max_channels, max_columns, max_extra_points, max_bytes)
    ws = tr.workspace(channels * columns)
    names = ["mask", "coarse", *[f"context {k}" for k in range(tr.N_CONTEXTS)], "escapes"]
    sections = [ent.decompress_frame(f, n, name) for f, n, name in zip(frames, raw, names)]
    cells = channels * columns
    bits = np.unpackbits(np.frombuffer(sections[0], np.uint8))
    if bits[cells:].any():
        raise WireError("mask padding bits are set", cause="malformed")
    valid = bits[:cells].view(bool).reshape(channels, columns)
    n_level = int(np.count_nonzero(valid)) - int(np.count_nonzero(valid[:, ::1 << coarse_log2]))
    if sum(raw[2:-1]) != n_level:
        raise WireError(f"residual sections hold {sum(raw[2:-1])} values for {n_level} "
                        "returns", cause="size")
    symbols = [np.frombuffer(s, np.uint8) for s in sections[1:-1]]
    escapes = ent.escapes_from_planes(sections[-1])
    counts = np.cumsum([0] + [int(np.count_nonzero(s == ent.ESCAPE)) for s in symbols])
    if counts[-1] != escapes.size:
        raise WireError("escape count does not match the escape section", cause="size")
    values = [ent.from_symbols(s, escapes[counts[i]:counts[i + 1]],
                               ws.get(f"values {i}", s.size, np.int32))
              for i, s in enumerate(symbols)]
    try:
        q = tr.inverse(valid, coarse_log2, coarse_mode, values[0], values[1:], ws)
    except ValueError as exc:
        raise WireError(f"inconsistent residual streams: {exc}", cause="malformed") from exc
    q *= valid  # no-return cells hold meaningless fill values
    if q.min() < 0 or q.max() >= Q_LIMIT:
        raise WireError("decoded range out of bounds", cause="range")
    if not np.isfinite(extras).all():
        raise WireError("extra points must be finite", cause="non_finite")
    ranges = np.empty(q.shape, np.float32)
    np.multiply(q, step, out=ranges, casting="unsafe")  # float64 product, rounded once
    np.copyto(ranges, np.float32(np.nan),
              where=np.logical_not(valid, out=ws.get("invalid", cells, np.bool_
                                                      ).reshape(valid.shape)))
    return DecodedScan(ranges_m=ranges, extra_points_m=extras.astype(np.float32),
                       step_m=float(step))
