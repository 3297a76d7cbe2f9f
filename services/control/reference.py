"""Reference layer for liveness: a visibility-graph shortest path around the unsafe polygons.

The MPC-DCBF of eq. 5 keeps the car safe, but with the goal as its only reference it can
stall in front of a face of an inflated polygon square to the line to the goal (the DCBF
h_l(x[t+1]) >= (1 - gamma) h_l(x[t]) lets the car slide along the face only if the cost
pulls it sideways; square on, the cost gradient is parallel to a_l and the optimum is to
stop). This module fixes liveness only; safety stays with the DCBF constraints.

Graph: the vertices of every polygon inflated by ``ego radius + clearance`` (the faces
h_l(s) = a_l . s + b_l moved out by a further ``clearance``), plus the goal. An edge
joins two nodes when the segment between them does not meet the interior
{s : h_l(s) < 0 for all l} of any ego-inflated polygon (Cyrus-Beck clipping, vectorised
over edges x polygons x faces after a bounding-box pre-filter). Dijkstra from the goal
gives the cost-to-go of every node; it is built only while the straight segment to the
goal is blocked and cached until the polygons change. Each step only the edges from the
ego are tested, the one to the goal first: if it is free, the reference is the goal;
otherwise it is the visible node minimising |s0 - v| + D(v), or its successor once the
ego is within ``switch_m`` of it (no stop at a corner). A previous choice is kept while
its cost is within ``hysteresis_m`` of the best (no flip-flop between two nearly equal
detours while FDII's polygons jitter).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import dijkstra

_TOL = 1e-9


def crosses_interior(p: np.ndarray, q: np.ndarray, A: np.ndarray, B: np.ndarray,
                     tol: np.ndarray | float = _TOL) -> np.ndarray:
    """(K,) bool: does segment [p_k, q_k] meet {s: h_l(s) < -tol_k for every face l} of the
    polygon (A_k, B_k)?

    ``p``, ``q``: (K, 2); ``A``: (K, F, 2) unit normals a_l; ``B``: (K, F) offsets b_l
    (padded faces repeat a real face); ``tol``: scalar or (K,). Cyrus-Beck: on s = p + t (q - p),
    t in [0, 1], face l keeps num + t den < 0 with num = h_l(p) + tol, den = a_l . (q - p).
    """
    num = np.einsum("kfi,ki->kf", A, p) + B + np.reshape(tol, (-1, 1))
    den = np.einsum("kfi,ki->kf", A, q - p)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = -num / den
    t_lo = np.maximum(np.where(den < 0.0, ratio, -np.inf).max(axis=1), 0.0)
    t_hi = np.minimum(np.where(den > 0.0, ratio, np.inf).min(axis=1), 1.0)
    parallel_out = ((den == 0.0) & (num >= 0.0)).any(axis=1)
    return (t_lo < t_hi) & ~parallel_out


def polygon_vertices(A: np.ndarray, B: np.ndarray, counts: np.ndarray,
                     offset_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of {s: a_l . s + b_l <= offset_m} for every polygon (CCW-ordered faces,
    padded to F): (P, F, 2) intersections of the face lines l and l+1 (mod count) and a
    (P, F) mask of the valid ones (real faces, neighbours not nearly parallel)."""
    P, F = B.shape
    lidx = np.arange(F)[None, :]
    nxt = np.where(lidx + 1 < counts[:, None], lidx + 1, 0)
    rows = np.arange(P)[:, None]
    a1, a2 = A, A[rows, nxt]
    r1, r2 = offset_m - B, offset_m - B[rows, nxt]
    det = a1[..., 0] * a2[..., 1] - a1[..., 1] * a2[..., 0]
    ok = (lidx < counts[:, None]) & (np.abs(det) > 1e-9)
    d = np.where(ok, det, 1.0)
    V = np.stack([(r1 * a2[..., 1] - r2 * a1[..., 1]) / d,
                  (a1[..., 0] * r2 - a2[..., 0] * r1) / d], axis=-1)
    return V, ok


