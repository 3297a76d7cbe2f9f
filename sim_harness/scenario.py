"""Scenario files (YAML): schema, defaults, loading and validation.

One place reads scenario files. Unknown fields are an error, and every error names the
file, the field (``vehicles[1].lidar.channels``) and the problem. The schema is the one of
issue 4 (see ``scenarios/paper/*.yaml``); omitted vehicle fields take the defaults of
:class:`VehicleConfig` and :class:`sim_harness.lidar.LidarConfig`. Additions to the issue's
schema: ``comm_range`` (V2V range [m]), per vehicle ``dynamics`` and ``wheelbase``, per
obstacle ``reflectivity``, and per attack ``point_budget``, ``max_angle_deg``,
``reflectivity``, ``size`` and ``yaw`` (AO object as a box), ``track``, ``standoff_m`` and
``spoof_points`` (PRA).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from proto.scan import BodySize
from proto.sim import Wall
from sim_harness.lidar import LidarConfig
from sim_harness.schema import (Obj, ScenarioError, choice, dataclass_from, integer, num, positive, raise_,  # noqa: F401
                                 string, vec)

ATTACK_KINDS = ("NEO", "PRA", "AO")
LABELS = ("NONE", "NEO", "PRA1", "PRA2", "PRA3", "AO")
OBSTACLE_KINDS = ("pedestrian", "cylinder", "box")
CONTROLLERS = ("none", "mpc")
DYNAMICS = ("bicycle", "double_integrator")


@dataclass(frozen=True)
class VehicleConfig:
    id: str
    pose: tuple[float, float, float]
    """x [m], y [m], yaw [rad] of the body centre, world frame."""
    size: BodySize = BodySize()
    speed: float = 0.0
    controller: str = "none"
    goal: tuple[float, float] | None = None
    dynamics: str = "bicycle"
    wheelbase: float = 4.0
    """Paper section 5.B uses l = 4 m."""
    lidar: LidarConfig = LidarConfig()


@dataclass(frozen=True)
class ObstacleConfig:
    id: str
    kind: str
    position: tuple[float, float]
    radius: float = 0.3
    height: float = 1.8
    size: tuple[float, float, float] | None = None
    yaw: float = 0.0
    velocity: tuple[float, float] = (0.0, 0.0)
    reflectivity: float = 1.0


@dataclass(frozen=True)
class AttackConfig:
    kind: str
    victim: str
    center: tuple[float, float]
    radius: float = 1.0
    height: float = 1.8
    start_s: float = 0.0
    end_s: float | None = None
    point_budget: int = 200
    """NEO: most points the spoofer can inject per frame (published attacks: about 200)."""
    max_angle_deg: float = 45.0
    """Widest horizontal angle the spoofer covers (NEO/PRA)."""
    reflectivity: float = 1.0
    """AO: reflectivity of the object's surface (low -> sparse returns)."""
    size: tuple[float, float, float] | None = None
    """AO: a box (length, width, height) instead of a cylinder."""
    yaw: float = 0.0
    track: str | None = None
    """PRA: an obstacle id to keep hidden. The spoof cylinder then follows the victim, on its
    sensor's line of sight to that obstacle, ``standoff_m`` ahead (``center`` is only where
    it starts); a frame where it cannot sit between them within ``max_angle_deg`` is not
    attacked (see :func:`sim_harness.attacker.tracking_center`)."""
    standoff_m: float = 4.0
    spoof_points: int | None = None
    """PRA: how many spoofed returns the victim's scan records per frame. None: one per
    removed beam (the paper's simulation, section 5.A: Gaussian noise in the cylinder). A
    number: a sparse pattern; the true return of every beam through the cylinder is still
    discarded (the spoofer's pulse arrives first), but only this many of the spoofer's
    returns are recorded (the rest are shaped or timed so that the LiDAR rejects them):
    fewer than the detector's ``min_box_points`` are never boxed, yet they are the points
    e' between the victim and the obstacle that the paper's theorem needs (the residual)."""

    def active(self, t_s: float) -> bool:
        return t_s >= self.start_s and (self.end_s is None or t_s < self.end_s)


