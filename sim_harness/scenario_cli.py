"""``v2v scenario generate|validate|play``: scenario files from the command line.

- ``generate --kind NONE|NEO|PRA|AO --count N --seed S --out DIR``: seeded, verified scenes
  (:mod:`sim_harness.generator`).
- ``validate FILE...``: load each file; print the first problem (file, field, problem).
- ``play FILE...``: run each scene in-process (no Zenoh, no controllers) and print the
  victim's labels per frame; fails if a scene's ``expect:`` or AO check fails.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter

import numpy as np

from sim_harness.scenario import ScenarioError, load_scenario

HELP = "generate, validate or play scenario files (YAML)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="scenario_cmd", metavar="ACTION")
    g = sub.add_parser("generate", help="write seeded, verified scenes of one attack kind")
    g.add_argument("--kind", required=True, choices=("NONE", "NEO", "PRA", "AO"))
    g.add_argument("--count", type=int, default=10)
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--out", required=True, help="output directory")
    v = sub.add_parser("validate", help="load scenario files and report problems")
    v.add_argument("files", nargs="+")
    pl = sub.add_parser("play", help="run scenes in-process and check their expect: labels")
    pl.add_argument("files", nargs="+")


def run(args: argparse.Namespace) -> int:
    cmd = getattr(args, "scenario_cmd", None)
    if cmd == "generate":
        from sim_harness import generator

        try:
            scenes = generator.generate(args.kind, args.count, args.seed)
        except (ValueError, RuntimeError) as e:
            print(f"v2v scenario generate: {e}", file=sys.stderr)
            return 1
        paths = generator.write(scenes, args.out, args.seed, args.kind)
        labels = Counter(d["expect"].get("A", "NONE") for d in scenes)
        print(f"wrote {len(paths)} scenes to {args.out}: {dict(labels)}")
        return 0
    if cmd == "validate":
        bad = 0
        for f in args.files:
            try:
                sc = load_scenario(f)
                print(f"ok {f}: {sc.name}, {len(sc.vehicles)} vehicles, "
                      f"attack {sc.attack.kind if sc.attack else 'none'}")
            except ScenarioError as e:
                bad += 1
                print(f"error {e}")
        return 1 if bad else 0
    if cmd == "play":
        return _play(args.files)
    print("usage: v2v scenario generate|validate|play ...", file=sys.stderr)
    return 2


def _play(files: list[str]) -> int:
    from sim_harness.engine import Simulation

    failed = 0
    for f in files:
        try:
            sc = load_scenario(f)
        except ScenarioError as e:
            print(f"error {e}")
            failed += 1
            continue
        sim = Simulation(sc, np.random.default_rng(sc.seed))
        labels: dict[str, Counter] = {}
        while not sim.done:
            obs = sim.observe()
            if obs.truth is not None:
                for vid, vt in obs.truth.vehicles.items():
                    labels.setdefault(vid, Counter())[vt.label] += 1
            sim.step({})
        status = "FAILED" if sim.failures else "ok"
        failed += bool(sim.failures)
        print(f"{status} {f}: frames {sim.seq + 1}, labels {({k: dict(v) for k, v in labels.items()})}, "
              f"collisions {sorted(sim.collisions_seen)}")
        for msg in sim.failures + sim.warnings:
            print(f"  {msg}")
    return 1 if failed else 0
