"""One scenario in one process: the harness's Simulation and every vehicle's brain, no Zenoh.

Every message still crosses the wire contract (encode -> bytes -> strict decode), in the
same order the distributed lockstep run delivers them: all vehicles receive their frame,
then each asks its neighbours, then control. So ``--inprocess`` gives the same verdicts as
``v2v up``; a test compares them. Used for fast evaluation of large suites.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from proto.envelope import decode, encode
from proto.fdii import FdiiReport
from services.node.brain import QueryRefused, VehicleBrain, VehicleConfig


@dataclass
class InprocessResult:
    """What a run produced (the record file, if asked for, has the same content)."""

    reports: dict[str, list[FdiiReport]] = field(default_factory=dict)
    truth: list = field(default_factory=list)
    collisions: set = field(default_factory=set)
    failures: list[str] = field(default_factory=list)
    frame_ms: list[float] = field(default_factory=list)
    trajectories: dict[str, list[np.ndarray]] = field(default_factory=dict)
    record_path: Path | None = None
    sim: object = None


def make_brains(scenario, vehicle_config: Callable[[str], VehicleConfig] | None = None) -> dict[str, VehicleBrain]:
    make = vehicle_config or (lambda vid: VehicleConfig(vid, comm_range_m=scenario.comm_range))
    return {v.id: VehicleBrain(make(v.id)) for v in scenario.vehicles}


def run_inprocess(scenario, record_path: str | Path | None = None, brains: dict[str, VehicleBrain] | None = None,
                  on_tick: Callable[[int, int], None] | None = None,
                  drop_neighbours: Callable[[int, str, str], bool] | None = None) -> InprocessResult:
    """Play ``scenario`` to the end. ``drop_neighbours(tick, victim, nb)`` can withhold a
    neighbour's answer (tests of the fail-safe path)."""
    from sim_harness.engine import Simulation

    sim = Simulation(scenario, np.random.default_rng(scenario.seed))
    brains = brains or make_brains(scenario)
    map_bytes = encode(sim.sim_map)
    for b in brains.values():
        b.on_map(map_bytes)
    writer = None
    if record_path is not None:
        from sim_harness.record import RecordWriter

        writer = RecordWriter(record_path)
        writer.header(scenario, "inprocess")
    res = InprocessResult(reports={vid: [] for vid in brains}, sim=sim,
                          record_path=Path(record_path) if record_path else None)
    ids = sorted(brains)
    try:
        while not sim.done:
            obs = sim.observe()
            timings: dict[str, float] = {}
            if obs.lidar:
                t0 = time.perf_counter()
                lidars = {vid: brains[vid].receive_lidar(encode(obs.lidar[vid])) for vid in ids if vid in obs.lidar}
                # the early queries (brain.plan_prefetch), answered before anyone perceives,
                # as the node sends them before perceiving
                early = {vid: _ask(brains, vid, brains[vid].plan_prefetch(l, [i for i in ids if i != vid]))
                         for vid, l in lidars.items() if l is not None}
                frames = {vid: (None if l is None else brains[vid].perceive_frame(l)) for vid, l in lidars.items()}
                for vid, f in frames.items():
                    if f is None:
                        continue
                    replies, missing = {}, []
                    for nb, params in brains[vid].plan_queries(f, [i for i in ids if i != vid]):
                        if drop_neighbours is not None and drop_neighbours(obs.tick, vid, nb):
                            missing.append(nb)
                            continue
                        first = early.get(vid, {}).get(nb)
                        if first is not None and brains[vid].covers(first, f, nb):
                            replies[nb] = first      # the early answer covers this frame's ROI
                            continue
                        try:
                            replies[nb] = brains[nb].answer_query(params)
                        except QueryRefused:
                            missing.append(nb)
                    out = brains[vid].on_neighbour_replies(f, replies, missing)
                    report = decode(out.data, FdiiReport)
                    res.reports[vid].append(report)
                    if writer is not None:
                        writer.report(report, obs.tick)
                for vid, f in frames.items():  # then the occupied areas reach everyone (pose tracking),
                    if f is None:               # as the node publishes them after its report
                        continue
                    for other in ids:
                        if other != vid:
                            brains[other].on_neighbour_occupied(f.occupied_bytes, sender=vid)
                ms = (time.perf_counter() - t0) * 1e3
                res.frame_ms.append(ms)
                timings["vehicles_ms"] = ms
                res.truth.append(obs.truth)
            cmds = {}
            for vid in ids:
                out = brains[vid].on_state(encode(obs.states[vid]))
                if out is not None:
                    cmds[vid] = out.msg
            for vid, st in obs.states.items():
                res.trajectories.setdefault(vid, []).append(st.x.copy())
            res.collisions.update(obs.collisions)
            if writer is not None:
                writer.tick(obs, cmds, timings)
            sim.step(cmds)
            if on_tick is not None:
                on_tick(sim.tick, sim.n_ticks)
    finally:
        if writer is not None:
            writer.summary(ticks=sim.tick, misses=dict(sim.misses), collisions=sorted(map(list, sim.collisions_seen)),
                           failures=list(sim.failures), warnings=list(sim.warnings), mode="inprocess")
            writer.close()
    res.failures = list(sim.failures)
    return res


def _ask(brains: dict, vid: str, plans: list[tuple[str, str]]) -> dict[str, bytes]:
    """The answers to ``vid``'s queries (refused ones left out: they are asked again)."""
    out = {}
    for nb, params in plans:
        try:
            out[nb] = brains[nb].answer_query(params)
        except QueryRefused:
            pass
    return out
