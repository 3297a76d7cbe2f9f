"""``v2v eval SCENARIO_OR_DIR... [--out DIR] [--inprocess] [--jobs N] [--json] [--figures] [--methods ...]``.

Default: every scene through the real distributed stack (router + harness + one process
per vehicle, one scene at a time, ``services.launch.run_scenario``); the product's verdicts
come from the run record, the baselines (which need the per-frame evidence) from an
in-process pass of the same seeded scene. ``--inprocess``: everything in-process, ``--jobs N``
worker processes ('spawn'). ``--noise none,pose0.2_lat100`` runs every scene under each
setting (``--noise-methods`` limits the methods for the non-default settings);
``--closed-loop`` adds the MPC scenes (paper control scene, with NEO and PRA, pedestrians
crossing behind a dense and behind a sparse PRA: 8 scenes; ``--crossing-grid`` adds 28 more
crossings under each PRA pattern: 64) for every method, under every ``--noise`` setting
(the ``--noise-methods`` drive the non-default ones; the report has a closed-loop table per
setting, and its headline closed loop is the noise-free one).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

HELP = "evaluate scenes: confusion matrix, baselines, coverage, closed-loop safety, figures"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenarios", nargs="*", help="scenario YAML files or folders of them")
    p.add_argument("--out", default="out/eval", help="output folder (summary.json, report.md, figures)")
    p.add_argument("--inprocess", action="store_true", help="run in-process (fast; same verdicts)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes for --inprocess")
    p.add_argument("--json", action="store_true", help="print summary.json to stdout")
    p.add_argument("--figures", action="store_true", help="scene figures (first scenes) and suite figures")
    p.add_argument("--figure-scenes", type=int, default=4, help="how many scenes get a scene figure")
    p.add_argument("--methods", default="ours,paper,free_space,no_defence")
    p.add_argument("--noise", default="none", help="comma list of noise settings: none, pose0.2_lat100, pose0.2, lat100")
    p.add_argument("--noise-methods", default=None, help="methods for the non-'none' noise settings")
    p.add_argument("--noise-limit", type=int, default=0, help="per scene label, at most this many scenes get "
                   "the non-'none' noise settings (0: all)")
    p.add_argument("--closed-loop", action="store_true",
                   help="add the MPC closed-loop scenes for every method, under every --noise setting")
    p.add_argument("--closed-duration", type=float, default=14.0,
                   help="closed-loop scene duration [s] (default: the paper control scene's 14 s)")
    p.add_argument("--crossing-grid", action="store_true",
                   help="with --closed-loop: also a grid of crossing pedestrians hidden by a following PRA, "
                        "dense and sparse (5 kerb starts, -6 to -9 m, x 6 speeds, 0.6-1.5 m/s, minus the named "
                        "scenes: 56 more)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def scene_files(items: list[str]) -> list[Path]:
    out: list[Path] = []
    for it in items:
        p = Path(it)
        if p.is_dir():
            out += sorted(x for x in p.iterdir() if x.suffix in (".yaml", ".yml"))
        elif p.exists():
            out.append(p)
        else:
            raise FileNotFoundError(f"no such scenario or folder: {it}")
    return out


def _bar(done: int, total: int, t0: float, quiet: bool, width: int = 30) -> None:
    if quiet:
        return
    frac = done / total if total else 1.0
    n = int(frac * width)
    el = time.monotonic() - t0
    eta = el / done * (total - done) if done else 0.0
    print(f"\r[{'#' * n}{'.' * (width - n)}] {done}/{total} {el:.0f}s eta {eta:.0f}s", end="", file=sys.stderr,
          flush=True)


def _label_of_file(p: Path) -> str:
    n = p.stem.lower()
    for lab in ("pra1", "pra2", "pra3", "neo", "ao", "none"):
        if f"-{lab}" in n or n.endswith(lab):
            return lab.upper()
    return "?"


def build_tasks(files: list[Path], args) -> list[dict]:
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    noise = [n.strip() for n in args.noise.split(",") if n.strip()]
    nm = [m.strip() for m in (args.noise_methods or args.methods).split(",") if m.strip()]
    tasks = []
    per_label: dict = {}
    for f in files:
        lab = _label_of_file(f)
        per_label[lab] = per_label.get(lab, 0) + 1
        for n in noise:
            if n != "none" and args.noise_limit and per_label[lab] > args.noise_limit:
                continue
            tasks.append({"path": str(f), "methods": methods if n == "none" else nm, "noise": n})
    if args.closed_loop:
        from sim_harness.evaluation.runner import closed_loop_scenes

        for n in noise:  # every noise setting, as for the open-loop scenes (--noise-methods drive)
            for sc in closed_loop_scenes(args.closed_duration, args.crossing_grid):
                for m in (methods if n == "none" else nm):
                    tasks.append({"closed": sc.name, "closed_duration_s": args.closed_duration,
                                  "crossing_grid": args.crossing_grid,
                                  "methods": sorted({"ours", m}), "drive": m, "noise": n})
    return tasks


def _distributed(task: dict, out: Path) -> dict:
    """Product from the distributed stack's record; baselines from an in-process pass."""
    from services.launch import run_scenario
    from sim_harness.evaluation.metrics import scene_from_record
    from sim_harness.evaluation.runner import evaluate_task
    from sim_harness.record import read_record
    from sim_harness.scenario import load_scenario

    sc = load_scenario(task["path"])
    t0 = time.perf_counter()
    rr = run_scenario(task["path"], "lockstep", out / "runs" / sc.name, quiet=True)
    d = scene_from_record(sc, read_record(rr.record_path))
    d.update(noise="none", drive="ours", closed_loop=False, wall_s=time.perf_counter() - t0,
             record=str(rr.record_path))
    others = [m for m in task["methods"] if m != "ours"]
    if others:
        ip = evaluate_task({**task, "methods": ["ours", *others]})
        if "error" not in ip:
            for m in others:
                d["methods"][m] = ip["methods"][m]
            d["inprocess_agrees"] = ip["methods"]["ours"]["pred"] == d["methods"]["ours"]["pred"]
    return d