@dataclass(frozen=True)
class NoiseConfig:
    pose_position_stddev: float = 0.0
    pose_yaw_stddev: float = 0.0
    latency_ms: float = 0.0


@dataclass(frozen=True)
class Scenario:
    name: str
    vehicles: tuple[VehicleConfig, ...]
    seed: int = 0
    duration_s: float = 1.0
    lidar_rate_hz: float = 10.0
    control_dt: float = 0.03
    comm_range: float = 100.0
    walls: tuple[Wall, ...] = ()
    obstacles: tuple[ObstacleConfig, ...] = ()
    attack: AttackConfig | None = None
    noise: NoiseConfig = NoiseConfig()
    expect: dict[str, str] = field(default_factory=dict)
    source: str = "<memory>"

    def vehicle(self, vid: str) -> VehicleConfig:
        for v in self.vehicles:
            if v.id == vid:
                return v
        raise KeyError(vid)


def _lidar(v: Any, path: str, src: str) -> LidarConfig:
    o = Obj(v, path, src)
    opt = lambda x, p="": None if x is None else num(x)  # noqa: E731
    convs = {"channels": integer, "upper_fov": num, "lower_fov": num, "horizontal_resolution": opt,
             "points_per_second": opt, "rotation_frequency": opt, "range": num, "height": num,
             "noise_stddev": num, "dropoff_general_rate": num, "dropoff_intensity_limit": num,
             "dropoff_zero_intensity": num, "atmosphere_attenuation_rate": num}
    if "points_per_second" in o.d and "horizontal_resolution" not in o.d:
        o.d = {**o.d, "horizontal_resolution": None}
    return dataclass_from(LidarConfig, o, convs)


