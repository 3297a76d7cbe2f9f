"""Integer hierarchical prediction of an organised range image (the scan codec's model).

Issue 2, "Scan codec": "predict each value from its neighbours, entropy-code the
residuals, and carry the no-return mask cheaply". The quantised range image ``q`` (channels
x columns, integer steps) is coded coarse-to-fine along the azimuth, row by row, all rows at
once (so every step is a handful of numpy operations, not a Python loop over points):

1. **Coarse grid**: every ``G``-th column (``G = 2**coarse_log2``). No-return cells are
   filled from their row neighbours, then the grid is differenced along the row (mode ``h``)
   and, optionally, also down the channels (mode ``hv``). Every coarse cell is sent.
2. **Levels** ``s = G/2, G/4, ..., 1``: the columns ``p = s, 3s, 5s, ...`` are predicted
   from the already known columns ``p +- s, p +- 3s, ...`` of the same channel:

   - linear interpolation ``(L + R) // 2`` (the noise of two samples: 1.5 sigma**2);
   - on smooth stretches at fine levels, an 8-tap filter exact for cubics (taps at
     ``+-1, 3, 5, 7`` steps, weights ``36, 28, 12, -12 / 128``: 1.29 sigma**2), because the
     2 cm sensor noise, not the geometry, dominates the residual there;
   - with one neighbour a no-return, the other one.

   Each level is sent either as the prediction error ``e`` itself (mode 0) or as ``e``
   differenced down the channels (mode 1), which wins at coarse levels where the same wall
   or car bends the interpolation the same way in neighbouring channels.
3. **Contexts**: each residual is routed to one of ``N_CONTEXTS`` streams by how far its
   neighbours are from a straight line (``|2L - LL - R| + |2R - RR - L|``), so edges and
   flat road get their own entropy-coder tables.

No-return cells carry no residual: their value is defined as the prediction (plus the
carried channel difference in mode 1), which encoder and decoder compute identically.
"""

from __future__ import annotations

import threading

import numpy as np

#: number of residual streams: 0 smooth or mildly bent, 1 strongly bent, 2 edge
N_CONTEXTS = 3
#: the edge context: high activity or a no-return neighbour
EDGE = N_CONTEXTS - 1
#: activity at which contexts 1 and 2 start [quantisation steps]; the sensor noise alone
#: (sigma = 2 steps at 1 cm) gives an activity of about 8 +- 5
ACTIVITY_BINS = (24, 64)
#: the 8-tap smooth filter is used at levels with stride <= this, where activity < SMOOTH_MAX
SMOOTH_MAX_STRIDE = 4
SMOOTH_MAX = 16
#: default coarse stride exponent (G = 16 columns)
DEFAULT_COARSE_LOG2 = 4
#: grids up to this many cells use the calling thread's reusable work buffers
WORKSPACE_MAX_CELLS = 1 << 17


class Workspace:
    """Reusable work buffers, one per name, grown on demand; :meth:`get` returns a
    flat prefix view. Fresh numpy temporaries of a few hundred kB are new pages to the
    allocator on every call, and their page faults cost about as much as the arithmetic
    (measured: ~0.7 ms per encode + decode of a 64x1024 frame), so the codec keeps them.
    A buffer is only valid until the next :meth:`get` of the same name."""

    def __init__(self) -> None:
        self._buffers: dict[str, np.ndarray] = {}

    def get(self, name: str, size: int, dtype) -> np.ndarray:
        buf = self._buffers.get(name)
        if buf is None or buf.dtype != dtype or buf.size < size:
            buf = self._buffers[name] = np.empty(size, dtype)
        return buf[:size]


_LOCAL = threading.local()


def workspace(cells: int) -> Workspace:
    """The calling thread's :class:`Workspace` for a grid of ``cells`` cells, or a fresh
    throwaway one above :data:`WORKSPACE_MAX_CELLS` (so one huge scan does not pin its
    buffers). Not re-entrant: one encode or decode per thread at a time."""
    if cells > WORKSPACE_MAX_CELLS:
        return Workspace()
    ws = getattr(_LOCAL, "workspace", None)
    if ws is None:
        ws = _LOCAL.workspace = Workspace()
    return ws


def level_strides(columns: int, coarse_log2: int) -> list[int]:
    """Strides of the refinement levels, coarse to fine; empty when G == 1."""
    return [1 << k for k in range(coarse_log2 - 1, -1, -1) if (1 << k) < columns]


#: known columns replicated beyond each image edge (the 8-tap filter reaches 4 columns out)
_PAD = 4
#: spare flat cells after the last row, so that every tap is a full-length flat slice
_TAIL = 2 * _PAD


def level_width(columns: int, s: int) -> int:
    """Row length ``K`` of :func:`_level`'s padded layout at stride ``s``."""
    return (columns + 2 * s - 1) // (2 * s) + 2 * _PAD


