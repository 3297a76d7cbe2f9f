"""Run the FDII on the harness's scans (sim_harness.engine.Simulation) for scene tests."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import yaml

from services.fdii import FdiiConfig, NeighbourView, run_fdii
from sim_harness.engine import Simulation
from sim_harness.scenario import load_scenario, parse_scenario

PAPER = Path(__file__).resolve().parents[2] / "scenarios" / "paper"


def view_of(m) -> NeighbourView:  # noqa: ANN001
    """A SimLidar frame as the FDII receives it (no codec round trip here)."""
    return NeighbourView(m.vehicle_id, m.ranges_m, m.sensor, m.pose, m.body_pose, m.body, m.extra_points_m)


def scenario(name: str, **overrides):  # noqa: ANN003
    """A paper scene, optionally with top-level keys replaced (e.g. noise, seed, obstacles)."""
    if not overrides:
        return load_scenario(PAPER / f"{name}.yaml")
    data = yaml.safe_load((PAPER / f"{name}.yaml").read_text())
    data = copy.deepcopy(data)
    data.update(overrides)
    return parse_scenario(data, f"{name}+overrides")


def frames(sc, seed: int, n_frames: int = 1):  # noqa: ANN001
    """Yield (truth, lidar frames, sim) for the first ``n_frames`` LiDAR frames."""
    sim = Simulation(sc, np.random.default_rng(seed))
    got = 0
    while not sim.done and got < n_frames:
        obs = sim.observe()
        if obs.lidar:
            got += 1
            yield obs.truth, obs.lidar, sim
        sim.step({})


def fdii_for(lidar: dict, vid: str, sim, config: FdiiConfig | None = None, with_neighbours: bool = True):  # noqa: ANN001
    nbs = [view_of(lidar[o]) for o in lidar if o != vid] if with_neighbours else []
    return run_fdii(view_of(lidar[vid]), nbs, config or FdiiConfig(), sim.sim_map, 0, 0)


def covered(report, footprint: np.ndarray, tol_m: float = 1e-6) -> bool:  # noqa: ANN001
    """Every vertex of a (convex) footprint lies in one unsafe polygon or another.

    Vertices are densified along the edges so a footprint straddling two pieces is checked
    along its boundary too (the pieces are convex, the footprints are convex)."""
    fp = np.asarray(footprint, float)
    t = np.linspace(0, 1, 6, endpoint=False)
    pts = np.concatenate([fp + tt * (np.roll(fp, -1, axis=0) - fp) for tt in t])
    inside = np.zeros(len(pts), bool)
    for u in report.unsafe_region:
        inside |= (pts @ u.a_l.T + u.b_l).max(axis=1) <= tol_m
    return bool(inside.all())
