"""Per-frame face bookkeeping of the MPC-DCBF (paper eq. 4-5): the inflated half-planes of
the unsafe polygons (cached while FDII sends the same polygons), the active face per polygon
and step, and the exact check of the applied step against the DCBF of eq. 5.

Notation as in :mod:`services.control.polygons`: h_l(s) = a_l . s + b_l (<= 0 inside),
hbar = max_l h_l, the DCBF of eq. 5 on the applied step hbar(x[1]) >= (1 - gamma) hbar(x[0]).

:func:`select_faces` and :func:`step_shortfall` are the reference implementations: the
controller evaluates the same choice and check symbolically inside its one CasADi call
(:func:`services.control.qp.select_sym`, :func:`services.control.qp.shortfall_sym`;
tests/control/test_symbolic_faces.py compares them on random geometry).
:func:`step_shortfall` and :func:`largest_safe_scale` still run here on the bicycle's rare
shortened-step path.
"""

from __future__ import annotations

import numpy as np

from . import polygons as poly


class FaceCache:
    """Inflated half-planes (A (n, F, 2), B (n, F), counts (n,)) of this frame's polygons,
    and each row's worst-case speed c (n,) in m/s (0: static; see ``MpcConfig.obstacle_speed_mps``).

    FDII publishes a new polygon list every LiDAR frame (10 Hz) while the controller steps
    every 30 ms: the contents (bytes and shapes) are compared with the previous call and the
    arrays are rebuilt only when they differ. ``version`` increases on every rebuild, so
    downstream caches (the visibility graph) can key on it. More than ``max_polygons``
    polygons: if none beyond the first P (the caller's order, nearest first) can be reached
    within the horizon (``reach``: per polygon the hbar(s0) from which no step of the horizon
    can be constrained, see ``SafeController._reachable``), the first P are kept (dropping the
    rest changes no constraint of the QP); otherwise the unreachable ones are dropped and, if
    still more than P remain, the nearest P-1 are kept and the rest merged into their convex
    hull (a superset, moving at the largest speed of the polygons merged; static and moving
    polygons merged apart, into two hulls, when both are left over). Without ``reach``
    every polygon counts as reachable. The choice depends on the ego position; it is made per
    call and the arrays are kept while it is the same.
    """

    def __init__(self, max_polygons: int, max_faces: int, ego_radius_m: float) -> None:
        self.P, self.F, self.r = max_polygons, max_faces, float(ego_radius_m)
        self._key: bytes | None = None
        self._planes: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._out: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._sel_key: bytes | None = None
        self.version = 0

    def __call__(self, polygons, s0: np.ndarray, speeds=None, reach=None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        polys = [np.asarray(v, dtype=float) for v in polygons]
        c_in = np.zeros(len(polys)) if speeds is None else np.asarray(speeds, dtype=float).reshape(-1)
        if c_in.shape != (len(polys),) or not (np.isfinite(c_in).all() and (c_in >= 0.0).all()):
            raise ValueError(f"speeds must hold one finite value >= 0 per polygon ({len(polys)}), "
                             f"got shape {c_in.shape}")
        parts = [str([v.shape for v in polys]).encode()] + [v.tobytes() for v in polys]
        key = b"".join(parts) + c_in.tobytes()
        if key == self._key and len(polys) <= self.P:
            return self._out
        planes = []
        cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        for v, k in zip(polys, parts[1:]):
            k = k + str(v.shape).encode()
            ab = self._planes.get(k)
            if ab is None:
                a, b = poly.half_planes(v, self.F)
                ab = (a, poly.inflate(b, self.r))
            cache[k] = ab
            planes.append(ab)
        self._planes = cache
        c = c_in
        if len(planes) > self.P:
            hb = np.array([float(poly.hbar(a, b, s0)) for a, b in planes])
            far = np.zeros(len(planes), bool) if reach is None else \
                hb >= np.broadcast_to(np.asarray(reach, dtype=float), hb.shape)
            if far[self.P:].all():
                # what lies beyond the first P (the caller's order, nearest first) cannot
                # constrain any step of the horizon: keep the first P, drop the rest (exact)
                sel, merged = np.arange(self.P), []
            else:
                order = np.argsort(np.where(far, np.inf, hb), kind="stable")
                n_near = int((~far).sum())
                if n_near <= self.P:
                    sel, merged = np.sort(order[:self.P]), []
                else:                           # too many reachable: superset of the farthest
                    # static (c = 0: walls, hard rows) and moving content are merged apart, so
                    # a wall never shares a hull with a polygon whose rows the slack relaxes
                    # (review of the merge); two slots when both kinds are left over
                    k = self.P - 1
                    rest = order[k:n_near]
                    if self.P >= 2 and (c_in[rest] > 0).any() and (c_in[rest] == 0).any():
                        k = self.P - 2
                        rest = order[k:n_near]
                    groups = [g for g in (rest[c_in[rest] == 0], rest[c_in[rest] > 0]) if g.size] \
                        if self.P >= 2 else [rest]
                    sel, merged = np.sort(order[:k]), []
                    for g in groups:
                        a, b = poly.half_planes(poly.convex_hull(np.vstack([polys[i] for i in g])), self.F)
                        merged.append(((a, poly.inflate(b, self.r)), float(c_in[g].max())))
            sel_key = key + sel.tobytes() + (b"m%d" % len(merged) if merged else b"")
            if sel_key == self._sel_key:
                return self._out
            self._sel_key = sel_key
            planes = [planes[i] for i in sel] + [m[0] for m in merged]
            c = np.append(c_in[sel], [m[1] for m in merged])
        else:
            self._sel_key = None
        A, B = np.empty((len(planes), self.F, 2)), np.empty((len(planes), self.F))
        counts = np.array([len(b) for _, b in planes], dtype=int)
        for k, (a, b) in enumerate(planes):
            n = len(b)
            A[k, :n], B[k, :n] = a, b
            A[k, n:], B[k, n:] = a[0], b[0]      # repeat a face: harmless padding
        if not (np.isfinite(A).all() and np.isfinite(B).all()):
            # finite but huge vertices (e.g. 1e308) overflow into NaN normals: a polygon the
            # controller cannot bound is bad input (the caller brakes), never a silent skip
            raise ValueError("unsafe polygon half-planes are not finite (vertex overflow)")
        c = np.array(c, dtype=float)
        for arr in (A, B, counts, c):
            arr.setflags(write=False)
        self._key, self._out = key, (A, B, counts, c)
        self.version += 1
        return self._out


def select_faces(A, B, h0, s_bar) -> tuple[np.ndarray, np.ndarray]:
    """Face l_t per polygon and step: the face that best separates the predicted segment
    [xbar[t], xbar[t+1]] from the polygon, max_l min(h_l(xbar[t]), h_l(xbar[t+1]));
    at t = 0 only faces with h_l(x[0]) >= min(hbar(x[0]), 0) qualify (segment safety of
    the applied step: outside, the segment stays in h_l >= 0; inside the inflated margin
    only the face attaining hbar qualifies, and the segment stays in h_l >= hbar(x[0])
    >= -ego_radius, outside the raw polygon) and among them the largest h_l(xbar[1]) wins."""
    h = np.einsum("pfk,tk->ptf", A, s_bar) + B[:, None, :]   # (n, T+1, F)
    h[:, 0, :] = h0
    score = np.minimum(h[:, :-1, :], h[:, 1:, :])
    floor = np.minimum(h0.max(axis=1), 0.0)[:, None]
    score[:, 0, :] = np.where(h0 >= floor, h[:, 1, :], -np.inf)
    l_sel = score.argmax(axis=2)                              # (n, T)
    rows = np.arange(l_sel.shape[0])[:, None]
    return A[rows, l_sel], B[rows, l_sel]


def step_shortfall(A, B, h0, hbar0, s1, g1: float, grow=None) -> float:
    """How far (m) the applied step x[0] -> x[1] misses eq. 5 with segment safety, <= 0 if met.

    Per polygon the step needs a face l with h_l(x[0]) >= min(hbar(x[0]), 0) and
    h_l(x[1]) - g >= (1 - gamma) hbar(x[0]). That implies the paper's DCBF hbar(x[1]) >=
    (1 - gamma) hbar(x[0]) and, the segment being straight, keeps it in the half-plane
    h_l >= min(h_l(x[0]), h_l(x[1])) (outside the polygon when hbar(x[0]) >= 0).

    ``grow`` (n,): how far each polygon's faces move out during the step (g = c dt for a
    polygon whose content moves at up to c m/s; default 0, static). Its barrier at x[1] is
    h_l(x[1]) - g, and the segment stays in h_l - g tau / dt >= min(h_l(x[0]), h_l(x[1]) - g)
    at every time tau of the step (both sides are affine in tau)."""
    ok = h0 >= np.minimum(hbar0, 0.0)[:, None]
    best = np.where(ok, A @ s1 + B, -np.inf).max(axis=1)
    if grow is not None:
        best = best - np.asarray(grow, dtype=float)
    return float((g1 * hbar0 - best).max())


def largest_safe_scale(A, B, h0, hbar0, ds: np.ndarray, g1: float, grow=None) -> float:
    """Largest s in [0, 1] such that the straight step s0 -> s0 + s ds meets
    :func:`step_shortfall` <= 0 (exact, closed form: h_l is affine along the step); -1 if no
    s qualifies. The kinematic bicycle's Euler step (eq. 3) moves the point by dt v along
    the direction phi + psi, so scaling v by s scales its displacement ds by s. ``grow``
    as in :func:`step_shortfall`."""
    ok = h0 >= np.minimum(hbar0, 0.0)[:, None]
    w = A @ ds                                                 # dh_l / ds  (n, F)
    g = np.zeros(len(h0)) if grow is None else np.asarray(grow, dtype=float)
    need = (g1 * hbar0 + g)[:, None] - h0                      # h0 + s w - g >= g1 hbar0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        cand = np.where(ok & (w != 0.0), need / w, np.nan).ravel()
    cand = np.concatenate([[0.0, 1.0], cand[(cand >= 0.0) & (cand <= 1.0)]])
    margin = h0[None] + cand[:, None, None] * w[None] - (g1 * hbar0 + g)[None, :, None]
    feas = np.where(ok[None], margin >= -1e-12, False).any(axis=2).all(axis=1)
    return float(cand[feas].max()) if feas.any() else -1.0
