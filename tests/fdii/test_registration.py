"""Relative pose registration (services.fdii.registration): it recovers a rigid error within
its stated bound, refuses what the scans cannot fix (a bare street between two walls), and
is not moved by points only one side has (spoofed returns, hidden objects)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from proto.sim import Wall
from services.fdii.registration import (Registration, RegistrationConfig, register, thin, visible_outline,
                                        wall_normals, wall_pins)

K = 3.0
WALLS = (Wall((-40.0, -6.0), (40.0, -6.0)), Wall((-40.0, 6.0), (40.0, 6.0)))


def _wall_points(rng: np.random.Generator, step: float = 0.05) -> np.ndarray:
    x = np.arange(-35.0, 35.0, step)
    pts = np.concatenate([np.stack([x, np.full_like(x, y)], axis=1) for y in (-5.75, 5.75)])
    return pts + rng.normal(0.0, 0.01, pts.shape)


def _box_points(center, length, width, yaw, step: float = 0.05) -> np.ndarray:  # noqa: ANN001
    c, s = math.cos(yaw), math.sin(yaw)
    hx, hy = length / 2, width / 2
    corners = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]]) @ np.array([[c, s], [-s, c]]) + center
    out = []
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        n = max(int(np.hypot(*(b - a)) / step), 1)
        out.append(a + (np.arange(n) / n)[:, None] * (b - a))
    return np.concatenate(out)


def _objects(rng: np.random.Generator) -> np.ndarray:
    """Parked boxes and cars on both sides of the street: structure along the street."""
    pts = [_box_points(np.array([x, y]), ln, w, yaw) for x, y, ln, w, yaw in
           ((-12.0, -3.5, 4.5, 1.9, 0.05), (3.0, 3.6, 2.0, 1.0, 0.6), (15.0, -3.2, 4.2, 1.8, -0.1),
            (22.0, 2.0, 0.8, 0.8, 0.3))]
    return np.concatenate(pts) + rng.normal(0.0, 0.01, (sum(p.shape[0] for p in pts), 2))


def _move(xy: np.ndarray, t: np.ndarray, th: float, pivot: np.ndarray) -> np.ndarray:
    return Registration(True, "", t, th, pivot).apply_xy(xy)


def _split(xy_wall: np.ndarray, xy_obj: np.ndarray, cell: float):  # noqa: ANN202
    w, o = thin(xy_wall, cell), thin(xy_obj, cell)
    pts = np.concatenate([o, w])
    normals = np.concatenate([np.full(o.shape, np.nan), wall_normals(w, np.ones(w.shape[0], bool), WALLS)])
    on = np.concatenate([np.zeros(o.shape[0], bool), np.ones(w.shape[0], bool)])
    return pts, normals, on


@settings(max_examples=25, deadline=None)
@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-0.006, 0.006), st.integers(0, 2 ** 31 - 1))
def test_recovers_a_rigid_error_within_its_bound(dx: float, dy: float, dth: float, seed: int) -> None:
    """The neighbour's believed frame is off by (dx, dy, dth) about its sensor (within the
    3-sigma bounds of two 0.2 m / 0.2 deg poses); the registration brings its points back
    onto the victim's within k times its stated sigma, and that sigma is smaller than the
    stated one."""
    rng = np.random.default_rng(seed)
    cfg = RegistrationConfig()
    pivot = np.array([8.0, 1.5])
    wall_t, obj_t = _wall_points(rng), _objects(rng)
    # the neighbour measures the same world, but believes it is elsewhere: its points are
    # the world points moved by the inverse of the error M
    true = Registration(True, "", np.array([dx, dy]), dth, pivot)
    inv_t = -(np.array([[math.cos(-dth), -math.sin(-dth)], [math.sin(-dth), math.cos(-dth)]]) @ true.t_xy)
    wall_s = _move(_wall_points(rng), inv_t, -dth, pivot)
    obj_s = _move(_objects(rng), inv_t, -dth, pivot)
    tgt, tn, _ = _split(wall_t, obj_t, cfg.cell_m)
    src, _, on = _split(wall_s, obj_s, cfg.cell_m)
    reg = register(tgt, src, pivot, K * 0.4, K * math.radians(0.4), 0.01, cfg, None, tn, on)
    assert reg.ok, reg.reason
    probe = np.array([[pivot[0], pivot[1]], [pivot[0] + 30.0, pivot[1]], [pivot[0] - 30.0, pivot[1]]])
    err = np.hypot(*(reg.apply_xy(_move(probe, inv_t, -dth, pivot)) - probe).T)
    bound = K * (reg.position_stddev_m + reg.yaw_stddev_rad * np.hypot(*(probe - pivot).T))
    assert (err <= bound).all(), (err, bound, reg)
    assert reg.position_stddev_m < 0.4 and reg.yaw_stddev_rad < math.radians(0.4)


def test_a_bare_street_is_refused() -> None:
    """Two parallel walls and nothing else fix the lateral position and the yaw, never the
    position along the street: the registration says so instead of guessing."""
    rng = np.random.default_rng(7)
    cfg = RegistrationConfig()
    pivot = np.array([0.0, 0.0])
    wall = _wall_points(rng)
    tgt, tn, _ = _split(wall, np.zeros((0, 2)), cfg.cell_m)
    src, _, on = _split(_move(_wall_points(rng), np.array([0.4, 0.1]), 0.0, pivot), np.zeros((0, 2)), cfg.cell_m)
    reg = register(tgt, src, pivot, K * 0.4, K * math.radians(0.4), 0.01, cfg, None, tn, on)
    assert not reg.ok


def test_a_repetitive_street_is_refused() -> None:
    """Identical posts every 1 m along the street, of which the neighbour sees a stretch in
    the middle: every 1 m shift fits as well as the truth (0.7 m off), the nearest fit is
    0.3 m the wrong way; the translation landscape has no distinct peak, so no estimate."""
    rng = np.random.default_rng(3)
    cfg = RegistrationConfig()
    pivot = np.array([0.0, 0.0])
    row = [_box_points(np.array([x, 4.0]), 0.3, 0.3, 0.0) for x in np.arange(-30.0, 30.0, 1.0)]
    tgt, tn, _ = _split(_wall_points(rng), np.concatenate(row), cfg.cell_m)
    src, _, on = _split(_move(_wall_points(rng), np.array([0.7, 0.0]), 0.0, pivot),
                        _move(np.concatenate(row[15:45]), np.array([0.7, 0.0]), 0.0, pivot), cfg.cell_m)
    reg = register(tgt, src, pivot, K * 0.4, K * math.radians(0.4), 0.01, cfg, None, tn, on)
    assert not reg.ok, reg


def test_points_only_the_victim_has_do_not_move_it() -> None:
    """A dense spoofed blob (a PRA cylinder of 1.3 m radius) in the victim's scan only, and a
    hidden pedestrian in the neighbour's only: the estimate stays within its bound."""
    rng = np.random.default_rng(11)
    cfg = RegistrationConfig()
    pivot = np.array([10.0, -1.0])
    t_true = np.array([0.35, -0.2])
    blob = rng.normal(0.0, 0.5, (800, 2)) + np.array([2.0, 0.5])
    ped = np.array([5.0, 0.0]) + 0.3 * np.stack([np.cos(np.linspace(0, 6.2, 40)), np.sin(np.linspace(0, 6.2, 40))], 1)
    tgt, tn, _ = _split(_wall_points(rng), np.concatenate([_objects(rng), blob]), cfg.cell_m)
    src, _, on = _split(_move(_wall_points(rng), -t_true, 0.0, pivot),
                        _move(np.concatenate([_objects(rng), ped]), -t_true, 0.0, pivot), cfg.cell_m)
    reg = register(tgt, src, pivot, K * 0.4, K * math.radians(0.4), 0.01, cfg, None, tn, on)
    assert reg.ok, reg.reason
    assert float(np.hypot(*(reg.t_xy - t_true))) <= K * reg.position_stddev_m


