"""Conservative (outer) simplification of convex polygons: fewer half-planes h_l, never less area.

Dropping an edge l of a convex polygon and extending its two neighbours to their crossing X
gives a superset (the intersection of fewer half-planes). An edge is dropped only if X lies
within ``eps_m`` of the original polygon's every half-plane (max_l h_l(X) <= eps_m), so the
result R satisfies P subset R subset {s : hbar_P(s) <= eps_m}: containment (Lemma 1,
Theorem 1) is kept and the growth is bounded.
"""

from __future__ import annotations

import numpy as np

from services.perception.geometry import rings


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
    return _rounds(p, a0.T, b0[None, :], eps_m, max(3, max_vertices), max_rounds)


def _rounds(p: np.ndarray, at: np.ndarray, bt: np.ndarray, eps_m: float, n_min: int, rounds: int) -> np.ndarray:
    """simplify_outer's rounds on polygon ``p`` against the original half-planes (at = a.T, bt = b[None, :])."""
    for _ in range(rounds):
        n = p.shape[0]
        if n <= n_min:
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
        h = np.where(valid, (x @ at + bt).max(axis=1), np.inf)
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


def simplify_outer_many(polys: list[np.ndarray], eps_m: float, max_vertices: int = 3,
                        max_rounds: int = 12) -> list[np.ndarray]:
    """simplify_outer of several convex CCW polygons at once (the same polygons, bit for bit).

    Every round runs on all polygons still being simplified, stored one after another: the
    same elementwise formulas on the concatenated vertices (P subset R, hbar_P <= eps_m on R).
    h(X) = max_l h_l(X) over each polygon's own original half-planes is its own matrix
    product, as in simplify_outer. A polygon leaves where simplify_outer's loop would stop.
    """
    ps = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in polys]
    n_min = max(3, max_vertices)
    out = list(ps)
    work = [i for i, p in enumerate(ps) if p.shape[0] > n_min] if eps_m > 0 else []
    if not work:
        return out
    n_g = len(work)
    p = np.concatenate([ps[i] for i in work])
    counts = np.array([ps[i].shape[0] for i in work], dtype=np.int64)
    starts, nxt, prv = rings(counts)
    e0 = p[nxt] - p
    n0 = np.stack([e0[:, 1], -e0[:, 0]], axis=1)
    norm = np.hypot(n0[:, 0], n0[:, 1])
    ok = norm > 1e-12
    a0 = n0[ok] / norm[ok, None]
    b0 = -np.einsum("ij,ij->i", a0, p[ok])
    # the original half-planes h_l of each polygon, as simplify_outer uses them (a.T, b[None, :])
    m_end = np.cumsum(np.add.reduceat(ok.astype(np.int64), starts)).tolist()
    planes = [(a0[m0:m1].T, b0[m0:m1][None, :]) for m0, m1 in zip([0] + m_end[:-1], m_end)]
    active = np.ones(n_g, dtype=bool)
    done: dict[int, np.ndarray] = {}
    for r in range(max_rounds):
        active &= counts > n_min
        if not active.any():
            break
        starts, nxt, prv = rings(counts)
        if active.sum() <= 2:  # few left: simplify_outer's own rounds are cheaper from here
            for g in np.nonzero(active)[0].tolist():
                s0 = int(starts[g])
                done[g] = _rounds(p[s0:s0 + int(counts[g])], *planes[g], eps_m, n_min, max_rounds - r)
            break
        e = p[nxt] - p
        ep, en = e[prv], e[nxt]
        den = ep[:, 0] * en[:, 1] - ep[:, 1] * en[:, 0]
        num = e[:, 0] * en[:, 1] - e[:, 1] * en[:, 0]
        he = np.hypot(e[:, 0], e[:, 1])  # |e|; |e_prev| and |e_next| are its shifts
        valid = den > 1e-12 * he[prv] * he[nxt]
        s = np.full(p.shape[0], -1.0)
        np.divide(num, den, out=s, where=valid)
        valid &= s >= 0
        x = p + np.where(valid, s, 0.0)[:, None] * ep
        # h(X) of the polygons still running: their X padded to (G', n_max, 2)
        h = np.full(p.shape[0], np.inf)
        for g in np.nonzero(active)[0].tolist():
            s0, s1 = int(starts[g]), int(starts[g]) + int(counts[g])
            h[s0:s1] = (x[s0:s1] @ planes[g][0] + planes[g][1]).max(axis=1)
        h = np.where(valid, h, np.inf)
        cand = h <= eps_m
        sel = cand & (h < h[prv]) & (h <= h[nxt])
        sel &= ~sel[prv]
        k = np.add.reduceat(sel.astype(np.int64), starts)
        go = active & np.logical_or.reduceat(cand, starts) & (k > 0) & (counts - k >= 3)
        active = go  # a polygon that stops here keeps its vertices (simplify_outer's breaks)
        if not go.any():
            break
        sel &= np.repeat(go, counts)
        p = np.where(sel[:, None], x, p)[~sel[prv]]
        counts = counts - np.where(go, k, 0)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    for j, i in enumerate(work):
        out[i] = done[j] if j in done else p[starts[j]:starts[j] + counts[j]]
    return out
