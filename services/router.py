"""``v2v router``: a Zenoh router in a Python process (no external zenohd needed).

It loads the router configuration from ``deploy/zenoh/router.json5`` (endpoints from the
command line win) and runs until SIGTERM/SIGINT, then closes its session.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from services.zconfig import TlsFiles, ZenohSettings, build_config

HELP = "run a Zenoh router (embedded, config from deploy/zenoh/router.json5)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--listen", action="append", default=None,
                   help="endpoint to listen on (repeatable), default tcp/127.0.0.1:7447")
    p.add_argument("--connect", action="append", default=[], help="another router to connect to")
    p.add_argument("--lease-ms", type=int, default=500)
    p.add_argument("--secure", action="store_true", help="mutual TLS and access control")
    p.add_argument("--certs", default="certs", help="certificate folder (secure mode)")
    p.add_argument("--acl", default=None, help="access-control JSON5 file (secure mode)")
    p.add_argument("--shm", action="store_true", help="allow shared memory transport")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="a zenohd json5 config (deploy/zenoh/*.json5); --listen/--connect win")


def settings_from_args(args: argparse.Namespace) -> ZenohSettings:
    listen = tuple(args.listen or (["tls/127.0.0.1:7447"] if args.secure else ["tcp/127.0.0.1:7447"]))
    tls = None
    acl = None
    if args.secure:
        from deploy.certs import tls_files_for

        tls = tls_files_for(args.certs, "router")
        acl = args.acl
    return ZenohSettings(mode="router", listen=listen, connect=tuple(args.connect),
                         lease_ms=args.lease_ms, shared_memory=args.shm, tls=tls, acl_file=acl)


def config_from_file(path: str, listen: list[str] | None, connect: list[str]):
    """``zenoh.Config`` from a zenohd json5 file (the one docker compose mounts), with the
    command line's endpoints applied on top; returns it and the listen endpoints."""
    import json

    import json5
    import zenoh

    text = Path(path).read_text()
    conf = zenoh.Config.from_json5(text)
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    endpoints = listen or json5.loads(text).get("listen", {}).get("endpoints", [])
    return conf, tuple(endpoints)


def run(args: argparse.Namespace) -> int:
    import zenoh

    try:
        if args.config is not None:
            conf, listen = config_from_file(args.config, args.listen, args.connect)
            settings = ZenohSettings(mode="router", listen=listen, lease_ms=args.lease_ms)
        else:
            settings = settings_from_args(args)
            conf = build_config(settings)
    except (ValueError, OSError, zenoh.ZError) as e:
        print(f"v2v router: {e}", file=sys.stderr)
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    session = zenoh.open(conf)
    try:
        print(f"v2v router: listening on {', '.join(settings.listen)}", flush=True)
        while not stop.wait(0.2):
            pass
    finally:
        session.close()
    return 0
