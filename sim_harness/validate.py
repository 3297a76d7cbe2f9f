"""Semantic checks of a parsed scenario: ids, references, geometry at t = 0, attack limits.

Called by :func:`sim_harness.scenario.parse_scenario`; raises ScenarioError naming the file,
the field and the problem.
"""

from __future__ import annotations

import math

from proto.keys import check_vehicle_id
from sim_harness.geometry import circle_footprint, convex_overlap, rect_footprint, wall_footprint


def vehicle_footprint(v) -> "np.ndarray":  # noqa: F821
    x, y, yaw = v.pose
    return rect_footprint(x, y, yaw, v.size.length_m, v.size.width_m)


def obstacle_footprint(o) -> "np.ndarray":  # noqa: F821
    if o.kind == "box":
        return rect_footprint(*o.position, o.yaw, o.size[0], o.size[1])
    return circle_footprint(*o.position, o.radius)


def attack_object_footprint(a) -> "np.ndarray":  # noqa: F821
    if a.size is not None:
        return rect_footprint(*a.center, a.yaw, a.size[0], a.size[1])
    return circle_footprint(*a.center, a.radius)


def validate_scenario(sc) -> None:
    from sim_harness.scenario import ScenarioError

    src = sc.source
    seen: dict[str, str] = {}
    for i, v in enumerate(sc.vehicles):
        try:
            check_vehicle_id(v.id)
        except ValueError as e:
            raise ScenarioError(src, f"vehicles[{i}].id", str(e)) from None
        if v.id in seen:
            raise ScenarioError(src, f"vehicles[{i}].id", f"duplicate id {v.id!r} (also {seen[v.id]})")
        seen[v.id] = f"vehicles[{i}]"
        if v.controller == "mpc" and v.goal is None:
            raise ScenarioError(src, f"vehicles[{i}].goal", "controller: mpc needs a goal")
        if v.lidar.height <= v.size.height_m:
            raise ScenarioError(src, f"vehicles[{i}].lidar.height",
                                f"the LiDAR ({v.lidar.height} m) must be mounted above the body ({v.size.height_m} m)")
    for i, o in enumerate(sc.obstacles):
        if o.id in seen or ":" in o.id:
            raise ScenarioError(src, f"obstacles[{i}].id", f"duplicate or reserved id {o.id!r}")
        seen[o.id] = f"obstacles[{i}]"
        if o.kind == "box" and o.size is None:
            raise ScenarioError(src, f"obstacles[{i}].size", "a box needs size: [length, width, height]")
        if o.kind == "box" and min(o.size) <= 0:
            raise ScenarioError(src, f"obstacles[{i}].size", "sizes must be positive")
    for k in sc.expect:
        if k not in {v.id for v in sc.vehicles}:
            raise ScenarioError(src, f"expect.{k}", "not a vehicle of this scene")
    if 1.0 / sc.lidar_rate_hz < sc.control_dt - 1e-12:
        raise ScenarioError(src, "lidar_rate_hz", f"a LiDAR period shorter than control_dt ({sc.control_dt} s)")
    if sc.duration_s < sc.control_dt:
        raise ScenarioError(src, "duration_s", "shorter than one control tick")
    _check_attack(sc, src)
    _check_overlaps(sc, src)


def _check_attack(sc, src: str) -> None:
    from sim_harness.scenario import ScenarioError

    a = sc.attack
    if a is None:
        for k, lab in sc.expect.items():
            if lab != "NONE":
                raise ScenarioError(src, f"expect.{k}", f"{lab} expected but the scene has no attack")
        return
    ids = [v.id for v in sc.vehicles]
    if a.victim not in ids:
        raise ScenarioError(src, "attack.victim", f"{a.victim!r} is not a vehicle (have {', '.join(ids)})")
    if a.end_s is not None and a.end_s <= a.start_s:
        raise ScenarioError(src, "attack.end_s", "must be after start_s")
    if a.point_budget < 1:
        raise ScenarioError(src, "attack.point_budget", "must be at least 1")
    if a.size is not None and (a.kind != "AO" or min(a.size) <= 0):
        raise ScenarioError(src, "attack.size", "only an AO object can be a box, with positive sizes")
    if a.track is not None:
        if a.kind != "PRA":
            raise ScenarioError(src, "attack.track", "only a PRA can follow an obstacle")
        if a.track not in {o.id for o in sc.obstacles}:
            raise ScenarioError(src, "attack.track", f"{a.track!r} is not an obstacle")
    if a.kind in ("NEO", "PRA"):
        if a.reflectivity != 1.0:
            raise ScenarioError(src, "attack.reflectivity", "only meaningful for AO")
        vx, vy, _ = sc.vehicle(a.victim).pose
        d = math.hypot(a.center[0] - vx, a.center[1] - vy)
        if d <= a.radius + 0.5:
            raise ScenarioError(src, "attack.center", f"the spoof cylinder ({d:.2f} m away) encloses the victim")
        width = math.degrees(2 * math.asin(min(1.0, a.radius / d)))
        if width > a.max_angle_deg:
            raise ScenarioError(src, "attack.radius", f"the spoof area spans {width:.1f} deg from the victim, "
                                f"more than max_angle_deg = {a.max_angle_deg}")
    for k, lab in sc.expect.items():
        ok = {"NEO": ("NEO", "NONE"), "PRA": ("PRA1", "PRA2", "PRA3", "NONE"), "AO": ("AO", "NONE")}[a.kind]
        if lab not in ok:
            raise ScenarioError(src, f"expect.{k}", f"{lab} impossible for a {a.kind} attack")


def _check_overlaps(sc, src: str) -> None:
    from sim_harness.scenario import ScenarioError

    items = [(f"vehicles[{i}]", vehicle_footprint(v)) for i, v in enumerate(sc.vehicles)]
    items += [(f"obstacles[{i}]", obstacle_footprint(o)) for i, o in enumerate(sc.obstacles)]
    if sc.attack is not None and sc.attack.kind == "AO":
        items.append(("attack", attack_object_footprint(sc.attack)))
    walls = [(f"map.walls[{i}]", wall_footprint(w.start_m, w.end_m, w.thickness_m)) for i, w in enumerate(sc.walls)]
    for i, (na, pa) in enumerate(items):
        for nb, pb in items[i + 1:] + walls:
            if convex_overlap(pa, pb):
                raise ScenarioError(src, na, f"overlaps {nb} at t = 0")
