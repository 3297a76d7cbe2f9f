"""Unsafe region (paper Theorem 1): (cup_k U_Ak) cap (cup_m U_jm), restricted to I_j, as half-planes.

For each victim area a (a box U_Ak or a residual cluster U^u_A) and each neighbour j with a
view of some of a, a is replaced by the exact convex pieces a cap U_jm (``verified``) plus
everything of a where j's rays gave no evidence (``unverified``): a \\ I_j, a cap blind_j,
and the cells of a inside I_j that are neither in j's free space nor in one of j's areas
(occluded for j, e.g. behind a wall). With several such neighbours the pieces are united
(sound if any one is honest). Without one, or when the verdict is UNVERIFIED / DISAGREE, a
stays whole. A NEO box thus
vanishes exactly because a cap U_jm is empty where j saw free space.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import accumulate

import numpy as np
from scipy import ndimage

from proto.fdii import UnsafePolygon
from services.fdii._region_fast import clip_many, hbar_gemm, hbar_rows, inside_any_blocks
from services.fdii.neighbour import NeighbourData, area_bounds
from services.fdii.visibility import FreeSpace, column_of, in_free_space, margin_for
from services.perception.geometry import (EMPTY, bbox_overlap, clip_by_halfplanes, clip_convex, convex_hull,
                                          convex_hull_many, convex_hulls, halfplanes, hbar, halfplanes_many, inflate,
                                          inflate_many, points_in_convex, polygon_area, regular_polygon,
                                          sample_polygon, subtract_convex)
from services.perception.occupied_area import Area


@dataclass(frozen=True, eq=False)
class Piece:
    """One convex piece of the unsafe region and why it is unsafe (UnsafePolygon.SOURCES)."""

    polygon_m: np.ndarray
    source: str


@dataclass(frozen=True)
class _Pending:
    """A clip of a ClipBatch not run yet (its job number)."""

    job: int


class ClipBatch:
    """The exact clips of a frame's unsafe region (a cap U_jm, a cap unseen hull), collected
    while the pieces are planned and then run together (_region_fast.clip_many: the same
    polygons as one clip_by_halfplanes each). ``immediate``: each clip runs when it is added
    (the reference, area by area)."""

    def __init__(self, immediate: bool = False) -> None:  # noqa: D107
        self.immediate = immediate
        self._jobs: list[tuple] = []
        self._out: list[np.ndarray] = []

    def add(self, s: np.ndarray, a: np.ndarray, b: np.ndarray, h: np.ndarray | None = None
            ) -> np.ndarray | _Pending:
        """clip_by_halfplanes(s, a, b, h), now (immediate) or as a pending job."""
        if self.immediate:
            return clip_by_halfplanes(s, a, b, h)
        self._jobs.append((s, a, b, h))
        return _Pending(len(self._jobs) - 1)

    def run(self) -> None:
        self._out = clip_many(self._jobs)

    def polygon(self, q: np.ndarray | _Pending) -> np.ndarray:
        return self._out[q.job] if isinstance(q, _Pending) else q


def _inside_inscribed(p: np.ndarray, poly: np.ndarray) -> bool:
    """Every vertex of p lies in the disc about poly's centroid c of radius r_in - 1 um,
    r_in = -max_l h_l(c) (the disc inscribed in convex poly). Then h_l(v) <= |v - c| + h_l(c)
    < -1 um for every edge l and vertex v (a_l unit), far below subtract_convex's -1e-9 m
    no-cut bound (and any rounding of these sums): no edge of poly cuts p, p \\ poly is empty."""
    if p.shape[0] < 3:
        return False
    c, r_in, _ = _view_disc(poly)
    return float(np.hypot(p[:, 0] - c[0], p[:, 1] - c[1]).max()) < r_in - 1e-6


def _kept(q: np.ndarray | _Pending) -> bool:
    """A clip result that may be a piece (>= 3 vertices; a pending clip is judged when run)."""
    return isinstance(q, _Pending) or q.shape[0] >= 3


def view_polygons(nb: NeighbourData, sides: int, k_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """(I_j, blind_j): I_j inscribed in the evidence disc shrunk by the visibility margin, and
    j's blind disc (under its steepest beam) grown by it, circumscribed."""
    c = nb.sensor_xyz[:2]
    view = float(nb.free.view_m - margin_for(nb.sensor, np.array(nb.free.view_m), k_sigma))
    near = float(nb.free.near_m + margin_for(nb.sensor, np.array(nb.free.near_m), k_sigma))
    return regular_polygon(c, max(view, 1e-3), sides), regular_polygon(c, max(near, 1e-3), sides, outer=True)


def _seen(s: np.ndarray, nb: NeighbourData, k_sigma: float, block_ends: list[int] | None = None) -> np.ndarray:
    """Which samples j's rays give evidence about: in j's free space or in one of U_j.

    ``block_ends``: s is stored in blocks with y non-decreasing in each (cells of the
    victim areas, row by row; default: one block sorted by y), so the test against U_j
    takes inside_any_blocks (the same points as scan_match.inside_any)."""
    cols = column_of(nb.free, s)
    if np.array_equal(nb.free.sensor_xyz[:2], nb.sensor_xyz[:2]):
        d = cols[2]  # the same hypot of the same differences
    else:
        d = np.hypot(s[:, 0] - nb.sensor_xyz[0], s[:, 1] - nb.sensor_xyz[1])
    ok = in_free_space(nb.free, s, margin_for(nb.sensor, d, k_sigma), cols)
    rest = ~ok
    if rest.any():
        if block_ends is None:
            order = np.argsort(s[:, 1], kind="stable")
            return _seen(s[order], nb, k_sigma, [s.shape[0]])[np.argsort(order, kind="stable")]
        # between two columns a sample may be up to one column gap off j's sampled rays
        ends = np.concatenate(([0], np.cumsum(rest)))[np.asarray(block_ends, dtype=np.int64)].tolist()
        ok[rest] = inside_any_blocks(s[rest], ends, nb.areas,
                                     d[rest] * nb.sensor.azimuth_step_rad + nb.sensor.noise_bound_m, nb.bounds)
    return ok


@dataclass(frozen=True, eq=False)
class AreaCells:
    """The square cells (side ``step``) touching a victim area a: centres, grid shape, flat index."""

    centres_m: np.ndarray
    flat: np.ndarray
    nx: int
    ny: int
    step: float


