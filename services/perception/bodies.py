"""Reported vehicle bodies: points on a vehicle that reports its pose and size are explained."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from proto.scan import BodySize, Pose
from services.perception.geometry import halfplanes, hbar, oriented_rectangle


@dataclass(frozen=True)
class KnownBody:
    """A vehicle's reported body: id, body-centre pose, size and its stated pose 1-sigma."""

    vehicle_id: str
    pose: Pose
    size: BodySize
    position_stddev_m: float = 0.0
    yaw_stddev_rad: float = 0.0

    def __post_init__(self) -> None:
        for v in (self.pose.x_m, self.pose.y_m, self.pose.yaw_rad, self.position_stddev_m, self.yaw_stddev_rad):
            if not math.isfinite(v):
                raise ValueError(f"KnownBody {self.vehicle_id!r}: non-finite pose or stddev")
        if self.position_stddev_m < 0 or self.yaw_stddev_rad < 0:
            raise ValueError(f"KnownBody {self.vehicle_id!r}: negative stddev")

    @cached_property
    def footprint_m(self) -> np.ndarray:
        """P(body): the body's footprint rectangle in the world frame (built once per body, read-only)."""
        fp = oriented_rectangle(np.array([self.pose.x_m, self.pose.y_m]), self.size.length_m,
                                self.size.width_m, self.pose.yaw_rad)
        fp.setflags(write=False)
        return fp

    @cached_property
    def footprint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) corner of P(body)'s axis-aligned bounding box (footprint_m.min / max over axis 0)."""
        fp = self.footprint_m
        return fp.min(axis=0), fp.max(axis=0)

    @cached_property
    def footprint_halfplanes(self) -> tuple[np.ndarray, np.ndarray]:
        """(a_l, b_l) of P(body) (geometry.halfplanes), as points_in_convex builds them on every call."""
        return halfplanes(self.footprint_m)

    def pose_margin_m(self, k_sigma: float) -> float:
        """Bound on how far the reported footprint may be off: k (sigma_pos + sigma_yaw * half-diagonal)."""
        half_diag = 0.5 * math.hypot(self.size.length_m, self.size.width_m)
        return k_sigma * (self.position_stddev_m + self.yaw_stddev_rad * half_diag)


def as_known_bodies(known_bodies) -> list[KnownBody]:  # noqa: ANN001
    """Accept KnownBody or (vehicle_id, body_pose, BodySize[, sigma_pos, sigma_yaw]) tuples."""
    out: list[KnownBody] = []
    for kb in known_bodies or ():
        if isinstance(kb, KnownBody):
            out.append(kb)
            continue
        if not isinstance(kb, (tuple, list)) or len(kb) not in (3, 5):
            raise ValueError(f"known body must be (vehicle_id, Pose, BodySize[, sigma_pos, sigma_yaw]), got {kb!r}")
        if not isinstance(kb[1], Pose) or not isinstance(kb[2], BodySize):
            raise ValueError(f"known body {kb[0]!r}: expected a Pose and a BodySize")
        out.append(KnownBody(str(kb[0]), kb[1], kb[2], *(float(x) for x in kb[3:])))
    return out


def body_point_mask(points_m: np.ndarray, body: KnownBody, tol_m: float, among: np.ndarray | None = None
                    ) -> np.ndarray:
    """Points of O(x, S) explained by a reported body: inside its footprint + tol, below its top + tol.

    ``among`` (a mask over the points): only those may be explained; the same mask as
    body_point_mask(points_m[among]) placed back, without copying the points."""
    if points_m.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    f_lo, f_hi = body.footprint_bounds
    lo, hi = f_lo - tol_m - 1e-6, f_hi + tol_m + 1e-6  # cheap pre-test, a superset
    # the pre-test along x on every point, the rest (y, height, ``among``) on those only
    x = points_m[:, 0]
    m = x >= lo[0]
    m &= x <= hi[0]
    idx = np.flatnonzero(m)
    if idx.size:
        q = points_m[idx]
        keep = (q[:, 2] <= body.size.height_m + tol_m) & (q[:, 1] >= lo[1]) & (q[:, 1] <= hi[1])
        if among is not None:
            keep &= among[idx]
        m[idx] = keep
        idx = idx[keep]
    if idx.size:
        a, b = body.footprint_halfplanes  # points_in_convex(., fp, tol_m) with fp's half-planes built once
        m[idx] = hbar(points_m[idx, :2], a, b) <= tol_m
    return m
