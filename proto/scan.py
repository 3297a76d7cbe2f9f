"""Scan family: the sender's pose, body and sensor model, and the encoded organised scan.

A ``ScanFrame`` is what crosses the V2V link: the organised range image (channels x
columns, NaN = no return) compressed by :mod:`proto.scan_codec`, possibly cropped to a
window of columns (``column_start``/``column_count``, wrapping around the azimuth seam),
plus everything a receiver needs to rebuild the world-frame observation O(x_j, S_j) of the
paper (section 3.A) and its noise bound zeta_n and resolution (for zeta_h, section 4.A).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from proto.envelope import message
from proto.keys import check_vehicle_id
from proto.wire import Reader, pack_array

#: Absolute coordinate bound on the wire [m]; semantic plausibility is checked by the node.
MAX_COORD_M = 1.0e6


def _vid(r: Reader, key: str = "vehicle_id") -> str:
    from proto.errors import WireError

    v = r.str(key)
    try:
        return check_vehicle_id(v)
    except ValueError as e:
        raise WireError(f"{r.path}.{key}: {e}", "range") from None


@dataclass(frozen=True)
class Pose:
    """Sensor or body pose in the world frame (z = 0 on the ground, yaw about +z)."""

    x_m: float
    y_m: float
    z_m: float = 0.0
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        for n in ("x_m", "y_m", "z_m", "yaw_rad"):
            v = getattr(self, n)
            if not math.isfinite(v):
                raise ValueError(f"Pose.{n} must be finite, got {v}")

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])

    def to_body(self) -> dict[str, Any]:
        return {"x_m": self.x_m, "y_m": self.y_m, "z_m": self.z_m, "yaw_rad": self.yaw_rad}

    @classmethod
    def from_body(cls, r: Reader) -> "Pose":
        return cls(r.float("x_m", -MAX_COORD_M, MAX_COORD_M), r.float("y_m", -MAX_COORD_M, MAX_COORD_M),
                   r.float("z_m", -1e4, 1e4), r.float("yaw_rad", -1e3, 1e3))


@dataclass(frozen=True)
class BodySize:
    """Vehicle body box [m]; with the pose it explains the sender's own body in others' scans."""

    length_m: float = 4.7
    width_m: float = 1.9
    height_m: float = 1.5

    def __post_init__(self) -> None:
        for n in ("length_m", "width_m", "height_m"):
            v = getattr(self, n)
            if not (math.isfinite(v) and 0.0 < v <= 30.0):
                raise ValueError(f"BodySize.{n} must be in (0, 30] m, got {v}")

    def to_body(self) -> dict[str, Any]:
        return {"length_m": self.length_m, "width_m": self.width_m, "height_m": self.height_m}

    @classmethod
    def from_body(cls, r: Reader) -> "BodySize":
        return cls(r.float("length_m", 0.0, 30.0), r.float("width_m", 0.0, 30.0),
                   r.float("height_m", 0.0, 30.0))


@dataclass(frozen=True, eq=False)
class SensorModel:
    """Spinning LiDAR model (CARLA ``sensor.lidar.ray_cast`` semantics).

    Column c looks at azimuth ``azimuth_start_rad + c * azimuth_step_rad`` in the sensor
    frame (x forward, y left); channel i at elevation ``elevation_rad[i]``.
    """

    elevation_rad: np.ndarray
    """Elevation of each channel [rad], shape (channels,)."""
    azimuth_start_rad: float
    """Azimuth of column 0 [rad]."""
    azimuth_step_rad: float
    """Horizontal angular resolution, azimuth increment between columns [rad]."""
    columns: int
    """Columns of the full scan (one revolution)."""
    max_range_m: float
    """Maximum range [m]; beyond it there is no return."""
    noise_bound_m: float
    """zeta_n: bound on the range noise [m] (e.g. 3 sigma)."""
    pose_position_stddev_m: float = 0.0
    """Stated 1-sigma uncertainty of the shared position [m] (0 for the receiver's own)."""
    pose_yaw_stddev_rad: float = 0.0
    """Stated 1-sigma uncertainty of the shared yaw [rad]."""

    def __post_init__(self) -> None:
        el = np.asarray(self.elevation_rad, dtype=np.float64)
        if el.ndim != 1 or not (1 <= el.size <= 256) or not np.isfinite(el).all() \
                or np.abs(el).max() > math.pi / 2:
            raise ValueError("SensorModel.elevation_rad must be 1..256 finite angles within +-pi/2")
        object.__setattr__(self, "elevation_rad", el)
        if not (1 <= int(self.columns) <= 8192):
            raise ValueError(f"SensorModel.columns must be in [1, 8192], got {self.columns}")
        if not (math.isfinite(self.azimuth_step_rad) and 0 < self.azimuth_step_rad <= 2 * math.pi):
            raise ValueError("SensorModel.azimuth_step_rad must be in (0, 2 pi]")
        if not (math.isfinite(self.azimuth_start_rad) and abs(self.azimuth_start_rad) <= 4 * math.pi):
            raise ValueError("SensorModel.azimuth_start_rad must be finite")
        if not (math.isfinite(self.max_range_m) and 0 < self.max_range_m <= 1000):
            raise ValueError("SensorModel.max_range_m must be in (0, 1000] m")
        for n in ("noise_bound_m", "pose_position_stddev_m", "pose_yaw_stddev_rad"):
            v = getattr(self, n)
            if not (math.isfinite(v) and 0 <= v <= 100):
                raise ValueError(f"SensorModel.{n} must be in [0, 100], got {v}")

    @property
    def channels(self) -> int:
        return int(self.elevation_rad.size)

    def azimuth_rad(self, column_start: int = 0, column_count: int | None = None) -> np.ndarray:
        """Azimuth of columns ``column_start .. column_start + count - 1`` (wrapping)."""
        n = self.columns if column_count is None else column_count
        c = (column_start + np.arange(n)) % self.columns
        return self.azimuth_start_rad + c * self.azimuth_step_rad

    def without_pose_error(self) -> "SensorModel":
        """The same sensor with no stated pose error (data taken as exact in its frame)."""
        return replace(self, pose_position_stddev_m=0.0, pose_yaw_stddev_rad=0.0)

    @property
    def elevation_step_rad(self) -> float:
        """Largest gap between adjacent channels [rad] (vertical resolution)."""
        if self.channels < 2:
            return 0.0
        return float(np.max(np.abs(np.diff(np.sort(self.elevation_rad)))))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, SensorModel) and self.to_body() == other.to_body()

    def to_body(self) -> dict[str, Any]:
        return {"elevation_rad": pack_array(self.elevation_rad.astype(np.float64)),
                "azimuth_start_rad": self.azimuth_start_rad, "azimuth_step_rad": self.azimuth_step_rad,
                "columns": int(self.columns), "max_range_m": self.max_range_m,
                "noise_bound_m": self.noise_bound_m,
                "pose_position_stddev_m": self.pose_position_stddev_m,
                "pose_yaw_stddev_rad": self.pose_yaw_stddev_rad}

    @classmethod
    def from_body(cls, r: Reader) -> "SensorModel":
        return cls(r.array("elevation_rad", np.float64, (None,), max_elements=256,
                           lo=-math.pi / 2, hi=math.pi / 2),
                   r.float("azimuth_start_rad", -4 * math.pi, 4 * math.pi),
                   r.float("azimuth_step_rad", 1e-6, 2 * math.pi),
                   r.int("columns", 1, 8192), r.float("max_range_m", 1e-3, 1000.0),
                   r.float("noise_bound_m", 0.0, 100.0),
                   r.float("pose_position_stddev_m", 0.0, 100.0, default=0.0),
                   r.float("pose_yaw_stddev_rad", 0.0, 100.0, default=0.0))


