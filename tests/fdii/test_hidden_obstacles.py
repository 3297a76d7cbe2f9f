"""What the victim cannot see stays unsafe until a neighbour sees it (Theorem 1 beyond the boxes).

Three ways an obstacle escapes the victim's boxes and residual clusters: it is hidden behind
another vehicle (whose body is explained by its report, but whose shadow is not), it gives
the victim too few returns to be a residual cluster (clutter), or it lies beyond the
victim's range. In each case the unsafe region must still contain it.
"""

from types import SimpleNamespace

import numpy as np
from hypothesis import given, settings, strategies as st

from services.fdii import FdiiConfig, run_fdii
from services.fdii.pipeline import beyond_range_pieces, victim_areas
from services.perception import PerceptionConfig, perceive
from services.perception.geometry import convex_hull, halfplanes, points_in_convex, polygon_area
from services.perception.occupied_area import Area

from .harness_scenes import covered, fdii_for, frames, scenario, view_of


def _box_behind_b(x: float, y: float, length: float, height: float):
    """The paper's attack-free street (A at x = -54.34, B 20 m ahead), the pedestrian
    replaced by a low box a few metres in front of B: hidden from A by B's body."""
    obstacles = [{"id": "box1", "kind": "box", "position": [x, y], "size": [length, 0.8, height], "yaw": 0.0}]
    return scenario("attack_free", obstacles=obstacles, expect={})


@settings(max_examples=6, deadline=None)
@given(x=st.floats(-29.5, -26.0), y=st.floats(136.6, 137.5), length=st.floats(0.8, 2.0),
       height=st.floats(0.6, 1.1), seed=st.integers(0, 1000))
def test_obstacle_hidden_behind_a_vehicle_stays_unsafe(x, y, length, height, seed):
    truth, lidar, sim = next(frames(_box_behind_b(x, y, length, height), seed))
    rep = fdii_for(lidar, "A", sim)
    assert covered(rep, truth.footprints["box1"]), (truth.vehicles["A"].returns_per_object, rep.attack_class)
    # and with no neighbour at all, the whole shadow of B stays: nothing removes it
    alone = fdii_for(lidar, "A", sim, with_neighbours=False)
    assert covered(alone, truth.footprints["box1"])


def test_body_shadow_is_the_victims_occupied_area_of_the_body_points():
    truth, lidar, sim = next(frames(_box_behind_b(-27.0, 137.05, 1.0, 0.8), 3))
    a, b = lidar["A"], lidar["B"]
    kb = view_of(b).known_body()
    p = perceive(a.ranges_m, a.extra_points_m, a.sensor, a.pose, sim.sim_map, PerceptionConfig(), a.body_pose,
                 a.body, [kb])
    va = victim_areas(p, "A", [kb], 3.0)
    assert len(va.shadows) == 1 and va.shadows[0].tag == "body"
    shadow = va.shadows[0].polygon_m
    # it covers B's visible face and reaches well past B (the oblique projection), and the
    # published areas carry it (the ROI the victim asks about)
    assert polygon_area(shadow) > polygon_area(va.bodies[0].polygon_m)
    assert shadow[:, 0].max() > -34.34 + 5.0
    assert any(x is va.shadows[0] for x in va.all)


def test_clutter_returns_stay_unsafe_without_a_view():
    """Two returns on something (below min_residual_points): never an attack, never dropped."""
    truth, lidar, sim = next(frames(scenario("attack_free"), 5))
    a = lidar["A"]
    # two off-grid returns 1 m up, 8 m to the left of A's sensor (sensor frame)
    extra = np.array([[6.0, 5.0, -0.7], [6.05, 5.02, -0.72]], np.float32)
    from dataclasses import replace

    a2 = replace(a, extra_points_m=np.concatenate([a.extra_points_m, extra]))
    rep = run_fdii(view_of(a2), [], FdiiConfig(), sim.sim_map, 0, 0)
    c, s_ = np.cos(a.pose.yaw_rad), np.sin(a.pose.yaw_rad)
    world = np.array([a.pose.x_m + 6.0 * c - 5.0 * s_, a.pose.y_m + 6.0 * s_ + 5.0 * c])
    assert rep.attack_class in ("NONE", "UNVERIFIED")
    inside = [u for u in rep.unsafe_region if (world @ u.a_l.T + u.b_l).max() <= 1e-6]
    assert inside, "a clutter return left the unsafe region"