def _padded(v: np.ndarray, m: np.ndarray, s: int, ws: Workspace
            ) -> tuple[np.ndarray, np.ndarray, int]:
    """The known columns ``0, 2s, 4s, ...`` of ``v`` and ``m`` with ``_PAD`` edge-replicated
    columns each side, as flat arrays of ``C * K + _TAIL`` cells (rows of ``K = k + 2 _PAD``
    cells; the tail is 0 / False). Returns ``(values, mask, K)``."""
    known, known_m = v[:, ::2 * s], m[:, ::2 * s]
    channels, k = known.shape
    width = k + 2 * _PAD
    size = channels * width
    kf, mf = ws.get("kf", size + _TAIL, v.dtype), ws.get("mf", size + _TAIL, np.bool_)
    kf[size:], mf[size:] = 0, False
    kp, mp = kf[:size].reshape(channels, width), mf[:size].reshape(channels, width)
    kp[:, _PAD:_PAD + k], mp[:, _PAD:_PAD + k] = known, known_m
    kp[:, :_PAD], mp[:, :_PAD] = known[:, :1], known_m[:, :1]
    kp[:, _PAD + k:], mp[:, _PAD + k:] = known[:, -1:], known_m[:, -1:]
    return kf, mf, width


def _level(v: np.ndarray, m: np.ndarray, s: int, ws: Workspace,
           route: np.ndarray | None = None
           ) -> tuple[slice, int, int, np.ndarray, np.ndarray, np.ndarray]:
    """Prediction and routing of the level with stride ``s`` (see :func:`predict_level`).

    Works in the padded layout of :func:`_padded`: output cell ``t = c K + j`` is target
    ``j`` of channel ``c`` (``j < n``; the cells ``j >= n`` of each row are padding) and its
    tap ``o = 1 .. 8`` (``L7 L5 LL L R RR R5 R7``) is flat known cell ``t + o``, so every
    operation runs on contiguous 1-D slices, in place in ``ws``. Returns ``(columns, n, K,
    pred int32, route uint8, target mask)``, the last three flat over ``C * K`` cells and
    valid until the next call: ``route`` is the context (0 .. ``N_CONTEXTS - 1``) of a
    return and ``N_CONTEXTS`` for a no-return target or a padding cell, which carry no
    residual (written to ``route`` if given).
    """
    channels, columns = v.shape
    cols = slice(s, None, 2 * s)
    n = (columns - s + 2 * s - 1) // (2 * s)
    kf, mf, width = _padded(v, m, s, ws)
    size = channels * width
    flag = ws.get("flag", size, np.bool_)  # scratch mask
    m_left, m_right = mf[4:4 + size], mf[5:5 + size]
    both = np.logical_and(m_left, m_right, out=ws.get("both", size, np.bool_))
    pair = np.add(kf[4:4 + size], kf[5:5 + size], out=ws.get("pred", size, np.int32))
    # |second difference| centred at known cell t + 1 (exact mod 2**32 like the direct form)
    d1 = np.subtract(kf[1:], kf[:-1], out=ws.get("d1", size + _TAIL - 1, np.int32))
    sd = np.subtract(d1[1:], d1[:-1], out=ws.get("sd", size + _TAIL - 2, np.int32))
    np.abs(sd, out=sd)
    activity = np.add(sd[3:3 + size], sd[4:4 + size], out=d1[:size])
    if route is None:
        route = ws.get("route", size, np.uint8)
    np.greater_equal(activity, ACTIVITY_BINS[0], out=route.view(np.bool_))
    route += np.greater_equal(activity, ACTIVITY_BINS[1], out=flag)
    np.copyto(route, EDGE, where=np.logical_not(both, out=flag))
    smooth_level = s <= SMOOTH_MAX_STRIDE
    if smooth_level:
        lo = np.less(sd, SMOOTH_MAX, out=ws.get("lo", sd.size, np.bool_))
        w2 = np.logical_and(lo[:-1], lo[1:], out=ws.get("w2", sd.size - 1, np.bool_))
        # all six |second differences| around the target below SMOOTH_MAX
        smooth = np.logical_and(w2[1:1 + size], w2[3:3 + size],
                                out=ws.get("smooth", size, np.bool_))
        smooth &= w2[5:5 + size]
        smooth &= both
        for o in (1, 2, 7, 8):  # (LL and RR may be no-returns)
            smooth &= mf[o:o + size]
        # all eight taps inside the image: targets j = 3 .. (columns - 8 s) / (2 s)
        s2 = smooth.reshape(channels, width)
        s2[:, :3] = False
        s2[:, max(3, -(-(columns - 8 * s) // (2 * s))):] = False
        # (36 pair + 28 (LL + RR) + 12 (L5 + R5 - L7 - R7) + 64) >> 7, divided through by 4
        acc = np.add(kf[2:2 + size], kf[7:7 + size], out=ws.get("acc", size, np.int32))
        acc -= kf[1:1 + size]
        acc -= kf[8:8 + size]
        acc *= 3
        tmp = np.add(kf[3:3 + size], kf[6:6 + size], out=d1[:size])  # (activity is done)
        tmp *= 7
        acc += tmp
        np.multiply(pair, 9, out=tmp)
        acc += tmp
        acc += 16
        acc >>= 5
    pred = pair
    pred >>= 1
    one_sided = np.flatnonzero(np.not_equal(m_left, m_right, out=flag))
    if one_sided.size:
        at = one_sided + 4
        pred[one_sided] = np.where(mf[at], kf[at], kf[at + 1])
    if smooth_level:  # pred = where(smooth, acc, pred), as integer arithmetic
        acc -= pred
        acc *= smooth
        pred += acc
    mt = ws.get("mt", size, np.bool_)
    mt2 = mt.reshape(channels, width)
    mt2[:, :n] = m[:, cols]
    mt2[:, n:] = False
    np.copyto(route, N_CONTEXTS, where=np.logical_not(mt, out=flag))
    return cols, n, width, pred, route, mt


def predict_level(v: np.ndarray, m: np.ndarray, s: int) -> tuple[slice, np.ndarray,
                                                                    np.ndarray]:
    """Prediction and context of the columns ``p = s, 3s, ...`` from the known columns.

    ``v`` holds every column that is a multiple of ``2s`` (others are ignored), ``m`` the
    valid mask. Target ``j`` has known neighbours ``L = known[j]`` and ``R = known[j + 1]``;
    beyond the image edge the known columns are edge-replicated, so a missing ``R`` is ``L``
    (and a missing ``RR`` is ``R``). Returns ``(columns, pred, ctx)`` with ``pred``/``ctx``
    of shape (C, number of targets); ``ctx`` of a no-return target is ``N_CONTEXTS``.
    """
    cols, n, width, pred, route, _ = _level(v, m, s, Workspace())
    channels = v.shape[0]
    return (cols, pred.reshape(channels, width)[:, :n].copy(),
            route.reshape(channels, width)[:, :n].copy())


def _edge_cells(pm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices (column-major: down each column) of the edge cells of ``pm`` (2-D) and,
    for each, whether the previous one lies in the same column."""
    channels, width = pm.shape
    t = np.flatnonzero(pm.T)  # column-major positions col * channels + row, in that order
    col, row = np.divmod(t, channels)
    idx = row * width + col  # the same cells as flat row-major indices
    same = np.empty(idx.size, bool)
    same[:1] = False
    np.equal(col[1:], col[:-1], out=same[1:])
    return idx, same


def _edge_diff(res: np.ndarray, pm: np.ndarray) -> None:
    """In place: each edge cell's error minus the one of the edge cell above it (``res``
    flat, ``pm`` its 2-D edge mask)."""
    flat_idx, same = _edge_cells(pm)
    vals = res[flat_idx]
    vals[1:] -= np.where(same[1:], vals[:-1], 0)
    res[flat_idx] = vals


def _edge_undiff(res: np.ndarray, pm: np.ndarray) -> None:
    """In place: inverse of :func:`_edge_diff`, a cumulative sum restarting at each column
    (int32, wrapping like the stored values)."""
    flat_idx, same = _edge_cells(pm)
    cs = np.cumsum(res[flat_idx], dtype=np.int32)
    starts = np.flatnonzero(~same)
    if starts.size > 1:  # subtract the running total at the end of the previous column
        cs[starts[1]:] -= np.repeat(cs[starts[1:] - 1], np.diff(starts[1:], append=cs.size))
    res[flat_idx] = cs


def _fill_coarse(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """No-return coarse cells take the last valid value to their left (else right, else 0)."""
    if valid.all():
        return x
    cols = np.where(valid, np.arange(x.shape[1])[None, :], -1)
    fwd = np.maximum.accumulate(cols, axis=1)
    first = np.argmax(valid, axis=1)
    fwd = np.where(fwd >= 0, fwd, first[:, None])
    out = np.take_along_axis(x, fwd, axis=1)
    return np.where(valid.any(axis=1)[:, None], out, 0)


def forward_routed(q: np.ndarray, m: np.ndarray, coarse_log2: int = DEFAULT_COARSE_LOG2,
                   ws: Workspace | None = None
                   ) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`forward` before the split: ``(coarse_mode, coarse, residuals, route)``.

    ``residuals`` (int32) and ``route`` (uint8) cover every refinement cell (and the padding
    cells of :func:`_level`'s layout), level by level, row-major within a level; stream
    ``k`` is ``residuals[route == k]`` (no-return and padding cells have route
    ``N_CONTEXTS``). The entropy stage splits the byte symbols, which is cheaper. Both
    live in ``ws`` (a fresh :class:`Workspace` if none is given).
    """
    ws = Workspace() if ws is None else ws
    g = 1 << coarse_log2
    x = _fill_coarse(q[:, ::g], m[:, ::g])
    d_h = x.astype(np.int32)  # differences along the row, then down the channels
    np.subtract(x[:, 1:], x[:, :-1], out=d_h[:, 1:])
    d_hv = d_h.copy()
    np.subtract(d_h[1:], d_h[:-1], out=d_hv[1:])
    coarse_mode = int(np.abs(d_hv).sum() < np.abs(d_h).sum())
    coarse = (d_hv if coarse_mode else d_h).ravel()
    channels, columns = q.shape
    v = ws.get("v", q.size, np.int32).reshape(q.shape)
    v[:, ::g] = x
    strides = level_strides(columns, coarse_log2)
    sizes = [channels * level_width(columns, s) for s in strides]
    res_all = ws.get("res_all", sum(sizes), np.int32)
    route_all = ws.get("route_all", sum(sizes), np.uint8)
    start = 0
    for s, size in zip(strides, sizes):
        part = slice(start, start + size)
        start += size
        cols, n, width, pred, route, mt = _level(v, m, s, ws, route_all[part])
        res = res_all[part]
        res2d = res.reshape(channels, width)
        res2d[:, :n] = q[:, cols]
        res2d[:, n:] = 0
        res -= pred
        res *= mt  # no-return targets take the prediction, as in the decoder
        new = np.add(pred, res, out=ws.get("acc", size, np.int32))
        v[:, cols] = new.reshape(channels, width)[:, :n]
        pm = np.equal(route, EDGE, out=ws.get("flag", size, np.bool_))
        if pm.any():
            _edge_diff(res, pm.reshape(channels, width))
    return coarse_mode, coarse, res_all, route_all


def forward(q: np.ndarray, m: np.ndarray, coarse_log2: int = DEFAULT_COARSE_LOG2
            ) -> tuple[int, np.ndarray, list[np.ndarray]]:
    """Residuals of ``q`` (int32, C x W) under valid mask ``m``.

    Returns ``(coarse_mode, coarse_residuals, context_residuals)``: the coarse residuals
    cover every coarse cell (row-major), ``context_residuals[k]`` the valid cells of context
    ``k`` in level order, then row-major order. Edge-context cells (``EDGE``) are sent as
    the difference of their prediction error from the one of the nearest edge cell above
    (same column): object outlines run across channels, so their errors repeat.
    """
    coarse_mode, coarse, res, route = forward_routed(q, m, coarse_log2)
    return coarse_mode, coarse, [res[route == k] for k in range(N_CONTEXTS)]


def inverse(m: np.ndarray, coarse_log2: int, coarse_mode: int, coarse: np.ndarray,
            streams: list[np.ndarray], ws: Workspace | None = None) -> np.ndarray:
    """Rebuild ``q`` (int32, C x W) from :func:`forward`'s output and the mask.

    No-return cells come back holding their (meaningless) fill values. Raises
    ``ValueError`` if the residual streams are too short or too long. The result lives in
    ``ws`` (a fresh :class:`Workspace` if none is given).
    """
    ws = Workspace() if ws is None else ws
    channels, width = m.shape
    g = 1 << coarse_log2
    n_coarse = (width + g - 1) // g
    if coarse.size != channels * n_coarse or len(streams) != N_CONTEXTS:
        raise ValueError("residual counts do not match the grid")
    d = coarse.reshape(channels, n_coarse)
    if coarse_mode:
        d = np.cumsum(d, axis=0, dtype=np.int32)
    v = ws.get("v", m.size, np.int32).reshape(m.shape)
    v[:, ::g] = np.cumsum(d, axis=1, dtype=np.int32)
    used = [0] * N_CONTEXTS
    sizes = [st.size for st in streams]
    for s in level_strides(width, coarse_log2):
        cols, n, row, pred, route, _ = _level(v, m, s, ws)
        res = ws.get("res", pred.size, np.int32)
        res.fill(0)
        pm = None
        for k in range(N_CONTEXTS):
            sel = np.equal(route, k, out=ws.get("flag", route.size, np.bool_))
            count = int(np.count_nonzero(sel))
            if used[k] + count > sizes[k]:
                raise ValueError("a residual stream is too short")
            if count:
                res[sel] = streams[k][used[k]:used[k] + count]
                used[k] += count
                if k == EDGE:
                    pm = sel
        if pm is not None:
            _edge_undiff(res, pm.reshape(channels, row))
        res += pred
        v[:, cols] = res.reshape(channels, row)[:, :n]
    if used != sizes:
        raise ValueError("residual streams have unused symbols")
    return v
