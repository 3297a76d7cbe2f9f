"""``v2v swarm deploy/docker-compose.yml --vehicles N [--faults all|NAME,..] [--json]``.

Plays the compose file without Docker: every container compose would start becomes its
own host (network namespace with one interface per compose network: the vehicles are on
the ``v2v`` and the ``sensors`` bridge, own addresses, hostname and environment), the
zenoh router image is played by ``v2v router --config`` with the same json5 file (secure:
``v2v router --secure --certs --acl``), network faults hit only the V2V links, and the
scene runs once per fault of the suite (:mod:`deploy.suite`), each on fresh hosts. Prints
one row per fault (``--json``: ``{"faults": [...]}``) and exits 1 if any fault broke a
rule, 2 if it cannot run (not root, bad compose file or scenario).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

HELP = "play the docker-compose swarm on network namespaces and run the network-fault suite"
DEFAULT_SCENE = "scenarios/faults/neo-swarm.yaml"
COLUMNS = ("fault", "frames", "wrong_verdicts", "unverified_frames", "recovery_s", "collisions",
           "report_lag_s",
           "max_rss_mb", "ok")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("compose", help="the compose file (deploy/docker-compose.yml)")
    p.add_argument("--vehicles", type=int, default=None,
                   help="vehicle replicas (--scale vehicle=N); default: the scenario's vehicles")
    p.add_argument("--scenario", default=None, help=f"scene to play (default {DEFAULT_SCENE})")
    p.add_argument("--faults", default="baseline",
                   help="'all', or comma-separated fault names (default: baseline, no fault)")
    p.add_argument("--json", action="store_true", help='print {"faults": [...]} only')
    p.add_argument("--secure", action="store_true",
                   help="overlay docker-compose.secure.yml (mutual TLS on both buses, ACL, signed "
                        "messages; certificates made in $V2V_CERTS or out/certs when missing)")
    p.add_argument("--out", default="out/swarm", help="run folder (records and logs per fault)")
    p.add_argument("--profile", action="append", default=[], help="compose profile to enable")
    p.add_argument("--rss-limit-mb", type=float, default=1500.0)


def table(rows: list[dict]) -> str:
    """A plain-text table of the fault rows."""
    cells = [[str(r.get(c, "")) for c in COLUMNS] for r in rows]
    widths = [max(len(c), *(len(x[i]) for x in cells)) if cells else len(c) for i, c in enumerate(COLUMNS)]
    line = "  ".join(c.ljust(w) for c, w in zip(COLUMNS, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(x.ljust(w) for x, w in zip(r, widths)) for r in cells]
    for r in rows:
        out += [f"  {r['fault']}: {p}" for p in r.get("problems", [])]
    return "\n".join(out)


def build_config(args: argparse.Namespace, repo: Path):
    """Validate the inputs and build the suite configuration (ValueError on bad input)."""
    from deploy.compose import load_compose, plan_hosts
    from deploy.suite import SuiteConfig
    from sim_harness.scenario import load_scenario

    scene_path = Path(args.scenario or DEFAULT_SCENE)
    sc = load_scenario(scene_path if scene_path.is_absolute() else repo / scene_path)
    if sc.attack is None:
        raise ValueError(f"{scene_path}: the fault suite needs a scene with an attack")
    ids = tuple(v.id for v in sc.vehicles)
    n = args.vehicles if args.vehicles is not None else len(ids)
    if n != len(ids):
        raise ValueError(f"--vehicles {n}: the scene {sc.name} has {len(ids)} vehicles ({', '.join(ids)})")
    env = dict(os.environ, V2V_SCENARIO=str(scene_path), V2V_VEHICLES=",".join(ids))
    compose = Path(args.compose).resolve()
    overrides = (compose.with_name("docker-compose.secure.yml"),) if args.secure else ()
    project = load_compose(compose, env, overrides)
    certs = None
    if args.secure:  # CA, certificates, ACL and the routers' config, before the plan reads it
        from deploy.secure_setup import prepare

        certs = project.services["vehicle"].host_path("/certs")
        if certs is None:
            raise ValueError(f"{overrides[0]}: the vehicle service mounts no /certs")
        prepare(certs, ids)
    plans = tuple(plan_hosts(project, {"vehicle": n}, tuple(args.profile)))
    return SuiteConfig(plans, repo, Path(args.out).resolve(), ids, sc.attack.victim, sc.duration_s,
                       rss_limit_mb=args.rss_limit_mb, certs=certs)


def run(args: argparse.Namespace) -> int:
    from deploy import netns
    from deploy.compose import ComposeError
    from deploy.suite import run_case, select

    if not netns.is_root():
        print("v2v swarm: needs root (network namespaces, veth, iptables, tc); run it as root "
              "or in CI", file=sys.stderr)
        return 2
    missing = netns.tools_missing()
    if missing:
        print(f"v2v swarm: missing system tools {missing} (apt-get install iproute2 iptables util-linux)",
              file=sys.stderr)
        return 2
    repo = Path(__file__).resolve().parents[1]
    try:
        cfg = build_config(args, repo)
        cases = select(args.faults)
    except (ValueError, ComposeError, OSError) as e:
        print(f"v2v swarm: {e}", file=sys.stderr)
        return 2
    rows = []
    t0 = time.monotonic()
    for case in cases:
        if not args.json:
            print(f"v2v swarm: {case.name} ...", file=sys.stderr, flush=True)
        rows.append(run_case(case, cfg).row())
    if args.json:
        print(json.dumps({"faults": rows, "wall_s": round(time.monotonic() - t0, 1)}))
    else:
        print(table(rows))
        print(f"records and logs: {cfg.out_dir}/<fault>/  ({time.monotonic() - t0:.0f} s)")
    return 0 if all(r["ok"] for r in rows) else 1
