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


def level_strides(columns: int, coarse_log2: int) -> list[int]:
    """Strides of the refinement levels, coarse to fine; empty when G == 1."""
    return [1 << k for k in range(coarse_log2 - 1, -1, -1) if (1 << k) < columns]


def _padded(v: np.ndarray, m: np.ndarray, s: int, pad: int) -> tuple[np.ndarray, np.ndarray]:
    """The known columns ``0, 2s, 4s, ...`` with ``pad`` edge-replicated columns each side."""
    known, known_m = v[:, ::2 * s], m[:, ::2 * s]
    k = known.shape[1]
    kp = np.empty((v.shape[0], k + 2 * pad), v.dtype)
    mp = np.empty((v.shape[0], k + 2 * pad), bool)
    kp[:, pad:pad + k], mp[:, pad:pad + k] = known, known_m
    kp[:, :pad], mp[:, :pad] = known[:, :1], known_m[:, :1]
    kp[:, pad + k:], mp[:, pad + k:] = known[:, -1:], known_m[:, -1:]
    return kp, mp


def predict_level(v: np.ndarray, m: np.ndarray, s: int) -> tuple[slice, np.ndarray,
                                                                    np.ndarray]:
    """Prediction and context of the columns ``p = s, 3s, ...`` from the known columns.

    ``v`` holds every column that is a multiple of ``2s`` (others are ignored), ``m`` the
    valid mask. Target ``j`` has known neighbours ``L = known[j]`` and ``R = known[j + 1]``;
    beyond the image edge the known columns are edge-replicated, so a missing ``R`` is ``L``
    (and a missing ``RR`` is ``R``). Returns ``(columns, pred, ctx)`` with ``pred``/``ctx``
    of shape (C, number of targets).
    """
    width = v.shape[1]
    n = (width - s + 2 * s - 1) // (2 * s)
    kp, mp = _padded(v, m, s, 4)
    tap = [kp[:, 4 + o:4 + o + n] for o in range(-3, 5)]  # L7 L5 LL L R RR R5 R7
    l7, l5, ll, left, right, rr, r5, r7 = tap
    m_left, m_right = mp[:, 4:4 + n], mp[:, 5:5 + n]
    both = m_left & m_right
    pair = left + right
    pred = pair >> 1
    one_sided = m_left != m_right
    if one_sided.any():
        pred[one_sided] = np.where(m_left, left, right)[one_sided]
    sd = np.abs(kp[:, :-2] - 2 * kp[:, 1:-1] + kp[:, 2:])  # |second difference| at known k+1
    activity = sd[:, 3:3 + n] + sd[:, 4:4 + n]
    ctx = (activity >= ACTIVITY_BINS[0]).view(np.uint8) + (activity >= ACTIVITY_BINS[1])
    ctx[~both] = EDGE
    if s <= SMOOTH_MAX_STRIDE:
        pair_max = np.maximum(sd[:, :-1], sd[:, 1:])  # largest |second difference| of the
        quad = np.maximum(pair_max[:, :-2], pair_max[:, 2:])  # six around the target
        bend = np.maximum(quad[:, 1:1 + n], pair_max[:, 5:5 + n])
        smooth = both & (bend < SMOOTH_MAX)
        smooth &= mp[:, 1:1 + n] & mp[:, 2:2 + n] & mp[:, 7:7 + n] & mp[:, 8:8 + n]
        p = np.arange(s, width, 2 * s)
        smooth = smooth & ((p - 7 * s >= 0) & (p + 7 * s < width))[None, :]
        total = 36 * pair + 28 * (ll + rr) + 12 * (l5 + r5) - 12 * (l7 + r7) + 64
        pred = np.where(smooth, total >> 7, pred)
    return slice(s, None, 2 * s), pred, ctx


