"""Entropy coding of the scan codec's residual streams (issue 2, "Scan codec").

Residuals are signed integers, mostly a few quantisation steps wide (the 2 cm sensor noise
at 1 cm steps). Each stream is zig-zag mapped to bytes (0, -1, 1, -2, ... -> 0, 1, 2, 3,
...), values of 255 and more become the escape byte 255 with the excess in a shared uint32
escape stream (stored as byte planes), and every byte stream is one zstd frame. zstd runs
with a long minimum match, the fast strategy and a small (256-entry) match table: noise has
no long repeats, so the frame is in effect zstd's Huffman literal coder (about 1 % over the
order-0 entropy, measured), which is what we want; the small table only saves clearing a
large one per frame (no size change, measured). Compressor and decompressor are reused per
thread.

Decoding is bounded: a frame's declared content size must equal the size the header
promised (itself checked against the scan's shape) before anything is decompressed, so a
small message can never inflate into a large allocation.
"""

from __future__ import annotations

import threading

import numpy as np
import zstandard

from proto.errors import WireError

ESCAPE = 255
#: largest residual magnitude a valid encoding can hold [quantisation steps]
MAX_RESIDUAL = 1 << 25


_PARAMS = zstandard.ZstdCompressionParameters(
    window_log=17, hash_log=8, chain_log=8, search_log=1, min_match=7,
    strategy=zstandard.STRATEGY_FAST, write_content_size=1, write_checksum=0)
#: zstd contexts are not thread-safe: one compressor and decompressor per thread
_LOCAL = threading.local()


def _compressor() -> zstandard.ZstdCompressor:
    """This thread's zstd compressor tuned for noise-like literals (see the module doc)."""
    z = getattr(_LOCAL, "compressor", None)
    if z is None:
        z = _LOCAL.compressor = zstandard.ZstdCompressor(compression_params=_PARAMS)
    return z


def _decompressor() -> zstandard.ZstdDecompressor:
    """This thread's zstd decompressor."""
    z = getattr(_LOCAL, "decompressor", None)
    if z is None:
        z = _LOCAL.decompressor = zstandard.ZstdDecompressor()
    return z


def to_symbols(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Zig-zag map int32 ``values`` to bytes; return ``(bytes uint8, escapes uint32)``."""
    v = values.astype(np.int32, copy=False)
    zz = ((v << 1) ^ (v >> 31)).view(np.uint32)
    big = zz >= ESCAPE
    sym = zz.astype(np.uint8)
    sym[big] = ESCAPE
    return sym, zz[big] - np.uint32(ESCAPE)


def split_symbols(values: np.ndarray, route: np.ndarray, n_streams: int, ws=None
                  ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """:func:`to_symbols` of ``values[route == k]`` for ``k < n_streams``, as
    ``(symbols per stream, escapes per stream)``; cells with a larger route are dropped.

    The zig-zag map runs once over all cells, in place in ``values`` (int32, clobbered),
    and the split works on the byte symbols. ``ws`` (a
    :class:`proto.scan_codec_transform.Workspace`) provides the scratch buffers.
    """
    n = values.size
    v = values
    sign = np.right_shift(v, 31, out=ws.get("sign", n, np.int32) if ws else None)
    v <<= 1
    v ^= sign
    zz = v.view(np.uint32)
    wide = np.minimum(zz, ESCAPE, out=sign.view(np.uint32))
    sym = ws.get("sym", n, np.uint8) if ws else np.empty(n, np.uint8)
    np.copyto(sym, wide, casting="unsafe")
    esc_at = np.flatnonzero(sym == ESCAPE)
    esc_route = route[esc_at]
    sel = ws.get("sel", n, np.bool_) if ws else np.empty(n, np.bool_)
    symbols = [sym[np.equal(route, k, out=sel)] for k in range(n_streams)]
    escapes = [zz[esc_at[esc_route == k]] - np.uint32(ESCAPE) for k in range(n_streams)]
    return symbols, escapes


def from_symbols(symbols: np.ndarray, escapes: np.ndarray,
                 out: np.ndarray | None = None) -> np.ndarray:
    """Inverse of :func:`to_symbols`; ``escapes`` must hold exactly one value per escape.
    ``out``: an int32 array of ``symbols.size`` to write the values to."""
    values = np.empty(symbols.size, np.int32) if out is None else out
    np.copyto(values, symbols, casting="unsafe")
    sign = values & 1
    values >>= 1
    np.negative(sign, out=sign)
    values ^= sign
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
        out = _decompressor().decompress(
            frame, max_output_size=raw_len, allow_extra_data=False)
    except zstandard.ZstdError as exc:
        raise WireError(f"{name}: zstd decompression failed ({exc})") from exc
    if len(out) != raw_len:
        raise WireError(f"{name}: decompressed {len(out)} bytes, expected {raw_len}",
                        cause="size")
    return out
