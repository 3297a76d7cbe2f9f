"""``v2v demo``: the main job. The paper's scenes through the real distributed stack.

Plays the paper's four FDII scenes (attack-free, NEO, PRA2, PRA3; section 5.A), the PRA1
and AO scenes this product adds, and the safe-control scene (section 5.B), each as a
router + harness + one process per vehicle on loopback (``--inprocess`` for one process).
Prints each vehicle's verdicts per scene against the ground truth, writes the figures of
the paper's Figs. 4-6 to the output folder, and exits non-zero if any verdict disagrees
with the truth, a car collides, or the control scene misses its goal.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

HELP = "play the paper's scenes through the distributed stack, print verdicts vs truth, write figures"

PAPER_SCENES = ("attack_free", "neo", "pra1", "pra2", "pra3", "ao", "control")
GOAL_TOLERANCE_M = 0.05


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="out/demo", help="output folder (records, logs, figures)")
    p.add_argument("--scenes", default=",".join(PAPER_SCENES), help="comma-separated scene names")
    p.add_argument("--scenario-dir", default=str(Path(__file__).resolve().parent.parent / "scenarios" / "paper"))
    p.add_argument("--inprocess", action="store_true", help="one process, no Zenoh (same verdicts)")
    p.add_argument("--secure", action="store_true", help="mutual TLS, access control, signed messages")
    p.add_argument("--no-figures", action="store_true")


@dataclass
class SceneResult:
    name: str
    rows: dict
    collisions: list
    goal_error_m: float | None
    wall_s: float
    record: Path

    @property
    def verdicts_ok(self) -> bool:
        return all(t == p for row in self.rows.values() for t, p in zip(row["truth"], row["pred"]))

    @property
    def ok(self) -> bool:
        goal_ok = self.goal_error_m is None or self.goal_error_m <= GOAL_TOLERANCE_M
        return self.verdicts_ok and not self.collisions and goal_ok


def _goal_error(record_path: Path, scenario) -> float | None:
    from sim_harness.record import read_record

    ctl = [v for v in scenario.vehicles if v.controller == "mpc" and v.goal is not None]
    if not ctl:
        return None
    rec = read_record(record_path)
    v = ctl[0]
    x = rec.ticks[-1]["states"][v.id]
    xy = (x[0], x[1]) if v.dynamics == "double_integrator" else (x[1], x[2])
    return math.hypot(xy[0] - v.goal[0], xy[1] - v.goal[1])


def play(path: Path, out: Path, inprocess: bool, secure: bool) -> SceneResult:
    from services.report import record_verdicts
    from sim_harness.record import read_record
    from sim_harness.scenario import load_scenario

    scenario = load_scenario(path)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    if inprocess:
        from services.inprocess import run_inprocess

        record = out / "record.jsonl"
        run_inprocess(scenario, record_path=record)
    else:
        from services.launch import run_scenario

        record = run_scenario(str(path), "lockstep", out, secure=secure, quiet=True).record_path
    rows = record_verdicts(record)
    rec = read_record(record)
    coll = (rec.summary or {}).get("collisions") or []
    return SceneResult(path.stem, rows, coll, _goal_error(record, scenario), time.monotonic() - t0, record)


def _cell(row: dict) -> str:
    truth = sorted(set(row["truth"]))
    pred = [p if p is not None else "missing" for p in row["pred"]]
    ok = sum(t == p for t, p in zip(row["truth"], row["pred"]))
    shown = "/".join(sorted(set(pred)))
    return f"{'/'.join(truth)} -> {shown} ({ok}/{len(pred)})"


def print_table(results: list[SceneResult]) -> None:
    vids = sorted({v for r in results for v in r.rows})
    head = ["scene", *[f"vehicle {v}: truth -> verdict (frames ok)" for v in vids], "collisions", "goal err", "ok"]
    lines = [head]
    for r in results:
        goal = "-" if r.goal_error_m is None else f"{r.goal_error_m:.3f} m"
        lines.append([r.name, *[_cell(r.rows[v]) if v in r.rows else "-" for v in vids],
                      ", ".join("-".join(c) for c in r.collisions) or "none", goal, "yes" if r.ok else "NO"])
    widths = [max(len(str(l[i])) for l in lines) for i in range(len(head))]
    for i, l in enumerate(lines):
        print("  ".join(str(c).ljust(w) for c, w in zip(l, widths)))
        if i == 0:
            print("  ".join("-" * w for w in widths))


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    sdir = Path(args.scenario_dir)
    names = [n for n in args.scenes.split(",") if n]
    results: list[SceneResult] = []
    mode = "in one process" if args.inprocess else "distributed (router + harness + one process per vehicle)"
    print(f"v2v demo: {len(names)} scenes, {mode}{', secure' if args.secure else ''}; output in {out}/")
    for i, name in enumerate(names, 1):
        path = sdir / f"{name}.yaml"
        print(f"[{i}/{len(names)}] {name} ...", end="", flush=True)
        try:
            res = play(path, out / name, args.inprocess, args.secure)
        except (OSError, ValueError, RuntimeError) as e:
            print(f" failed: {e}")
            return 2
        print(f" {res.wall_s:.1f} s")
        results.append(res)
    print()
    print_table(results)
    if not args.no_figures:
        written = _figures(names, sdir, out, results)
        if written:
            print(f"\nfigures: {len(written)} PNG files in {out}/ (e.g. {written[0]})")
    bad = [r.name for r in results if not r.ok]
    print(f"\nrun records: {out}/<scene>/record.jsonl")
    if bad:
        print(f"v2v demo: FAILED scenes: {', '.join(bad)}", file=sys.stderr)
        return 1
    print("v2v demo: every verdict matches the ground truth; no collision; goal reached")
    return 0


def _figures(names: list[str], sdir: Path, out: Path, results: list[SceneResult]) -> list[Path]:
    try:
        from sim_harness.evaluation.figures import write_scene_figures
    except ImportError as e:
        print(f"\n(figures unavailable: {e})")
        return []
    from sim_harness.scenario import load_scenario

    written: list[Path] = []
    for name, res in zip(names, results):
        written += write_scene_figures(load_scenario(sdir / f"{name}.yaml"), res.record, out / name)
    return written
