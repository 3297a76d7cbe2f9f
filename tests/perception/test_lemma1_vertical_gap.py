"""Lemma 1 across the vertical beam gap (services.perception.front_bound).

Without the two-rings assumption of test_lemma1: a low obstacle far out may be hit by one
ring only, on its top, while the ring below meets the ground metres short of it. The
occupied area built with each point's bound from the beam below (Perception.front_m) still
contains the footprint of any vertical-prism obstacle the LiDAR sees (every column across
it has a return on it above zeta^z; the casts here have no drop-outs, which front_bound
does not claim). Random scenes meet the gap rarely (the paper's area failed 13 of 2205 that
meet the premise, the new one none): the @example and the unit test below pin one.
"""

import math

import numpy as np
from hypothesis import HealthCheck, assume, example, given, settings, strategies as st

from proto.scan import Pose
from services.perception import PerceptionConfig, occupied_area, perceive
from services.perception.front_bound import front_candidates, front_range_bound
from services.perception.geometry import oriented_rectangle, points_in_convex, regular_polygon

from .scenes import box, cast, cylinder, ground, sensor

SENSORS = {n: sensor(n, 1024) for n in (16, 32, 64)}
SXYZ = (3.0, -2.0, 1.8)


def _seen_above_ground_band(mesh, fp, s, sensor_yaw) -> bool:
    """Lemma 1's premise, "the LiDAR sees the obstacle": every column whose azimuth crosses
    the footprint has a return on it above zeta^z (plus the noise bound). A column whose beams
    all pass over it or meet it at or below zeta^z (read as ground) says nothing of it: no
    area can hold what no beam saw (zeta_r covers the gaps between seeing columns)."""
    t = cast([mesh], s, SXYZ, sensor_yaw, np.random.default_rng(0), sigma_m=0.0).astype(np.float64)
    z = SXYZ[2] + t * np.sin(s.elevation_rad)[:, None]
    above = (np.isfinite(t) & (z > PerceptionConfig().zeta_z_m + s.noise_bound_m)).any(axis=0)
    rel = fp - np.array(SXYZ[:2])
    mid = math.atan2(rel[:, 1].mean(), rel[:, 0].mean())
    ang = (np.arctan2(rel[:, 1], rel[:, 0]) - mid + math.pi) % (2 * math.pi) - math.pi
    az = (s.azimuth_rad() + sensor_yaw - mid + math.pi) % (2 * math.pi) - math.pi
    cross = (az >= ang.min()) & (az <= ang.max())
    return bool(cross.any() and above[cross].all())


def _scene(kind, channels, dist, bearing, size, aspect, height, yaw, sensor_yaw, seed):
    s = SENSORS[channels]
    sx, sy, sz = SXYZ
    x, y = sx + dist * math.cos(bearing), sy + dist * math.sin(bearing)
    if kind == "cylinder":
        mesh, fp = cylinder(x, y, size / 2, height), regular_polygon(np.array([x, y]), size / 2, 48)
    else:
        mesh, fp = box(x, y, size * aspect, size, height, yaw), oriented_rectangle(np.array([x, y]), size * aspect,
                                                                                  size, yaw)
    ranges = cast([ground(), mesh], s, SXYZ, sensor_yaw, np.random.default_rng(seed))
    return s, fp, _seen_above_ground_band(mesh, fp, s, sensor_yaw), perceive(ranges, None, s, Pose(sx, sy, sz, sensor_yaw), None, PerceptionConfig())


# the premise (the LiDAR sees the object) filters many draws out
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(kind=st.sampled_from(["cylinder", "box"]), channels=st.sampled_from([16, 32, 64]), dist=st.floats(5.0, 45.0),
       bearing=st.floats(-math.pi, math.pi), size=st.floats(0.3, 2.0), aspect=st.floats(1.0, 2.5),
       height=st.floats(0.3, 1.5), yaw=st.floats(-math.pi, math.pi), sensor_yaw=st.floats(-math.pi, math.pi),
       seed=st.integers(0, 2**16))
@example(kind="cylinder", channels=64, dist=38.19305053862597, bearing=0.2828585601489344, size=1.8791919110643798,
         aspect=1.0, height=0.4206624883895298, yaw=0.0, sensor_yaw=0.0, seed=95)
def test_occupied_area_contains_low_obstacle(kind, channels, dist, bearing, size, aspect, height, yaw, sensor_yaw,
                                             seed):
    s, fp, seen, p = _scene(kind, channels, dist, bearing, size, aspect, height, yaw, sensor_yaw, seed)
    assume(seen and p.points_m.shape[0] > 0)
    u = occupied_area(p.points_m, p.sensor_xyz, s, "A", "obstacle", 0, 3.0, columns=p.column, front_m=p.front_m)
    assert points_in_convex(fp, u.polygon_m, 1e-9).all()