@message
@dataclass(frozen=True)
class ScanFrame:
    """One vehicle's LiDAR frame on ``v2v/v1/veh/{id}/scan`` (published or a query reply).

    ``scan`` holds :func:`proto.scan_codec.encode_scan` bytes of a (channels x
    column_count) range image whose column 0 is full-scan column ``column_start``.
    """

    KIND = "ScanFrame"
    vehicle_id: str
    seq: int
    stamp_ns: int
    pose: Pose
    """Sensor pose in the world frame (z = mount height)."""
    body_pose: Pose
    """Body centre pose in the world frame (for explaining the sender's own body)."""
    body: BodySize
    sensor: SensorModel
    scan: bytes
    column_start: int = 0
    column_count: int = 0
    """Columns carried; 0 is invalid on the wire (use sensor.columns for a full frame)."""

    def __post_init__(self) -> None:
        check_vehicle_id(self.vehicle_id)
        if not (0 <= self.column_start < self.sensor.columns and 1 <= self.column_count <= self.sensor.columns):
            raise ValueError(f"column window [{self.column_start}, +{self.column_count}) does not fit "
                             f"{self.sensor.columns} columns")
        if self.seq < 0 or self.stamp_ns < 0:
            raise ValueError("seq and stamp_ns must be non-negative")

    def to_body(self) -> dict[str, Any]:
        return {"vehicle_id": self.vehicle_id, "seq": self.seq, "stamp_ns": self.stamp_ns,
                "pose": self.pose.to_body(), "body_pose": self.body_pose.to_body(),
                "body": self.body.to_body(), "sensor": self.sensor.to_body(), "scan": self.scan,
                "column_start": self.column_start, "column_count": self.column_count}

    @classmethod
    def from_body(cls, r: Reader) -> "ScanFrame":
        return cls(_vid(r), r.int("seq", 0, 2**63 - 1), r.int("stamp_ns", 0, 2**63 - 1),
                   Pose.from_body(r.sub("pose")), Pose.from_body(r.sub("body_pose")),
                   BodySize.from_body(r.sub("body")), SensorModel.from_body(r.sub("sensor")),
                   r.bytes("scan", max_len=r.limits.max_message_bytes),
                   r.int("column_start", 0, 8191), r.int("column_count", 1, 8192))