def _area(poly: np.ndarray) -> Area:
    from services.perception.geometry import halfplanes

    a, b = halfplanes(poly)
    return Area(poly, a, b, "B", "residual", 0, 0.1)


@settings(max_examples=60, deadline=None)
@given(cx=st.floats(20.0, 80.0), cy=st.floats(-20.0, 20.0), w=st.floats(0.5, 15.0), h=st.floats(0.5, 15.0),
       r=st.floats(30.0, 60.0), seed=st.integers(0, 10_000))
def test_beyond_range_pieces_cover_the_area_outside_the_victims_range(cx, cy, w, h, r, seed):
    """Every point of U_jm farther than the victim's range is in a ``neighbour`` piece, and
    every piece lies in U_jm (nothing is added where j saw nothing)."""
    rng = np.random.default_rng(seed)
    poly = convex_hull(np.column_stack([cx + w * rng.uniform(-0.5, 0.5, 12), cy + h * rng.uniform(-0.5, 0.5, 12)]))
    nb = SimpleNamespace(residual_areas=[_area(poly)])
    pieces = beyond_range_pieces([nb], np.zeros(3), r)
    assert all(p.source == "neighbour" for p in pieces)
    pts = np.column_stack([cx + w * rng.uniform(-0.5, 0.5, 400), cy + h * rng.uniform(-0.5, 0.5, 400)])
    pts = pts[points_in_convex(pts, poly)]
    far = pts[np.hypot(pts[:, 0], pts[:, 1]) > r]
    for q in far:
        assert any(points_in_convex(q[None], p.polygon_m, 1e-9)[0] for p in pieces)
    for p in pieces:
        assert points_in_convex(p.polygon_m, poly, 1e-6).all()
    if np.hypot(poly[:, 0], poly[:, 1]).max() <= r * 0.99:
        assert not pieces


@settings(max_examples=80, deadline=None)
@given(bx=st.floats(-30.0, 30.0), by=st.floats(-30.0, 30.0), yaw=st.floats(-3.2, 3.2), length=st.floats(2.0, 12.0),
       width=st.floats(1.5, 3.0), height=st.floats(1.0, 3.5), h=st.floats(1.4, 2.2), r=st.floats(30.0, 80.0),
       margin=st.floats(0.0, 0.5), sensor_margin=st.floats(0.0, 0.6), seed=st.integers(0, 10_000))
def test_body_shadow_contains_every_ray_the_body_stops(bx, by, yaw, length, width, height, h, r, margin,
                                                        sensor_margin, seed):
    """Every ground point behind the body (its ray to the sensor meets the body box) within
    the sensor's range lies in body_shadow_area: the whole shadow, not only sampled rays,
    and from wherever the sensor really is within its position bound. Besides random rays
    through the box, the far edge itself: the rays over the top face's boundary, continued
    to the ground or to the range, where a hull of capped projections would cut inside."""
    from services.perception.geometry import oriented_rectangle
    from services.perception.occupied_area import body_shadow_area

    fp = oriented_rectangle(np.array([bx, by]), length, width, yaw)
    if points_in_convex(np.zeros((1, 2)), fp, 0.5)[0]:
        return  # the sensor inside the body: not a neighbour's body
    area = body_shadow_area(fp, height, np.array([0.0, 0.0, h]), r, "A", 0, margin, sensor_margin)
    rng = np.random.default_rng(seed)
    phi, rho = rng.uniform(0, 2 * np.pi), sensor_margin * np.sqrt(rng.uniform())
    sensor = np.array([rho * np.cos(phi), rho * np.sin(phi), h])  # where the sensor really is
    # points of the body box, and the ray from the sensor through each, continued to the ground
    u, v = rng.uniform(-0.5, 0.5, 300), rng.uniform(-0.5, 0.5, 300)
    c, s_ = np.cos(yaw), np.sin(yaw)
    q = np.column_stack([bx + u * length * c - v * width * s_, by + u * length * s_ + v * width * c,
                         rng.uniform(0.0, height, 300)])
    t = rng.uniform(1.0, 30.0, 300)
    ray = sensor + t[:, None] * (q - sensor)
    keep = (ray[:, 2] >= 0.0) & (np.hypot(*(ray[:, :2] - sensor[:2]).T) <= r)
    # the top face's boundary, each point's ray continued to its ground hit or to the range
    w = np.linspace(0.0, 1.0, 41)[:, None]
    edge = np.concatenate([fp + w_ * (np.roll(fp, -1, axis=0) - fp) for w_ in w])
    top = np.column_stack([edge, np.full(len(edge), height)])
    dxy = top[:, :2] - sensor[:2]
    dist = np.hypot(dxy[:, 0], dxy[:, 1])
    mu_ground = h / (h - height) if height < h else np.inf
    mu = np.minimum(mu_ground, r / np.maximum(dist, 1e-9)) * (1 - 1e-9)
    far = sensor[:2] + mu[:, None] * dxy
    far = far[mu >= 1.0]
    pts = np.vstack([q[:, :2], ray[keep, :2], far])
    pts = pts[np.hypot(*(pts - sensor[:2]).T) <= r]
    assert points_in_convex(pts, area.polygon_m, 1e-6).all()


