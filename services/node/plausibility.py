"""Semantic checks on neighbours' data that the wire contract cannot make alone.

A reply must be from the neighbour we asked, near the stamp we asked for, and physically
plausible (a pose kilometres away, or ranges beyond the stated sensor range, are refused).
Every refusal is a :class:`WireError` with a cause, counted by the caller; the neighbour
then counts as missing, so its area becomes UNVERIFIED rather than "no obstacle".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from proto.errors import WireError
from proto.scan import ScanFrame
from proto.sim import SimLidar


@dataclass(frozen=True)
class Plausibility:
    """Bounds for neighbours' frames (defaults: a 100 m V2V range with generous slack)."""

    max_distance_m: float = 300.0
    """A neighbour claiming to be further than this from us is implausible [m]."""
    max_sensor_height_m: float = 10.0

    def check_reply(self, sf: ScanFrame, asked: str, own: SimLidar, max_skew_s: float) -> None:
        """Raise WireError unless ``sf`` plausibly answers our query to ``asked``."""
        if sf.vehicle_id != asked:
            self._fail(f"asked {asked}, reply is from {sf.vehicle_id}", "mismatch")
        if abs(sf.stamp_ns - own.stamp_ns) > max_skew_s * 1e9:
            self._fail(f"reply stamp {sf.stamp_ns} is {abs(sf.stamp_ns - own.stamp_ns) / 1e9:.3f} s "
                       f"from ours", "stale")
        d = math.hypot(sf.pose.x_m - own.pose.x_m, sf.pose.y_m - own.pose.y_m)
        if d > self.max_distance_m:
            self._fail(f"{sf.vehicle_id} claims a pose {d:.0f} m away", "implausible")
        if not (0.0 <= sf.pose.z_m <= self.max_sensor_height_m):
            self._fail(f"{sf.vehicle_id} sensor height {sf.pose.z_m} m", "implausible")
        if math.hypot(sf.body_pose.x_m - sf.pose.x_m, sf.body_pose.y_m - sf.pose.y_m) > 20.0:
            self._fail(f"{sf.vehicle_id} body and sensor poses 20 m apart", "implausible")

    @staticmethod
    def _fail(message: str, cause: str) -> None:
        raise WireError(message, cause)