def test_a_correction_beyond_the_stated_bounds_is_refused() -> None:
    """The data say 2 m, the stated poses allow 1.2 m: a measurement the bounds rule out
    is not applied."""
    rng = np.random.default_rng(5)
    cfg = RegistrationConfig()
    pivot = np.array([0.0, 0.0])
    tgt, tn, _ = _split(_wall_points(rng), _objects(rng), cfg.cell_m)
    shift = np.array([-1.0, 0.0])
    src, _, on = _split(_move(_wall_points(rng), shift, 0.0, pivot), _move(_objects(rng), shift, 0.0, pivot),
                        cfg.cell_m)
    reg = register(tgt, src, pivot, 0.6, K * math.radians(0.4), 0.01, cfg, None, tn, on)
    assert not reg.ok


def test_bad_input_is_refused_not_raised() -> None:
    cfg = RegistrationConfig()
    assert thin(np.array([[np.nan, 1.0], [np.inf, 0.0]]), 0.1).shape == (0, 2)
    reg = register(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(2), 1.0, 0.01, 0.01, cfg)
    assert not reg.ok and "too few" in reg.reason


def test_thin_keeps_one_mean_point_per_cell() -> None:
    p = np.array([[0.01, 0.01], [0.03, 0.05], [0.5, 0.5]])
    out = thin(p, 0.1)
    assert out.shape == (2, 2)
    assert np.allclose(sorted(map(tuple, out)), [(0.02, 0.03), (0.5, 0.5)])