def _edge_cells(pm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices (column-major: down each column) of the edge cells and, for each, whether
    the previous one lies in the same column."""
    idx = np.flatnonzero(pm.T)
    col = idx // pm.shape[0]
    same = np.zeros(idx.size, bool)
    same[1:] = col[1:] == col[:-1]
    return (idx % pm.shape[0]) * pm.shape[1] + col, same


def _edge_diff(res: np.ndarray, pm: np.ndarray) -> None:
    """In place: each edge cell's error minus the one of the edge cell above it."""
    flat_idx, same = _edge_cells(pm)
    vals = res.ravel()[flat_idx]
    vals[1:][same[1:]] -= vals[:-1][same[1:]]
    res.ravel()[flat_idx] = vals


def _edge_undiff(res: np.ndarray, pm: np.ndarray) -> None:
    """In place: inverse of :func:`_edge_diff`, a cumulative sum restarting at each column."""
    flat_idx, same = _edge_cells(pm)
    cs = np.cumsum(res.ravel()[flat_idx], dtype=np.int64)
    start = np.flatnonzero(~same)
    offset = np.concatenate([[0], cs[start[1:] - 1]])
    res.ravel()[flat_idx] = cs - offset[np.cumsum(~same) - 1]


def _fill_coarse(x: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """No-return coarse cells take the last valid value to their left (else right, else 0)."""
    cols = np.where(valid, np.arange(x.shape[1])[None, :], -1)
    fwd = np.maximum.accumulate(cols, axis=1)
    first = np.argmax(valid, axis=1)
    fwd = np.where(fwd >= 0, fwd, first[:, None])
    out = np.take_along_axis(x, fwd, axis=1)
    return np.where(valid.any(axis=1)[:, None], out, 0)


def forward(q: np.ndarray, m: np.ndarray, coarse_log2: int = DEFAULT_COARSE_LOG2
            ) -> tuple[int, np.ndarray, list[np.ndarray]]:
    """Residuals of ``q`` (int64, C x W) under valid mask ``m``.

    Returns ``(coarse_mode, coarse_residuals, context_residuals)``: the coarse residuals
    cover every coarse cell (row-major), ``context_residuals[k]`` the valid cells of context
    ``k`` in level order, then row-major order. Edge-context cells (``EDGE``) are sent as
    the difference of their prediction error from the one of the nearest edge cell above
    (same column): object outlines run across channels, so their errors repeat.
    """
    g = 1 << coarse_log2
    x = _fill_coarse(q[:, ::g], m[:, ::g])
    d_h = np.diff(x, axis=1, prepend=0)
    d_hv = np.diff(d_h, axis=0, prepend=0)
    coarse_mode = int(np.abs(d_hv).sum() < np.abs(d_h).sum())
    coarse = (d_hv if coarse_mode else d_h).ravel()
    v = np.zeros_like(q)
    v[:, ::g] = x
    chunks: list[list[np.ndarray]] = [[] for _ in range(N_CONTEXTS)]
    for s in level_strides(q.shape[1], coarse_log2):
        cols, pred, ctx = predict_level(v, m, s)
        mt = m[:, cols]
        target = q[:, cols]
        res = target - pred
        v[:, cols] = np.where(mt, target, pred)
        pm = mt & (ctx == EDGE)
        if pm.any():
            _edge_diff(res, pm)
        ctx_valid = ctx[mt]
        order = np.argsort(ctx_valid, kind="stable")
        counts = np.bincount(ctx_valid, minlength=N_CONTEXTS)
        parts = np.split(res[mt][order], np.cumsum(counts)[:-1])
        for k in range(N_CONTEXTS):
            chunks[k].append(parts[k])
    out = [np.concatenate(c) if c else np.zeros(0, np.int32) for c in chunks]
    return coarse_mode, coarse, out


def inverse(m: np.ndarray, coarse_log2: int, coarse_mode: int, coarse: np.ndarray,
            streams: list[np.ndarray]) -> np.ndarray:
    """Rebuild ``q`` (int64, C x W) from :func:`forward`'s output and the mask.

    No-return cells come back holding their (meaningless) fill values. Raises
    ``ValueError`` if the residual streams are too short or too long.
    """
    channels, width = m.shape
    g = 1 << coarse_log2
    n_coarse = (width + g - 1) // g
    if coarse.size != channels * n_coarse or len(streams) != N_CONTEXTS:
        raise ValueError("residual counts do not match the grid")
    d = coarse.reshape(channels, n_coarse)
    if coarse_mode:
        d = np.cumsum(d, axis=0)
    v = np.zeros((channels, width), np.int32)
    v[:, ::g] = np.cumsum(d, axis=1)
    used = np.zeros(N_CONTEXTS, np.int32)
    sizes = np.array([st.size for st in streams])
    for s in level_strides(width, coarse_log2):
        cols, pred, ctx = predict_level(v, m, s)
        mt = m[:, cols]
        ctx_valid = ctx[mt]
        order = np.argsort(ctx_valid, kind="stable")
        counts = np.bincount(ctx_valid, minlength=N_CONTEXTS)
        if np.any(used + counts > sizes):
            raise ValueError("a residual stream is too short")
        res_valid = np.empty(ctx_valid.size, np.int32)
        res_valid[order] = np.concatenate(
            [streams[k][used[k]:used[k] + counts[k]] for k in range(N_CONTEXTS)])
        used += counts
        res = np.zeros(pred.shape, np.int32)
        res[mt] = res_valid
        pm = mt & (ctx == EDGE)
        if pm.any():
            _edge_undiff(res, pm)
        v[:, cols] = pred + res
    if np.any(used != sizes):
        raise ValueError("residual streams have unused symbols")
    return v
