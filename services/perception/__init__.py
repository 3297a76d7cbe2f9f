"""Perception: O(x, S), map pruning, ground removal, detection, oblique projections, U_jk.

Public API: ``perceive(ranges_m, extra_points_m, sensor, pose, static_map, config, ...)``
returns a :class:`Perception` with ``boxes`` (:class:`Box`), ``bodies`` and the residual
points O^u; :func:`occupied_area` builds U_jk (Lemma 1).
"""

from services.perception.bodies import KnownBody
from services.perception.config import PerceptionConfig
from services.perception.detector import Box, Detector, fit_box, geometric_detector
from services.perception.observation import Observation, observe
from services.perception.occupied_area import Area, occupied_area, zeta_h, zeta_pose, zeta_r
from services.perception.pipeline import Perception, perceive

__all__ = ["Area", "Box", "Detector", "KnownBody", "Observation", "Perception", "PerceptionConfig",
           "fit_box", "geometric_detector", "observe", "occupied_area", "perceive", "zeta_h", "zeta_pose",
           "zeta_r"]