def _thin_by_sort(p: np.ndarray, cell: float) -> np.ndarray:
    """thin's definition: the cells sorted by their key i_x * 4000003 + i_y (np.unique)."""
    p = p[np.isfinite(p).all(axis=1)]
    key = np.floor(p / cell).astype(np.int64)
    _, inv, counts = np.unique(key[:, 0] * 4_000_003 + key[:, 1], return_inverse=True, return_counts=True)
    inv = inv.ravel()
    return np.stack([np.bincount(inv, p[:, 0], counts.size), np.bincount(inv, p[:, 1], counts.size)],
                    axis=1) / counts[:, None]


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 3000), st.sampled_from([0.05, 0.1, 0.37]), st.sampled_from([1.0, 30.0, 1e5]),
       st.integers(0, 2**31))
def test_thin_on_a_dense_grid_is_thin_by_sorting(n: int, cell: float, spread: float, seed: int) -> None:
    """A small span numbers the cells on a dense grid, a large one sorts the keys: the same
    points, bit for bit, in the same order."""
    rng = np.random.default_rng(seed)
    p = rng.normal(0.0, spread, (n, 2)) + rng.uniform(-200.0, 200.0, 2)
    p[rng.random(n) < 0.05] = np.nan
    if not np.isfinite(p).all(axis=1).any():
        return
    assert thin(p, cell).tobytes() == _thin_by_sort(p, cell).tobytes()


@settings(max_examples=30, deadline=None)
@given(st.integers(20, 300), st.integers(20, 150), st.integers(1, 12), st.integers(3, 3000), st.integers(0, 2**31))
def test_landscape_is_that_of_the_distance_transform(nx: int, ny: int, k: int, n: int, seed: int) -> None:
    """translation_peak's scores read cell by cell or over the grid: the floats of
    exp(-d^2 / (2 cell^2)) on distance_transform_edt's distances, summed in the same order."""
    from scipy.ndimage import distance_transform_edt

    from services.fdii.registration import _landscape

    if nx <= 2 * k or ny <= 2 * k:
        return
    rng = np.random.default_rng(seed)
    occ = np.ones((nx, ny), bool)
    occ[rng.integers(0, nx, 50), rng.integers(0, ny, 50)] = False
    si = np.stack([rng.integers(k, nx - k, n), rng.integers(k, ny - k, n)], axis=1)
    offs, g = np.arange(-k, k + 1), 0.1
    L = np.exp(-0.5 * ((distance_transform_edt(occ) * g) / g) ** 2)
    ref = np.stack([L[si[:, 0:1] + ox, si[:, 1:2] + offs[None, :]].sum(axis=0) for ox in offs])
    near = distance_transform_edt(occ, return_distances=False, return_indices=True)
    assert _landscape(near, si, offs, g).tobytes() == ref.tobytes()


