"""Check the relative pose registration (services.fdii.registration) against the harness's truth.

For every pair (victim A, neighbour j) within communication range in every LiDAR frame of
the given scenes, under a noise setting, register j's full scan to A's frame and compare
the correction with the true one, M = T^_A T_A^-1 T_j T^_j^-1 (T: true pose, T^: the shared
one). Reports how many pairs were registered, why the others were refused, the error
before and after, and how many registered pairs lie outside k times their stated sigma
(a registration is only as good as that count is small).

    python -m sim_harness.evaluation.registration_check SCENE.yaml... [--noise pose0.2] [--frames 4] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from services.fdii.config import FdiiConfig
from services.fdii.neighbour import NeighbourView
from services.fdii.registration import register_view, victim_cloud
from services.node.localisation import own_frame
from services.perception.observation import observe_above
from sim_harness.engine import Simulation
from sim_harness.evaluation.runner import with_noise
from sim_harness.scenario import load_scenario


def _T(x: float, y: float, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def check_scene(path: Path | str, noise: str = "pose0.2", frames: int = 4, config: FdiiConfig | None = None
                ) -> list[dict]:
    """One row per (frame, victim, neighbour) pair: registered, reason, errors [m, deg], sigmas."""
    cfg = config or FdiiConfig()
    pc, rc = cfg.perception, cfg.registration
    sc = with_noise(load_scenario(path), noise)
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    rows: list[dict] = []
    n = 0
    while not sim.done and n < frames:
        ob = sim.observe()
        if ob.lidar:
            n += 1
            true = sim._history[-1][1]
            views = {vid: NeighbourView(vid, m.ranges_m, m.sensor, m.pose, m.body_pose, m.body, m.extra_points_m, 0)
                     for vid, m in ob.lidar.items()}
            # the victim registers to its own frame, as the node does (localisation.own_frame)
            own = {vid: NeighbourView(vid, o.ranges_m, o.sensor, o.pose, o.body_pose, o.body, o.extra_points_m, 0)
                   for vid, o in ((vid, own_frame(m)) for vid, m in ob.lidar.items())}
            for a, va in own.items():
                pts = observe_above(va.ranges_m, va.extra_points_m, va.sensor, va.pose, pc.zeta_z_m).points_m
                cloud = victim_cloud(pts, va, pc.zeta_z_m, pc.k_sigma, sim.sim_map, pc.map_margin_m, rc.cell_m)
                for b, vb in views.items():
                    if a == b or math.hypot(va.pose.x_m - vb.pose.x_m, va.pose.y_m - vb.pose.y_m) > sc.comm_range:
                        continue
                    _, reg = register_view(cloud, va, vb, pc.k_sigma, pc.zeta_z_m, rc, sim.sim_map, pc.map_margin_m)
                    M = (_T(va.pose.x_m, va.pose.y_m, va.pose.yaw_rad) @ np.linalg.inv(_T(*true[a]))
                         @ _T(*true[b]) @ np.linalg.inv(_T(vb.pose.x_m, vb.pose.y_m, vb.pose.yaw_rad)))
                    c = np.array([vb.pose.x_m, vb.pose.y_m])
                    t_true = (M @ np.array([c[0], c[1], 1.0]))[:2] - c
                    th_true = math.atan2(M[1, 0], M[0, 0])
                    e0 = float(np.hypot(*t_true))
                    if reg.ok:
                        ep = float(np.hypot(*(t_true - reg.t_xy)))
                        ey = abs(th_true - reg.theta_rad)
                    else:
                        ep, ey = e0, abs(th_true)
                    rows.append({"scene": sc.name, "frame": n - 1, "victim": a, "neighbour": b, "ok": reg.ok,
                                 "reason": reg.reason, "error_before_m": e0, "error_m": ep,
                                 "yaw_error_deg": math.degrees(ey),
                                 "sigma_m": reg.position_stddev_m if reg.ok else None,
                                 "sigma_yaw_deg": math.degrees(reg.yaw_stddev_rad) if reg.ok else None,
                                 "inliers": reg.inliers})
        sim.step({}, require_tick=False)
    return rows


def summarise(rows: list[dict], k_sigma: float = 3.0) -> dict:
    ok = [r for r in rows if r["ok"]]
    out = {"pairs": len(rows), "registered": len(ok),
           "refused": dict(Counter(r["reason"].split(" (")[0].split(" with ")[0] for r in rows if not r["ok"])
                           .most_common(8))}
    if ok:
        e0 = np.array([r["error_before_m"] for r in ok])
        e = np.array([r["error_m"] for r in ok])
        bad = [r for r in ok if r["error_m"] > k_sigma * r["sigma_m"] or r["yaw_error_deg"] > k_sigma * r["sigma_yaw_deg"]]
        out.update(error_before_median_m=float(np.median(e0)), error_median_m=float(np.median(e)),
                   error_p95_m=float(np.percentile(e, 95)), error_max_m=float(e.max()),
                   sigma_median_m=float(np.median([r["sigma_m"] for r in ok])),
                   outside_k_sigma=len(bad), outside=bad[:10])
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scenes", nargs="+")
    p.add_argument("--noise", default="pose0.2")
    p.add_argument("--frames", type=int, default=4)
    p.add_argument("--json", action="store_true")
    a = p.parse_args(argv)
    files = [f for s in a.scenes for f in (sorted(Path(s).glob("*.yaml")) if Path(s).is_dir() else [Path(s)])]
    rows = [r for f in files for r in check_scene(f, a.noise, a.frames)]
    s = summarise(rows)
    if a.json:
        print(json.dumps(s, indent=1, default=float))
    else:
        print(f"{len(files)} scenes, {s['pairs']} pairs, {s['registered']} registered; refused: {s['refused']}")
        if s["registered"]:
            print(f"error before: median {s['error_before_median_m']:.3f} m; after: median {s['error_median_m']:.3f}"
                  f" p95 {s['error_p95_m']:.3f} max {s['error_max_m']:.3f} m; stated sigma median "
                  f"{s['sigma_median_m']:.3f} m; outside 3 sigma: {s['outside_k_sigma']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
