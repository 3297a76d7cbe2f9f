"""Summaries of a run record for the terminal: each vehicle's verdicts against the truth."""

from __future__ import annotations

from collections import Counter
from pathlib import Path


def record_verdicts(record_path: str | Path) -> dict[str, dict]:
    """Per vehicle: the truth labels and predicted classes per LiDAR frame (by seq)."""
    from sim_harness.record import read_record

    rec = read_record(record_path)
    truth: dict[str, dict[int, str]] = {}
    for t in rec.frames():
        for vid, vt in t["truth"]["vehicles"].items():
            truth.setdefault(vid, {})[int(vt["seq"])] = vt["label"]
    pred: dict[str, dict[int, str]] = {}
    for r in rec.reports:
        pred.setdefault(r["vehicle_id"], {})[int(r["seq"])] = r["attack_class"]
    out = {}
    for vid in sorted(truth):
        seqs = sorted(truth[vid])
        out[vid] = {"truth": [truth[vid][s] for s in seqs],
                    "pred": [pred.get(vid, {}).get(s) for s in seqs]}
    return out


def agreement(rows: dict[str, dict]) -> tuple[int, int]:
    """(frames whose prediction equals the truth, frames)."""
    ok = n = 0
    for row in rows.values():
        for t, p in zip(row["truth"], row["pred"]):
            n += 1
            ok += int(t == p)
    return ok, n


def summary_line(truth: list[str], pred: list) -> str:
    c = Counter(p if p is not None else "missing" for p in pred)
    t = Counter(truth)
    return f"truth {dict(t)} -> predicted {dict(c)}"


def print_record_summary(record_path: str | Path) -> None:
    from sim_harness.record import read_record

    rows = record_verdicts(record_path)
    for vid, row in rows.items():
        print(f"  {vid}: {summary_line(row['truth'], row['pred'])}")
    rec = read_record(record_path)
    if rec.summary:
        coll = rec.summary.get("collisions") or []
        print(f"  collisions: {coll if coll else 'none'}; misses: {rec.summary.get('misses')}")
