"""``v2v bench e2e``: sensor-to-command latency of the distributed service, wall clock.

A router and N vehicle processes run on loopback with shared memory OFF (the figure must
predict a multi-host deployment). The benchmark process plays the harness in realtime: a
10 Hz LiDAR frame (ray-cast by the harness's Simulation) and a SimState every control
tick; it timestamps each SimLidar publish and the arrival of the first ControlCommand
whose ``fdii_seq`` reaches that frame (the command computed from that frame's FDII). A
frame no command ever reaches (skipped because the vehicle fell behind) is a missed frame.

``--flood`` adds a rogue sender publishing occupied areas and scan queries at 50x the
normal rate, to check that per-sender rate limiting keeps the victim's latency.
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import sys
import threading
import time
from pathlib import Path

import numpy as np

HELP = "sensor-to-command latency of router + N vehicle processes (realtime, shm off)"

LIDAR_HZ = 10.0
CONTROL_DT = 0.03


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--vehicles", type=int, action="append", default=None,
                   help="vehicle count (repeatable; default: 2 and 6)")
    p.add_argument("--seconds", type=float, default=12.0, help="measured wall time per case")
    p.add_argument("--warmup-s", type=float, default=2.0)
    p.add_argument("--flood", action="store_true", help="also run with a 50x flooding sender")
    p.add_argument("--json", action="store_true")
    p.add_argument("--out", default="out/bench-e2e", help="logs of the started processes")
    p.add_argument("--vehicle-config", default=None,
                   help="YAML of VehicleConfig fields for every vehicle (e.g. 'prefetch: false' to compare)")


def street_scenario(n: int, duration_s: float):
    """N vehicles in two lanes 10 m apart, pedestrians between them, a PRA2-style spoof on A."""
    from sim_harness.scenario import parse_scenario

    vehicles = []
    for i in range(n):
        vid = chr(ord("A") + i)
        x = -54.34 + 20.0 * (i // 2)
        y = 137.05 if i % 2 == 0 else 140.5
        vehicles.append({"id": vid, "pose": [x, y, 0.0]})
    data = {"name": f"bench-e2e-{n}", "seed": 7, "duration_s": duration_s, "lidar_rate_hz": LIDAR_HZ,
            "control_dt": CONTROL_DT,
            "map": {"walls": [{"start": [-80.0, 131.0], "end": [40.0, 131.0], "height": 4.0, "thickness": 0.5},
                              {"start": [-80.0, 146.5], "end": [40.0, 146.5], "height": 4.0, "thickness": 0.5}]},
            "vehicles": vehicles,
            "obstacles": [{"id": "ped1", "kind": "pedestrian", "position": [-42.34, 137.05], "radius": 0.3,
                           "height": 1.8}],
            "attack": {"kind": "PRA", "victim": "A", "center": [-46.34, 137.05], "radius": 1.3, "height": 1.8}}
    return parse_scenario(data, "<bench e2e>")


def _pct(xs: list[float], q: float) -> float:
    if not xs:
        return math.nan
    s = sorted(xs)
    return float(s[min(len(s) - 1, int(round(q * (len(s) - 1))))])


def run_case(n: int, seconds: float, warmup_s: float, out: Path, flood: bool = False,
             vehicle_config: str | None = None) -> dict:
    """One case: start router + vehicles, play realtime, measure, stop everything."""
    import zenoh

    from proto import keys
    from proto.control import ControlCommand
    from proto.envelope import decode, encode
    from proto.errors import WireError
    from services.procs import ProcessGroup, free_tcp_port, v2v_argv, wait_for_port
    from services.zconfig import ZenohSettings, build_config
    from sim_harness.engine import Simulation

    sc = street_scenario(n, warmup_s + seconds + 1.0)
    ids = [v.id for v in sc.vehicles]
    port = free_tcp_port()
    ep = f"tcp/127.0.0.1:{port}"
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    published: dict[tuple[str, int], float] = {}
    arrived: dict[tuple[str, int], float] = {}
    cmds: queue.SimpleQueue = queue.SimpleQueue()
    with ProcessGroup(log_dir=out / f"{n}{'-flood' if flood else ''}") as group:
        group.start("router", v2v_argv("router", "--listen", ep))
        if not wait_for_port(port, timeout_s=15):
            raise RuntimeError("router did not start")
        for vid in ids:
            extra = ("--config", vehicle_config) if vehicle_config else ()
            group.start(f"vehicle-{vid}", v2v_argv("vehicle", "--id", vid, "--connect", ep, *extra))
        session = zenoh.open(build_config(ZenohSettings(connect=(ep,))))
        flood_stop = threading.Event()
        try:
            pubs = {(v, t): session.declare_publisher(keys.sim_vehicle_key(v, t),
                                                      congestion_control=zenoh.CongestionControl.DROP)
                    for v in ids for t in ("lidar", "state")}
            map_bytes = encode(sim.sim_map)
            mq = session.declare_queryable(keys.SIM_MAP_KEY, lambda q: q.reply(q.key_expr, map_bytes))
            sub = session.declare_subscriber(keys.all_cmd_wildcard(),
                                             lambda s: cmds.put((time.perf_counter(), s.payload.to_bytes())))
            alive: set[str] = set()
            ls = session.liveliness().declare_subscriber(
                keys.ALIVE_WILDCARD, lambda s: alive.add(str(s.key_expr).rsplit("/", 1)[-1]), history=True)
            deadline = time.monotonic() + 60
            while not set(ids) <= alive and time.monotonic() < deadline:
                time.sleep(0.05)
            if not set(ids) <= alive:
                raise RuntimeError(f"vehicles not alive: {sorted(set(ids) - alive)}")
            time.sleep(1.0)  # maps fetched
            flood_thread = None
            if flood:
                flood_thread = threading.Thread(target=_flood, args=(ep, ids[0], flood_stop), daemon=True)
                flood_thread.start()
            t0 = time.perf_counter()
            warm_ticks = int(warmup_s / CONTROL_DT)
            first_seq = None
            while not sim.done and time.perf_counter() - t0 < warmup_s + seconds:
                obs = sim.observe()
                now = time.perf_counter()
                for vid, msg in obs.lidar.items():
                    pubs[(vid, "lidar")].put(encode(msg))
                    if obs.tick >= warm_ticks:
                        first_seq = msg.seq if first_seq is None else first_seq
                        published[(vid, msg.seq)] = now
                for vid, st in obs.states.items():
                    pubs[(vid, "state")].put(encode(st))
                latest: dict[str, ControlCommand] = {}
                next_t = t0 + (obs.tick + 1) * CONTROL_DT
                while True:
                    try:
                        t_arr, data = cmds.get(timeout=max(0.0, next_t - time.perf_counter()))
                    except queue.Empty:
                        break
                    try:
                        c = decode(data, ControlCommand)
                    except WireError:
                        continue
                    latest[c.vehicle_id] = c
                    for s in range(max(0, c.fdii_seq - 3), c.fdii_seq + 1):
                        if (c.vehicle_id, s) in published and (c.vehicle_id, s) not in arrived:
                            if s == c.fdii_seq:
                                arrived[(c.vehicle_id, s)] = t_arr
                sim.step(latest, require_tick=False)
            end = time.perf_counter() + 0.5
            while time.perf_counter() < end:
                try:
                    t_arr, data = cmds.get(timeout=0.05)
                except queue.Empty:
                    continue
                c = decode(data, ControlCommand)
                if (c.vehicle_id, c.fdii_seq) in published and (c.vehicle_id, c.fdii_seq) not in arrived:
                    arrived[(c.vehicle_id, c.fdii_seq)] = t_arr
            status = {}
            for vid in ids:
                for r in session.get(keys.vehicle_key(vid, "status"), timeout=2.0):
                    if r.ok is not None:
                        status[vid] = json.loads(r.ok.payload.to_bytes())
            for d in (sub, ls, mq, *pubs.values()):
                d.undeclare()
        finally:
            flood_stop.set()
            session.close()
    return _summarise(ids, published, arrived, status, flood)


def _summarise(ids, published, arrived, status, flood) -> dict:
    lat_all: list[float] = []
    per: dict[str, dict] = {}
    missed = 0
    last_seq = max((s for (_, s) in published), default=-1)
    for vid in ids:
        seqs = sorted(s for (v, s) in published if v == vid and s < last_seq)  # the final frame may be in flight
        lat = [(arrived[(vid, s)] - published[(vid, s)]) * 1e3 for s in seqs if (vid, s) in arrived]
        m = len(seqs) - len(lat)
        missed += m
        lat_all += lat
        st = status.get(vid, {})
        sent = st.get("bytes_sent", {})
        frames = max(1, int(st.get("counters", {}).get("frames_processed", len(lat)) or 1))
        per[vid] = {"p50_ms": _pct(lat, 0.5), "p99_ms": _pct(lat, 0.99), "frames": len(seqs), "missed_frames": m,
                    "bytes_sent_per_frame": (sum(sent.values()) / frames) if sent else None,
                    "bytes_sent_per_frame_by_topic": {k: v / frames for k, v in sent.items()},
                    "rate_limited": {k: v for k, v in st.get("counters", {}).items() if k.startswith("rate_limited")},
                    "stage_p50_ms": {k[:-3]: st[k]["p50"] for k in ("inbox_ms", "perceive_ms", "wait_ms", "fdii_ms",
                                                                    "command_ms") if k in st}}
    return {"vehicles_n": len(ids), "flood": flood, "p50_ms": _pct(lat_all, 0.5), "p99_ms": _pct(lat_all, 0.99),
            "missed_frames": missed, "frames": sum(p["frames"] for p in per.values()), "vehicles": per}


def _flood(ep: str, victim: str, stop: threading.Event) -> None:
    """A rogue 'Z' at 50x a vehicle's rate: occupied areas at 500 Hz and scan queries at 500 Hz."""
    import zenoh

    from proto import keys
    from proto.envelope import encode
    from proto.occupied import OccupiedAreas
    from proto.scan import Pose
    from services.zconfig import ZenohSettings, build_config

    with zenoh.open(build_config(ZenohSettings(connect=(ep,)))) as s:
        pub = s.declare_publisher(keys.vehicle_key("Z", "occupied"))
        msg = encode(OccupiedAreas("Z", 0, 0, Pose(-50.0, 137.0, 1.8, 0.0), ()))
        period = 1.0 / 500.0
        k = 0
        t_next = time.perf_counter()
        while not stop.is_set() and k < 500 * 120:
            pub.put(msg)
            s.get(f"{keys.vehicle_key(victim, 'scan')}?stamp=0", handler=lambda r: None, timeout=0.05,
                  attachment=b"Z")
            k += 1
            t_next += period
            time.sleep(max(0.0, t_next - time.perf_counter()))
        pub.undeclare()


