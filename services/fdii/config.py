"""FdiiConfig: decision thresholds of the FDII (paper section 4.B) and the perception bounds."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

from services.fdii.registration import RegistrationConfig
from services.perception.config import PerceptionConfig


@dataclass(frozen=True)
class FdiiConfig:
    """Thresholds of the scan match and the decision tree.

    Geometric tolerances are never set here: they come from the stated bounds (zeta_n,
    resolution, pose stddevs) in each SensorModel. What is here are robust-statistics
    shares: ``outlier_fraction`` of the seen points may fall on the wrong side of a bound
    (the bounds are k-sigma, so a few points can) before a verdict flips.
    """

    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    outlier_fraction: float = 0.1
    """Share of a subject's seen points allowed outside/inside before it counts (robustness)."""
    min_visible_fraction: float = 0.3
    """A neighbour gives evidence on a subject only if it saw at least this share of its points."""
    min_evidence_points: int = 3
    """... and at least this many of them."""
    surface_fraction: float = 0.5
    """AO vs PRA3: share of the victim's points where the neighbour's first return lies on them."""
    view_polygon_sides: int = 32
    """Sides of the inscribed polygon approximating a neighbour's view disc I_j."""
    sample_spacing_m: float = 0.25
    """Grid spacing of the samples that check a neighbour saw all of an area."""
    ego_radius_m: float = 0.0
    """Unsafe polygons are inflated by this radius (ego footprint) before the half-planes."""
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)
    """Relative pose registration of the neighbours' scans (only with a stated pose error)."""

    def __post_init__(self) -> None:
        if not isinstance(self.perception, PerceptionConfig):
            raise ValueError("FdiiConfig.perception must be a PerceptionConfig")
        if not isinstance(self.registration, RegistrationConfig):
            raise ValueError("FdiiConfig.registration must be a RegistrationConfig")
        for f in fields(self):
            if f.name in ("perception", "registration"):
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"FdiiConfig.{f.name} must be a finite number >= 0, got {v!r}")
        for n in ("outlier_fraction", "min_visible_fraction", "surface_fraction"):
            if not 0.0 <= getattr(self, n) < 1.0:
                raise ValueError(f"FdiiConfig.{n} must be in [0, 1)")
        if self.view_polygon_sides < 6 or self.sample_spacing_m <= 0:
            raise ValueError("FdiiConfig.view_polygon_sides must be >= 6 and sample_spacing_m > 0")