class VisibilityPlanner:
    """First waypoint of the shortest collision-free path to the goal (see module doc)."""

    def __init__(self, clearance_m: float = 0.15, switch_m: float = 0.5,
                 hysteresis_m: float = 0.3) -> None:
        self.clearance_m, self.switch_m, self.hysteresis_m = clearance_m, switch_m, hysteresis_m
        self._key: bytes | None = None
        self._prev: np.ndarray | None = None
        # h_l(goal) for the goal-visibility test, kept while the face arrays (FaceCache
        # returns the same read-only object while the polygons do not change) and goal do
        self._goal_key: np.ndarray | None = None
        self._goal_b: np.ndarray | None = None
        self._goal_bytes = b""
        self._h_goal = np.zeros((0, 0))

    # --- graph (cached per polygon set and goal) ---------------------------------------
    def _build(self, A: np.ndarray, B: np.ndarray, counts: np.ndarray, goal: np.ndarray) -> None:
        Vc, ok = polygon_vertices(A, B, counts, self.clearance_m)
        V0, ok0 = polygon_vertices(A, B, counts, 0.0)
        big = np.where(ok0[..., None], V0, np.nan)
        self._box = np.concatenate([np.nanmin(big, axis=1), np.nanmax(big, axis=1)], axis=1)
        V = np.vstack([Vc[ok], goal[None]])
        hb = (np.einsum("pfk,nk->npf", A, V) + B[None]).max(axis=2)         # (N, P)
        keep = (hb >= -_TOL).all(axis=1)
        keep[-1] = True                                                     # the goal
        V = V[keep]
        N = len(V)
        i, j = np.triu_indices(N, 1)
        W = np.zeros((N, N))
        free = ~self._blocked(V[i], V[j], A, B)
        W[i[free], j[free]] = np.hypot(*(V[i[free]] - V[j[free]]).T) + 1e-12
        D, pred = dijkstra(W, directed=False, indices=N - 1, return_predecessors=True)
        self._V, self._D, self._nxt = V, D, pred                            # pred: next hop to goal

    def _blocked(self, p: np.ndarray, q: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """(E,) bool: the segment meets some polygon interior (bounding boxes first)."""
        lo, hi = np.minimum(p, q), np.maximum(p, q)
        box = self._box
        cand = ((lo[:, None, 0] <= box[None, :, 2]) & (hi[:, None, 0] >= box[None, :, 0]) &
                (lo[:, None, 1] <= box[None, :, 3]) & (hi[:, None, 1] >= box[None, :, 1]))
        e, k = np.nonzero(cand)
        out = np.zeros(len(p), dtype=bool)
        if len(e):
            hit = crosses_interior(p[e], q[e], A[k], B[k])
            out[e[hit]] = True
        return out

    @staticmethod
    def _visible(V: np.ndarray, s0: np.ndarray, A: np.ndarray, num: np.ndarray,
                 den: np.ndarray | None = None) -> np.ndarray:
        """(N,) bool: the segment s0 -> V[n] stays out of every polygon shrunk by the margin
        (Cyrus-Beck on num + t den < 0, t in [0, 1], num = h_l(s0) - margin + tol,
        den = a_l . (V[n] - s0), computed here unless given)."""
        if den is None:
            den = np.einsum("pfk,nk->npf", A, V - s0)                         # (N, P, F)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = -num / den
        t_lo = np.maximum(np.where(den < 0.0, ratio, -np.inf).max(axis=2), 0.0)
        t_hi = np.minimum(np.where(den > 0.0, ratio, np.inf).min(axis=2), 1.0)
        par = ((den == 0.0) & (num >= 0.0)).any(axis=2)
        return ~((t_lo < t_hi) & ~par).any(axis=1)

    # --- per step -------------------------------------------------------------------------
    def reference(self, s0: np.ndarray, goal: np.ndarray, A: np.ndarray, B: np.ndarray,
                  counts: np.ndarray, h0: np.ndarray,
                  hbar0: np.ndarray | None = None) -> tuple[np.ndarray, bool]:
        """(reference position, detour?) for the ego at ``s0``. ``A``, ``B``, ``counts``: the
        ego-inflated half-planes (padded) and face counts; ``h0``: h_l(s0) (P, F); ``hbar0``:
        its row maxima hbar(s0) if the caller has them.

        The ego's own segments must keep ``clearance_m / 2`` from every inflated polygon (no
        grazing at hbar ~ 0 where the DCBF only lets the car creep), or the ego's current
        hbar if it is already closer (inside a margin it is not blocked by that layer)."""
        if hbar0 is None:
            hbar0 = h0.max(axis=1)
        margin = np.minimum(hbar0, 0.5 * self.clearance_m)                    # (P,)
        goal_bytes = goal.tobytes()
        if self._goal_key is not A or self._goal_b is not B or A.flags.writeable \
                or B.flags.writeable or goal_bytes != self._goal_bytes:
            self._goal_key, self._goal_b, self._goal_bytes = A, B, goal_bytes
            self._h_goal = A @ goal + B                                       # h_l(goal)
        # both ends outside one face of every polygon: the segment is (exactly) clear
        mg = margin[:, None]
        if (np.minimum(h0, self._h_goal) >= mg).any(axis=1).all():
            self._prev = None
            return goal, False
        num = (h0 - mg)[None] + _TOL                                         # (1, P, F)
        # a_l . (goal - s0) = h_l(goal) - h_l(s0): no product per step
        if self._visible(goal[None], s0, A, num, (self._h_goal - h0)[None])[0]:  # the goal first
            self._prev = None
            return goal, False
        key = A.tobytes() + B.tobytes() + goal.tobytes()        # graph only when blocked
        if key != self._key:
            self._key = key
            self._build(A, B, counts, goal)
        V, D = self._V, self._D
        free = self._visible(V, s0, A, num)
        cost = np.where(free, np.hypot(*(V - s0).T) + D, np.inf)
        j = int(np.argmin(cost))
        if not np.isfinite(cost[j]):
            self._prev = None
            return goal, False                                 # no path: goal, DCBF keeps safety
        if self._prev is not None:
            d_prev = np.hypot(*(V - self._prev).T)
            jp = int(np.argmin(d_prev))
            if d_prev[jp] < 0.3 and cost[jp] <= cost[j] + self.hysteresis_m:
                j = jp
        if np.hypot(*(V[j] - s0)) < self.switch_m and self._nxt[j] >= 0:
            j = int(self._nxt[j])
        self._prev = V[j].copy()
        return V[j].copy(), j != len(V) - 1