def test_one_ring_on_a_low_box_needs_the_lower_return():
    # a 0.42 m tall, 1.9 m wide cylinder 38 m out, seen by a 64-channel LiDAR: one ring on
    # its top, the ring below on the ground short of it; the paper's hull + zeta_h loses its front
    s, fp, seen, p = _scene("cylinder", 64, 38.19305053862597, 0.2828585601489344, 1.8791919110643798, 1.0,
                            0.4206624883895298, 0.0, 0.0, 95)
    assert seen and p.points_m.shape[0] > 0
    assert np.unique(p.channel).size == 1
    plain = occupied_area(p.points_m, p.sensor_xyz, s, "A", "obstacle", 0, 3.0, columns=p.column)
    held = occupied_area(p.points_m, p.sensor_xyz, s, "A", "obstacle", 0, 3.0, columns=p.column, front_m=p.front_m)
    assert not points_in_convex(fp, plain.polygon_m, 1e-9).all()
    assert points_in_convex(fp, held.polygon_m, 1e-9).all()


def test_front_range_bound_from_the_nearest_returning_beam_below():
    s = sensor(4, 8)  # elevations 10, -3.3, -16.7, -30 deg
    z_s, zeta_z = 1.8, 0.2
    el = s.elevation_rad
    r = np.full((4, 8), np.nan, np.float32)
    r[0, 2], r[1, 2], r[3, 2] = 20.0, 10.0, 3.4  # channel 2 dropped out in column 2
    r[3, 5] = 4.0
    ch = np.array([0, 1, 2, 3, 0, 1, -1])
    col = np.array([2, 2, 2, 2, 5, 5, -1])
    got = front_range_bound(r, s, 0, ch, col, z_s, zeta_z)
    # channel 0's beam below stopped at 1.22 m (above zeta^z): the bound is that beam's ground
    # reach (behind what stopped it lies its shadow); channel 1's beam below returned nothing
    # (a drop-out or a removed return: no bound); channel 2's returned at 0.1 m, ground: its
    # range; channel 3 has no beam below; column 5's beams below channels 0-1 returned nothing
    want = [z_s / math.tan(-el[1]), math.inf, float(r[3, 2]) * math.cos(el[3]), math.inf, math.inf, math.inf,
            math.inf]
    assert np.allclose(got, want)
    # a cropped scan: the same beams from the window's own columns
    assert np.allclose(front_range_bound(r[:, 2:6], s, 2, ch, col, z_s, zeta_z), want)
    # a column outside the window gives no bound
    assert math.isinf(front_range_bound(r[:, 3:6], s, 3, ch[:1], col[:1], z_s, zeta_z)[0])


def test_front_candidates_only_beyond_the_inflation():
    p = np.array([[10.0, 0.0, 0.5], [0.0, 20.0, 0.5], [-5.0, 0.0, 0.5]])
    lo = np.array([9.95, 15.0, math.inf])
    c = front_candidates(p, lo, np.zeros(3), 0.1)
    assert np.allclose(c, [[0.0, 15.0]])  # within zeta_h (first) or no bound (last): none


def _dense(fp: np.ndarray, step_m: float = 0.05) -> np.ndarray:
    """The footprint's boundary sampled every ``step_m`` plus a grid inside it."""
    pts = [fp]
    for a, b in zip(fp, np.roll(fp, -1, axis=0)):
        n = max(2, int(np.hypot(*(b - a)) / step_m))
        pts.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    lo, hi = fp.min(axis=0), fp.max(axis=0)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], step_m), np.arange(lo[1], hi[1], step_m))
    g = np.c_[gx.ravel(), gy.ravel()]
    pts.append(g[points_in_convex(g, fp, 0.0)])
    return np.concatenate(pts)


# the premise (every column across O has a return on O) filters most draws out
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(channels=st.sampled_from([16, 32, 64]), dist=st.floats(8.0, 35.0), bearing=st.floats(-math.pi, math.pi),
       gap=st.floats(0.5, 6.0), lateral=st.floats(-1.0, 1.0), front_h=st.floats(0.3, 1.2),
       back_h=st.floats(0.3, 0.8), back_w=st.floats(0.4, 2.0), yaw=st.floats(-math.pi, math.pi),
       seed=st.integers(0, 2**16))
