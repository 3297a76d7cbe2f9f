"""``v2v bench fdii``: the whole per-frame FDII pipeline of one vehicle, one thread.

Per frame: decode the neighbours' scans (proto.scan_codec), perception of the victim's own
scan and of the neighbours' data, scan match, unsafe region (services.fdii.run_fdii). The
street: ground, two building walls (in the default map), parked cars, a pedestrian and the
neighbours' own bodies (explained by their reported poses). Prints median and p95 [ms].
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

import numpy as np
import open3d as o3d

from proto.scan import BodySize, Pose, SensorModel
from proto.sim import SimMap, Wall
from services.fdii import FdiiConfig, NeighbourView, run_fdii

HELP = "FDII per-frame pipeline (decode, perception, scan match, unsafe region): median/p95 ms"
CASES = {"64x1024/1": (64, 1024, 1, 15.0), "64x1024/5": (64, 1024, 5, 40.0), "32x1024/1": (32, 1024, 1, 8.0)}
HEIGHT_M, BODY = 1.8, BodySize()
WALLS = (Wall((-80.0, -9.0), (80.0, -9.0), 6.0, 0.5), Wall((-80.0, 9.0), (80.0, 9.0), 6.0, 0.5))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object keyed by case")
    parser.add_argument("--frames", type=int, default=40, help="timed frames per case")
    parser.add_argument("--case", choices=sorted(CASES), action="append", help="run only this case")


def _box(x: float, y: float, yaw: float, size: tuple[float, float, float]) -> o3d.t.geometry.TriangleMesh:
    m = o3d.t.geometry.TriangleMesh.create_box(*size)
    m.translate(np.array([-size[0] / 2, -size[1] / 2, 0.0]))
    c, s = math.cos(yaw), math.sin(yaw)
    m.rotate(o3d.core.Tensor(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])), o3d.core.Tensor(np.zeros(3)))
    m.translate(np.array([x, y, 0.0]))
    return m


def _street(n_vehicles: int, rng: np.random.Generator):
    """Vehicle poses (victim first) and static meshes: ground, walls, parked cars, a pedestrian."""
    poses = [(0.0, -3.0, 0.0)] + [(12.0 + 9.0 * i, 3.0 * (1 if i % 2 else -1), math.pi * (i % 2))
                                  for i in range(n_vehicles - 1)]
    meshes = [_box(0.0, 0.0, 0.0, (400.0, 400.0, 0.1))]
    meshes[0].translate(np.array([0.0, 0.0, -0.1]))
    for w in WALLS:
        meshes.append(_box(0.5 * (w.start_m[0] + w.end_m[0]), w.start_m[1], 0.0, (160.0, w.thickness_m, w.height_m)))
    for x in (-15.0, 8.0, 30.0):
        meshes.append(_box(x + rng.uniform(-1, 1), -7.0, 0.0, (4.5, 1.8, 1.5)))
    ped = o3d.t.geometry.TriangleMesh.create_cylinder(radius=0.3, height=1.8, resolution=24)
    ped.translate(np.array([9.0, 1.0, 0.9]))
    meshes.append(ped)
    return poses, meshes


def _sensor(channels: int, columns: int, stddev: float) -> SensorModel:
    return SensorModel(np.deg2rad(np.linspace(2.0, -24.8, channels)), -math.pi, 2 * math.pi / columns, columns,
                       100.0, 0.06, stddev, math.radians(0.1) if stddev else 0.0)


def _cast(meshes, s: SensorModel, pose: Pose, rng: np.random.Generator) -> np.ndarray:
    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(m)
    el = s.elevation_rad[:, None]
    az = s.azimuth_rad()[None, :] + pose.yaw_rad
    d = np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), axis=-1)
    o = np.broadcast_to(np.array([pose.x_m, pose.y_m, pose.z_m]), d.shape)
    t = scene.cast_rays(o3d.core.Tensor(np.concatenate([o, d], -1).astype(np.float32)))["t_hit"].numpy()
    r = t + np.clip(rng.normal(0, 0.02, t.shape), -0.06, 0.06)
    r[~np.isfinite(t) | (t > s.max_range_m)] = np.nan
    return r.astype(np.float32)


def _frames(channels: int, columns: int, n_nb: int, n_frames: int, rng: np.random.Generator):
    """Pre-cast frames: (victim view, [encoded neighbour scans + metadata]) with fresh noise each."""
    try:
        from proto.scan_codec import decode_scan, encode_scan
    except ImportError:
        encode_scan = decode_scan = None
    poses, static = _street(n_nb + 1, rng)
    own = _sensor(channels, columns, 0.0)
    shared = _sensor(channels, columns, 0.05)
    bodies = [_box(x, y, yaw, (BODY.length_m, BODY.width_m, BODY.height_m)) for x, y, yaw in poses]
    out = []
    for _ in range(min(n_frames, 4)):
        views = []
        for i, (x, y, yaw) in enumerate(poses):
            meshes = static + [b for j, b in enumerate(bodies) if j != i]
            s = own if i == 0 else shared
            pose = Pose(x, y, HEIGHT_M, yaw)
            r = _cast(meshes, s, pose, rng)
            blob = encode_scan(r, None, 0.01) if (encode_scan and i) else None
            views.append((f"V{i}", r, s, pose, Pose(x, y, 0.0, yaw), blob))
        out.append(views)
    return out, decode_scan


def _run_case(channels: int, columns: int, n_nb: int, n_frames: int) -> dict:
    rng = np.random.default_rng(7)
    frames, decode_scan = _frames(channels, columns, n_nb, n_frames, rng)
    cfg, smap = FdiiConfig(), SimMap(WALLS, "bench-street")
    times, stages = [], []
    for k in range(n_frames + 3):
        views = frames[k % len(frames)]
        t0 = time.perf_counter()
        vid, r, s, pose, bpose, _ = views[0]
        victim = NeighbourView(vid, r, s, pose, bpose, BODY)
        nbs = []
        for nid, nr, ns, npose, nbpose, blob in views[1:]:
            if blob is not None:
                d = decode_scan(blob)
                nr, ne = d.ranges_m, d.extra_points_m
            else:
                ne = np.zeros((0, 3), np.float32)
            nbs.append(NeighbourView(nid, nr, ns, npose, nbpose, BODY, ne))
        t1 = time.perf_counter()
        rep = run_fdii(victim, nbs, cfg, smap, k, k)
        t2 = time.perf_counter()
        if k >= 3:  # warm-up frames are not timed
            times.append((t2 - t0) * 1e3)
            stages.append({"decode_ms": (t1 - t0) * 1e3, **rep.stage_ms})
    st = {key: float(np.median([s_[key] for s_ in stages])) for key in stages[0]}
    return {"median_ms": float(np.median(times)), "p95_ms": float(np.percentile(times, 95)), "stages": st,
            "frames": n_frames, "attack_class": rep.attack_class, "boxes": len(rep.verdicts),
            "unsafe_polygons": len(rep.unsafe_region)}


def run(args: argparse.Namespace) -> int:
    cases = args.case or list(CASES)
    machine = {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
               "processor": platform.processor() or platform.machine(), "numpy": np.__version__,
               "load_avg": os.getloadavg() if hasattr(os, "getloadavg") else None}
    res = {}
    for c in cases:
        ch, cols, n, target = CASES[c]
        res[c] = {**_run_case(ch, cols, n, max(5, int(args.frames))), "target_median_ms": target}
        res[c]["meets_target"] = res[c]["median_ms"] <= target
    if args.json:
        print(json.dumps({**res, "machine": machine}))
        return 0
    print(f"machine: {machine}")
    for c, r in res.items():
        print(f"{c:>10}: median {r['median_ms']:7.2f} ms  p95 {r['p95_ms']:7.2f} ms  target <= {r['target_median_ms']} ms"
              f"  {'ok' if r['meets_target'] else 'MISS'}  class {r['attack_class']}")
        print("            stages: " + ", ".join(f"{k} {v:.2f}" for k, v in r["stages"].items()))
    return 0