@settings(max_examples=80, deadline=None)
@given(wx=st.floats(-30.0, 30.0), wy=st.floats(3.0, 30.0), yaw=st.floats(-3.2, 3.2), length=st.floats(2.0, 40.0),
       height=st.floats(0.8, 5.0), h=st.floats(1.4, 2.2), r=st.floats(30.0, 80.0),
       sensor_margin=st.floats(0.0, 0.6), seed=st.integers(0, 10_000))
def test_what_a_wall_hides_is_hidden_from_every_sensor_position(wx, wy, yaw, length, height, h, r, sensor_margin,
                                                                seed):
    """Every ground point in wall_shadow's shrunk region is hidden by the wall from wherever
    the sensor really is within its position bound (its ray meets the wall's prism), so
    taking it out of a body's shadow removes no view."""
    from services.perception.geometry import oriented_rectangle
    from services.perception.occupied_area import wall_shadow

    fp = oriented_rectangle(np.array([wx, wy]), length, 0.5, yaw)
    if points_in_convex(np.zeros((1, 2)), fp, 1.0)[0]:
        return
    poly, a, b = wall_shadow(fp, height, np.array([0.0, 0.0, h]), r, sensor_margin)
    rng = np.random.default_rng(seed)
    phi, rho = rng.uniform(0, 2 * np.pi), sensor_margin * np.sqrt(rng.uniform())
    sensor = np.array([rho * np.cos(phi), rho * np.sin(phi), h])
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    p = rng.uniform(lo, hi, (3000, 2))
    p = p[((p @ a.T + b) <= 0).all(axis=1) & (np.hypot(p[:, 0], p[:, 1]) <= r)]
    fa, fb = halfplanes(fp)
    t0 = max(0.0, 1.0 - height / h)  # the part of the ray at or below the wall's top
    for q in p[:60]:
        # Cyrus-Beck: the ray's sub-segment t in [t0, 1] against the footprint's half-planes
        d = q - sensor[:2]
        num, den = sensor[:2] @ fa.T + fb, fa @ d
        lo_t, hi_t = t0, 1.0
        for n_, d_ in zip(num, den):
            if abs(d_) < 1e-15:
                assert n_ <= 1e-9, (q, sensor)
            elif d_ > 0:
                hi_t = min(hi_t, -n_ / d_)
            else:
                lo_t = max(lo_t, -n_ / d_)
        assert lo_t <= hi_t + 1e-9, (q, sensor)


def test_beyond_range_pieces_with_no_range_keep_every_area_whole():
    """A pose bound as large as the range leaves no disc the victim surely sees: U^u_j whole."""
    poly = np.array([[1.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0]])
    pieces = beyond_range_pieces([SimpleNamespace(residual_areas=[_area(poly)])], np.zeros(3), 0.0)
    assert len(pieces) == 1 and np.array_equal(pieces[0].polygon_m, poly)