def test_visible_outline_is_the_side_facing_the_viewer() -> None:
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    pts, nrm = visible_outline(square, np.array([10.0, 0.0]), 0.1)
    assert pts.shape[0] == 20 and np.allclose(pts[:, 0], 1.0) and np.allclose(nrm, [1.0, 0.0])


def test_config_is_validated() -> None:
    import pytest

    with pytest.raises(ValueError):
        RegistrationConfig(cell_m=0.0)
    with pytest.raises(ValueError):
        RegistrationConfig(min_linearity=1.5)
    with pytest.raises(ValueError):
        RegistrationConfig(enabled=1)  # type: ignore[arg-type]


def test_oriented_support_ignores_the_far_side_of_a_surface() -> None:
    """Two vehicles on opposite sides of a wall-like surface see its two faces: the same
    line, normals facing opposite ways; that is no support. The same face is."""
    from scipy.spatial import cKDTree

    from services.fdii.registration import oriented_support

    x = np.arange(0.0, 3.0, 0.1)
    line = np.stack([x, np.zeros_like(x)], axis=1)
    up, down = np.tile([0.0, 1.0], (x.size, 1)), np.tile([0.0, -1.0], (x.size, 1))
    tree = cKDTree(line)
    assert oriented_support(tree, up, line, down, np.zeros(2), 0.3) == 0
    assert oriented_support(tree, up, line, up, np.zeros(2), 0.3) == x.size


def test_body_support_counts_returns_not_outline_samples() -> None:
    """A far car with 3 returns on it supports the neighbour's densely sampled outline of
    that car by 3, not by the 30 samples near them."""
    from scipy.spatial import cKDTree

    from services.fdii.registration import body_support

    returns = np.array([[0.5, 0.0], [1.5, 0.0], [2.5, 0.0]])
    x = np.arange(0.0, 3.0, 0.1)
    outline = np.stack([x, np.zeros_like(x)], axis=1)
    n_t, n_s = np.tile([0.0, 1.0], (3, 1)), np.tile([0.0, 1.0], (x.size, 1))
    # the target: the victim's 3 returns (scanned); the source: only the outline samples
    assert body_support(cKDTree(returns), n_t, 3, outline, n_s, 0, 0.3) == 3


def test_registration_check_against_the_harness_truth() -> None:
    """On a generated scene under 0.2 m / 0.2 deg pose noise, the registered pairs' true
    errors lie within 3 times their stated sigma (the check the README's figures come from)."""
    from pathlib import Path

    from sim_harness.evaluation.registration_check import check_scene, summarise

    scene = Path(__file__).resolve().parent / "noise_scenes" / "gen-pra-2024-0025-pra2.yaml"
    s = summarise(check_scene(scene, "pose0.2", frames=2))
    assert s["registered"] >= 1
    assert s["outside_k_sigma"] == 0, s["outside"]
    assert s["error_median_m"] < s["error_before_median_m"]


