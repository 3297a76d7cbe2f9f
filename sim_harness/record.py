"""The run record: one JSON object per line (JSONL), written by the harness, read by evaluation.

Lines, each with a ``type``:

- ``header``: scenario name, source, seed, mode, vehicles (id, controller, dynamics,
  channels, columns), control_dt, lidar_rate_hz, attack (kind, victim) or null.
- ``tick``: ``tick``, ``stamp_ns``, ``states`` {id: x}, ``commands`` {id: command fields or
  null}, ``collisions`` [[id, other]], ``timings_ms`` {stage: ms} and, on LiDAR frames,
  ``truth``: {``footprints`` {name: [[x, y], ...]}, ``vehicles`` {id: {seq, label,
  spoofed (flat beam indices into the C x W scan), shape [C, W], extra_spoofed,
  returns_per_object, neo_requested_points, neo_budget_exceeded, pra_visible_fraction,
  pra_best_neighbour, ao_check}}}.
- ``report``: an FdiiReport as received (``vehicle_id``, ``seq``, ``stamp_ns``,
  ``attack_class``, ``verdicts``, ``unsafe_region``, ...) with the harness ``tick`` at receipt.
- ``summary``: ticks, misses per vehicle, late/bad message counters, collisions, failures,
  warnings, wall time.

:func:`read_record` returns a :class:`RunRecord`; :func:`spoofed_mask` rebuilds a mask.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, IO

import numpy as np

from proto.control import ControlCommand
from proto.fdii import FdiiReport
from sim_harness.engine import Observation
from sim_harness.scenario import Scenario


def _json(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, float) and v != v:
        return None
    return v


def command_fields(c: ControlCommand | None) -> dict[str, Any] | None:
    if c is None:
        return None
    return {"tick": c.tick, "stamp_ns": c.stamp_ns, "model": c.model, "u": c.u.tolist(), "degraded": c.degraded,
            "reason": c.reason, "solve_ms": c.solve_ms, "fdii_seq": c.fdii_seq, "lidar_seq": c.lidar_seq}


def report_fields(r: FdiiReport) -> dict[str, Any]:
    return {"vehicle_id": r.vehicle_id, "seq": r.seq, "stamp_ns": r.stamp_ns, "attack_class": r.attack_class,
            "verdicts": [{"subject": v.subject, "index": v.index, "verdict": v.verdict,
                          "attack_class": v.attack_class, "polygon_m": v.polygon_m.tolist(),
                          "neighbours": list(v.neighbours), "evidence": dict(v.evidence)} for v in r.verdicts],
            "unsafe_region": [{"vertices_m": u.vertices_m.tolist(), "a_l": u.a_l.tolist(), "b_l": u.b_l.tolist(),
                               "source": u.source} for u in r.unsafe_region],
            "neighbours_used": list(r.neighbours_used), "neighbours_missing": list(r.neighbours_missing),
            "disagreement": r.disagreement, "stage_ms": dict(r.stage_ms)}


def truth_fields(obs: Observation) -> dict[str, Any] | None:
    t = obs.truth
    if t is None:
        return None
    vehicles = {}
    for vid, vt in t.vehicles.items():
        vehicles[vid] = {"seq": vt.seq, "label": vt.label, "spoofed": np.flatnonzero(vt.spoofed_mask).tolist(),
                         "shape": list(vt.spoofed_mask.shape), "extra_spoofed": vt.extra_spoofed,
                         "returns_per_object": vt.returns_per_object,
                         "neo_requested_points": vt.neo_requested_points,
                         "neo_budget_exceeded": vt.neo_budget_exceeded,
                         "pra_visible_fraction": vt.pra_visible_fraction,
                         "pra_best_neighbour": vt.pra_best_neighbour, "ao_check": vt.ao_check}
    return {"footprints": {k: np.round(v, 4).tolist() for k, v in t.footprints.items()}, "vehicles": vehicles}


class RecordWriter:
    """Appends record lines to a file (flushed per line, so a killed run keeps its frames)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f: IO[str] = self.path.open("w")

    def _write(self, obj: dict[str, Any]) -> None:
        self._f.write(json.dumps(_clean_tree(obj), default=_json, allow_nan=False) + "\n")
        self._f.flush()

    def header(self, sc: Scenario, mode: str, **extra: Any) -> None:
        self._write({"type": "header", "name": sc.name, "source": sc.source, "seed": sc.seed, "mode": mode,
                     "control_dt": sc.control_dt, "lidar_rate_hz": sc.lidar_rate_hz, "duration_s": sc.duration_s,
                     "vehicles": [{"id": v.id, "controller": v.controller, "dynamics": v.dynamics,
                                   "channels": v.lidar.channels, "columns": v.lidar.columns} for v in sc.vehicles],
                     "attack": None if sc.attack is None else {"kind": sc.attack.kind, "victim": sc.attack.victim},
                     "expect": sc.expect, **extra})

    def tick(self, obs: Observation, commands: dict[str, ControlCommand | None], timings_ms: dict[str, float]) -> None:
        self._write({"type": "tick", "tick": obs.tick, "stamp_ns": obs.stamp_ns,
                     "lidar_seq": {v: m.seq for v, m in obs.lidar.items()},
                     "states": {v: _clean(s.x.tolist()) for v, s in obs.states.items()},
                     "commands": {v: command_fields(commands.get(v)) for v in obs.states},
                     "collisions": [list(c) for c in obs.collisions],
                     "timings_ms": {**obs.timings_ms, **timings_ms}, "truth": truth_fields(obs)})

    def report(self, report: FdiiReport, tick: int) -> None:
        self._write({"type": "report", "tick": tick, **_clean_tree(report_fields(report))})

    def summary(self, **fields_: Any) -> None:
        self._write({"type": "summary", **fields_})

    def close(self) -> None:
        self._f.close()


