"""Play one scene in-process and capture, per vehicle per LiDAR frame, what every method decides.

The product runs unchanged (``FdiiStage.assess`` -> ``run_fdii``); :class:`EvalStage`
wraps it: after the product's report it computes the shared evidence once
(:func:`baselines.shared_evidence`) and the baselines' decisions from it. With
``drive=METHOD`` the controller is fed that method's unsafe region instead (closed loop
per method); the product's report is still computed and kept for the metrics.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import yaml

from proto.fdii import ATTACK_CLASSES, FdiiReport
from services.fdii.neighbour import NeighbourView
from services.fdii.unsafe_region import Piece, to_unsafe_polygon
from services.node.brain import VehicleBrain, VehicleConfig
from services.node.fdii_adapter import FdiiStage
from services.perception import perceive
from sim_harness.evaluation import baselines as B
from sim_harness.scenario import NoiseConfig, Scenario, load_scenario, parse_scenario

#: the issue's setting (0.2 m / 0.2 deg shared-pose error, 100 ms pose latency) and its two parts
NOISE_SETTINGS = {"none": NoiseConfig(), "pose0.2_lat100": NoiseConfig(0.2, math.radians(0.2), 100.0),
                  "pose0.2": NoiseConfig(0.2, math.radians(0.2), 0.0), "lat100": NoiseConfig(0.0, 0.0, 100.0)}
REPO = Path(__file__).resolve().parents[2]


class EvalStage(FdiiStage):
    """FdiiStage that also records every method's class and unsafe region per frame."""

    def __init__(self, methods: tuple[str, ...], drive: str = "ours") -> None:
        super().__init__()
        self.methods = tuple(methods)
        self.drive = drive
        self.frames: dict[int, dict[str, B.MethodFrame]] = {}
        self.reports: dict[int, FdiiReport] = {}
        self.roi: dict[int, tuple[float, float, float, float]] = {}

    def assess(self, lidar, perception, views, missing, static_map) -> FdiiReport:
        t0 = time.perf_counter()
        rep = super().assess(lidar, perception, views, missing, static_map)
        out = {"ours": B.MethodFrame(rep.attack_class, [u.vertices_m for u in rep.unsafe_region],
                                     (time.perf_counter() - t0) * 1e3)}
        others = [m for m in self.methods if m != "ours"]
        if self.drive != "ours" and self.drive not in others:
            others.append(self.drive)
        if others:
            ts = time.perf_counter()
            reuse = self.last_reused   # the perception run_fdii used: this one, or perceived again
            victim = NeighbourView(lidar.vehicle_id, lidar.ranges_m, lidar.sensor, lidar.pose, lidar.body_pose,
                                   lidar.body, lidar.extra_points_m, 0)
            p = perception
            if not reuse:  # what run_fdii does: perceive again with the fresh bodies
                kbs = [kb for kb in (v.known_body() for v in views) if kb is not None]
                p = perceive(lidar.ranges_m, lidar.extra_points_m, lidar.sensor, lidar.pose, static_map,
                             self.config.perception, lidar.body_pose, lidar.body, kbs)
            ev = B.shared_evidence(victim, p, views, static_map, self.config)
            shared_ms = (time.perf_counter() - ts) * 1e3
            for m in others:
                t1 = time.perf_counter()
                mf = B.BASELINES[m](ev, self.config)
                mf.ms = shared_ms + (time.perf_counter() - t1) * 1e3
                out[m] = mf
        self.frames[lidar.seq] = out
        self.reports[lidar.seq] = rep
        if self.drive == "ours":
            return rep
        mf = out[self.drive]
        cls = mf.cls if mf.cls in ATTACK_CLASSES else "PRA2"
        unsafe = tuple(to_unsafe_polygon(Piece(p, "verified"), self.config.ego_radius_m)
                       for p in mf.unsafe if np.asarray(p).shape[0] >= 3)
        return FdiiReport(rep.vehicle_id, rep.seq, rep.stamp_ns, cls, (), unsafe, rep.neighbours_used,
                          rep.neighbours_missing, False, rep.stage_ms)