def test_an_obstacle_behind_another_stays_in_the_areas(channels, dist, bearing, gap, lateral, front_h, back_h, back_w,
                                                       yaw, seed):
    # X (a 1 m box) in front, O behind it, partly hidden: where X stops the beam below O's
    # lowest return, the bound is that beam's ground reach, not X's range (X's shadow is
    # X's area's); the areas of the frame (victim_areas: boxes, residual clusters, clutter)
    # together still hold O's footprint. (In 543 such scenes the areas held O also without
    # the gap's candidates: this checks that the shorter bound loses nothing, the test
    # above that the candidates are needed.)
    from services.fdii.pipeline import victim_areas

    s = SENSORS[channels]
    sx, sy, sz = SXYZ
    c, si = math.cos(bearing), math.sin(bearing)
    xf, yf = sx + dist * c, sy + dist * si
    d_o = dist + 0.5 + gap + back_w / 2
    xo, yo = sx + d_o * c - lateral * si, sy + d_o * si + lateral * c
    x_mesh = box(xf, yf, 1.0, 1.0, front_h, bearing)
    o_mesh = box(xo, yo, back_w, back_w, back_h, yaw)
    fp_o = oriented_rectangle(np.array([xo, yo]), back_w, back_w, yaw)
    # premise (Lemma 1's "the LiDAR sees O"): every column crossing O has a return on O itself
    # above the ground band, X in front or not (an O that X hides whole is no one's to see)
    t = cast([x_mesh, o_mesh], s, SXYZ, 0.0, np.random.default_rng(0), sigma_m=0.0).astype(np.float64)
    t_o = cast([o_mesh], s, SXYZ, 0.0, np.random.default_rng(0), sigma_m=0.0).astype(np.float64)
    z = sz + t * np.sin(s.elevation_rad)[:, None]
    on_o = np.isfinite(t) & (np.abs(t - t_o) < 1e-3)
    above = (on_o & (z > PerceptionConfig().zeta_z_m + s.noise_bound_m)).any(axis=0)
    rel = fp_o - np.array([sx, sy])
    mid = math.atan2(rel[:, 1].mean(), rel[:, 0].mean())
    ang = (np.arctan2(rel[:, 1], rel[:, 0]) - mid + math.pi) % (2 * math.pi) - math.pi
    az = (s.azimuth_rad() - mid + math.pi) % (2 * math.pi) - math.pi
    cross = (az >= ang.min()) & (az <= ang.max())
    assume(cross.any() and above[cross].all())
    ranges = cast([ground(), x_mesh, o_mesh], s, SXYZ, 0.0, np.random.default_rng(seed))
    p = perceive(ranges, None, s, Pose(sx, sy, sz, 0.0), None, PerceptionConfig())
    areas = [a for a in victim_areas(p, "A", [], 3.0).all if not a.empty]
    assume(areas)
    q = _dense(fp_o)
    held = np.zeros(q.shape[0], bool)
    for a in areas:
        held |= points_in_convex(q, a.polygon_m, 1e-9)
    assert held.all()


def test_front_range_bound_follows_elevation_not_channel_order_and_wraps():
    # channels listed out of elevation order, and a window wrapping past the last column
    el_sorted = np.deg2rad([10.0, -3.3, -16.7, -30.0])
    perm = np.array([2, 0, 3, 1])  # channel i has elevation el_sorted[perm[i]]
    from proto.scan import SensorModel

    s = SensorModel(el_sorted[perm], -math.pi, 2 * math.pi / 8, 8, 50.0, 0.06)
    z_s, zeta_z = 1.8, 0.2
    r = np.full((4, 4), np.nan, np.float32)  # window of columns 6, 7, 0, 1
    ch_of = {int(perm[i]): i for i in range(4)}  # sorted rank -> channel
    r[ch_of[3], 3] = 3.4                           # the lowest beam, full-scan column 1: ground (0.1 m)
    r[ch_of[2], 3] = 6.0                           # -16.7 deg at 6 m: 0.08 m, ground too
    got = front_range_bound(r, s, 6, np.array([ch_of[2], ch_of[1], ch_of[3]]), np.array([1, 1, 1]), z_s, zeta_z)
    el2 = el_sorted[3]
    assert np.allclose(got, [3.4 * math.cos(el2), 6.0 * math.cos(el_sorted[2]), math.inf])


def test_batched_areas_equal_one_call_each_with_the_gap_bound():
    from services.perception.occupied_area import occupied_areas

    s, fp, seen, p = _scene("cylinder", 64, 38.19305053862597, 0.2828585601489344, 1.8791919110643798, 1.0,
                            0.4206624883895298, 0.0, 0.0, 95)
    n = p.points_m.shape[0]
    halves = [np.arange(n)[: n // 2], np.arange(n)[n // 2:], np.arange(n)]
    groups = [(p.points_m[i], p.column[i], "obstacle", k, p.front_m[i]) for k, i in enumerate(halves)]
    batch = occupied_areas(groups, p.sensor_xyz, s, "A", 3.0)
    for (pts, cols, _, k, fm), a in zip(groups, batch):
        one = occupied_area(pts, p.sensor_xyz, s, "A", "obstacle", k, 3.0, columns=cols, front_m=fm)
        assert np.array_equal(one.polygon_m, a.polygon_m)
        assert (one.seen_a_l is None) == (a.seen_a_l is None)
        if one.seen_a_l is not None:
            assert np.array_equal(one.seen_a_l, a.seen_a_l) and np.array_equal(one.seen_b_l, a.seen_b_l)
    assert batch[2].seen_a_l is not None  # the whole cylinder reaches across the gap
