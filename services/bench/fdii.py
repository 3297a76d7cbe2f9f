"""``v2v bench fdii``: the whole per-frame FDII pipeline of one vehicle, one thread.

Per frame: decode the neighbours' scans (proto.scan_codec, through the node's
``neighbour_view``), perception of the victim's own scan and of the neighbours' data, scan
match, unsafe region (services.fdii.run_fdii). The scans are the harness's
(:func:`sim_harness.bench.street_scene` without its attack: two walls in the default map,
parked cars, pedestrians and the vehicles' own bodies, explained by their reported poses),
ray-cast by sim_harness.engine with 2 cm range noise and 5 cm / 0.1 degree shared-pose
noise (the victim's own scan in its own frame, services.node.localisation.own_frame, as the
node places it). Each neighbour's scan is cropped to the columns that see the victim's region of
interest and encoded the way the vehicle node answers a query (services.node.frames).

Reported per case: CPU time of this thread (time.thread_time: what the pipeline costs, not
what other processes on a shared machine take from it) and wall time, median and p95, and
per-stage CPU medians; plus the machine and its load average before and after.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

import numpy as np

HELP = "FDII per-frame pipeline (decode, perception, scan match, unsafe region): median/p95 ms"
CASES = {"64x1024/1": (64, 1024, 1, 15.0), "64x1024/5": (64, 1024, 5, 40.0), "32x1024/1": (32, 1024, 1, 8.0)}
#: Distinct harness frames per case (the timed frames cycle through them).
N_SCANS = 4
#: Shared-pose noise of the bench street (1 sigma): position [m], yaw [rad].
POSE_NOISE = (0.05, math.radians(0.1))
#: The node's defaults (services.node.brain.VehicleConfig): ROI margin and codec step [m].
ROI_MARGIN_M, CODEC_STEP_M = 4.0, 0.01


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object keyed by case")
    parser.add_argument("--frames", type=int, default=40, help="timed frames per case")
    parser.add_argument("--case", choices=sorted(CASES), action="append", help="run only this case")


def street(channels: int, columns: int, n_vehicles: int) -> dict:
    """The harness bench street (sim_harness.bench.street_scene) without its spoofer, with pose noise."""
    from sim_harness.bench import street_scene

    d = street_scene(channels, columns, n_vehicles)
    d.pop("attack", None)
    d["name"] = f"fdii-bench-{channels}x{columns}-{n_vehicles}"
    d["noise"] = {"pose_position_stddev": POSE_NOISE[0], "pose_yaw_stddev": POSE_NOISE[1]}
    return d


def _roi(areas) -> tuple[float, float, float, float] | None:  # noqa: ANN001
    """The world box the victim asks about, as the node builds it: the bounding box of its
    occupied areas (obstacles, residual clusters with their shadows, reported bodies) plus a
    margin; None when there is nothing to verify."""
    polys = [a.polygon_m for a in areas if not a.empty]
    if not polys:
        return None
    allp = np.vstack(polys)
    return (float(allp[:, 0].min() - ROI_MARGIN_M), float(allp[:, 1].min() - ROI_MARGIN_M),
            float(allp[:, 0].max() + ROI_MARGIN_M), float(allp[:, 1].max() + ROI_MARGIN_M))


def frames(channels: int, columns: int, n_nb: int, n_scans: int = N_SCANS, seed: int = 7):
    """Harness frames: (victim SimLidar, [neighbour ScanFrame cropped to the victim's ROI]), map.

    The victim is V0; the neighbours' replies are built as services.node.brain.answer_query
    does (column_window + crop + encode_scan) for the ROI of the victim's own perception.
    """
    from proto.scan import ScanFrame
    from proto.scan_codec import encode_scan
    from services.fdii import FdiiConfig, victim_areas
    from services.node.frames import column_window, crop
    from services.node.localisation import own_frame
    from services.perception import perceive
    from services.perception.bodies import as_known_bodies
    from sim_harness.engine import Simulation
    from sim_harness.scenario import parse_scenario

    sc = parse_scenario(street(channels, columns, n_nb + 1), "<fdii bench>")
    sim = Simulation(sc, np.random.default_rng(seed))
    pc = FdiiConfig().perception
    out = []
    while len(out) < n_scans:
        obs = sim.observe()
        sim.step({})
        if len(obs.lidar) != n_nb + 1:
            continue
        me = own_frame(obs.lidar["V0"])   # the victim's own scan in its own frame, as the node places it
        others = [obs.lidar[v] for v in sorted(obs.lidar) if v != "V0"]
        bodies = [(o.vehicle_id, o.body_pose, o.body, o.sensor.pose_position_stddev_m, o.sensor.pose_yaw_stddev_rad)
                  for o in others]
        p = perceive(me.ranges_m, me.extra_points_m, me.sensor, me.pose, sim.sim_map, pc, me.body_pose, me.body,
                     bodies)
        roi = _roi(victim_areas(p, "V0", as_known_bodies(bodies), pc.k_sigma, pc.cluster_cell_m, sim.sim_map).all)
        replies = []
        for o in others:
            start, count = column_window(o, roi)
            ranges, extra = crop(o, start, count) if count < o.sensor.columns else (o.ranges_m, o.extra_points_m)
            replies.append(ScanFrame(o.vehicle_id, o.seq, o.stamp_ns, o.pose, o.body_pose, o.body, o.sensor,
                                     encode_scan(ranges, extra, CODEC_STEP_M), start if count < o.sensor.columns
                                     else 0, min(count, o.sensor.columns)))
        out.append((me, replies))
    return out, sim.sim_map


def run_case(channels: int, columns: int, n_nb: int, n_frames: int, warmup: int = 3) -> dict:
    """Time ``n_frames`` frames (after ``warmup``) of the whole pipeline on harness scans."""
    from services.fdii import FdiiConfig, NeighbourView, run_fdii
    from services.node.fdii_adapter import neighbour_view

    data, smap = frames(channels, columns, n_nb)
    cfg = FdiiConfig()
    cpu, wall, stages, cpu_stages = [], [], [], []
    rep = None
    for k in range(n_frames + warmup):
        me, replies = data[k % len(data)]
        c0, t0 = time.thread_time(), time.perf_counter()
        victim = NeighbourView(me.vehicle_id, me.ranges_m, me.sensor, me.pose, me.body_pose, me.body,
                               me.extra_points_m)
        nbs = [neighbour_view(sf) for sf in replies]
        c1, t1 = time.thread_time(), time.perf_counter()
        st_cpu: dict[str, float] = {}
        rep = run_fdii(victim, nbs, cfg, smap, k, k, cpu_stage_ms=st_cpu)
        c2, t2 = time.thread_time(), time.perf_counter()
        if k >= warmup:
            cpu.append((c2 - c0) * 1e3)
            wall.append((t2 - t0) * 1e3)
            stages.append({"decode_ms": (t1 - t0) * 1e3, **rep.stage_ms})
            cpu_stages.append({"decode_ms": (c1 - c0) * 1e3, **st_cpu})

    def med(rows: list[dict]) -> dict:
        return {key: round(float(np.median([r[key] for r in rows])), 3) for key in rows[0]}

    return {"median_ms": round(float(np.median(wall)), 3), "p95_ms": round(float(np.percentile(wall, 95)), 3),
            "cpu_median_ms": round(float(np.median(cpu)), 3), "cpu_p95_ms": round(float(np.percentile(cpu, 95)), 3),
            "stages": med(stages), "cpu_stages": med(cpu_stages), "frames": n_frames,
            "attack_class": rep.attack_class, "verdicts": len(rep.verdicts), "unsafe_polygons": len(rep.unsafe_region),
            "columns_sent": [sf.column_count for sf in data[0][1]]}


def machine() -> dict:
    """CPU model, cores, versions and the 1/5/15-minute load average."""
    from services.bench.machine import cpu_model

    model = cpu_model()
    return {"cpu": model or platform.processor() or platform.machine(), "cpus": os.cpu_count(),
            "python": platform.python_version(), "numpy": np.__version__,
            "load_avg": [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None}


def run(args: argparse.Namespace) -> int:
    cases = args.case or list(CASES)
    info = machine()
    res = {}
    for c in cases:
        ch, cols, n, target = CASES[c]
        r = run_case(ch, cols, n, max(5, int(args.frames)))
        res[c] = {**r, "target_median_ms": target, "meets_target": r["cpu_median_ms"] <= target}
    info["load_avg_after"] = machine()["load_avg"]
    if args.json:
        print(json.dumps({**res, "machine": info}))
        return 0
    print(f"machine: {info}")
    for c, r in res.items():
        print(f"{c:>10}: cpu median {r['cpu_median_ms']:7.2f} ms  p95 {r['cpu_p95_ms']:7.2f} | wall median "
              f"{r['median_ms']:7.2f} ms  p95 {r['p95_ms']:7.2f} | target <= {r['target_median_ms']} ms (cpu) "
              f"{'ok' if r['meets_target'] else 'MISS'}  class {r['attack_class']}")
        print("            cpu stages: " + ", ".join(f"{k} {v:.2f}" for k, v in r["cpu_stages"].items()))
        print("           wall stages: " + ", ".join(f"{k} {v:.2f}" for k, v in r["stages"].items()))
    return 0
