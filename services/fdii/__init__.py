"""FDII (paper section 4.B): scan match, decision tree, unsafe region (Theorem 1), FdiiReport.

Public API: ``run_fdii(victim, neighbours, config, static_map, seq, stamp_ns, missing=())``
with :class:`NeighbourView` frames and an :class:`FdiiConfig`; see services.fdii.pipeline.
"""

from services.fdii.config import FdiiConfig
from services.fdii.neighbour import NeighbourView
from services.fdii.pipeline import run_fdii, victim_areas
from services.fdii.report import occupied_areas_message

__all__ = ["FdiiConfig", "NeighbourView", "occupied_areas_message", "run_fdii", "victim_areas"]
