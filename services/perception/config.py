"""PerceptionConfig: the stated bounds and object priors of the perception pipeline."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


@dataclass(frozen=True)
class PerceptionConfig:
    """Bounds and priors (paper section 4.A); every tolerance below is a stated bound.

    ``zeta_z_m`` is the paper's zeta^z (ground if o^z <= zeta^z). ``k_sigma`` turns the
    stated 1-sigma pose uncertainties into bounds (3 sigma). The box priors say what the
    geometric detector calls an object.
    """

    zeta_z_m: float = 0.2
    """zeta^z: altitude estimation error bound; points with z <= zeta^z are ground [m]."""
    k_sigma: float = 3.0
    """Stated 1-sigma pose uncertainties are turned into bounds k_sigma * sigma."""
    map_margin_m: float = 0.15
    """Extra margin around default-map walls when pruning (wall surface roughness) [m]."""
    cluster_cell_m: float = 0.4
    """Grid cell of the 2-D connected-component clustering (8-connected) [m]."""
    min_box_points: int = 8
    """Detector prior: fewest points in a box."""
    min_box_height_m: float = 0.5
    """Detector prior: a box's highest point is at least this tall [m]."""
    min_box_height_bound_m: float = 0.0
    """Detector prior on the sampled top (0: off): a cluster whose highest return is below
    ``min_box_height_m`` is still a box when the highest its surface can reach between the
    beams (detector.top_bound_m: the next beam above each point, at that point's distance)
    is at least this [m]. At ``min_box_height_m`` the height prior misses no object of that
    height for lack of samples; but the AO objects of the suite (0.5-0.65 m) are missed
    only that way, so there it leaves no AO scene (see README, issue 9)."""
    max_box_height_m: float = 4.5
    max_box_length_m: float = 12.0
    max_box_width_m: float = 4.0
    max_points_per_beam: float = 1.5
    """Detector prior (surface): a real surface gives at most one return per beam, so a
    cluster with more points than distinct beam directions is a volume, not an object."""
    min_obstacle_height_m: float = 0.5
    """Smallest obstacle height the system guarantees to see; sets how far silence is
    evidence (ground-sample density, see services.fdii.visibility) [m]."""
    min_residual_points: int = 3
    """Residual clusters with fewer points are dropped as clutter (never boxes)."""
    body_margin_m: float = 0.2
    """Margin around a reported vehicle body when explaining points on it [m]."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"PerceptionConfig.{f.name} must be a finite number, got {v!r}")
            if v < 0:
                raise ValueError(f"PerceptionConfig.{f.name} must be >= 0, got {v}")
        if self.cluster_cell_m <= 0 or self.k_sigma <= 0:
            raise ValueError("PerceptionConfig.cluster_cell_m and k_sigma must be > 0")
        if self.min_box_points < 1 or self.max_points_per_beam < 1:
            raise ValueError("PerceptionConfig.min_box_points and max_points_per_beam must be >= 1")
        if not self.min_box_height_m < self.max_box_height_m:
            raise ValueError("PerceptionConfig.min_box_height_m must be < max_box_height_m")
