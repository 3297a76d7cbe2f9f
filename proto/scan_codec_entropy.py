"""Entropy coding of the scan codec's residual streams (issue 2, "Scan codec").

Residuals are signed integers, mostly a few quantisation steps wide (the 2 cm sensor noise
at 1 cm steps). Each stream is zig-zag mapped to bytes (0, -1, 1, -2, ... -> 0, 1, 2, 3,
...), values of 255 and more become the escape byte 255 with the excess in a shared uint32
escape stream (stored as byte planes), and every byte stream is one zstd frame. zstd runs with a long minimum match
and the fast strategy: noise has no long repeats, so the frame is in effect zstd's Huffman
literal coder (about 1 % over the order-0 entropy, measured), which is what we want.

Decoding is bounded: a frame's declared content size must equal the size the header
promised (itself checked against the scan's shape) before anything is decompressed, so a
small message can never inflate into a large allocation.
"""

from __future__ import annotations

import numpy as np
import zstandard

from proto.errors import WireError

ESCAPE = 255
#: largest residual magnitude a valid encoding can hold [quantisation steps]
MAX_RESIDUAL = 1 << 25


def _compressor() -> zstandard.ZstdCompressor:
    """A zstd compressor tuned for noise-like literals (see the module docstring)."""
    params = zstandard.ZstdCompressionParameters(
        window_log=17, hash_log=17, chain_log=17, search_log=1, min_match=7,
        strategy=zstandard.STRATEGY_FAST, write_content_size=1, write_checksum=0)
    return zstandard.ZstdCompressor(compression_params=params)


def to_symbols(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Zig-zag map int32 ``values`` to bytes; return ``(bytes uint8, escapes uint32)``."""
    v = values.astype(np.int32, copy=False)
    zz = ((v << 1) ^ (v >> 31)).view(np.uint32)
    big = zz >= ESCAPE
    sym = zz.astype(np.uint8)
    sym[big] = ESCAPE
    return sym, zz[big] - np.uint32(ESCAPE)


#: zig-zag decoding of the 255 non-escape byte values
_UNZIGZAG = np.array([(k >> 1) ^ -(k & 1) for k in range(256)], np.int32)


def from_symbols(symbols: np.ndarray, escapes: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_symbols`; ``escapes`` must hold exactly one value per escape."""
    values = _UNZIGZAG[symbols]
    if escapes.size:
        if escapes.max() > 2 * MAX_RESIDUAL:
            raise WireError("residual out of range", cause="range")
        zz = escapes.astype(np.int32) + ESCAPE
        values[symbols == ESCAPE] = (zz >> 1) ^ -(zz & 1)
    return values


def escapes_to_planes(escapes: np.ndarray) -> bytes:
    """uint32 escapes as four byte planes (all low bytes first): the high planes are mostly
    zeros, which zstd then codes in a few bytes."""
    return np.ascontiguousarray(escapes.astype("<u4").view(np.uint8).reshape(-1, 4).T).tobytes()


def escapes_from_planes(raw: bytes) -> np.ndarray:
    """Inverse of :func:`escapes_to_planes` (``len(raw)`` must be a multiple of 4)."""
    planes = np.frombuffer(raw, np.uint8).reshape(4, -1)
    return np.ascontiguousarray(planes.T).view("<u4").ravel()


def compress_frames(payloads: list[bytes]) -> list[bytes]:
    """One zstd frame per non-empty payload (an empty payload stays empty)."""
    z = _compressor()
    return [z.compress(p) if p else b"" for p in payloads]


def decompress_frame(frame: bytes, raw_len: int, name: str) -> bytes:
    """Decompress one frame that must expand to exactly ``raw_len`` bytes.

    Raises :class:`WireError` on a bad frame, a missing or different declared content
    size, trailing data or a short output; the declared size is checked before
    decompressing, so the allocation never exceeds ``raw_len``.
    """
    if not frame:
        if raw_len:
            raise WireError(f"{name}: empty section for {raw_len} bytes", cause="size")
        return b""
    try:
        declared = zstandard.frame_content_size(frame)
    except zstandard.ZstdError as exc:
        raise WireError(f"{name}: bad zstd frame header ({exc})") from exc
    if declared != raw_len:
        raise WireError(f"{name}: frame declares {declared} bytes, header says {raw_len}",
                        cause="size")
    try:
        out = zstandard.ZstdDecompressor().decompress(
            frame, max_output_size=raw_len, allow_extra_data=False)
    except zstandard.ZstdError as exc:
        raise WireError(f"{name}: zstd decompression failed ({exc})") from exc
    if len(out) != raw_len:
        raise WireError(f"{name}: decompressed {len(out)} bytes, expected {raw_len}",
                        cause="size")
    return out