def _attack_scene(shift: float, axis: int = 0):  # noqa: ANN202
    """The victim A at the origin (its body 4.5 x 1.9 m), neighbour j 12 m ahead, 3 m aside,
    parked objects, two walls; j's believed frame is off by (0.2, 0.1) m. A's compromised
    LiDAR copies its returns on the objects and on j's car ``shift`` m along the street
    (``axis`` 0; 1: across it); j's returns on A's own car it cannot touch."""
    from services.fdii.registration import visible_outline

    rng = np.random.default_rng(21)
    a_xy, c = np.array([0.0, 0.0]), np.array([12.0, 3.0])
    t_true = np.array([0.2, 0.1])
    a_body = _box_points(a_xy, 4.5, 1.9, 0.0)
    j_body = _box_points(c, 4.5, 1.9, 0.0)
    objs = _objects(rng)
    face_a = a_body[np.isclose(a_body[:, 0], 2.25) | np.isclose(a_body[:, 1], 0.95)]  # j sees A's front and side
    face_j = j_body[np.isclose(j_body[:, 0], 12.0 - 2.25) | np.isclose(j_body[:, 1], 3.0 - 0.95)]  # j's rear, side
    moved = np.concatenate([objs, face_j]) + shift * np.eye(2)[axis]
    tgt, tn, _ = _split(_wall_points(rng), moved, 0.1)
    src_w = _move(_wall_points(rng), -t_true, 0.0, c)
    src_o = _move(np.concatenate([objs, face_a]), -t_true, 0.0, c)
    src, _, on = _split(src_w, src_o, 0.1)
    a_rect = np.array([[2.25, 0.95], [-2.25, 0.95], [-2.25, -0.95], [2.25, -0.95]])
    fixed = visible_outline(a_rect, c, 0.1)
    j_rect = _move(a_rect + c, -t_true, 0.0, c)  # j's body in j's believed frame
    s_fixed = visible_outline(j_rect, a_xy, 0.1)
    return tgt, src, c, tn, on, a_xy, fixed, s_fixed, t_true


def test_a_spoofer_of_the_victim_cannot_move_the_registration() -> None:
    """The copies make a consistent wrong fit 0.8 m off (objects and j's car agree on it);
    j's returns on the victim's own car, which the spoofer cannot move, do not: refused, or
    right within its bound. Without the anchor rule the wrong fit is applied with a 5 cm
    sigma (review of the registration change)."""
    tgt, src, c, tn, on, a_xy, fixed, s_fixed, t_true = _attack_scene(0.8)
    for cfg, must_hold in ((RegistrationConfig(), True), (RegistrationConfig(min_anchor_returns=0, min_anchor_pin=0.0, min_anchor_share=0.0),
                                                          False)):
        reg = register(tgt, src, c, K * 0.4, K * math.radians(0.4), 0.01, cfg, fixed, tn, on, a_xy, s_fixed)
        right = not reg.ok or float(np.hypot(*(reg.t_xy - t_true))) <= K * reg.position_stddev_m
        assert right == must_hold, (cfg, reg)


def test_the_honest_scene_registers_with_the_anchor() -> None:
    """The same scene without the spoofer registers (the anchor rule is not a refusal of
    everything): j sees A's front and side, A sees j's rear and side and the objects."""
    tgt, src, c, tn, on, a_xy, fixed, s_fixed, t_true = _attack_scene(0.0)
    reg = register(tgt, src, c, K * 0.4, K * math.radians(0.4), 0.01, RegistrationConfig(), fixed, tn, on, a_xy,
                   s_fixed)
    assert reg.ok, reg.reason
    assert float(np.hypot(*(reg.t_xy - t_true))) <= K * reg.position_stddev_m


def test_a_spoofer_cannot_move_it_across_the_street_either() -> None:
    """The same copies 0.8 m across the street: the walls, which the victim sees over far
    more azimuth than a spoof window, hold the lateral direction; refused, or right."""
    tgt, src, c, tn, on, a_xy, fixed, s_fixed, t_true = _attack_scene(0.8, axis=1)
    reg = register(tgt, src, c, K * 0.4, K * math.radians(0.4), 0.01, RegistrationConfig(), fixed, tn, on, a_xy,
                   s_fixed)
    assert not reg.ok or float(np.hypot(*(reg.t_xy - t_true))) <= K * reg.position_stddev_m, reg


