"""Shared fixture of the node tests: the e2e bench's street, its first LiDAR frames."""

import numpy as np
import pytest

from services.bench.e2e import street_scenario
from sim_harness.engine import Simulation


def street_frames(n_frames: int, n_vehicles: int = 2):
    """(default map, [per-frame {vehicle id: SimLidar}]) of the bench street (standing cars)."""
    sc = street_scenario(n_vehicles, 1.0)
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    frames = []
    while len(frames) < n_frames and not sim.done:
        ob = sim.observe()
        if ob.lidar:
            frames.append(ob.lidar)
        sim.step({})
    return sim.sim_map, frames


@pytest.fixture(scope="module")
def street():
    """Two vehicles, two frames."""
    return street_frames(2)
