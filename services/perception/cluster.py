"""Clustering of obstacle points on a 2-D grid (connected components; no DBSCAN)."""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

_OFFSETS = np.array([(1, 0), (0, 1), (1, 1), (1, -1)], dtype=np.int64)


def grid_components(xy: np.ndarray, cell_m: float) -> tuple[np.ndarray, int]:
    """Label points by 8-connected components of the occupied cells of a ``cell_m`` grid.

    Sparse: only occupied cells are handled (sort + searchsorted), so the cost does not
    depend on the extent of the scene. Returns (labels (n,), number of clusters).
    """
    n = xy.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64), 0
    ij = np.floor(xy / cell_m).astype(np.int64)
    ij -= ij.min(axis=0) - 1
    width = int(ij[:, 1].max()) + 3
    keys = ij[:, 0] * width + ij[:, 1]
    cells, inv = np.unique(keys, return_inverse=True)
    m = cells.size
    rows, cols = [np.arange(m)], [np.arange(m)]
    for di, dj in _OFFSETS:
        nk = cells + di * width + dj
        pos = np.searchsorted(cells, nk)
        pos = np.minimum(pos, m - 1)
        hit = cells[pos] == nk
        rows.append(np.nonzero(hit)[0])
        cols.append(pos[hit])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    g = coo_matrix((np.ones(r.size, dtype=np.int8), (r, c)), shape=(m, m))
    k, lab = connected_components(g, directed=False)
    return lab[inv.reshape(-1)], int(k)


def split_labels(labels: np.ndarray, k: int) -> list[np.ndarray]:
    """Index arrays of the points of each cluster label 0..k-1 (one argsort, no Python scan)."""
    if labels.size == 0:
        return []
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(k + 1))
    return [order[bounds[i]:bounds[i + 1]] for i in range(k)]
