"""Clustering of obstacle points on a 2-D grid (connected components; no DBSCAN)."""

from __future__ import annotations

import numpy as np

_OFFSETS = np.array([(1, 0), (0, 1), (1, 1), (1, -1)], dtype=np.int64)


def grid_components(xy: np.ndarray, cell_m: float) -> tuple[np.ndarray, int]:
    """Label points by 8-connected components of the occupied cells of a ``cell_m`` grid.

    Sparse: only occupied cells are handled (sort + searchsorted), so the cost does not
    depend on the extent of the scene. Returns (labels (n,), number of clusters).
    """
    n = xy.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64), 0
    # the cell indices, shifted to start at 1 (per axis: the same integers as on the (n, 2) array)
    i = np.floor(xy[:, 0] / cell_m).astype(np.int64)
    j = np.floor(xy[:, 1] / cell_m).astype(np.int64)
    i -= i.min() - 1
    j -= j.min() - 1
    width = int(j.max()) + 3
    keys = i * width
    keys += j
    order = np.argsort(keys, kind="stable")
    sk = keys[order]
    new_cell = np.concatenate(([True], sk[1:] != sk[:-1]))
    cells = sk[new_cell]  # the sorted distinct keys (np.unique)
    inv = np.empty(n, dtype=np.int64)
    inv[order] = np.cumsum(new_cell) - 1
    m = cells.size
    rows, cols = [], []
    for di, dj in _OFFSETS:
        nk = cells + di * width + dj
        pos = np.searchsorted(cells, nk)
        pos = np.minimum(pos, m - 1)
        hit = cells[pos] == nk
        rows.append(np.nonzero(hit)[0])
        cols.append(pos[hit])
    k, lab = _components(m, np.concatenate(rows), np.concatenate(cols))
    return lab[inv], k


def _components(m: int, r: np.ndarray, c: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected components of the undirected graph on nodes 0..m-1 with edges (r, c).

    Labels as scipy.sparse.csgraph.connected_components numbers them (in the order of each
    component's smallest node), found by propagating the smallest node index along the
    edges with pointer jumping (a few vectorised rounds; no sparse matrix).
    """
    lab = np.arange(m)
    if r.size:
        while True:
            new = lab.copy()
            np.minimum.at(new, r, lab[c])
            np.minimum.at(new, c, lab[r])
            new = new[new[new]]
            if np.array_equal(new, lab):
                break
            lab = new
    # every node's label is its component's smallest node, which is its own label: the roots
    # in increasing order are np.unique(lab), and a node's rank among them its inverse index
    is_root = lab == np.arange(m)
    rank = np.cumsum(is_root) - 1
    return int(rank[-1]) + 1, rank[lab].astype(np.int32)


def split_labels(labels: np.ndarray, k: int) -> list[np.ndarray]:
    """Index arrays of the points of each cluster label 0..k-1 (one argsort, no Python scan)."""
    if labels.size == 0:
        return []
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(k + 1))
    return [order[bounds[i]:bounds[i + 1]] for i in range(k)]
