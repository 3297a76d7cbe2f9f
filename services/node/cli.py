"""``v2v vehicle --id A --connect ENDPOINT [--config FILE]``: one vehicle process."""

from __future__ import annotations

import argparse
import logging
import signal
import sys

HELP = "run one vehicle: publish scans/occupied areas, answer and ask neighbours, FDII + MPC"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--id", dest="vehicle_id", default=None,
                   help="vehicle id (default: $V2V_VEHICLE_ID, else derived from the hostname)")
    p.add_argument("--connect", action="append", default=None,
                   help="router endpoint (repeatable; default $V2V_CONNECT or tcp/127.0.0.1:7447)")
    p.add_argument("--sim-connect", action="append", default=None,
                   help="sensor-bus router for the harness's LiDAR/state/commands (default: "
                        "$V2V_SIM_CONNECT, else the V2V --connect session). In a real car the "
                        "sensor is on board; a separate bus keeps V2V network faults off it")
    p.add_argument("--config", default=None, help="YAML file with VehicleConfig fields")
    p.add_argument("--vehicles", default=None,
                   help="comma-separated scenario vehicle ids (to map a replica hostname to an id)")
    p.add_argument("--query-deadline-ms", type=float, default=None,
                   help="neighbour answers later than this are ignored (default 40 ms; v2v up "
                        "--mode lockstep relaxes it so the run is deterministic on a busy machine)")
    p.add_argument("--lease-ms", type=int, default=500)
    p.add_argument("--secure", action="store_true", help="mutual TLS + signed messages")
    p.add_argument("--certs", default="certs", help="certificate folder (secure mode)")
    p.add_argument("--log-level", default="WARNING")


def _vehicle_config(args: argparse.Namespace, vehicle_id: str):
    from services.node.brain import VehicleConfig

    fields: dict = {}
    if args.config:
        import yaml

        with open(args.config, encoding="utf-8") as f:
            data = yaml.safe_load(f) or {}
        if not isinstance(data, dict):
            raise ValueError(f"{args.config}: expected a mapping of VehicleConfig fields")
        known = set(VehicleConfig.__dataclass_fields__)
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"{args.config}: unknown fields {sorted(unknown)} (known: {sorted(known)})")
        fields.update(data)
    fields["vehicle_id"] = vehicle_id
    if args.query_deadline_ms is not None:
        fields["query_deadline_s"] = args.query_deadline_ms / 1e3
    return VehicleConfig(**fields)


def _resolve_id(args: argparse.Namespace) -> str:
    import os
    import socket

    try:
        from deploy.identity import resolve_vehicle_id
    except ImportError:
        resolve_vehicle_id = None
    ids = [v for v in (args.vehicles or os.environ.get("V2V_VEHICLES", "")).split(",") if v]
    if resolve_vehicle_id is not None:
        return resolve_vehicle_id(args.vehicle_id, env=os.environ, hostname=socket.gethostname(),
                                  scenario_vehicle_ids=ids)
    vid = args.vehicle_id or os.environ.get("V2V_VEHICLE_ID")
    if not vid:
        raise ValueError("no vehicle id: pass --id or set V2V_VEHICLE_ID")
    return vid


def _zenoh_log_from_env() -> None:
    """Zenoh's own (Rust) log when ``RUST_LOG`` is set (e.g. ``zenoh=debug``: links, leases)."""
    import os

    if os.environ.get("RUST_LOG"):
        import zenoh

        zenoh.try_init_log_from_env()


def run(args: argparse.Namespace) -> int:
    import os

    from services.node.brain import VehicleBrain
    from services.node.node import NodeSettings, VehicleNode
    from services.zconfig import ZenohSettings, v2v_block_close_ms

    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(message)s")
    _zenoh_log_from_env()
    # the query worker and the control thread must get the interpreter quickly while the
    # perception thread crunches a frame (default switch interval: 5 ms)
    sys.setswitchinterval(0.0005)
    try:
        vid = _resolve_id(args)
        cfg = _vehicle_config(args, vid)
        connect = tuple(args.connect or [os.environ.get("V2V_CONNECT", "tcp/127.0.0.1:7447")])
        signer = verifier = tls = None
        if args.secure:
            from deploy.certs import load_signer, load_verifier, tls_files_for

            tls = tls_files_for(args.certs, vid)
            signer = load_signer(args.certs, vid)
            verifier = load_verifier(args.certs)
        sim_ep = args.sim_connect or [e for e in os.environ.get("V2V_SIM_CONNECT", "").split(",") if e]
        sim = None
        if sim_ep and tuple(sim_ep) != connect:
            sim = ZenohSettings(mode="client", connect=tuple(sim_ep), lease_ms=args.lease_ms, tls=tls)
        # the V2V link can saturate: bound its BLOCK waits (services.zconfig, module notes)
        v2v = ZenohSettings(mode="client", connect=connect, lease_ms=args.lease_ms, tls=tls,
                            block_close_ms=v2v_block_close_ms(args.lease_ms))
        settings = NodeSettings(v2v, sim_zenoh=sim)
    except (ValueError, OSError) as e:
        print(f"v2v vehicle: {e}", file=sys.stderr)
        return 2
    node = VehicleNode(VehicleBrain(cfg), settings, signer=signer, verifier=verifier)
    signal.signal(signal.SIGTERM, lambda *_: node.stop())
    signal.signal(signal.SIGINT, lambda *_: node.stop())
    try:
        return node.run()
    except RuntimeError as e:
        print(f"v2v vehicle {vid}: {e}", file=sys.stderr)
        return 3