def _row_candidates(poly: np.ndarray, lo: np.ndarray, step: float, nx: int, ny: int, tol_m: float,
                    planes: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Flat indices of grid cells whose centre may lie within ``tol_m`` of convex ``poly`` (a superset).

    Each row's x-interval comes from the half-planes (O(rows x edges), not O(cells x edges));
    ``planes``: poly's (a_l, b_l) if known.
    """
    a, b = halfplanes(poly) if planes is None else planes
    y = lo[1] + (np.arange(ny) + 0.5) * step
    rhs = tol_m + 1e-6 - b[None, :] - y[:, None] * a[None, :, 1]
    ax = a[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = rhs / ax[None, :]
    pos, neg = ax > 1e-9, ax < -1e-9
    x_hi = np.where(pos[None, :], bound, np.inf).min(axis=1) + 1e-6
    x_lo = np.where(neg[None, :], bound, -np.inf).max(axis=1) - 1e-6
    flat_rhs = np.where((~pos & ~neg)[None, :], rhs + np.abs(ax)[None, :] * 1e4, 0.0)
    ok = (flat_rhs >= 0).all(axis=1) & (x_hi >= x_lo)
    i_lo = np.clip(np.ceil((x_lo - lo[0]) / step - 0.5), 0, nx).astype(np.int64)
    i_hi = np.clip(np.floor((x_hi - lo[0]) / step - 0.5), -1, nx - 1).astype(np.int64)
    n = np.where(ok, np.maximum(i_hi - i_lo + 1, 0), 0)
    if n.sum() == 0:
        return np.zeros(0, np.int64)
    rows = np.repeat(np.arange(ny), n)
    start = np.repeat(i_lo - np.concatenate([[0], np.cumsum(n)[:-1]]), n)
    return rows * nx + start + np.arange(rows.size)


def area_cells(area: Area, spacing_m: float, max_cells: int = 900) -> AreaCells:
    """Cells covering a: side max(spacing, sqrt(|a| / max_cells)), kept if the centre lies within
    half a cell diagonal of a (the same cells for every neighbour)."""
    p = area.polygon_m
    area_m2 = polygon_area(p)
    step = max(spacing_m, float(np.sqrt(area_m2 / max_cells))) if area_m2 > 0 else spacing_m
    lo, hi = p.min(axis=0) - 0.5 * step, p.max(axis=0) + 0.5 * step
    nx, ny = max(1, int(np.ceil((hi[0] - lo[0]) / step))), max(1, int(np.ceil((hi[1] - lo[1]) / step)))
    planes = (area.a_l, area.b_l)  # halfplanes(p), kept with the area
    flat = _row_candidates(p, lo, step, nx, ny, 0.7072 * step, planes)
    c = np.column_stack([lo[0] + (flat % nx + 0.5) * step, lo[1] + (flat // nx + 0.5) * step])
    touch = hbar_rows(c, *planes) <= 0.7072 * step
    return AreaCells(c[touch], flat[touch], nx, ny, step)


def area_cells_many(areas: list[Area], spacing_m: float, max_cells: int = 900) -> list[AreaCells]:
    """[area_cells(a, spacing_m, max_cells) for a in areas]: the same cells.

    Each area's grid (step, lo, nx, ny) is set up as in area_cells; then _row_candidates of
    all areas runs as one pass over all their rows (the half-planes padded to the most edges
    by repeating an area's first one: the same minima, maxima and all()), the same float
    operations element by element; the centres likewise. The touch test hbar <= 0.7072 step
    holds for the cells _sure_touch finds (no hbar needed: it cannot fail there); the other
    candidates get the same hbar on the area's half-planes (the same gemm rows)."""
    out: list[AreaCells | None] = [None] * len(areas)
    grid = []
    for i, area in enumerate(areas):
        p = area.polygon_m
        if area.a_l.shape[0] == 0:
            out[i] = area_cells(area, spacing_m, max_cells)
            continue
        area_m2 = polygon_area(p)
        step = max(spacing_m, float(np.sqrt(area_m2 / max_cells))) if area_m2 > 0 else spacing_m
        lo, hi = p.min(axis=0) - 0.5 * step, p.max(axis=0) + 0.5 * step
        nx, ny = max(1, int(np.ceil((hi[0] - lo[0]) / step))), max(1, int(np.ceil((hi[1] - lo[1]) / step)))
        grid.append((i, step, float(lo[0]), float(lo[1]), nx, ny))
    if not grid:
        return out  # type: ignore[return-value]
    idx = [g[0] for g in grid]
    step, lo_x, lo_y = (np.array([g[k] for g in grid]) for k in (1, 2, 3))
    nx, ny = (np.array([g[k] for g in grid], dtype=np.int64) for k in (4, 5))
    m_max = max(areas[i].a_l.shape[0] for i in idx)
    a_pad = np.empty((len(idx), m_max, 2))
    b_pad = np.empty((len(idx), m_max))
    for j, i in enumerate(idx):
        a, b = areas[i].a_l, areas[i].b_l
        a_pad[j], b_pad[j] = a[0], b[0]
        a_pad[j, :a.shape[0]], b_pad[j, :b.shape[0]] = a, b
    # _row_candidates(p, lo, step, nx, ny, 0.7072 step, planes) of every area, row by row
    g = np.repeat(np.arange(len(idx)), ny)
    r = np.arange(g.size) - np.repeat(np.cumsum(ny) - ny, ny)
    y = lo_y[g] + (r + 0.5) * step[g]
    tol = 0.7072 * step
    rhs = (tol + 1e-6)[g][:, None] - b_pad[g] - y[:, None] * a_pad[g, :, 1]
    ax = a_pad[g, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = rhs / ax
    pos, neg = ax > 1e-9, ax < -1e-9
    x_hi = np.where(pos, bound, np.inf).min(axis=1) + 1e-6
    x_lo = np.where(neg, bound, -np.inf).max(axis=1) - 1e-6
    flat_rhs = np.where(~pos & ~neg, rhs + np.abs(ax) * 1e4, 0.0)
    ok = (flat_rhs >= 0).all(axis=1) & (x_hi >= x_lo)
    i_lo = np.clip(np.ceil((x_lo - lo_x[g]) / step[g] - 0.5), 0, nx[g]).astype(np.int64)
    i_hi = np.clip(np.floor((x_hi - lo_x[g]) / step[g] - 0.5), -1, nx[g] - 1).astype(np.int64)
    n = np.where(ok, np.maximum(i_hi - i_lo + 1, 0), 0)
    cg = np.repeat(g, n)  # area of each candidate cell
    flat = np.repeat(r * nx[g] + i_lo - np.concatenate(([0], np.cumsum(n)[:-1])), n) + np.arange(cg.size)
    c = np.column_stack([lo_x[cg] + (flat % nx[cg] + 0.5) * step[cg], lo_y[cg] + (flat // nx[cg] + 0.5) * step[cg]])
    sure = _sure_touch(c[:, 0], np.repeat(np.arange(g.size), n), (tol - 1e-6)[g], y, a_pad[g], b_pad[g],
                       np.maximum(np.abs(lo_x), np.abs(lo_x + nx * step))[g])
    ends = np.searchsorted(cg, np.arange(len(idx) + 1))
    for j, i in enumerate(idx):
        cj, fj = c[ends[j]:ends[j + 1]], flat[ends[j]:ends[j + 1]]
        if cj.shape[0] < 2:  # one row: its hbar as area_cells computes it (one gemv)
            touch = hbar_rows(cj, areas[i].a_l, areas[i].b_l) <= tol[j] if cj.shape[0] else np.zeros(0, dtype=bool)
        else:
            touch = sure[ends[j]:ends[j + 1]].copy()
            amb = np.flatnonzero(~touch)
            if amb.size:
                touch[amb] = hbar_gemm(cj[amb], areas[i].a_l, areas[i].b_l) <= tol[j]
        out[i] = AreaCells(cj[touch], fj[touch], int(nx[j]), int(ny[j]), float(step[j]))
    return out  # type: ignore[return-value]


def _sure_touch(x: np.ndarray, row: np.ndarray, t_in: np.ndarray, y: np.ndarray, a: np.ndarray, b: np.ndarray,
                x_abs: np.ndarray) -> np.ndarray:
    """Cells (centre x, grid row ``row``) whose centre provably has hbar <= t_in + 1e-12 m: per row
    (y, tolerance t_in, half-planes a, b, |x| bound x_abs) the x-interval where every
    h_l = a0 x + a1 y + b <= t_in, as _row_candidates bounds it (a0 x <= t_in - b - a1 y) with
    no slack outward; an edge with |a0| <= 1e-9 must hold for every |x| <= x_abs. The bounds'
    rounding (~1e-13 m at these coordinates) is far below the 1 um that t_in = tol - 1 um
    leaves, so these cells pass area_cells' test hbar <= tol, whatever its rounding."""
    rhs = t_in[:, None] - b - y[:, None] * a[:, :, 1]
    ax = a[:, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = rhs / ax
    pos, neg = ax > 1e-9, ax < -1e-9
    x_hi = np.where(pos, bound, np.inf).min(axis=1)
    x_lo = np.where(neg, bound, -np.inf).max(axis=1)
    ok = (np.where(~pos & ~neg, rhs - np.abs(ax) * x_abs[:, None], 0.0) >= 0).all(axis=1)
    return ok[row] & (x <= x_hi[row]) & (x >= x_lo[row])


def _in_disc_polygon(c: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """points_in_convex(c, poly) with a disc shortcut: points within the inradius about the centroid
    are inside, points beyond the circumradius outside; only the annulus is tested edge by edge."""
    centre, r_in, r_out = _view_disc(poly)
    a, b = _view_halfplanes(poly)
    d = np.hypot(c[:, 0] - centre[0], c[:, 1] - centre[1])
    out = d <= r_in - 1e-9
    amb = np.nonzero(~out & (d <= r_out + 1e-9))[0]
    if amb.size:
        out[amb] = hbar_rows(c[amb], a, b) <= 0.0  # points_in_convex(c[amb], poly)
    return out


def cell_evidence(cells: list[AreaCells], nb: NeighbourData, i_j: np.ndarray, blind_j: np.ndarray,
                  k_sigma: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """(judged, seen) per cell set: centre in I_j and outside blind_j; and seen by j (_seen).

    Every test is per cell centre, so the cells of all victim areas are judged in one pass
    per neighbour (the same values as area by area); the cells' concatenation and each
    set's bounding box are built once for all neighbours (_cell_blocks).
    """
    if not cells:
        return []
    c, bounds, b_lo, b_hi = _cell_blocks(cells)
    judged = _in_disc_blocks(c, bounds, b_lo, b_hi, i_j) & ~_in_disc_blocks(c, bounds, b_lo, b_hi, blind_j)
    seen = np.zeros(c.shape[0], dtype=bool)
    if judged.any():
        # each area's cells row by row: y non-decreasing within each block
        ends = np.concatenate(([0], np.cumsum(judged)))[bounds[1:]]
        seen[judged] = _seen(c[judged], nb, k_sigma, ends.tolist())
    return [(judged[lo:hi], seen[lo:hi]) for lo, hi in zip(bounds[:-1], bounds[1:])]


#: The last cell sets' concatenation (cell_evidence runs once per neighbour on the same sets).
_CELL_BLOCKS: list[tuple[list[AreaCells], tuple]] = []


def _cell_blocks(cells: list[AreaCells]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(all centres, set boundaries, each set's bounding box lo / hi) of a list of cell sets."""
    for held, blocks in _CELL_BLOCKS:
        if len(held) == len(cells) and all(x is y for x, y in zip(held, cells)):
            return blocks
    c = np.concatenate([cl.centres_m for cl in cells])
    bounds = np.cumsum([0] + [cl.centres_m.shape[0] for cl in cells])
    full = np.flatnonzero(bounds[1:] > bounds[:-1])
    b_lo = np.full((len(cells), 2), np.inf)
    b_hi = np.full((len(cells), 2), -np.inf)
    if full.size:
        b_lo[full] = np.minimum.reduceat(c, bounds[full], axis=0)
        b_hi[full] = np.maximum.reduceat(c, bounds[full], axis=0)
    blocks = (c, bounds, b_lo, b_hi)
    _CELL_BLOCKS[:] = [(list(cells), blocks)]
    return blocks


def _in_disc_blocks(c: np.ndarray, bounds: np.ndarray, b_lo: np.ndarray, b_hi: np.ndarray, poly: np.ndarray
                    ) -> np.ndarray:
    """_in_disc_polygon(c, poly) for cells stored in sets with bounding boxes [b_lo, b_hi].

    A set whose box lies within r_in - 1 um of the centroid has every centre at d <= r_in - 1e-9
    (inside), one whose box lies beyond r_out + 1 um every centre at d > r_out + 1e-9 (outside):
    neither has a centre in the annulus, so only the other sets are tested centre by centre
    (the same annulus points, hence the same hbar rows)."""
    centre, r_in, r_out = _view_disc(poly)
    far = np.maximum(np.abs(b_lo - centre), np.abs(b_hi - centre))
    gap = np.maximum(np.maximum(b_lo - centre, centre - b_hi), 0.0)
    inside = np.hypot(far[:, 0], far[:, 1]) < r_in - 1e-6
    outside = np.hypot(gap[:, 0], gap[:, 1]) > r_out + 1e-6
    if inside.all():
        return np.ones(c.shape[0], dtype=bool)
    if outside.all():
        return np.zeros(c.shape[0], dtype=bool)
    sizes = np.diff(bounds)
    out = np.repeat(inside, sizes)
    test = ~(inside | outside)
    if test.any():
        # the centres of the tested sets, set by set (ascending: the sets lie one after another)
        idx = np.flatnonzero(np.repeat(test, sizes))
        out[idx] = _in_disc_polygon(c[idx], poly)
    return out


def unseen_pieces(area: Area, nb: NeighbourData, i_j: np.ndarray, blind_j: np.ndarray, spacing_m: float,
                  k_sigma: float, max_cells: int = 900, cells: AreaCells | None = None,
                  evidence: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[list[np.ndarray], bool]:
    """The parts of a inside I_j (outside j's blind disc) where j's rays gave no evidence.

    a is covered by square cells (side ``step``); a cell whose centre j did not see is
    unseen, and each 8-connected group of unseen cells becomes one convex piece: the hull of
    its cells' corners clipped to a. Returns (pieces, any_seen): ``any_seen`` is False when
    j saw no cell of a at all (j has no view of a). ``cells`` may be given (area_cells), and
    with them their ``evidence`` (cell_evidence).
    """
    p = area.polygon_m
    cl = cells if cells is not None else area_cells(area, spacing_m, max_cells)
    c = cl.centres_m
    if evidence is not None and cells is not None:
        judged, seen = evidence
    else:
        judged, seen = cell_evidence([cl], nb, i_j, blind_j, k_sigma)[0]
    unseen = judged & ~seen
    if not unseen.any():
        return [], bool(seen.any())
    grid = np.zeros(cl.ny * cl.nx, dtype=bool)
    grid[cl.flat[unseen]] = True
    labels, k = ndimage.label(grid.reshape(cl.ny, cl.nx), structure=np.ones((3, 3), dtype=int))
    flat = cl.flat[unseen]
    lab = labels.ravel()[flat]
    # the hull of a group of cells is the hull of the first and last cell of each of its rows
    order = np.lexsort((flat, lab))
    flat, lab = flat[order], lab[order]
    key = lab * cl.ny + flat // cl.nx
    first = np.concatenate([[True], key[1:] != key[:-1]])
    last = np.concatenate([key[1:] != key[:-1], [True]])
    end_lab = lab[first | last]
    ctr = c[unseen][order][first | last]
    half = 0.5 * cl.step
    corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    bounds = np.searchsorted(end_lab, np.arange(1, k + 2))
    out = []
    for i in range(k):
        cc = ctr[bounds[i]:bounds[i + 1]]
        hull = convex_hull((cc[:, None, :] + corners[None, :, :]).reshape(-1, 2))
        piece = clip_convex(p, hull)
        if piece.shape[0] >= 3:
            out.append(piece)
    return out, bool(seen.any())


def intersect_areas(a: Area, u: Area) -> np.ndarray:
    """Exact a cap U_jm: the smaller polygon (by bounding box) is clipped by the larger one's
    half-planes (already in the Area), so a small U_jm inside a large a needs no clip step."""
    pa, pu = a.polygon_m, u.polygon_m
    if not bbox_overlap(pa, pu):
        return EMPTY
    return _intersect_overlapping(a, u)


def _intersect_overlapping(a: Area, u: Area, ea: np.ndarray | None = None, eu: np.ndarray | None = None
                           ) -> np.ndarray:
    """intersect_areas for two areas whose bounding boxes overlap (``ea``/``eu``: their
    bounding-box extents, if known)."""
    pa, pu = a.polygon_m, u.polygon_m
    # separating edge (all of one polygon outside an edge of the other): empty, no clipping
    if ((pu @ a.a_l.T + a.b_l[None, :]).min(axis=0) >= 0).any() or \
            ((pa @ u.a_l.T + u.b_l[None, :]).min(axis=0) >= 0).any():
        return EMPTY
    ea = np.ptp(pa, axis=0) if ea is None else ea
    eu = np.ptp(pu, axis=0) if eu is None else eu
    if pa.shape[0] < 3 or pu.shape[0] < 3:
        return EMPTY
    if ea[0] * ea[1] <= eu[0] * eu[1]:
        return clip_by_halfplanes(pa, u.a_l, u.b_l)
    return clip_by_halfplanes(pu, a.a_l, a.b_l)


def pieces_for(area: Area, nb: NeighbourData, i_j: np.ndarray, blind_j: np.ndarray,
               batch: ClipBatch | None = None, box: tuple[np.ndarray, np.ndarray] | None = None) -> list[Piece]:
    """Theorem 1 for one victim area and one neighbour: a cap U_jm, plus a \\ I_j and a cap blind_j.

    Only the U_jm whose bounding box meets a's are intersected (one vectorised test); the
    separating-edge tests of all of them, and the h_l each clip starts from, come from two
    matrix products (a's vertices against every near U_jm's half-planes, every near U_jm's
    vertices against a's): the same values as _intersect_overlapping computes pair by pair.
    ``batch``: where the clips a cap U_jm go (pending pieces until it runs; default: now);
    ``box``: a's bounding box (lo, hi), if known."""
    p = area.polygon_m
    out: list[Piece] = []
    lo, hi = box if box is not None else (p.min(axis=0), p.max(axis=0))
    if nb.areas:
        a_lo, a_hi = nb.bounds
        near = np.nonzero((a_lo[:, 0] <= hi[0]) & (lo[0] <= a_hi[:, 0]) & (a_lo[:, 1] <= hi[1])
                          & (lo[1] <= a_hi[:, 1]))[0]
        if near.size:
            out += _verified_pieces(area, [nb.areas[i] for i in near.tolist()], hi - lo, (a_hi - a_lo)[near],
                                    batch)
    return out + _view_pieces(p, lo, hi, i_j, blind_j, batch)


def _view_pieces(p: np.ndarray, lo: np.ndarray, hi: np.ndarray, i_j: np.ndarray, blind_j: np.ndarray,
                 batch: ClipBatch | None = None) -> list[Piece]:
    """The unverified pieces of victim area p (bounding box lo, hi) for neighbour j: a \\ I_j
    (subtract_convex), then a cap blind_j (a pending clip if ``batch``)."""
    out: list[Piece] = []
    if not _inside_inscribed(p, i_j):  # else a \ I_j is empty: subtract_convex gives no piece
        out += [Piece(q, "unverified") for q in subtract_convex(p, i_j, _view_halfplanes(i_j))]
    if p.shape[0] >= 3 and blind_j.shape[0] >= 3 and _box_meets(lo, hi, blind_j):  # clip_convex(p, blind_j)
        nb_blind = (batch or ClipBatch(immediate=True)).add(p, *_view_halfplanes(blind_j))
        if _kept(nb_blind):
            out.append(Piece(nb_blind, "unverified"))
    return out


@dataclass(frozen=True, eq=False)
class AreaStack:
    """The areas U_j of several neighbours j one after another (neighbour by neighbour, each
    in its ``areas`` order): their bounding boxes (lo, hi) and extents hi - lo (the values
    NeighbourData.bounds gives), where each neighbour's start (``starts``, one more than
    neighbours), and which are too small for the batched a cap U_jm (< 3 vertices or < 2
    half-planes: _verified_pieces takes the pairwise path for them)."""

    areas: list[Area]
    lo: np.ndarray
    hi: np.ndarray
    ext: np.ndarray
    starts: list[int]
    n_vert: list[int]
    n_plane: list[int]
    tiny: np.ndarray


def area_stack(neighbours: list[NeighbourData]) -> AreaStack:
    """AreaStack of the neighbours' U_j (computed once per list of neighbours)."""
    for held, stack in _AREA_STACKS:
        if len(held) == len(neighbours) and all(x is y for x, y in zip(held, neighbours)):
            return stack
    areas = [u for nb in neighbours for u in nb.areas]
    starts = [0, *accumulate(len(nb.areas) for nb in neighbours)]
    bounds = [nb.bounds for nb in neighbours if nb.areas]
    lo = np.concatenate([b[0] for b in bounds]) if bounds else np.zeros((0, 2))
    hi = np.concatenate([b[1] for b in bounds]) if bounds else np.zeros((0, 2))
    n_vert = [u.polygon_m.shape[0] for u in areas]
    n_plane = [u.a_l.shape[0] for u in areas]
    tiny = (np.array(n_vert, dtype=np.int64) < 3) | (np.array(n_plane, dtype=np.int64) < 2)
    stack = AreaStack(areas, lo, hi, hi - lo, starts, n_vert, n_plane, tiny)
    _AREA_STACKS[:] = [(list(neighbours), stack)]
    return stack


#: The last AreaStack built, with the neighbours it holds (one per frame).
_AREA_STACKS: list[tuple[list[NeighbourData], AreaStack]] = []


def verified_pieces_many(a: Area, stack: AreaStack, which: list[int], box: tuple[np.ndarray, np.ndarray],
                         batch: ClipBatch | None = None) -> list[list[Piece]]:
    """[the verified pieces pieces_for gives for neighbour k (a cap U_km for the U_km whose
    bounding box meets a's)] for k in ``which`` (indices into the neighbours of ``stack``).

    One vectorised bounding-box test against every neighbour's U_j; then the neighbours with
    a tiny near U_km (or a tiny a) go through _verified_pieces one by one, and all others'
    separating-edge tests and the h_l each clip starts from come from two matrix products
    for all of them at once (the rows of a's h_l, the columns of each U_km's: the same
    values as the products _verified_pieces forms neighbour by neighbour)."""
    batch = ClipBatch(immediate=True) if batch is None else batch
    out: list[list[Piece]] = [[] for _ in which]
    pa = a.polygon_m
    if pa.shape[0] < 3 or not stack.areas or not which:
        return out
    lo, hi = box
    near = np.flatnonzero((stack.lo[:, 0] <= hi[0]) & (lo[0] <= stack.hi[:, 0]) & (stack.lo[:, 1] <= hi[1])
                          & (lo[1] <= stack.hi[:, 1]))
    if near.size == 0:
        return out
    cut = np.searchsorted(near, stack.starts).tolist()
    ea = hi - lo
    small_a = a.a_l.shape[0] < 2
    sel: list[np.ndarray] = []  # the near U of the batched neighbours, neighbour by neighbour
    owner: list[int] = []
    for w, k in enumerate(which):
        if cut[k + 1] == cut[k]:
            continue
        idx = near[cut[k]:cut[k + 1]]
        if small_a or stack.tiny[idx].any():  # tiny shapes: the pairwise path
            out[w] = _verified_pieces(a, [stack.areas[i] for i in idx.tolist()], ea, stack.ext[idx], batch)
            continue
        sel.append(idx)
        owner += [w] * idx.size
    if not sel:
        return out
    idx = np.concatenate(sel) if len(sel) > 1 else sel[0]
    ids = idx.tolist()
    us = [stack.areas[i] for i in ids]
    rs = [0, *accumulate(stack.n_vert[i] for i in ids)]
    cs = [0, *accumulate(stack.n_plane[i] for i in ids)]
    hu = np.concatenate([u.polygon_m for u in us]) @ a.a_l.T + a.b_l[None, :]  # U_km's vertices in a's h_l
    ha = pa @ np.concatenate([u.a_l for u in us]).T + np.concatenate([u.b_l for u in us])[None, :]
    sep_u = (np.minimum.reduceat(hu, rs[:-1], axis=0) >= 0).any(axis=1)
    sep_a = np.logical_or.reduceat(ha.min(axis=0) >= 0, cs[:-1])
    eus = stack.ext[idx]
    small = (ea[0] * ea[1] <= eus[:, 0] * eus[:, 1]).tolist()
    for k in np.flatnonzero(~(sep_u | sep_a)).tolist():
        u = us[k]
        if small[k]:
            q = batch.add(pa, u.a_l, u.b_l, ha[:, cs[k]:cs[k + 1]])
        else:
            q = batch.add(u.polygon_m, a.a_l, a.b_l, hu[rs[k]:rs[k + 1]])
        if _kept(q):
            out[owner[k]].append(Piece(q, "verified"))
    return out


def _verified_pieces(a: Area, us: list[Area], ea: np.ndarray, eus: np.ndarray, batch: ClipBatch | None = None
                     ) -> list[Piece]:
    """[a cap U_jm for the U_jm in ``us``] (non-empty ones), as _intersect_overlapping gives them.

    ``ea``/``eus``: the bounding-box extents of a and of each U_jm; ``batch``: where the
    clips go (default: run now)."""
    batch = ClipBatch(immediate=True) if batch is None else batch
    pa = a.polygon_m
    if pa.shape[0] < 3:
        return []
    nu = [u.polygon_m.shape[0] for u in us]
    mu = [u.a_l.shape[0] for u in us]
    if min(nu) < 3 or min(mu) < 2 or a.a_l.shape[0] < 2:  # tiny shapes: the pairwise path
        out = []
        for u, eu in zip(us, eus):
            q = _intersect_overlapping(a, u, ea, eu)
            if q.shape[0] >= 3:
                out.append(Piece(q, "verified"))
        return out
    rs = [0, *accumulate(nu)]  # Python ints: cheaper to slice with than numpy scalars
    cs = [0, *accumulate(mu)]
    hu = np.concatenate([u.polygon_m for u in us]) @ a.a_l.T + a.b_l[None, :]  # U_jm's vertices in a's h_l
    ha = pa @ np.concatenate([u.a_l for u in us]).T + np.concatenate([u.b_l for u in us])[None, :]
    sep_u = (np.minimum.reduceat(hu, rs[:-1], axis=0) >= 0).any(axis=1)
    sep_a = np.logical_or.reduceat(ha.min(axis=0) >= 0, cs[:-1])
    small_a = (ea[0] * ea[1] <= eus[:, 0] * eus[:, 1]).tolist()
    out = []
    for k in np.flatnonzero(~(sep_u | sep_a)).tolist():
        u = us[k]
        if small_a[k]:
            q = batch.add(pa, u.a_l, u.b_l, ha[:, cs[k]:cs[k + 1]])
        else:
            q = batch.add(u.polygon_m, a.a_l, a.b_l, hu[rs[k]:rs[k + 1]])
        if _kept(q):
            out.append(Piece(q, "verified"))
    return out


#: Half-planes of the view polygons I_j / blind_j by id (each entry holds its polygon, so the
#: id stays its own): the same arrays halfplanes() gives, computed once per polygon; and
#: their discs (centroid c, inradius r_in = -max_l h_l(c), circumradius), once each.
_VIEW_PLANES: dict[int, tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]] = {}
_VIEW_DISCS: dict[int, tuple[np.ndarray, tuple[np.ndarray, float, float]]] = {}


def _view_halfplanes(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    hit = _VIEW_PLANES.get(id(poly))
    if hit is not None and hit[0] is poly:
        return hit[1]
    if len(_VIEW_PLANES) > 256:
        _VIEW_PLANES.clear()
    planes = halfplanes(poly)
    _VIEW_PLANES[id(poly)] = (poly, planes)
    return planes


def _box_meets(lo: np.ndarray, hi: np.ndarray, poly: np.ndarray) -> bool:
    """bbox_overlap(p, poly) for p with bounding box (lo, hi) and a view polygon (its box once)."""
    (plx, ply), (phx, phy) = lo.tolist(), hi.tolist()
    (qlx, qly), (qhx, qhy) = _view_box(poly)
    return (plx <= qhx) and (qlx <= phx) and (ply <= qhy) and (qly <= phy)


_VIEW_BOXES: dict[int, tuple[np.ndarray, tuple[list, list]]] = {}


def _view_box(poly: np.ndarray) -> tuple[list, list]:
    """A view polygon's bounding box ([lo_x, lo_y], [hi_x, hi_y]) as Python floats."""
    hit = _VIEW_BOXES.get(id(poly))
    if hit is not None and hit[0] is poly:
        return hit[1]
    if len(_VIEW_BOXES) > 256:
        _VIEW_BOXES.clear()
    box = (poly.min(axis=0).tolist(), poly.max(axis=0).tolist())
    _VIEW_BOXES[id(poly)] = (poly, box)
    return box


def _view_disc(poly: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(centroid c, inradius -max_l h_l(c), circumradius max |v - c|) of a view polygon."""
    hit = _VIEW_DISCS.get(id(poly))
    if hit is not None and hit[0] is poly:
        return hit[1]
    if len(_VIEW_DISCS) > 256:
        _VIEW_DISCS.clear()
    centre = poly.mean(axis=0)
    a, b = _view_halfplanes(poly)
    disc = (centre, float(-(a @ centre + b).max()), float(np.hypot(*(poly - centre).T).max()))
    _VIEW_DISCS[id(poly)] = (poly, disc)
    return disc


def needs_cells(area: Area, verdict: str) -> bool:
    """region_for_area judges a's cells (a non-empty area whose verdict may shrink it)."""
    return not area.empty and verdict not in ("UNVERIFIED", "DISAGREE")


def region_for_area(area: Area, verdict: str, neighbours: list[NeighbourData], views: dict[str, tuple],
                    spacing_m: float, k_sigma: float, cells: AreaCells | None = None,
                    evidence: dict[str, tuple[np.ndarray, np.ndarray]] | None = None) -> tuple[list[Piece], float]:
    """Pieces replacing one victim area, and the overlap area |a cap U_j| [m^2] of the pieces kept.

    ``cells`` (area_cells of a) and ``evidence`` (cell_evidence of them per neighbour id) may
    be given when they were computed for several areas at once."""
    batch = ClipBatch(immediate=True)
    return _finish_region(_plan_region(area, verdict, neighbours, views, spacing_m, k_sigma, cells, evidence,
                                       batch), batch)


def regions_for_areas(subjects: list[tuple[Area, str, AreaCells | None, dict | None]],
                      neighbours: list[NeighbourData], views: dict[str, tuple], spacing_m: float, k_sigma: float
                      ) -> list[tuple[list[Piece], float]]:
    """[region_for_area(a, verdict, ..., cells, evidence) for (a, verdict, cells, evidence) in
    subjects]: the same pieces in the same order. Every exact clip of the frame (a cap U_jm
    of all areas and neighbours, a cap the hulls of unseen cells) is planned first and run in
    one batch (ClipBatch, _region_fast.clip_many)."""
    batch = ClipBatch()
    preps = [_prepare_region(a, v, neighbours, views, spacing_m, k_sigma, c, e) for a, v, c, e in subjects]
    todo = [i for i, pr in enumerate(preps) if not isinstance(pr, tuple)]
    # the unseen pieces of every area and neighbour in one pass (unseen_pieces_frame)
    unseen = unseen_pieces_frame([(subjects[i][0], preps[i].cells, preps[i].evidence) for i in todo], batch)
    plans: list = list(preps)
    for i, un in zip(todo, unseen):
        plans[i] = _assemble_region(subjects[i][0], un, neighbours, views, batch)
    batch.run()
    return [_finish_region(p, batch) for p in plans]


def _finish_region(plan: tuple[list[Piece], bool], batch: ClipBatch) -> tuple[list[Piece], float]:
    """(pieces with the batch's clips filled in and empty ones dropped, their verified area)."""
    pieces, final = plan
    if final:
        return pieces, 0.0
    # a piece already final is kept as it is (the same polygon and source); a pending one gets its clip
    out = [p if not isinstance(p.polygon_m, _Pending) else Piece(batch.polygon(p.polygon_m), p.source)
           for p in pieces]
    out = [p for p in out if p.polygon_m.shape[0] >= 3]
    return out, float(sum(polygon_area(p.polygon_m) for p in out if p.source == "verified"))


def _plan_region(area: Area, verdict: str, neighbours: list[NeighbourData], views: dict[str, tuple],
                 spacing_m: float, k_sigma: float, cells: AreaCells | None, evidence: dict | None,
                 batch: ClipBatch) -> tuple[list[Piece], bool]:
    """region_for_area's pieces, the clips sent to ``batch`` (pending pieces); and whether
    they are final (a whole or empty area: overlap 0)."""
    prep = _prepare_region(area, verdict, neighbours, views, spacing_m, k_sigma, cells, evidence)
    if isinstance(prep, tuple):
        return prep
    return _assemble_region(area, _unseen_pieces_many(area, prep.cells, prep.evidence, batch), neighbours, views,
                            batch)


@dataclass(frozen=True, eq=False)
class _Prepared:
    """A victim area that may shrink: its cells and their evidence per neighbour (in order)."""

    cells: AreaCells
    evidence: list[tuple[np.ndarray, np.ndarray]]


def _prepare_region(area: Area, verdict: str, neighbours: list[NeighbourData], views: dict[str, tuple],
                    spacing_m: float, k_sigma: float, cells: AreaCells | None, evidence: dict | None
                    ) -> tuple[list[Piece], bool] | _Prepared:
    """The final plan of a whole or empty area, or its cells and their cell_evidence per neighbour."""
    if area.empty:
        return [], True
    if verdict in ("UNVERIFIED", "DISAGREE"):
        return [Piece(area.polygon_m, "unverified" if verdict == "UNVERIFIED" else "disagree")], True
    if cells is None:
        cells, evidence = area_cells(area, spacing_m), None
    evs = []
    for nb in neighbours:
        ev = None if evidence is None else evidence.get(nb.vehicle_id)
        if ev is None:
            i_j, blind_j = views[nb.vehicle_id]
            ev = cell_evidence([cells], nb, i_j, blind_j, k_sigma)[0]
        evs.append(ev)
    return _Prepared(cells, evs)


def _assemble_region(area: Area, unseen: list[tuple[list, bool]], neighbours: list[NeighbourData],
                     views: dict[str, tuple], batch: ClipBatch) -> tuple[list[Piece], bool]:
    """_plan_region's pieces of a prepared area from its unseen pieces per neighbour: per
    neighbour j with a view of a, a cap U_jm, a \\ I_j, a cap blind_j and the unseen pieces."""
    pieces: list[Piece] = []
    # j had no view of a (no cell seen): its silence is no evidence
    which = [k for k, (_, any_seen) in enumerate(unseen) if any_seen]
    if not which:
        return [Piece(area.polygon_m, "unverified")], True
    p = area.polygon_m
    lo, hi = p.min(axis=0), p.max(axis=0)
    # pieces_for(area, nb, ...) of every such neighbour, the a cap U_jm of all of them at once
    verified = verified_pieces_many(area, area_stack(neighbours), which, (lo, hi), batch)
    for k, ver in zip(which, verified):
        i_j, blind_j = views[neighbours[k].vehicle_id]
        pieces += ver
        pieces += _view_pieces(p, lo, hi, i_j, blind_j, batch)
        pieces += [Piece(q, "unverified") for q in unseen[k][0]]
    return pieces, False


#: 8-connectivity within each plane of a stack of grids, none across planes.
_PLANAR_8 = np.zeros((3, 3, 3), dtype=int)
_PLANAR_8[1] = 1


def _unseen_pieces_many(area: Area, cl: AreaCells, evidence: list[tuple[np.ndarray, np.ndarray]],
                        batch: ClipBatch | None = None) -> list[tuple[list[np.ndarray], bool]]:
    """unseen_pieces of one area for several neighbours (their cell ``evidence``) at once;
    for a neighbour that saw no cell (any_seen False: no view, region_for_area skips it)
    the pieces are not built.

    The unseen grids of all neighbours are labelled as one stack (8-connected within each
    grid: the same groups, numbered on in the same order), and the row ends of all groups
    found in one sort; each group's piece is then the hull of its cells' corners clipped to
    a, exactly as unseen_pieces builds it. ``batch``: where the clips go (default: run now;
    otherwise the pieces are pending until it runs)."""
    if not evidence:
        return []
    seen = np.array([sn for _, sn in evidence])
    any_seen = seen.any(axis=1)
    res: list[tuple[list[np.ndarray], bool]] = [([], bool(x)) for x in any_seen.tolist()]
    unseen = np.array([judged for judged, _ in evidence]) & ~seen
    # a neighbour that saw no cell of a has no view of it: its pieces are never used
    todo = np.nonzero(unseen.any(axis=1) & any_seen)[0]
    if todo.size == 0:
        return res
    # (grid, cell) of every unseen cell, grid by grid and cell by cell
    jj, cc = np.nonzero(unseen[todo])
    flat = cl.flat[cc]
    grid = np.zeros((todo.size, cl.ny * cl.nx), dtype=bool)
    grid[jj, flat] = True
    labels, n_lab = ndimage.label(grid.reshape(todo.size, cl.ny, cl.nx), structure=_PLANAR_8)
    labels = labels.reshape(todo.size, -1)
    lab = labels[jj, flat]
    ctr = cl.centres_m[cc]
    # the hull of a group of cells is the hull of the first and last cell of each of its rows
    order = np.lexsort((flat, lab))
    flat, lab = flat[order], lab[order]
    key = lab * cl.ny + flat // cl.nx
    first = np.concatenate([[True], key[1:] != key[:-1]])
    last = np.concatenate([key[1:] != key[:-1], [True]])
    ends = first | last
    end_lab = lab[ends]
    half = 0.5 * cl.step
    corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    pts = (ctr[order][ends][:, None, :] + corners[None, :, :]).reshape(-1, 2)
    bounds = 4 * np.searchsorted(end_lab, np.arange(1, n_lab + 2))
    # grid j holds the labels first_lab[j] + 1 .. first_lab[j + 1] (numbered on grid by grid)
    first_lab = np.concatenate(([0], labels.max(axis=1)))
    pieces = _clip_to(area, [convex_hull(pts[bounds[i]:bounds[i + 1]]) for i in range(n_lab)], batch)
    for j, k in enumerate(todo.tolist()):
        res[k] = ([q for q in pieces[int(first_lab[j]):int(first_lab[j + 1])] if _kept(q)], res[k][1])
    return res


def unseen_pieces_frame(items: list[tuple[Area, AreaCells, list[tuple[np.ndarray, np.ndarray]]]],
                        batch: ClipBatch | None = None) -> list[list[tuple[list[np.ndarray], bool]]]:
    """[_unseen_pieces_many(a, cells, evidence, batch) for (a, cells, evidence) in items]: the
    same pieces, every area's unseen grids of every neighbour labelled in one call.

    The grids (one per area a and neighbour j that saw some cell of a and left some unseen,
    area by area, neighbour by neighbour) are laid out one below the other in one array as
    wide as the widest, a blank row between two: 8-connected groups never cross it, and the
    raster order of a grid's cells (hence the order its groups are numbered in) is its own,
    so the groups and their order are those of _unseen_pieces_many, numbered on. Rows ends,
    corners and hulls are taken as there (the same points in the same order per group);
    the hulls are clipped to their area by _clip_many (_clip_to of every area at once)."""
    res: list[list[tuple[list[np.ndarray], bool]]] = []
    grids = []  # (item, neighbour, unseen cell indices)
    for t, (area, cl, evidence) in enumerate(items):
        if not evidence:
            res.append([])
            continue
        seen = np.array([sn for _, sn in evidence])
        any_seen = seen.any(axis=1)
        res.append([([], bool(x)) for x in any_seen.tolist()])
        unseen = np.array([judged for judged, _ in evidence]) & ~seen
        todo = np.nonzero(unseen.any(axis=1) & any_seen)[0]
        if todo.size == 0:
            continue
        jj, cc = np.nonzero(unseen[todo])
        grids.append((t, todo, jj, cc))
    if not grids:
        return res
    width = max(items[t][1].nx for t, _, _, _ in grids)
    # per grid (t, todo[q]): its first canvas row; every unseen cell's grid, canvas row and column
    g_t, g_rows, r0 = [], [], 0
    flats, cells_g, centres, halves, nys = [], [], [], [], []
    n_grid = 0
    for t, todo, jj, cc in grids:
        cl = items[t][1]
        flat = cl.flat[cc]
        base = r0 + jj * (cl.ny + 1)
        g_rows.append(base + flat // cl.nx)
        flats.append(flat % cl.nx)
        cells_g.append(n_grid + jj)
        centres.append(cl.centres_m[cc])
        halves.append(np.full(cc.size, 0.5 * cl.step))
        nys.append(flat // cl.nx)
        g_t += [t] * todo.size
        n_grid += todo.size
        r0 += todo.size * (cl.ny + 1)
    row = np.concatenate(g_rows)
    col = np.concatenate(flats)
    grid_of = np.concatenate(cells_g)
    canvas = np.zeros((r0, width), dtype=bool)
    canvas[row, col] = True
    labels, n_lab = ndimage.label(canvas, structure=_EIGHT)
    lab = labels[row, col]
    # the hull of a group of cells is the hull of the first and last cell of each of its rows;
    # sorting by (label, canvas position) is each grid's sort by (label, flat index)
    order = np.lexsort((col, row, lab))
    lab_o, row_o = lab[order], row[order]
    key_new = np.concatenate(([True], (lab_o[1:] != lab_o[:-1]) | (row_o[1:] != row_o[:-1])))
    first = key_new
    last = np.concatenate((key_new[1:], [True]))
    ends = first | last
    end_lab = lab_o[ends]
    sel = order[ends]
    ctr = np.concatenate(centres)[sel]
    half = np.concatenate(halves)[sel]
    corners = _CORNER_SIGNS[None, :, :] * half[:, None, None]
    pts = (ctr[:, None, :] + corners).reshape(-1, 2)
    bounds = (4 * np.searchsorted(end_lab, np.arange(1, n_lab + 2))).tolist()
    hulls = convex_hull_many([pts[bounds[i]:bounds[i + 1]] for i in range(n_lab)])
    # grid q holds the labels first_lab[q] + 1 .. first_lab[q + 1] (numbered on grid by grid)
    g_start = np.searchsorted(grid_of, np.arange(n_grid))
    first_lab = [0, *np.maximum.reduceat(lab, g_start).tolist()]
    lab_grid = np.repeat(np.arange(n_grid), np.diff(first_lab))  # the grid of each label (from 1)
    per_item: dict[int, list[int]] = {}
    for i, q in enumerate(lab_grid.tolist()):
        per_item.setdefault(g_t[q], []).append(i)
    clipped: list = [EMPTY] * n_lab
    ts = list(per_item)
    for t, qs in zip(ts, clip_to_many([items[t][0] for t in ts], [[hulls[i] for i in per_item[t]] for t in ts],
                                      batch)):
        for i, q in zip(per_item[t], qs):
            clipped[i] = q
    q = 0
    for t, todo, _, _ in grids:
        for k in todo.tolist():
            res[t][k] = ([c for c in clipped[first_lab[q]:first_lab[q + 1]] if _kept(c)], res[t][k][1])
            q += 1
    return res


#: 8-connectivity in a plane; the signs of a cell's corners about its centre (as unseen_pieces lists them).
_EIGHT = np.ones((3, 3), dtype=int)
_CORNER_SIGNS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def _clip_to(area: Area, hulls: list[np.ndarray], batch: ClipBatch | None = None) -> list[np.ndarray]:
    """[clip_convex(a, hull) for hull in hulls] (the same polygons): clip_to_many of one area."""
    return clip_to_many([area], [hulls], batch)[0]


def clip_to_many(areas: list[Area], hulls: list[list[np.ndarray]], batch: ClipBatch | None = None
                 ) -> list[list[np.ndarray]]:
    """[[clip_convex(a, hull) for hull in hs] for a, hs in zip(areas, hulls)] (the same
    polygons): the bounding-box tests and the hulls' half-planes of all areas in one pass
    each, and per area a's vertices against all its hulls' h_l in one matrix product (a
    hull with fewer than 2 half-planes among them: each clip computes its own h_l).
    ``batch``: where the clips go (default: run now)."""
    batch = ClipBatch(immediate=True) if batch is None else batch
    out = [[EMPTY] * len(hs) for hs in hulls]
    # every (area, hull) pair whose hull has >= 3 vertices, of an area with >= 3 vertices
    pairs = [(t, i) for t, (a, hs) in enumerate(zip(areas, hulls)) if a.polygon_m.shape[0] >= 3
             for i, h in enumerate(hs) if h.shape[0] >= 3]
    if not pairs:
        return out
    polys = [hulls[t][i] for t, i in pairs]
    v = np.concatenate(polys)
    st = np.cumsum([0] + [h.shape[0] for h in polys[:-1]])
    (qlx, qly), (qhx, qhy) = np.minimum.reduceat(v, st, axis=0).T, np.maximum.reduceat(v, st, axis=0).T
    used = sorted({t for t, _ in pairs})
    box = {t: (areas[t].polygon_m.min(axis=0).tolist(), areas[t].polygon_m.max(axis=0).tolist()) for t in used}
    ab = np.array([[*box[t][0], *box[t][1]] for t, _ in pairs])  # each pair's area box (plx, ply, phx, phy)
    # bbox_overlap(a, hull) of every pair at once
    ok = ((ab[:, 0] <= qhx) & (qlx <= ab[:, 2]) & (ab[:, 1] <= qhy) & (qly <= ab[:, 3])).tolist()
    keep = [pr for pr, o in zip(pairs, ok) if o]
    if not keep:
        return out
    planes = halfplanes_many([hulls[t][i] for t, i in keep])
    per_area: dict[int, list[int]] = {}
    for j, (t, _) in enumerate(keep):
        per_area.setdefault(t, []).append(j)
    for t, js in per_area.items():
        p = areas[t].polygon_m
        pl = [planes[j] for j in js]
        if min(a.shape[0] for a, _ in pl) < 2:  # a degenerate hull: one clip each
            for j, (a, b) in zip(js, pl):
                out[t][keep[j][1]] = batch.add(p, a, b)
            continue
        cs = [0, *accumulate(a.shape[0] for a, _ in pl)]
        h_all = p @ np.concatenate([a for a, _ in pl]).T + np.concatenate([b for _, b in pl])[None, :]
        for k, (j, (a, b)) in enumerate(zip(js, pl)):
            out[t][keep[j][1]] = batch.add(p, a, b, h_all[:, cs[k]:cs[k + 1]])
    return out


def to_unsafe_polygon(piece: Piece, ego_radius_m: float) -> UnsafePolygon:
    """UnsafePolygon with h_l(s) = a_l . s + b_l (<= 0 inside, hbar = max_l h_l >= 0 outside)."""
    poly = convex_hull(piece.polygon_m)
    if ego_radius_m > 0:
        poly = inflate(poly, ego_radius_m)
    a, b = halfplanes(poly)
    return UnsafePolygon(poly, a, b, piece.source)


def to_unsafe_polygons(pieces: list[Piece], ego_radius_m: float) -> list[UnsafePolygon]:
    """[to_unsafe_polygon(p, ego_radius_m) for p in pieces] (the same polygons), the
    hulls (convex_hulls: a piece already in robust convex position is only rotated), the
    inflation and the half-planes h_l of all pieces in one batched pass each."""
    polys = convex_hulls([p.polygon_m for p in pieces])
    if ego_radius_m > 0:
        polys = inflate_many(polys, [ego_radius_m] * len(polys))
    return [UnsafePolygon(poly, a, b, p.source) for p, poly, (a, b) in zip(pieces, polys, halfplanes_many(polys))]


# --- where the victim has no view: the neighbours' areas as reported (Theorem 1 outside I_A) ---
def cleared_by_free_space(centres_m: np.ndarray, half_diag_m: np.ndarray, fs: FreeSpace, k_sigma: float
                          ) -> np.ndarray:
    """Cells (centre c, half diagonal r) that lie WHOLLY in ``fs``'s free space.

    A point p of the cell is within r of c, so its distance d' <= d + r and its bearing
    within asin(r / d) of c's. in_free_space at c with margin margin_for(d + r) + 2 r asks
    every column across c's widened lateral window (the pose term at d + r, plus 2 r) to
    have passed free beyond d + r + margin, and d - r beyond the blind disc: every p of the
    cell then passes in_free_space with its own margin (the 2 r instead of r absorbs the
    bearing of p at d' < d). Fail-safe: a cell on the border stays."""
    if centres_m.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    d = np.hypot(centres_m[:, 0] - fs.sensor_xyz[0], centres_m[:, 1] - fs.sensor_xyz[1])
    out = np.zeros(d.shape, dtype=bool)
    # outside the evidence disc (view_m) nothing is free: only the cells that may be in it
    near = np.flatnonzero(d - half_diag_m <= fs.view_m)
    if near.size:
        r = half_diag_m[near]
        m = margin_for(fs.sensor, d[near] + r, k_sigma) + 2.0 * r
        out[near] = in_free_space(fs, centres_m[near], m)
    return out


def in_victims_view(u: Area, obstacle_xy: np.ndarray, holders: list[Area], h_lo: np.ndarray, h_hi: np.ndarray
                    ) -> bool:
    """Whether the obstacle of j's area u lies in the victim's view (I_A): every return of
    j inside u lies inside some victim area (``holders``, with bounding boxes h_lo / h_hi).

    Then the victim saw it or has it in a shadow of its own, Theorem 1 applies and
    regions_for_areas keeps U_Ak cap U_jm (and more where no neighbour's rays pass); u adds
    nothing the victim could not check. One return of j outside every victim area (or no
    return of j in u at all: nothing to check it by) and u is j's report."""
    if not holders or obstacle_xy.shape[0] == 0:
        return False
    lo, hi = u.polygon_m.min(axis=0), u.polygon_m.max(axis=0)
    ox, oy = obstacle_xy[:, 0], obstacle_xy[:, 1]
    q = obstacle_xy[(ox >= lo[0]) & (ox <= hi[0]) & (oy >= lo[1]) & (oy <= hi[1])]
    q = q[hbar(q, u.a_l, u.b_l) <= 0.0] if q.shape[0] else q
    if q.shape[0] == 0:
        return False
    qx, qy = q[:, 0], q[:, 1]  # the bounding box column by column (the same minima and maxima)
    q_lo, q_hi = (qx.min(), qy.min()), (qx.max(), qy.max())
    near = np.flatnonzero((h_lo[:, 0] <= q_hi[0]) & (q_lo[0] <= h_hi[:, 0]) & (h_lo[:, 1] <= q_hi[1])
                          & (q_lo[1] <= h_hi[:, 1]))
    held = np.zeros(q.shape[0], dtype=bool)
    for i in near.tolist():
        held[~held] = hbar(q[~held], holders[i].a_l, holders[i].b_l) <= 0.0
        if held.all():
            return True
    return False


def reported_pieces(neighbours: list[NeighbourData], free_spaces: list[FreeSpace], victim_areas: list[Area],
                    own_footprint_m: np.ndarray | None, spacing_m: float, k_sigma: float,
                    range_disc: tuple[np.ndarray, float] | None = None) -> list[Piece]:
    """Theorem 1 where the victim has no view: the parts of the neighbours' areas U_jm that
    no one's rays pass and that no victim area holds, as ``neighbour`` pieces.

    Theorem 1 covers an obstacle in I_A cap I_j: there the victim has an area U_Ak
    (its returns, their shadows) and the unsafe region is U_Ak cap U_jm (regions_for_areas);
    an area of j whose returns all lie in victim areas is such an obstacle (in_victims_view)
    and is left to it. Where the victim has no view (no returns of its own above zeta^z:
    occluded, below its beams, beyond its range; or a part of the obstacle its U_Ak misses),
    (cup_k U_Ak) is everything there, as beyond_range_pieces puts
    it for the range disc: the neighbour's U_jm is all the victim knows, and a neighbour's
    LiDAR is honest about physics (one LiDAR is compromised at most, section 3.B), so no
    evidence never removes it. What does remove a part of U_jm is free space: a cell of
    U_jm wholly inside the free space of the victim (I_A) or of any neighbour (its rays
    passed, an obstacle of min_obstacle_height_m there would have been hit: Lemma 1 keeps
    the obstacle's footprint in U_jm, and out of any free space), a cell wholly inside a
    victim area (Theorem 1 applies there: regions_for_areas keeps U_Ak cap U_jm where no
    neighbour's rays pass) and the victim's own footprint (no other object can be where
    the victim is). The rest is kept: each 8-connected group of kept cells becomes the hull
    of its cells' corners clipped to U_jm (as unseen_pieces builds them), so every point of
    U_jm outside the cleared cells is in a piece.

    ``neighbours``' areas are their box areas U_jk and residual areas U^u_j (not their
    reported bodies: those are vehicles, explained by their reports); ``free_spaces``: the
    victim's (visibility.free_space of its own scan) and the neighbours' (NeighbourData.free). ``range_disc``:
    (victim sensor xy, the range it surely senses within): the victim's areas end there
    (the shadows are capped at the range), so of an area in the victim's view the part
    beyond it is kept too (beyond_range_pieces, for U_jk as for U^u_j).
    """
    holders = [a for a in victim_areas if not a.empty]
    h_lo, h_hi = area_bounds(holders)
    areas, viewed = [], []
    for nb in neighbours:
        for u in (*nb.box_areas.values(), *nb.residual_areas):
            if not u.empty:
                (viewed if in_victims_view(u, nb.obstacle_xy, holders, h_lo, h_hi) else areas).append(u)
    beyond = [] if range_disc is None else beyond_disc_pieces(viewed, *range_disc)
    if not areas:
        return beyond
    cells = area_cells_many(areas, spacing_m)
    own = planes = None
    if own_footprint_m is not None and np.asarray(own_footprint_m).shape[0] >= 3:
        own = convex_hull(np.asarray(own_footprint_m, dtype=np.float64))
        planes = halfplanes(own)
    # the free-space test is pointwise (each cell by its own centre and half diagonal): every
    # area's cells against each free space in one pass, a cell cleared by one not asked again
    sizes = [cl.centres_m.shape[0] for cl in cells]
    bounds = np.concatenate(([0], np.cumsum(sizes))).tolist()
    c_all = np.concatenate([cl.centres_m for cl in cells])
    r_all = np.concatenate([np.full(n, 0.7072 * cl.step) for n, cl in zip(sizes, cells)])
    free_all = np.zeros(c_all.shape[0], dtype=bool)
    for fs in free_spaces:
        todo = np.flatnonzero(~free_all)
        if todo.size == 0:
            break
        free_all[todo] = cleared_by_free_space(c_all[todo], r_all[todo], fs, k_sigma)
    items, whole = [], []
    for k, (u, cl) in enumerate(zip(areas, cells)):
        c = cl.centres_m
        r = r_all[bounds[k]:bounds[k + 1]]
        cleared = free_all[bounds[k]:bounds[k + 1]].copy()
        lo, hi = u.polygon_m.min(axis=0), u.polygon_m.max(axis=0)
        near = np.flatnonzero((h_lo[:, 0] <= hi[0]) & (lo[0] <= h_hi[:, 0]) & (h_lo[:, 1] <= hi[1])
                              & (lo[1] <= h_hi[:, 1])).tolist() if holders else []
        for i in near:
            todo = np.flatnonzero(~cleared)
            if todo.size == 0:
                break
            cleared[todo] = hbar(c[todo], holders[i].a_l, holders[i].b_l) <= -r[todo]
        if own is not None and bbox_overlap(u.polygon_m, own):
            todo = np.flatnonzero(~cleared)
            if todo.size:
                cleared[todo] = hbar(c[todo], *planes) <= -r[todo]
        if not cleared.any():
            whole.append(u)
        elif not cleared.all():
            items.append((u, cl, [(np.ones(c.shape[0], dtype=bool), cleared)]))
    out = [Piece(u.polygon_m, "neighbour") for u in whole] + beyond
    for (pieces, _), in unseen_pieces_frame(items):
        out += [Piece(q, "neighbour") for q in pieces if q.shape[0] >= 3]
    if own is None:
        return out
    # no piece may hold the victim's own footprint (the cells above are judged by their
    # centres; a group's hull may still reach over it)
    kept = []
    for p in out:
        if bbox_overlap(p.polygon_m, own) and clip_convex(p.polygon_m, own, planes).shape[0] >= 3:
            kept += [Piece(q, "neighbour") for q in subtract_convex(p.polygon_m, own, planes) if q.shape[0] >= 3]
        else:
            kept.append(p)
    return kept


def beyond_disc_pieces(areas: list[Area], centre_xy: np.ndarray, radius_m: float, sides: int = 32) -> list[Piece]:
    """The parts of ``areas`` outside the disc (exact convex pieces of each minus the n-gon
    inscribed in it, a superset of each minus the disc), as ``neighbour`` pieces; every
    area whole when there is no disc (radius <= 0)."""
    if not areas:
        return []
    if not radius_m > 0.0:
        return [Piece(u.polygon_m, "neighbour") for u in areas]
    disc = regular_polygon(np.asarray(centre_xy, dtype=np.float64)[:2], radius_m, sides)
    planes = halfplanes(disc)
    out = []
    for u in areas:
        d = np.hypot(u.polygon_m[:, 0] - centre_xy[0], u.polygon_m[:, 1] - centre_xy[1])
        if float(d.max()) > radius_m * np.cos(np.pi / sides):
            out += [Piece(q, "neighbour") for q in subtract_convex(u.polygon_m, disc, planes) if q.shape[0] >= 3]
    return out
