"""Shared helpers for the harness tests."""

from __future__ import annotations

from pathlib import Path



REPO = Path(__file__).resolve().parents[2]
PAPER = REPO / "scenarios" / "paper"


def small_scene(**over) -> dict:
    """A two-vehicle scene dict with a small, fast LiDAR."""
    lidar = {"channels": 16, "upper_fov": 10.0, "lower_fov": -30.0, "horizontal_resolution": 0.5,
             "range": 40.0, "height": 1.8, "noise_stddev": 0.02}
    d = {"name": "t", "seed": 3, "duration_s": 0.3, "lidar_rate_hz": 10, "control_dt": 0.03,
         "vehicles": [{"id": "A", "pose": [0.0, 0.0, 0.0], "lidar": lidar},
                      {"id": "B", "pose": [20.0, 0.0, 0.0], "lidar": lidar}],
         "obstacles": [{"id": "ped1", "kind": "pedestrian", "position": [12.0, 0.0], "radius": 0.3, "height": 1.8}]}
    d.update(over)
    return d


