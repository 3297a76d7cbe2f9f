"""Visibility: where a neighbour's silence is evidence (its free space, from its rays).

The theorem only holds in I_A cap I_j. A neighbour's rays pass freely up to the first
obstacle return in each column; beyond it, or where a beam that should meet the ground
gave nothing, or beyond the distance up to which its ground samples are dense enough to
catch any obstacle of ``min_obstacle_height_m``, or nearer than its steepest beam meets
the ground, it has no evidence. Columns it did not send (a cropped frame) give none.
Under the stated pose bounds a point is in j's free space only if every column across
its lateral pose window passed free (in_free_space), and beyond j's range plus the bound
j has no view at all (beyond_range).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from proto.scan import SensorModel


@dataclass(frozen=True, eq=False)
class FreeSpace:
    """Free space of one sensor: per full-scan column the horizontal distance its rays passed free.

    ``free_m`` (columns,) is 0 where there is no evidence; ``first_return_m`` the nearest
    obstacle return per column (inf: none); ``near_m``/``view_m`` the radii of the blind
    disc and of the evidence disc I_j.
    """

    sensor_xyz: np.ndarray
    yaw_rad: float
    sensor: SensorModel
    free_m: np.ndarray
    first_return_m: np.ndarray
    near_m: float
    view_m: float

    @cached_property
    def free_min_table(self) -> list[np.ndarray]:
        """Sparse table of ``free_m`` over the doubled (circular) columns: level k holds the
        minimum of 2^k consecutive columns (window_min's range-minimum queries)."""
        return _min_table(self.free_m)

    @cached_property
    def free_min_grid(self) -> np.ndarray:
        """``free_min_table`` as one (levels, 2 columns) array, each level padded with inf at
        its end (window_min_grid reads every level within its own length only)."""
        return _min_grid(self.free_min_table)


def _min_grid(table: list[np.ndarray]) -> np.ndarray:
    grid = np.full((len(table), table[0].size), np.inf)
    for level, t in enumerate(table):
        grid[level, :t.size] = t
    return grid


def _min_table(values: np.ndarray) -> list[np.ndarray]:
    v = np.concatenate([values, values]).astype(np.float64)
    table = [v]
    span = 1
    while 2 * span <= values.size:
        prev = table[-1]
        table.append(np.minimum(prev[:-span], prev[span:]))
        span *= 2
    return table


def window_min(table: list[np.ndarray], n_columns: int, c_lo: np.ndarray, c_hi: np.ndarray) -> np.ndarray:
    """min of the circular column values c_lo .. c_hi (inclusive, integers, c_hi >= c_lo; any
    integer, taken modulo ``n_columns``); a window of at least ``n_columns`` is every column.

    Range-minimum query on the sparse table ``table`` (_min_table): the window of length L
    is covered by two blocks of 2^floor(log2 L) columns."""
    lo = np.mod(c_lo, n_columns).astype(np.int64)
    length = np.minimum(np.asarray(c_hi - c_lo, dtype=np.int64) + 1, n_columns)
    k = np.floor(np.log2(np.maximum(length, 1))).astype(np.int64)
    k = np.minimum(k, len(table) - 1)
    out = np.empty(lo.shape, dtype=np.float64)
    for level in np.unique(k).tolist():
        m = k == level
        span = 1 << level
        t = table[level]
        a = lo[m]
        b = a + length[m] - span
        out[m] = np.minimum(t[a], t[b])
    return out


def window_min_grid(grid: np.ndarray, n_columns: int, c_lo: np.ndarray, c_hi: np.ndarray) -> np.ndarray:
    """window_min on the table as one array (FreeSpace.free_min_grid): the same two blocks per
    window, read for all levels in one gather (the same values)."""
    lo = np.mod(c_lo, n_columns).astype(np.int64)
    length = np.minimum(np.asarray(c_hi - c_lo, dtype=np.int64) + 1, n_columns)
    k = np.floor(np.log2(np.maximum(length, 1))).astype(np.int64)
    k = np.minimum(k, grid.shape[0] - 1)
    b = lo + length - np.left_shift(1, k)
    return np.minimum(grid[k, lo], grid[k, b])


def view_radii(sensor: SensorModel, height_m: float, min_obstacle_height_m: float) -> tuple[float, float]:
    """(near, view): the blind radius under the steepest beam, and I_j's radius.

    Adjacent downward channels meet the ground at d1 < d2; an obstacle of height H between
    them is hit by the farther beam iff H >= h (1 - d1/d2). ``view`` is the largest d2 up to
    which every pair from the nearest outwards satisfies that for H = min_obstacle_height_m.
    """
    el = np.sort(sensor.elevation_rad[sensor.elevation_rad < -1e-6])[::-1]  # shallow first
    if el.size == 0 or height_m <= 0:
        return 0.0, 0.0
    g = height_m / np.tan(-el)  # far to near
    g = g[::-1]  # near to far
    near = float(g[0])
    ratio_ok = 1.0 - min(min_obstacle_height_m, height_m) / height_m
    view = near
    for d1, d2 in zip(g[:-1], g[1:]):
        if d1 / d2 < ratio_ok:
            break
        view = float(d2)
    return near, float(min(view, sensor.max_range_m))


def free_space(ranges_m: np.ndarray, sensor: SensorModel, sensor_xyz: np.ndarray, yaw_rad: float,
               zeta_z_m: float, min_obstacle_height_m: float, column_start: int = 0,
               column_mask: np.ndarray | None = None) -> FreeSpace:
    """Free space of sensor j from its organised scan (the non-obstacle scan-covered area I_j)."""
    h = float(sensor_xyz[2])
    near, _ = view_radii(sensor, h, min_obstacle_height_m)
    # Ground samples. The ground is z = 0 and the sensor height is stated exactly, so a ground
    # return's z lies within zn (_ground_noise_m) of 0; a return between zn and zeta^z hit
    # something above the ground that the detector ignores (e.g. an obstacle's base below
    # zeta^z): the column's free space ends there, as at an obstacle return. An obstacle met at
    # a true height above 2 zn is then never taken for ground, so the ground-density guarantee
    # is the same criterion with the plane z = 2 zn as the ground (heights h - 2 zn and H - 2 zn;
    # the beams cross it at (h - 2 zn) / tan(-el)). Before, a 0.5 m obstacle that j's beams met
    # only below zeta^z counted as ground, and j's free space passed through it.
    zn = _ground_noise_m(sensor)
    hv, hmin = max(h - 2.0 * zn, 0.0), max(float(min_obstacle_height_m) - 2.0 * zn, 0.0)
    _, view = view_radii(sensor, hv, hmin)
    r = np.asarray(ranges_m, dtype=np.float32)
    el = sensor.elevation_rad[:, None]
    with np.errstate(invalid="ignore"):
        hd = r * np.cos(el).astype(np.float32)
        z = r * np.sin(el).astype(np.float32)
        z += h  # h + r sin(el), in place (the same float32 sums)
        obst = np.greater(z, zeta_z_m, out=np.empty(r.shape, dtype=bool))
        obst &= np.isfinite(r)
        low = (z > zn) & ~obst   # above the ground's noise, at or below zeta^z (NaN: False)
    # nearest low hit per column (above the ground's noise, at or below zeta^z)
    first_low = np.where(low, hd, np.float32(np.inf)).min(axis=0) if low.any() else None
    # nearest obstacle return per column: the minimum of hd over obst (min is exact in any order)
    np.copyto(hd, np.float32(np.inf), where=~obst)
    first = hd.min(axis=0)
    reach = dense_ground_reach(r, sensor, hv, hmin, view) if hv > 0 else np.zeros(r.shape[1])
    free_w = np.minimum(np.minimum(first, reach), view)
    if first_low is not None:
        free_w = np.minimum(free_w, first_low)
    cols = (column_start + np.arange(r.shape[1])) % sensor.columns
    free_full = np.zeros(sensor.columns)
    first_full = np.full(sensor.columns, np.inf)
    if column_mask is not None:
        free_w = np.where(column_mask, free_w, 0.0)
    free_full[cols] = free_w
    first_full[cols] = first
    return FreeSpace(np.asarray(sensor_xyz, float), float(yaw_rad), sensor, free_full, first_full, near, view)


#: Range error of a neighbour's scan beyond the noise bound: the scan codec's 1 cm
#: quantisation (proto.scan_codec, half a step), and float32 rounding of z.
RANGE_QUANT_M = 0.005
Z_ROUND_M = 1e-4


def _ground_noise_m(sensor: SensorModel) -> float:
    """How far a ground return's z can lie from 0: the range error (zeta_n plus the codec's
    quantisation) along the steepest downward beam, plus float32 rounding."""
    down = sensor.elevation_rad[sensor.elevation_rad < -1e-6]
    s = float(np.sin(-down).max()) if down.size else 0.0
    return (float(sensor.noise_bound_m) + RANGE_QUANT_M) * s + Z_ROUND_M


def dense_ground_reach(r: np.ndarray, sensor: SensorModel, height_m: float, min_obstacle_height_m: float,
                       view_m: float) -> np.ndarray:
    """Per column, how far the returned beams sample the ground densely enough to see any obstacle.

    Downward channels, near to far: a return (ground or not) at nominal ground distance g_k
    keeps the run going if the previous return's g is at least (1 - H/h) g_k; a dropout
    (NaN) only widens the gap. The run ends at the last return before a too-wide gap.
    """
    down = np.nonzero(sensor.elevation_rad < -1e-6)[0]
    if down.size == 0:
        return np.zeros(r.shape[1])
    g = height_m / np.tan(-sensor.elevation_rad[down])
    order = np.argsort(g)
    down, g = down[order], g[order]
    ratio_ok = 1.0 - min(min_obstacle_height_m, height_m) / height_m
    valid = np.isfinite(r[down])  # (k, W) near to far
    w = r.shape[1]
    alive = np.ones(w, dtype=bool)
    prev = np.zeros(w)  # g of the last accepted return (also the reach: both move together)
    ok = np.empty(w, dtype=bool)
    v = np.empty(w, dtype=bool)
    for i, gi in enumerate(g.tolist()):
        if gi > view_m:
            break
        np.logical_and(valid[i], alive, out=v)
        if i:
            np.greater_equal(prev, ratio_ok * gi, out=ok)
            alive &= np.less_equal(valid[i], ok)  # dies where a return comes too far after the last
            v &= ok
        np.copyto(prev, gi, where=v)
    return prev


def column_of(fs: FreeSpace, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(column below, column above, horizontal distance) of points as seen by the sensor."""
    dx = xy[:, 0] - fs.sensor_xyz[0]
    dy = xy[:, 1] - fs.sensor_xyz[1]
    d = np.hypot(dx, dy)
    az = np.arctan2(dy, dx) - fs.yaw_rad - fs.sensor.azimuth_start_rad
    c = az / fs.sensor.azimuth_step_rad
    c0 = np.floor(c).astype(np.int64) % fs.sensor.columns
    return c0, (c0 + 1) % fs.sensor.columns, d


def in_free_space(fs: FreeSpace, xy: np.ndarray, margin_m: np.ndarray | float,
                  columns: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                  lateral_m: np.ndarray | float | None = None) -> np.ndarray:
    """Points whose ground position the sensor's rays passed freely (silence is evidence there).

    A point p at horizontal distance d from j's stated sensor position counts if
    d >= near + margin and every column of j whose ray may pass through p's true position
    returned free beyond d + margin. The true position of p relative to j's *true* sensor
    lies within ``lateral_m`` across j's ray of where the stated poses put it (the victim's
    bound on p plus j's pose term k (sigma_pos + sigma_yaw d); j's range noise zeta_n is
    along the ray and is in ``margin_m`` only), i.e. within the bearing window
    +- asin(lateral / d) about p's stated bearing. Lemma 2's "P(O) \\ U_j in j's free space"
    needs j's rays through the whole window, so the free distance is the minimum over every
    column that brackets the window (window_min): with lateral = 0 these are the two
    columns bracketing p's bearing (the column gap d * step is in ``margin_m``). A window as
    wide as the lateral bound itself (lateral >= d) gives no evidence.

    Without ``lateral_m`` it is read from ``margin_m`` as every caller builds it,
    margin_for(j, d) (+ the victim's bound): margin - zeta_n^j - d * step^j.
    ``columns``: column_of(fs, xy) if already computed."""
    if xy.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    c0, c1, d = column_of(fs, xy) if columns is None else columns
    step = fs.sensor.azimuth_step_rad
    if lateral_m is None:
        lateral_m = np.maximum(np.asarray(margin_m, dtype=np.float64) - fs.sensor.noise_bound_m - d * step, 0.0)
    lat = np.broadcast_to(np.asarray(lateral_m, dtype=np.float64), d.shape)
    free = np.minimum(fs.free_m[c0], fs.free_m[c1])
    k = np.nonzero(lat > 1e-12)[0]
    if k.size == 0:
        return (d >= fs.near_m + margin_m) & (d + margin_m <= free)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # lat/d -> inf: no reach
        ratio = np.where(d[k] > 1e-9, lat[k] / d[k], np.inf)
    reach = ratio < 1.0
    half = np.arcsin(np.minimum(ratio, 1.0))
    az = np.arctan2(xy[k, 1] - fs.sensor_xyz[1], xy[k, 0] - fs.sensor_xyz[0]) - fs.yaw_rad - fs.sensor.azimuth_start_rad
    c_lo = np.floor((az - half) / step).astype(np.int64)
    c_hi = np.floor((az + half) / step).astype(np.int64) + 1
    w = window_min_grid(fs.free_min_grid, fs.sensor.columns, c_lo, c_hi)
    free[k] = np.where(reach, w, 0.0)
    return (d >= fs.near_m + margin_m) & (d + margin_m <= free)


def on_first_surface(fs: FreeSpace, xy: np.ndarray, depth_m: float, tol_m: np.ndarray | float,
                     columns: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Points where the sensor's first return toward them lies on them (within depth + tol before, tol after).

    ``columns``: column_of(fs, xy) if already computed."""
    if xy.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    c0, c1, d = column_of(fs, xy) if columns is None else columns
    s = np.minimum(fs.first_return_m[c0], fs.first_return_m[c1])
    return (s >= d - depth_m - tol_m) & (s <= d + tol_m)


def beyond_range(sensor: SensorModel, distance_m: np.ndarray, margin_m: np.ndarray | float) -> np.ndarray:
    """Points that lie beyond j's maximum range for every pose within the bounds:
    d > max_range + margin (``margin_m``: j's visibility margin plus the victim's bound,
    the same bound as in_free_space's).

    The theorem only holds in I_A cap I_j: j's scan holds no return, no free space and no
    shadow of its own beyond its range, so there a point inside U_j is inside only by the
    inflation of Lemma 1 (zeta_h, a superset that reaches past the range) and is no view of
    j either way (Lemma 2 counts it unknown, not inside)."""
    return np.asarray(distance_m) > sensor.max_range_m + margin_m


def margin_for(sensor: SensorModel, distance_m: np.ndarray, k_sigma: float) -> np.ndarray:
    """Visibility margin at a distance: zeta_n + k (sigma_pos + sigma_yaw d) + one column gap."""
    return (sensor.noise_bound_m + k_sigma * (sensor.pose_position_stddev_m + sensor.pose_yaw_stddev_rad * distance_m)
            + distance_m * sensor.azimuth_step_rad)


def angular_columns(sensor: SensorModel, sensor_xyz: np.ndarray, yaw_rad: float, polygons: list[np.ndarray],
                    pad_columns: int = 2) -> np.ndarray:
    """Full-scan columns of a sensor that look at any of the polygons (a region-of-interest crop).

    Each polygon's angular span is taken about the bearing of its first vertex; the bearings,
    spans and the containment test run on all polygons at once (the same values)."""
    mask = np.zeros(sensor.columns, dtype=bool)
    step = sensor.azimuth_step_rad
    polys = [poly for poly in polygons if poly.shape[0]]
    if not polys:
        return mask
    sizes = np.array([poly.shape[0] for poly in polys])
    starts = np.concatenate(([0], np.cumsum(sizes)[:-1]))
    g = np.repeat(np.arange(len(polys)), sizes)
    allp = np.concatenate(polys)
    rel = allp - sensor_xyz[None, :2]
    near = np.minimum.reduceat(np.hypot(rel[:, 0], rel[:, 1]), starts) < 1e-6
    # _contains per polygon: the sensor is left of (or on) every edge
    nxt = np.arange(allp.shape[0]) + 1
    nxt[starts + sizes - 1] = starts
    e = allp[nxt] - allp
    q = sensor_xyz[None, :2] - allp
    inside = np.logical_and.reduceat(e[:, 0] * q[:, 1] - e[:, 1] * q[:, 0] >= 0, starts)
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    ref = ang[starts]
    off = (ang - ref[g] + math.pi) % (2 * math.pi) - math.pi
    lo = (ref + np.minimum.reduceat(off, starts)).tolist()
    hi = (ref + np.maximum.reduceat(off, starts)).tolist()
    for k in range(len(polys)):
        if near[k] or inside[k]:
            mask[:] = True
            return mask
        c_lo = int(math.floor((lo[k] - yaw_rad - sensor.azimuth_start_rad) / step)) - pad_columns
        c_hi = int(math.ceil((hi[k] - yaw_rad - sensor.azimuth_start_rad) / step)) + pad_columns
        mask[np.arange(c_lo, c_hi + 1) % sensor.columns] = True
    return mask


def _contains(poly: np.ndarray, p: np.ndarray) -> bool:
    e = np.roll(poly, -1, axis=0) - poly
    q = p[None, :] - poly
    return bool((e[:, 0] * q[:, 1] - e[:, 1] * q[:, 0] >= 0).all())


#: Largest angular window (channels x columns) beams_pass looks at per point; a point whose
#: tolerance needs a wider window gets no evidence.
BEAM_WINDOW = (7, 41)


def beam_range_image(ranges_m: np.ndarray, sensor: SensorModel, column_start: int = 0) -> np.ndarray:
    """The full-scan (channels x columns) range image of a (possibly cropped) scan, with
    -inf where there is no evidence (no return, or a column that was not sent)."""
    r = np.asarray(ranges_m, dtype=np.float32)
    if r.ndim == 2 and column_start == 0 and r.shape == (sensor.elevation_rad.size, sensor.columns):
        return np.where(np.isfinite(r), r, np.float32(-np.inf))  # the whole scan: no columns to place
    full = np.full((sensor.elevation_rad.size, sensor.columns), -np.inf, dtype=np.float32)
    if r.ndim == 2 and r.shape[1]:
        cols = (column_start + np.arange(r.shape[1])) % sensor.columns
        full[:, cols] = np.where(np.isfinite(r), r, -np.inf)
    return full


def beams_pass(beam_range_m: np.ndarray, sensor: SensorModel, sensor_xyz: np.ndarray, yaw_rad: float,
               points_m: np.ndarray, tol_m: np.ndarray | float) -> np.ndarray:
    """3-D free space of j's rays: the points that every nearby beam of j passed beyond.

    A point p at distance d counts if every beam of j within the angular window around p's
    direction -- at least the beams that bracket p in elevation and in azimuth, widened by
    ``tol_m / d`` (the bounds on both vehicles' noise and poses) -- returned farther than
    d + tol_m. Then no surface larger than j's beam gap (plus the tolerance) contains p: p
    is not a real return (Lemma 2's "outside", seen by j's rays at p's height, not only on
    the ground). Beams without a return, columns j did not send, points outside j's vertical
    field of view, and windows wider than BEAM_WINDOW give no evidence.
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    n = p.shape[0]
    out = np.zeros(n, dtype=bool)
    if n == 0 or beam_range_m.size == 0:
        return out
    el = sensor.elevation_rad
    order = np.argsort(el)
    el_asc = el[order]
    n_ch, n_col = el.size, sensor.columns
    if n_ch < 2:
        return out
    d = p - np.asarray(sensor_xyz, dtype=np.float64)[None, :]
    dh = np.hypot(d[:, 0], d[:, 1])
    d3 = np.hypot(dh, d[:, 2])
    tol = np.broadcast_to(np.asarray(tol_m, dtype=np.float64), (n,))
    el_p = np.arctan2(d[:, 2], dh)
    inside_fov = (el_p >= el_asc[0]) & (el_p <= el_asc[-1]) & (d3 > 1e-6)
    ci = np.interp(el_p, el_asc, np.arange(n_ch, dtype=np.float64))
    el_gap = (el_asc[-1] - el_asc[0]) / (n_ch - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        w_el = np.where(d3 > 1e-6, tol / d3, np.inf) / el_gap
        w_az = np.where(dh > 1e-6, tol / dh, np.inf) / sensor.azimuth_step_rad
    ca = (np.arctan2(d[:, 1], d[:, 0]) - yaw_rad - sensor.azimuth_start_rad) / sensor.azimuth_step_rad
    ch_lo = np.floor(ci - w_el)
    ch_hi = np.ceil(ci + w_el)
    col_lo = np.floor(ca - w_az)
    col_hi = np.ceil(ca + w_az)
    ok = inside_fov & (ch_lo >= 0) & (ch_hi <= n_ch - 1) & (ch_hi - ch_lo < BEAM_WINDOW[0]) \
        & (col_hi - col_lo < BEAM_WINDOW[1]) & np.isfinite(col_lo)
    k = np.nonzero(ok)[0]
    if k.size == 0:
        return out
    # pre-test: the beam at p's own direction (floor of its channel and column position) lies
    # in every window; where it returned nearer than d + tol the point fails anyway (most
    # real surfaces), so only the rest need the whole window (the same result)
    need_k = d3[k] + tol[k]
    r0 = beam_range_m[order[np.floor(ci[k]).astype(np.int64)], np.floor(ca[k]).astype(np.int64) % n_col]
    k = k[r0 > need_k]
    if k.size == 0:
        return out
    # the widest window actually needed by these points (not BEAM_WINDOW): a few beams each
    cho = np.arange(int((ch_hi[k] - ch_lo[k]).max()) + 1)
    colo = np.arange(int((col_hi[k] - col_lo[k]).max()) + 1)
    ch = ch_lo[k, None].astype(np.int64) + cho[None, :]                      # (m, wc)
    ch_ok = ch <= ch_hi[k, None]
    col = col_lo[k, None].astype(np.int64) + colo[None, :]                   # (m, wa)
    col_ok = col <= col_hi[k, None]
    rows = order[np.clip(ch, 0, n_ch - 1)]
    r = beam_range_m[rows[:, :, None], (col % n_col)[:, None, :]]            # (m, wc, wa)
    need = (d3[k] + tol[k])[:, None, None]
    valid = ch_ok[:, :, None] & col_ok[:, None, :]
    out[k] = np.where(valid, r > need, True).all(axis=(1, 2))
    return out
