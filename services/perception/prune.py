"""Pruning of O(x, S): default-map infrastructure and ground removal (paper section 4.A)."""

from __future__ import annotations

import numpy as np

from proto.sim import SimMap


def ground_mask(points_m: np.ndarray, zeta_z_m: float) -> np.ndarray:
    """Ground points of O(x, S): o^z <= zeta^z (the paper's altitude test)."""
    return points_m[:, 2] <= zeta_z_m


def map_mask(points_m: np.ndarray, static_map: SimMap | None, margin_m: float) -> np.ndarray:
    """Points of O(x, S) on the default map's walls (within thickness/2 + margin, below the top)."""
    out = np.zeros(points_m.shape[0], dtype=bool)
    if static_map is None or not static_map.walls or points_m.shape[0] == 0:
        return out
    xy = points_m[:, :2]
    for w in static_map.walls:
        p0 = np.asarray(w.start_m, dtype=np.float64)
        d = np.asarray(w.end_m, dtype=np.float64) - p0
        half = 0.5 * w.thickness_m + margin_m
        lo, hi = np.minimum(p0, p0 + d) - half, np.maximum(p0, p0 + d) + half
        cand = np.nonzero((xy[:, 0] >= lo[0]) & (xy[:, 0] <= hi[0]) & (xy[:, 1] >= lo[1]) & (xy[:, 1] <= hi[1])
                          & (points_m[:, 2] <= w.height_m + margin_m))[0]
        if cand.size == 0:
            continue
        q = xy[cand] - p0
        t = np.clip(q @ d / float(d @ d), 0.0, 1.0)
        dist = np.linalg.norm(q - t[:, None] * d[None, :], axis=1)
        out[cand[dist <= half]] = True
    return out