def parse_scenario(data: Any, source: str = "<memory>") -> Scenario:
    """Build and validate a :class:`Scenario` from parsed YAML; ScenarioError on any problem."""
    from sim_harness.validate import validate_scenario

    top = Obj(data, "", source)
    vehicles = []
    for i, vd in enumerate(top.get("vehicles", lambda v, p: v if isinstance(v, list) and v else
                                   raise_(ValueError("expected a non-empty list")))):
        o = Obj(vd, f"vehicles[{i}]", source)
        size = o.get("size", vec(3), None)
        lid = o.get("lidar", lambda v, p: _lidar(v, p, source), LidarConfig())
        vehicles.append(VehicleConfig(
            id=o.get("id", string), pose=o.get("pose", vec(3)),
            size=_body(size, o) if size else BodySize(), speed=o.get("speed", num, 0.0),
            controller=o.get("controller", choice(CONTROLLERS), "none"), goal=o.get("goal", vec(2), None),
            dynamics=o.get("dynamics", choice(DYNAMICS), "bicycle"),
            wheelbase=o.get("wheelbase", positive(0.5, 10.0), 4.0), lidar=lid))
        o.done()
    obstacles = []
    for i, od in enumerate(top.get("obstacles", lambda v, p: v if isinstance(v, list) else
                                   raise_(ValueError("expected a list")), [])):
        o = Obj(od, f"obstacles[{i}]", source)
        obstacles.append(ObstacleConfig(
            id=o.get("id", string), kind=o.get("kind", choice(OBSTACLE_KINDS)),
            position=o.get("position", vec(2)), radius=o.get("radius", positive(0.0, 20.0), 0.3),
            height=o.get("height", positive(0.0, 20.0), 1.8), size=o.get("size", vec(3), None),
            yaw=o.get("yaw", num, 0.0), velocity=o.get("velocity", vec(2), (0.0, 0.0)),
            reflectivity=o.get("reflectivity", positive(0.0, 1.0), 1.0)))
        o.done()
    walls = ()
    if "map" in top.d:
        mo = top.get("map", lambda v, p: Obj(v, "map", source))
        walls = tuple(_wall(w, f"map.walls[{i}]", source)
                      for i, w in enumerate(mo.get("walls", lambda v, p: v if isinstance(v, list)
                                                   else raise_(ValueError("expected a list")), [])))
        mo.done()
    attack = None
    if top.d.get("attack") is not None:
        o = top.get("attack", lambda v, p: Obj(v, "attack", source))
        attack = AttackConfig(
            kind=o.get("kind", choice(ATTACK_KINDS)), victim=o.get("victim", string),
            center=o.get("center", vec(2)), radius=o.get("radius", positive(0.0, 20.0), 1.0),
            height=o.get("height", positive(0.0, 20.0), 1.8), start_s=o.get("start_s", positive(0.0, strict=False), 0.0),
            end_s=o.get("end_s", positive(0.0), None), point_budget=o.get("point_budget", integer, 200),
            max_angle_deg=o.get("max_angle_deg", positive(0.0, 360.0), 45.0),
            reflectivity=o.get("reflectivity", positive(0.0, 1.0), 1.0), size=o.get("size", vec(3), None),
            yaw=o.get("yaw", num, 0.0), track=o.get("track", string, None),
            standoff_m=o.get("standoff_m", positive(0.5, 100.0), 4.0),
            spoof_points=o.get("spoof_points", _spoof_points, None))
        o.done()
    else:
        top.used.add("attack")
    noise = NoiseConfig()
    if "noise" in top.d:
        o = top.get("noise", lambda v, p: Obj(v, "noise", source))
        noise = NoiseConfig(o.get("pose_position_stddev", positive(0.0, 10.0, strict=False), 0.0),
                            o.get("pose_yaw_stddev", positive(0.0, 1.0, strict=False), 0.0),
                            o.get("latency_ms", positive(0.0, 10_000.0, strict=False), 0.0))
        o.done()
    expect = top.get("expect", lambda v, p: _expect(v, p, source), {})
    sc = Scenario(
        name=top.get("name", string), vehicles=tuple(vehicles), seed=top.get("seed", integer, 0),
        duration_s=top.get("duration_s", positive(0.0, 3600.0), 1.0),
        lidar_rate_hz=top.get("lidar_rate_hz", positive(0.0, 100.0), 10.0),
        control_dt=top.get("control_dt", positive(0.0, 1.0), 0.03), comm_range=top.get("comm_range", positive(0.0), 100.0),
        walls=walls, obstacles=tuple(obstacles), attack=attack, noise=noise, expect=expect, source=source)
    top.done()
    validate_scenario(sc)
    return sc


def _spoof_points(v: Any, p: str = "") -> int:
    n = integer(v, p)
    if n < 1:
        raise ValueError(f"expected an integer >= 1 (omit it for one return per removed beam), got {n}")
    return n


def _body(size: tuple, o: Obj) -> BodySize:
    try:
        return BodySize(*size)
    except ValueError as e:
        raise o.fail("size", str(e)) from None


def _wall(v: Any, path: str, src: str) -> Wall:
    o = Obj(v, path, src)
    args = (o.get("start", vec(2)), o.get("end", vec(2)), o.get("height", positive(0.0, 100.0), 4.0),
            o.get("thickness", positive(0.0, 100.0), 0.5))
    o.done()
    try:
        return Wall(*args)
    except ValueError as e:
        raise ScenarioError(src, path, str(e)) from None


def _expect(v: Any, path: str, src: str) -> dict[str, str]:
    if not isinstance(v, dict):
        raise ScenarioError(src, path, "expected a mapping vehicle id -> label")
    out = {}
    for k, lab in v.items():
        if lab not in LABELS:
            raise ScenarioError(src, f"{path}.{k}", f"expected one of {', '.join(LABELS)}, got {lab!r}")
        out[str(k)] = lab
    return out


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate one scenario file; ScenarioError naming the file on any problem."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise ScenarioError(str(p), "", f"cannot read: {e.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(str(p), "", f"not valid YAML: {e}") from None
    return parse_scenario(data, str(p))
