"""``v2v bench NAME``: one module per benchmark, each with HELP, add_arguments, run."""

from __future__ import annotations

import argparse
import importlib
import importlib.util

HELP = "run a benchmark and print a table (or --json)"

#: benchmark -> module (HELP, add_arguments, run)
BENCHES: dict[str, str] = {
    "codec": "services.bench.codec",
    "fdii": "services.bench.fdii",
    "mpc": "services.bench.mpc",
    "harness": "sim_harness.bench",
    "e2e": "services.bench.e2e",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", metavar="NAME")
    for name, module_name in BENCHES.items():
        try:
            found = importlib.util.find_spec(module_name) is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            continue
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_bench_run=module.run)


def run(args: argparse.Namespace) -> int:
    if getattr(args, "_bench_run", None) is None:
        print("usage: v2v bench NAME [--json]; names: " + ", ".join(BENCHES))
        return 2
    return int(args._bench_run(args) or 0)
