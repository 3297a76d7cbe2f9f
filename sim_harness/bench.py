"""``v2v bench harness [--json]``: milliseconds per world tick of the harness engine.

A tick here is one full LiDAR frame for every vehicle: scene build, one multithreaded
``cast_rays`` over all vehicles' rays, drop-off and noise, the attacker (a PRA on one
vehicle), ground truth (including the PRA visibility ray-cast), collisions and dynamics:
``Simulation.observe`` + ``Simulation.step`` with ``lidar_rate_hz = 1 / control_dt``.
Cases: 1, 2, 4, 8 vehicles with 32 x 1024 LiDARs and 2 with 64 x 2048. Targets (issue 4):
8 x 32x1024 <= 60 ms per tick; 64x2048 <= 15 ms per scan.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

HELP = "harness engine speed: ms per world tick for 1/2/4/8 x 32x1024 and 2 x 64x2048 LiDARs"
CASES = (("32x1024", 32, 1024, 1), ("32x1024", 32, 1024, 2), ("32x1024", 32, 1024, 4),
         ("32x1024", 32, 1024, 8), ("64x2048", 64, 2048, 2))
TARGETS = {"32x1024/8": ("median_ms", 60.0), "64x2048/2": ("per_scan_ms", 15.0)}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object keyed by case")
    p.add_argument("--ticks", type=int, default=20, help="measured ticks per case (after 3 warm-up ticks)")


def street_scene(channels: int, columns: int, n_vehicles: int) -> dict:
    """A street between two walls with n vehicles, pedestrians and parked boxes, one PRA."""
    lidar = {"channels": channels, "horizontal_resolution": 360.0 / columns}
    vehicles = [{"id": f"V{i}", "pose": [-60.0 + 12.0 * i, 137.05 + (3.0 if i % 2 else 0.0), 0.0],
                 "speed": 5.0, "lidar": lidar} for i in range(n_vehicles)]
    obstacles = [{"id": f"ped{k}", "kind": "pedestrian", "position": [-54.0 + 12.0 * k, 142.0], "radius": 0.3,
                  "height": 1.8, "velocity": [0.0, -0.5]} for k in range(4)]
    obstacles += [{"id": f"car{k}", "kind": "box", "position": [-50.0 + 15.0 * k, 133.0], "size": [4.5, 1.8, 1.5]}
                  for k in range(4)]
    return {"name": f"bench-{channels}x{columns}-{n_vehicles}", "seed": 1, "duration_s": 100.0,
            "lidar_rate_hz": 10.0, "control_dt": 0.1, "comm_range": 100.0,
            "map": {"walls": [{"start": [-90.0, 131.0], "end": [60.0, 131.0]},
                              {"start": [-90.0, 144.5], "end": [60.0, 144.5]}]},
            "vehicles": vehicles, "obstacles": obstacles,
            "attack": {"kind": "PRA", "victim": "V0", "center": [-52.0, 137.05], "radius": 1.3}}


def measure(channels: int, columns: int, n: int, ticks: int) -> dict:
    from sim_harness.engine import Simulation
    from sim_harness.scenario import parse_scenario

    sc = parse_scenario(street_scene(channels, columns, n), "<bench>")
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    times = []
    for k in range(3 + ticks):
        t0 = time.perf_counter()
        obs = sim.observe()
        sim.step({})
        if k >= 3:
            times.append((time.perf_counter() - t0) * 1e3)
        if len(obs.lidar) != n:
            raise RuntimeError("bench tick without a LiDAR frame for every vehicle")
    med = float(np.median(times))
    return {"median_ms": round(med, 2), "p95_ms": round(float(np.percentile(times, 95)), 2),
            "per_scan_ms": round(med / n, 2), "vehicles": n, "rays_per_tick": n * channels * columns}


def machine() -> dict:
    import open3d

    from services.bench.machine import cpu_model

    model = cpu_model()
    return {"cpu": model or platform.processor(), "cpus": os.cpu_count(), "python": platform.python_version(),
            "open3d": open3d.__version__, "numpy": np.__version__,
            "loadavg": [round(x, 2) for x in os.getloadavg()]}


def run(args: argparse.Namespace) -> int:
    ticks = max(3, int(args.ticks))
    results = {f"{name}/{n}": measure(c, w, n, ticks) for name, c, w, n in CASES}
    info = machine()
    ok = all(results[k][m] <= lim for k, (m, lim) in TARGETS.items())
    if args.json:
        print(json.dumps({**results, "machine": info, "targets_met": ok}, indent=1))
        return 0
    print(f"machine: {info}")
    print(f"{'case':<12}{'median ms':>10}{'p95 ms':>9}{'per scan':>10}")
    for k, r in results.items():
        print(f"{k:<12}{r['median_ms']:>10.2f}{r['p95_ms']:>9.2f}{r['per_scan_ms']:>10.2f}")
    for k, (m, lim) in TARGETS.items():
        print(f"target {k} {m} <= {lim}: {'met' if results[k][m] <= lim else 'MISSED'} ({results[k][m]})")
    return 0
