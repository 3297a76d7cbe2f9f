"""Conservative (outer) simplification of convex polygons: fewer half-planes h_l, never less area.

Dropping an edge l of a convex polygon and extending its two neighbours to their crossing X
gives a superset (the intersection of fewer half-planes). An edge is dropped only if X lies
within ``eps_m`` of the original polygon's every half-plane (max_l h_l(X) <= eps_m), so the
result R satisfies P subset R subset {s : hbar_P(s) <= eps_m}: containment (Lemma 1,
Theorem 1) is kept and the growth is bounded.
"""

from __future__ import annotations

import numpy as np


def _nxt(x: np.ndarray) -> np.ndarray:
    return np.concatenate((x[1:], x[:1]))


def _prv(x: np.ndarray) -> np.ndarray:
    return np.concatenate((x[-1:], x[:-1]))


def simplify_outer(poly: np.ndarray, eps_m: float, max_vertices: int = 3, max_rounds: int = 12) -> np.ndarray:
    """Outer approximation R of convex CCW ``poly`` with P subset R and hbar_P <= eps_m on R.

    Rounds drop an independent set of edges (no two adjacent: the cheapest candidate of each
    run) until nothing can be dropped or at most ``max_vertices`` remain.
    """
    p = np.asarray(poly, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] <= max(3, max_vertices) or eps_m <= 0:
        return p
    e0 = _nxt(p) - p
    n0 = np.stack([e0[:, 1], -e0[:, 0]], axis=1)
    norm = np.hypot(n0[:, 0], n0[:, 1])
    ok = norm > 1e-12
    a0 = n0[ok] / norm[ok, None]
    b0 = -np.einsum("ij,ij->i", a0, p[ok])
    for _ in range(max_rounds):
        n = p.shape[0]
        if n <= max(3, max_vertices):
            break
        e = _nxt(p) - p
        ep, en = _prv(e), _nxt(e)
        den = ep[:, 0] * en[:, 1] - ep[:, 1] * en[:, 0]
        num = e[:, 0] * en[:, 1] - e[:, 1] * en[:, 0]
        valid = den > 1e-12 * np.hypot(*ep.T) * np.hypot(*en.T)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(valid, num / den, -1.0)
        valid &= s >= 0
        x = p + np.where(valid, s, 0.0)[:, None] * ep
        h = np.where(valid, (x @ a0.T + b0[None, :]).max(axis=1), np.inf)
        cand = h <= eps_m
        if not cand.any():
            break
        hp, hn = _prv(h), _nxt(h)
        sel = cand & (h < hp) & (h <= hn)
        sel &= ~_prv(sel)  # defensive: never two adjacent
        if not sel.any():
            break
        if n - int(sel.sum()) < 3:
            break
        p = np.where(sel[:, None], x, p)[~_prv(sel)]
    return p
