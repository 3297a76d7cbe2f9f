"""Street scans for the codec benchmark, ray-cast by the harness's own LiDAR model.

The scene is the harness benchmark's street (:func:`sim_harness.bench.street_scene`: two
walls, vehicles, pedestrians, parked cars, a PRA spoof on the first vehicle), with the
vehicles shifted along the street by the caller's Generator so repeated scans differ. The
scan is the first vehicle's organised range image (channels x columns, NaN = no return)
with the harness's 2 cm range noise.
"""

from __future__ import annotations

import numpy as np


def street_scan(rng: np.random.Generator, channels: int = 64,
                columns: int = 1024) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ranges_m float32 (C, W), elevation_rad (C,), azimuth_rad (W,)) of one street scan."""
    from sim_harness.bench import street_scene
    from sim_harness.engine import Simulation
    from sim_harness.scenario import parse_scenario

    d = street_scene(channels, columns, 3)
    shift = float(rng.uniform(-4.0, 4.0))
    for v in d["vehicles"]:
        v["pose"][0] += shift
    d["attack"]["center"][0] += shift
    sim = Simulation(parse_scenario(d, "<codec bench street>"), rng)
    lidar = sim.observe().lidar["V0"]
    return lidar.ranges_m, lidar.sensor.elevation_rad, lidar.sensor.azimuth_rad()