class EvalBrain(VehicleBrain):
    """VehicleBrain that remembers the region it asked its neighbours about (for coverage)."""

    def on_neighbour_replies(self, frame, replies, missing):
        self.fdii.roi[frame.lidar.seq] = None if frame.roi_m is None else tuple(frame.roi_m)
        return super().on_neighbour_replies(frame, replies, missing)


def eval_brains(scenario: Scenario, methods: tuple[str, ...], drive: str = "ours") -> dict[str, EvalBrain]:
    return {v.id: EvalBrain(VehicleConfig(v.id, comm_range_m=scenario.comm_range), fdii=EvalStage(methods, drive))
            for v in scenario.vehicles}


def with_noise(sc: Scenario, setting: str) -> Scenario:
    if setting == "none":
        return sc
    return dataclasses.replace(sc, noise=NOISE_SETTINGS[setting], name=f"{sc.name}+{setting}")


# --- closed-loop scenes (MPC) -----------------------------------------------------------------
#: the crossing grid (``closed_loop_scenes(crossing_grid=True)``): the pedestrian's kerb start x [m]
#: and walking speed [m/s]; at -6.5 and -6 m the pedestrian walks through the car's goal pose, and
#: 1.5 m/s is the controller's walking-speed bound (MpcConfig.obstacle_speed_mps)
CROSSING_GRID = ((-6.0, -6.5, -7.0, -8.0, -9.0), (0.6, 0.8, 1.0, 1.2, 1.4, 1.5))
#: the following PRA with a sparse return pattern (``attack.spoof_points``): a 0.3 m spoof
#: cylinder (it still covers a 0.3 m pedestrian from 3.5 m ahead, and fits in front of it down
#: to about 3.5 m) of which the victim records 7 returns per frame (the detector boxes 8 or more)
SPARSE_PRA = {"kind": "PRA", "victim": "A", "center": [-11.6, 134.5], "radius": 0.3, "height": 1.8,
              "track": "ped1", "standoff_m": 3.5, "spoof_points": 7}
#: the dense relay pattern of the crossing scenes: the same spoofer, a 0.6 m cylinder, one
#: spoofed return per removed beam
DENSE_PRA = {**{k: v for k, v in SPARSE_PRA.items() if k != "spoof_points"}, "radius": 0.6}


