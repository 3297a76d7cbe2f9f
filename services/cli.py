"""The ``v2v`` console script.

Each subcommand lives in its own module that defines ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``. Only the modules that exist are listed,
so ``v2v --help`` always shows what this checkout can do.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys

#: subcommand -> module implementing it (HELP, add_arguments, run)
COMMANDS: dict[str, str] = {
    "demo": "services.demo",
    "up": "services.launch",
    "vehicle": "services.node.cli",
    "router": "services.router",
    "harness": "sim_harness.process",
    "scenario": "sim_harness.scenario_cli",
    "eval": "sim_harness.evaluation.cli",
    "bench": "services.bench.cli",
    "swarm": "deploy.swarm",
    "certs": "deploy.certs",
    "fuzz": "services.fuzz",
}


def _available(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="v2v",
        description="Cooperative V2V defence against LiDAR spoofing (NEO, PRA1/2/3, AO).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        if not _available(module_name):
            continue
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_run", None) is None:
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