def _clean(xs: list) -> list:
    return [None if isinstance(x, float) and x != x else x for x in xs]


def _clean_tree(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _clean_tree(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_clean_tree(x) for x in v]
    if isinstance(v, float) and (v != v or v in (float("inf"), float("-inf"))):
        return None
    return v


@dataclass
class RunRecord:
    header: dict[str, Any]
    ticks: list[dict[str, Any]] = field(default_factory=list)
    reports: list[dict[str, Any]] = field(default_factory=list)
    summary: dict[str, Any] | None = None

    def frames(self) -> list[dict[str, Any]]:
        """The ticks that carry a LiDAR frame (and its truth)."""
        return [t for t in self.ticks if t.get("truth")]


def read_record(path: str | Path) -> RunRecord:
    """Parse a run record; ValueError naming the line on a malformed one."""
    rec: RunRecord | None = None
    with Path(path).open() as f:
        for n, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as e:
                raise ValueError(f"{path}:{n}: not JSON ({e.msg})") from None
            kind = obj.get("type")
            if kind == "header":
                rec = RunRecord(obj)
            elif rec is None:
                raise ValueError(f"{path}:{n}: {kind!r} line before the header")
            elif kind == "tick":
                rec.ticks.append(obj)
            elif kind == "report":
                rec.reports.append(obj)
            elif kind == "summary":
                rec.summary = obj
            else:
                raise ValueError(f"{path}:{n}: unknown line type {kind!r}")
    if rec is None:
        raise ValueError(f"{path}: empty run record")
    return rec


def spoofed_mask(vehicle_truth: dict[str, Any]) -> np.ndarray:
    """The (C, W) bool spoofed-beam mask of one vehicle's recorded truth."""
    m = np.zeros(int(np.prod(vehicle_truth["shape"])), dtype=bool)
    m[np.asarray(vehicle_truth["spoofed"], dtype=np.int64)] = True
    return m.reshape(vehicle_truth["shape"])
