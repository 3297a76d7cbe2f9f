"""Occupied areas U_jk (paper section 4.A) as published on ``v2v/v1/veh/{id}/occupied``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from proto.envelope import message
from proto.keys import check_vehicle_id
from proto.scan import MAX_COORD_M, Pose, _vid
from proto.wire import Reader, pack_array

AREA_TAGS = ("obstacle", "residual", "body")


@dataclass(frozen=True, eq=False)
class OccupiedArea:
    """One convex occupied area: vertices (n, 2) CCW in the world frame [m].

    ``tag``: ``obstacle`` (a detected box, U_jk), ``residual`` (a cluster of undetected
    points, U^u_j) or ``body`` (a vehicle's own reported body). ``inflation_m`` is the
    zeta_h (+ pose term) already applied to the polygon.
    """

    polygon_m: np.ndarray
    source_vehicle: str
    tag: str
    inflation_m: float

    def __post_init__(self) -> None:
        p = np.asarray(self.polygon_m, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 1 or not np.isfinite(p).all():
            raise ValueError("OccupiedArea.polygon_m must be a finite (n, 2) array, n >= 1")
        if self.tag not in AREA_TAGS:
            raise ValueError(f"OccupiedArea.tag {self.tag!r} not in {AREA_TAGS}")
        check_vehicle_id(self.source_vehicle)
        object.__setattr__(self, "polygon_m", p)

    def to_body(self) -> dict[str, Any]:
        return {"polygon_m": pack_array(self.polygon_m), "source_vehicle": self.source_vehicle,
                "tag": self.tag, "inflation_m": self.inflation_m}

    @classmethod
    def from_body(cls, r: Reader) -> "OccupiedArea":
        return cls(r.array("polygon_m", np.float64, (None, 2), max_elements=8192,
                           lo=-MAX_COORD_M, hi=MAX_COORD_M),
                   _vid(r, "source_vehicle"), r.str("tag", AREA_TAGS), r.float("inflation_m", 0.0, 100.0))


@message
@dataclass(frozen=True)
class OccupiedAreas:
    """All occupied areas of one vehicle's frame."""

    KIND = "OccupiedAreas"
    vehicle_id: str
    seq: int
    stamp_ns: int
    pose: Pose
    areas: tuple[OccupiedArea, ...]

    def __post_init__(self) -> None:
        check_vehicle_id(self.vehicle_id)

    def to_body(self) -> dict[str, Any]:
        return {"vehicle_id": self.vehicle_id, "seq": self.seq, "stamp_ns": self.stamp_ns,
                "pose": self.pose.to_body(), "areas": [a.to_body() for a in self.areas]}

    @classmethod
    def from_body(cls, r: Reader) -> "OccupiedAreas":
        return cls(_vid(r), r.int("seq", 0, 2**63 - 1), r.int("stamp_ns", 0, 2**63 - 1),
                   Pose.from_body(r.sub("pose")), tuple(r.list("areas", OccupiedArea.from_body)))