def run_tasks(tasks: list[dict], args, out: Path) -> list[dict]:
    t0 = time.monotonic()
    results: list[dict] = []
    partial = (out / "scenes.partial.jsonl").open("w")
    _bar(0, len(tasks), t0, args.quiet)
    if args.inprocess:
        from sim_harness.evaluation.runner import evaluate_task

        if args.jobs > 1:
            import multiprocessing as mp

            for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
                os.environ.setdefault(k, "1")
            ctx = mp.get_context("spawn")  # never fork (zenoh elsewhere in the process tree)
            with ctx.Pool(args.jobs, maxtasksperchild=50) as pool:
                for d in pool.imap_unordered(evaluate_task, tasks, chunksize=1):
                    results.append(d)
                    partial.write(json.dumps(_jsonable(d)) + "\n")
                    partial.flush()
                    _bar(len(results), len(tasks), t0, args.quiet)
        else:
            for t in tasks:
                results.append(evaluate_task(t))
                _bar(len(results), len(tasks), t0, args.quiet)
    else:
        from sim_harness.evaluation.runner import evaluate_task

        for t in tasks:
            try:
                d = _distributed(t, out) if "path" in t and t.get("noise", "none") == "none" else evaluate_task(t)
            except Exception as e:  # noqa: BLE001 - a failed run is reported, the suite goes on
                d = {"name": t.get("path") or t.get("closed"), "error": f"{type(e).__name__}: {e}",
                     "noise": t.get("noise"), "drive": t.get("drive", "ours")}
            results.append(d)
            _bar(len(results), len(tasks), t0, args.quiet)
    partial.close()
    if not args.quiet:
        print(file=sys.stderr)
    results.sort(key=lambda d: (d.get("name", ""), d.get("noise", ""), d.get("drive", "")))
    return results


def run(args: argparse.Namespace) -> int:
    from sim_harness.evaluation.report import write_report

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        files = scene_files(args.scenarios)
    except FileNotFoundError as e:
        print(f"v2v eval: {e}", file=sys.stderr)
        return 2
    if not files and not args.closed_loop:
        print("v2v eval: no scenes given", file=sys.stderr)
        return 2
    tasks = build_tasks(files, args)
    t0 = time.monotonic()
    results = run_tasks(tasks, args, out)
    wall = time.monotonic() - t0
    (out / "scenes.jsonl").write_text("".join(json.dumps(_jsonable(r)) + "\n" for r in results))
    figs: list[Path] = []
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if args.figures:
        from sim_harness.evaluation import figures as F
        from sim_harness.evaluation.report import summarize

        s = summarize(results, methods, wall)
        figs += F.suite_figures(s, out / "figures")
        for f in files[: max(0, args.figure_scenes)]:
            try:
                figs += F.figures_for_file(f, out / "figures")
            except Exception as e:  # noqa: BLE001
                print(f"v2v eval: figure of {f} failed: {e}", file=sys.stderr)
    s = write_report(results, out, methods, wall, figs)
    if args.json:
        print(json.dumps(s))
    else:
        from sim_harness.evaluation.report import table

        print(table(s))
        print(f"{len(results)} runs in {wall:.0f} s -> {out / 'summary.json'}, {out / 'report.md'}")
    return 1 if s["errors"] else 0


def _jsonable(v):
    from sim_harness.evaluation.report import _clean

    return _clean(v)