def _machine() -> str:
    import os

    from services.bench.machine import cpu_model

    return f"{cpu_model()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}"


def run(args: argparse.Namespace) -> int:
    counts = args.vehicles or [2, 6]
    rows = []
    for n in counts:
        for flood in ([False, True] if args.flood else [False]):
            print(f"e2e: {n} vehicles{' + flood' if flood else ''} ...", file=sys.stderr, flush=True)
            rows.append(run_case(n, args.seconds, args.warmup_s, Path(args.out), flood, args.vehicle_config))
    result = {"machine": _machine(), "shared_memory": False, "vehicle_config": args.vehicle_config, "cases": rows}
    if len(rows) >= 1:
        result.update({k: rows[0][k] for k in ("p50_ms", "p99_ms", "missed_frames")})
        result["vehicles"] = rows[0]["vehicles"]
    if args.json:
        print(json.dumps(result, indent=1, default=float))
        return 0
    print(f"machine: {result['machine']}; shared memory off; realtime, {LIDAR_HZ:.0f} Hz LiDAR")
    print(f"{'vehicles':>8} {'flood':>6} {'frames':>7} {'p50 ms':>8} {'p99 ms':>8} {'missed':>7}  bytes/frame per vehicle")
    for r in rows:
        stages = "; ".join(f"{v}: " + " ".join(f"{k} {x:.1f}" for k, x in p["stage_p50_ms"].items())
                           for v, p in r["vehicles"].items())
        bpf = ", ".join(f"{v}:{(p['bytes_sent_per_frame'] or 0) / 1e3:.0f}k" for v, p in r["vehicles"].items())
        print(f"{r['vehicles_n']:>8} {str(r['flood']):>6} {r['frames']:>7} {r['p50_ms']:>8.1f} {r['p99_ms']:>8.1f} "
              f"{r['missed_frames']:>7}  {bpf}")
        print(f"{'':>8} per-vehicle p50 stages (ms): {stages}")
    return 0