def closed_loop_scenes(duration_s: float = 14.0, crossing_grid: bool = False) -> list[Scenario]:
    """The paper's control scene (section 5.B) and two attacked variants of it.

    ``control`` as published (pedestrian near the straight line to the goal, B parked ahead);
    ``control-neo``: a fake obstacle (NEO, r 0.6 m) on A's path past the pedestrian;
    ``control-pra``: a spoof cylinder (PRA, r 0.8 m) between A and the pedestrian, hiding it;
    ``control-pra-follow``: the same spoofer keeps the cylinder on A's line of sight to the
    pedestrian as A drives (``attack.track``), so the pedestrian stays hidden from A until
    it is too close to fit the cylinder in between;
    ``control-pra-cross-0.8`` / ``-1.0``: a pedestrian crossing A's path from the kerb at
    0.8 / 1.0 m/s, kept hidden from A the same way (FDII's unsafe region shows where the
    pedestrian was; the controller bounds where it may walk, ``MpcConfig.obstacle_speed_mps``).
    ``control-pra-sparse-cross-1.2`` / ``-1.4``: the same crossing at 1.2 / 1.4 m/s, hidden by a
    following PRA with a sparse return pattern (:data:`SPARSE_PRA`): every beam through the
    spoof cylinder still loses its true return, but the victim's scan records only 7 of the
    spoofer's returns, fewer than the detector's ``min_box_points``, so the victim's
    detector boxes nothing there (the paper's e': points in no box, section 4.A). A car
    trusting its own detector (``no_defence``) sees an empty road until the spoofer can no
    longer fit between them (about 3.5 m) and the pedestrian walks into it; FDII keeps the few
    returns' areas (with their oblique shadows) where the neighbour B sees the pedestrian.
    ``crossing_grid``: also ``cross-x{X}-v{V}`` for every other kerb start X and speed V of
    :data:`CROSSING_GRID` (28 more), and ``sparse-x{X}-v{V}`` the same grid under the sparse
    PRA (28 more).
    Derived from scenarios/paper/control.yaml; ``expect`` dropped (labels come from the harness).
    """
    base = yaml.safe_load((REPO / "scenarios" / "paper" / "control.yaml").read_text())
    base["duration_s"] = duration_s
    base.pop("expect", None)
    out = [parse_scenario(copy.deepcopy({**base, "name": "closed-control"}), "closed-loop:control")]
    neo = copy.deepcopy({**base, "name": "closed-control-neo"})
    neo["attack"] = {"kind": "NEO", "victim": "A", "center": [-7.6, 135.6], "radius": 0.6, "height": 1.6}
    out.append(parse_scenario(neo, "closed-loop:control-neo"))
    pra = copy.deepcopy({**base, "name": "closed-control-pra"})
    pra["attack"] = {"kind": "PRA", "victim": "A", "center": [-11.6, 136.63], "radius": 0.8, "height": 1.8}
    out.append(parse_scenario(pra, "closed-loop:control-pra"))
    follow = copy.deepcopy({**base, "name": "closed-control-pra-follow"})
    follow["attack"] = {**pra["attack"], "track": "ped1", "standoff_m": 3.5}
    out.append(parse_scenario(follow, "closed-loop:control-pra-follow"))
    dense = DENSE_PRA
    crossings = [(f"control-pra-cross-{v:.1f}", -8.0, v, dense) for v in (0.8, 1.0)]
    crossings += [(f"control-pra-sparse-cross-{v:.1f}", -8.0, v, SPARSE_PRA) for v in (1.2, 1.4)]
    if crossing_grid:
        for prefix, attack in (("cross", dense), ("sparse", SPARSE_PRA)):
            named = {(x, v) for _, x, v, a in crossings if a is attack}
            crossings += [(f"{prefix}-x{x:g}-v{v:.1f}", x, v, attack) for x in CROSSING_GRID[0]
                          for v in CROSSING_GRID[1] if (x, v) not in named]
    for name, x0, speed, attack in crossings:  # a pedestrian crossing A's path, kept hidden from A
        cross = copy.deepcopy({**base, "name": f"closed-{name}"})
        cross["obstacles"] = [{"id": "ped1", "kind": "pedestrian", "position": [x0, 133.0], "radius": 0.3,
                               "height": 1.8, "velocity": [0.0, speed]}]
        cross["attack"] = copy.deepcopy(attack)
        out.append(parse_scenario(cross, f"closed-loop:{name}"))
    return out


# --- one scene -----------------------------------------------------------------------------------
def run_scene_inprocess(sc: Scenario, methods: tuple[str, ...], drive: str = "ours", record_path=None):
    """(InprocessResult, brains) of one scene with every method captured."""
    from services.inprocess import run_inprocess

    brains = eval_brains(sc, methods, drive)
    res = run_inprocess(sc, record_path=record_path, brains=brains)
    return res, brains


def evaluate_task(task: dict) -> dict:
    """Worker entry (picklable): task = {path|closed, methods, noise, drive} -> scene dict."""
    from sim_harness.evaluation.metrics import scene_from_inprocess

    t0 = time.perf_counter()
    if task.get("closed") is not None:
        sc = {s.name: s for s in closed_loop_scenes(task.get("closed_duration_s", 14.0),
                                                    task.get("crossing_grid", False))}[task["closed"]]
    else:
        sc = load_scenario(task["path"])
    sc = with_noise(sc, task.get("noise", "none"))
    methods = tuple(task["methods"])
    drive = task.get("drive", "ours")
    try:
        res, brains = run_scene_inprocess(sc, methods, drive)
    except Exception as e:  # a scene that crashes the stack is a result, not a lost run
        import traceback

        return {"name": sc.name, "source": sc.source, "noise": task.get("noise", "none"), "drive": drive,
                "closed_loop": task.get("closed") is not None, "error": f"{type(e).__name__}: {e}",
                "traceback": traceback.format_exc()[-2000:], "wall_s": time.perf_counter() - t0}
    d = scene_from_inprocess(sc, res, brains, methods)
    d.update(noise=task.get("noise", "none"), drive=drive, closed_loop=task.get("closed") is not None,
             wall_s=time.perf_counter() - t0)
    return d
