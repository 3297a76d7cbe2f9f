"""Simulator family (harness -> vehicles): the default map, raw LiDAR, vehicle state, clock.

The harness plays the world; each vehicle receives only its own sensor data on
``sim/v1/veh/{id}/...`` (keys in :mod:`proto.keys`). Ground truth never crosses to a
vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from proto.envelope import message
from proto.keys import check_vehicle_id
from proto.scan import MAX_COORD_M, BodySize, Pose, SensorModel, _vid
from proto.wire import Reader, pack_array

#: bounds on SimLidar's localisation lag and odometry speed and yaw rate (a point-mass
#: vehicle's heading follows its velocity and may turn by pi in one 3 ms step near rest)
MAX_POSE_LAG_NS = 10_000_000_000
MAX_SPEED_MPS = 200.0
MAX_YAW_RATE_RADPS = 1000.0
#: the largest odometry displacement over the largest pose lag [m]
MAX_ODOM_DELTA_M = MAX_SPEED_MPS * MAX_POSE_LAG_NS / 1e9


@dataclass(frozen=True)
class Wall:
    """A wall segment of the default map: centre line ``start_m`` -> ``end_m``."""

    start_m: tuple[float, float]
    end_m: tuple[float, float]
    height_m: float = 4.0
    thickness_m: float = 0.5

    def __post_init__(self) -> None:
        vals = (*self.start_m, *self.end_m, self.height_m, self.thickness_m)
        if len(vals) != 6 or not all(math.isfinite(v) for v in vals):
            raise ValueError("Wall needs finite start_m, end_m (2 each), height_m, thickness_m")
        if self.height_m <= 0 or self.thickness_m <= 0:
            raise ValueError("Wall height_m and thickness_m must be positive")
        if math.dist(self.start_m, self.end_m) <= 0:
            raise ValueError("Wall start_m and end_m must differ")

    def to_body(self) -> dict[str, Any]:
        return {"start_m": list(self.start_m), "end_m": list(self.end_m),
                "height_m": self.height_m, "thickness_m": self.thickness_m}

    @classmethod
    def from_body(cls, r: Reader) -> "Wall":
        return cls(_pair(r, "start_m"), _pair(r, "end_m"),
                   r.float("height_m", 0.0, 1e3), r.float("thickness_m", 0.0, 1e3))


def _pair(r: Reader, key: str) -> tuple[float, float]:
    from proto.errors import WireError

    v = r._get(key)  # noqa: SLF001
    if not (isinstance(v, list) and len(v) == 2):
        raise WireError(f"{r.path}.{key}: expected [x, y]", "shape")
    rr = Reader({"x": v[0], "y": v[1]}, f"{r.path}.{key}", r.limits)
    return (rr.float("x", -MAX_COORD_M, MAX_COORD_M), rr.float("y", -MAX_COORD_M, MAX_COORD_M))


@message
@dataclass(frozen=True)
class SimMap:
    """The default map every vehicle knows (paper section 3.A): infrastructure to prune."""

    KIND = "SimMap"
    walls: tuple[Wall, ...] = ()
    name: str = ""

    def to_body(self) -> dict[str, Any]:
        return {"walls": [w.to_body() for w in self.walls], "name": self.name}

    @classmethod
    def from_body(cls, r: Reader) -> "SimMap":
        return cls(tuple(r.list("walls", Wall.from_body)), r.str("name", default=""))


@message
@dataclass(frozen=True, eq=False)
class SimLidar:
    """One raw organised scan for one vehicle (``sim/v1/veh/{id}/lidar``).

    ``ranges_m`` is (channels x columns) float32, NaN = no return; ``extra_points_m`` are
    (N, 3) off-grid returns in the sensor frame (what a spoofer injects off the beams).
    ``pose`` is the sensor pose the vehicle believes (shared pose noise applied by the
    harness); ``body_pose`` the matching body pose. They are the localisation estimate for
    ``stamp_ns - pose_lag_ns`` (localisation has latency); ``odom_twist`` = (v_x, v_y, yaw
    rate) [m/s, m/s, rad/s] in the world frame is the vehicle's odometry at ``stamp_ns``;
    ``odom_delta`` = (forward, left, yaw) [m, m, rad], when given, is the motion the odometry
    integrated over the lag, in the body frame at ``stamp_ns - pose_lag_ns`` (what a stack
    composes with its localisation estimate). The vehicle brings the pose to the stamp with
    the delta, or with the twist when there is none (services.node.localisation).

    ``ego_pose``, when given, is the sensor pose at ``stamp_ns`` in the frame of the
    vehicle's own state (``SimState``: what its controller steers by), exact: the harness's
    pose noise is on the *shared* poses (what ``pose`` carries and the vehicle sends its
    neighbours), and a vehicle's own returns are exact relative to itself. The vehicle places
    its own scan there (services.node.localisation.own_frame); without it ``pose`` serves both
    (the vehicle's own areas then carry its own stated error).
    """

    KIND = "SimLidar"
    vehicle_id: str
    seq: int
    stamp_ns: int
    pose: Pose
    body_pose: Pose
    body: BodySize
    sensor: SensorModel
    ranges_m: np.ndarray
    extra_points_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.float32))
    pose_lag_ns: int = 0
    odom_twist: tuple[float, float, float] = (0.0, 0.0, 0.0)
    odom_delta: tuple[float, float, float] | None = None
    ego_pose: Pose | None = None

    def __post_init__(self) -> None:
        check_vehicle_id(self.vehicle_id)
        if self.ego_pose is not None and not isinstance(self.ego_pose, Pose):
            raise ValueError(f"ego_pose must be None or a Pose, got {type(self.ego_pose).__name__}")
        if self.odom_delta is not None:
            dl = tuple(float(v) for v in self.odom_delta)
            if len(dl) != 3 or not all(math.isfinite(v) for v in dl) or max(abs(dl[0]), abs(dl[1])) > \
                    MAX_ODOM_DELTA_M or abs(dl[2]) > math.pi:
                raise ValueError(f"odom_delta must be None or 3 finite numbers (|dx|, |dy| <= {MAX_ODOM_DELTA_M} m,"
                                 f" |dyaw| <= pi), got {self.odom_delta!r}")
            object.__setattr__(self, "odom_delta", dl)
        if not 0 <= int(self.pose_lag_ns) <= MAX_POSE_LAG_NS:
            raise ValueError(f"pose_lag_ns must be in [0, {MAX_POSE_LAG_NS}], got {self.pose_lag_ns}")
        tw = tuple(float(v) for v in self.odom_twist)
        if len(tw) != 3 or not all(math.isfinite(v) for v in tw):
            raise ValueError(f"odom_twist must be 3 finite numbers, got {self.odom_twist!r}")
        object.__setattr__(self, "odom_twist", tw)
        r = np.asarray(self.ranges_m, dtype=np.float32)
        if r.shape != (self.sensor.channels, self.sensor.columns):
            raise ValueError(f"ranges_m shape {r.shape} != ({self.sensor.channels}, {self.sensor.columns})")
        e = np.asarray(self.extra_points_m, dtype=np.float32).reshape(-1, 3)
        object.__setattr__(self, "ranges_m", r)
        object.__setattr__(self, "extra_points_m", e)

    def to_body(self) -> dict[str, Any]:
        return {"vehicle_id": self.vehicle_id, "seq": self.seq, "stamp_ns": self.stamp_ns,
                "pose": self.pose.to_body(), "body_pose": self.body_pose.to_body(),
                "body": self.body.to_body(), "sensor": self.sensor.to_body(),
                "ranges_m": pack_array(self.ranges_m), "extra_points_m": pack_array(self.extra_points_m),
                "pose_lag_ns": int(self.pose_lag_ns), "odom_vx_mps": self.odom_twist[0],
                "odom_vy_mps": self.odom_twist[1], "odom_wz_radps": self.odom_twist[2],
                **({} if self.odom_delta is None else
                   {"odom_dx_m": self.odom_delta[0], "odom_dy_m": self.odom_delta[1],
                    "odom_dyaw_rad": self.odom_delta[2]}),
                **({} if self.ego_pose is None else {"ego_pose": self.ego_pose.to_body()})}

    @classmethod
    def from_body(cls, r: Reader) -> "SimLidar":
        sensor = SensorModel.from_body(r.sub("sensor"))
        ranges = r.array("ranges_m", np.float32, (sensor.channels, sensor.columns), finite=False,
                         lo=0.0, hi=sensor.max_range_m * 1.5)
        if np.isinf(ranges).any():
            from proto.errors import WireError
            raise WireError("SimLidar.ranges_m: infinite ranges", "non_finite")
        return cls(_vid(r), r.int("seq", 0, 2**63 - 1), r.int("stamp_ns", 0, 2**63 - 1),
                   Pose.from_body(r.sub("pose")), Pose.from_body(r.sub("body_pose")),
                   BodySize.from_body(r.sub("body")), sensor, ranges,
                   r.array("extra_points_m", np.float32, (None, 3), max_elements=300_000,
                           lo=-2000.0, hi=2000.0),
                   r.int("pose_lag_ns", 0, MAX_POSE_LAG_NS, default=0),
                   (r.float("odom_vx_mps", -MAX_SPEED_MPS, MAX_SPEED_MPS, default=0.0),
                    r.float("odom_vy_mps", -MAX_SPEED_MPS, MAX_SPEED_MPS, default=0.0),
                    r.float("odom_wz_radps", -MAX_YAW_RATE_RADPS, MAX_YAW_RATE_RADPS, default=0.0)),
                   _odom_delta(r), Pose.from_body(r.sub("ego_pose")) if r.has("ego_pose") else None)


def _odom_delta(r: Reader) -> tuple[float, float, float] | None:
    """SimLidar's optional ``odom_delta``: all three keys, or none (then None)."""
    keys_lims = (("odom_dx_m", MAX_ODOM_DELTA_M), ("odom_dy_m", MAX_ODOM_DELTA_M), ("odom_dyaw_rad", math.pi))
    present = [r.has(k) for k, _ in keys_lims]
    if not any(present):
        return None
    if not all(present):
        from proto.errors import WireError
        raise WireError("SimLidar: odom_dx_m, odom_dy_m and odom_dyaw_rad come together", "params")
    dx, dy, dyaw = (r.float(k, -lim, lim) for k, lim in keys_lims)
    return dx, dy, dyaw


CONTROL_MODELS = ("none", "double_integrator", "bicycle")


@message
@dataclass(frozen=True, eq=False)
class SimState:
    """A vehicle's own dynamic state at one control tick (``sim/v1/veh/{id}/state``).

    ``x`` follows ``model``: double integrator (x, y, vx, vy) or bicycle (phi, x, y)
    (paper eq. 3 and section 5.B); ``goal_m`` is the reach-avoid goal (NaN: keep lane).
    The vehicle answers every SimState with a ControlCommand carrying the same ``tick``.
    """

    KIND = "SimState"
    vehicle_id: str
    tick: int
    stamp_ns: int
    model: str
    x: np.ndarray
    goal_m: np.ndarray
    lidar_seq: int = -1
    """Seq of the latest SimLidar sent before this tick (-1: none yet)."""
    lockstep: bool = False
    """The harness waits for this tick's command: compute it from frame ``lidar_seq``'s
    FDII (deterministic), rather than from whatever region is newest (wall clock)."""

    def __post_init__(self) -> None:
        check_vehicle_id(self.vehicle_id)
        if self.model not in CONTROL_MODELS:
            raise ValueError(f"SimState.model {self.model!r} not in {CONTROL_MODELS}")
        object.__setattr__(self, "x", np.asarray(self.x, dtype=np.float64).reshape(-1))
        object.__setattr__(self, "goal_m", np.asarray(self.goal_m, dtype=np.float64).reshape(2))

    def to_body(self) -> dict[str, Any]:
        return {"vehicle_id": self.vehicle_id, "tick": self.tick, "stamp_ns": self.stamp_ns,
                "model": self.model, "x": pack_array(self.x), "goal_m": pack_array(self.goal_m),
                "lidar_seq": self.lidar_seq, "lockstep": self.lockstep}

    @classmethod
    def from_body(cls, r: Reader) -> "SimState":
        return cls(_vid(r), r.int("tick", 0, 2**63 - 1), r.int("stamp_ns", 0, 2**63 - 1),
                   r.str("model", CONTROL_MODELS),
                   r.array("x", np.float64, (None,), max_elements=16, lo=-MAX_COORD_M, hi=MAX_COORD_M),
                   r.array("goal_m", np.float64, (2,), finite=False),
                   r.int("lidar_seq", -1, 2**63 - 1, default=-1), r.bool("lockstep", default=False))


@message
@dataclass(frozen=True)
class SimClock:
    """Harness clock on ``sim/v1/clock``: tick, simulated stamp, and whether the run ended."""

    KIND = "SimClock"
    tick: int
    stamp_ns: int
    running: bool = True

    def to_body(self) -> dict[str, Any]:
        return {"tick": self.tick, "stamp_ns": self.stamp_ns, "running": self.running}

    @classmethod
    def from_body(cls, r: Reader) -> "SimClock":
        return cls(r.int("tick", 0, 2**63 - 1), r.int("stamp_ns", 0, 2**63 - 1), r.bool("running"))