def test_wall_pins_fix_the_lateral_direction_only() -> None:
    """Two parallel walls seen over a wide azimuth fix the direction across them, never the
    one along them. Not fixed: walls a spoofer's window could hold (all of the victim's
    matched returns within one ``spoof_window_deg``), j's wall returns that disagree with the
    estimate across the walls, no (or a non-finite) sensor position, the walls' part off."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(5)
    cfg = RegistrationConfig()
    w, tn, _ = _split(_wall_points(rng), np.zeros((0, 2)), 0.1)
    sensor = np.array([0.0, 0.0])
    pins = wall_pins(cKDTree(w), tn, w + np.array([0.03, 0.02]), sensor, cfg)
    assert pins.shape == (1, 2) and abs(abs(pins[0, 1]) - 1.0) < 1e-6
    # 9 m of one wall 15.5-24.5 m ahead: 13-20 deg from the sensor, inside one window (of 40
    # deg; a 3 deg window leaves enough of it)
    one = (w[:, 1] > 0) & (np.abs(w[:, 0] - 20.0) < 4.5)
    assert one.sum() >= 80
    assert wall_pins(cKDTree(w[one]), tn[one], w[one], sensor, cfg).shape == (0, 2)
    assert wall_pins(cKDTree(w[one]), tn[one], w[one], sensor, RegistrationConfig(spoof_window_deg=3.0)).shape == (1, 2)
    # j's walls 0.25 m across from the victim's: the estimate is off the walls, nothing fixed
    assert wall_pins(cKDTree(w), tn, w + np.array([0.0, 0.25]), sensor, cfg).shape == (0, 2)
    assert wall_pins(cKDTree(w), tn, w, None, cfg).shape == (0, 2)
    assert wall_pins(cKDTree(w), tn, w, np.array([np.nan, 0.0]), cfg).shape == (0, 2)
    assert wall_pins(cKDTree(w), tn, w, sensor, RegistrationConfig(spoof_window_deg=0.0)).shape == (0, 2)


def _rot(xy: np.ndarray, a: float) -> np.ndarray:
    c, s_ = math.cos(a), math.sin(a)
    return xy @ np.array([[c, s_], [-s_, c]])


def test_a_yawed_victim_seen_from_the_side_is_no_anchor_along_the_street() -> None:
    """Review of the walls' part: A stands 15 deg to the walls, j beside it sees only A's long
    side, and the one structure along the street is a 0.8 m box. A's spoofer removes A's
    returns on the box and injects a copy 0.5 m along the street (one window). The side's
    normal is 75 deg from the street, so its returns barely limit a shift along it: the
    anchor must not count them (refused, or right within the bound)."""
    psi = math.radians(15.0)
    for shift in (0.0, 0.5, 0.8):
        rng = np.random.default_rng(21)
        a_xy, c = np.array([0.0, 0.0]), np.array([1.0, 3.9])
        t_true = np.array([0.2, 0.1])
        a_rect = _rot(np.array([[2.25, 0.95], [-2.25, 0.95], [-2.25, -0.95], [2.25, -0.95]]), psi)
        side = a_rect[0] + np.arange(0.0, 1.0, 0.05 / 4.5)[:, None] * (a_rect[1] - a_rect[0])
        j_body = _box_points(c, 4.5, 1.9, 0.0)
        face_j = j_body[np.isclose(j_body[:, 1], c[1] - 0.95)]
        box = _box_points(np.array([8.0, -3.0]), 0.8, 0.8, 0.3) + rng.normal(0, 0.01, (1, 2))
        tgt, tn, _ = _split(_wall_points(rng), np.concatenate([box + np.array([shift, 0.0]), face_j]), 0.1)
        src, _, on = _split(_move(_wall_points(rng), -t_true, 0.0, c),
                            _move(np.concatenate([box, side + rng.normal(0, 0.01, side.shape)]), -t_true, 0.0, c),
                            0.1)
        j_rect = _move(np.array([[2.25, 0.95], [-2.25, 0.95], [-2.25, -0.95], [2.25, -0.95]]) + c, -t_true, 0.0, c)
        reg = register(tgt, src, c, K * 0.4, K * math.radians(0.4), 0.01, RegistrationConfig(),
                       visible_outline(a_rect, c, 0.1), tn, on, a_xy, visible_outline(j_rect, a_xy, 0.1))
        assert not reg.ok or float(np.hypot(*(reg.t_xy - t_true))) <= K * reg.position_stddev_m, (shift, reg)


def test_walls_and_one_face_of_each_car_register_together() -> None:
    """j 12 m ahead in A's lane: j sees only A's front, A only j's rear, and the walls. The
    faces fix the position along the street, the walls the one across it: neither alone
    pins the translation, together they do (with walls that fix nothing, refused)."""
    rng = np.random.default_rng(9)
    a_xy, c = np.array([0.0, 0.0]), np.array([12.0, 0.0])
    t_true = np.array([0.25, -0.15])
    a_rect = np.array([[2.25, 0.95], [-2.25, 0.95], [-2.25, -0.95], [2.25, -0.95]])
    a_body = _box_points(a_xy, 4.5, 1.9, 0.0)
    j_body = _box_points(c, 4.5, 1.9, 0.0)
    face_a = a_body[np.isclose(a_body[:, 0], 2.25)]
    face_j = j_body[np.isclose(j_body[:, 0], 12.0 - 2.25)]
    tgt, tn, _ = _split(_wall_points(rng), face_j + rng.normal(0.0, 0.01, face_j.shape), 0.1)
    src, _, on = _split(_move(_wall_points(rng), -t_true, 0.0, c),
                        _move(face_a + rng.normal(0.0, 0.01, face_a.shape), -t_true, 0.0, c), 0.1)
    fixed = visible_outline(a_rect, c, 0.1)
    s_fixed = visible_outline(_move(a_rect + c, -t_true, 0.0, c), a_xy, 0.1)
    args = (tgt, src, c, K * 0.4, K * math.radians(0.4), 0.01)
    reg = register(*args, RegistrationConfig(), fixed, tn, on, a_xy, s_fixed)
    assert reg.ok, reg.reason
    assert float(np.hypot(*(reg.t_xy - t_true))) <= K * reg.position_stddev_m
    assert not register(*args, RegistrationConfig(spoof_window_deg=0.0), fixed, tn, on, a_xy, s_fixed).ok


def test_an_attacker_outside_the_window_model_is_refused_with_the_walls_part_off() -> None:
    """Review of the walls' part: a spoofer that shifts *all* of A's wall returns (and its
    returns on j) 0.4 m across the street is outside the window model (``spoof_window_deg``):
    the walls then fix the wrong place and j, ahead, sees only A's front. With the walls'
    part off (``spoof_window_deg`` 0, the setting against such an attacker) it is refused."""
    rng = np.random.default_rng(9)
    a_xy, c = np.array([0.0, 0.0]), np.array([12.0, 0.0])
    t_true, shift = np.array([0.25, -0.15]), np.array([0.0, 0.4])
    a_rect = np.array([[2.25, 0.95], [-2.25, 0.95], [-2.25, -0.95], [2.25, -0.95]])
    face_a = _box_points(a_xy, 4.5, 1.9, 0.0)
    face_a = face_a[np.isclose(face_a[:, 0], 2.25)]
    face_j = _box_points(c, 4.5, 1.9, 0.0)
    face_j = face_j[np.isclose(face_j[:, 0], 12.0 - 2.25)]
    tgt, tn, _ = _split(_wall_points(rng) + shift, face_j + shift + rng.normal(0.0, 0.01, face_j.shape), 0.1)
    src, _, on = _split(_move(_wall_points(rng), -t_true, 0.0, c),
                        _move(face_a + rng.normal(0.0, 0.01, face_a.shape), -t_true, 0.0, c), 0.1)
    args = (tgt, src, c, K * 0.4, K * math.radians(0.4), 0.01)
    rest = (visible_outline(a_rect, c, 0.1), tn, on, a_xy, visible_outline(_move(a_rect + c, -t_true, 0.0, c), a_xy, 0.1))
    off = register(*args, RegistrationConfig(spoof_window_deg=0.0), *rest)
    assert not off.ok or float(np.hypot(*(off.t_xy - t_true))) <= K * off.position_stddev_m, off
