"""``v2v up SCENARIO``: the local multi-process deployment.

Starts a Zenoh router, the harness and one process per vehicle (subprocesses, never a fork
after a session is open), shows a progress bar from the harness clock, stops everything
cleanly at the end or on Ctrl-C, leaves no process behind, and says where the run record
is.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from services.procs import ProcessGroup, free_tcp_port, v2v_argv, wait_for_port

LOCKSTEP_QUERY_DEADLINE_MS = 400.0

HELP = "run a scenario as a local multi-process deployment (router + harness + vehicles)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default="lockstep")
    p.add_argument("--out", default="out/up", help="folder for the run record and logs")
    p.add_argument("--port", type=int, default=0, help="router port (default: a free one)")
    p.add_argument("--secure", action="store_true", help="mutual TLS, access control, signed messages")
    p.add_argument("--certs", default=None, help="certificate folder (secure mode; default OUT/certs)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


@dataclass(frozen=True)
class RunResult:
    record_path: Path
    harness_rc: int | None
    codes: dict[str, int | None]
    wall_s: float


def _progress(done: int, total: int, width: int = 30) -> str:
    frac = 0.0 if total <= 0 else min(1.0, done / total)
    n = int(frac * width)
    return f"[{'#' * n}{'.' * (width - n)}] {done}/{total}"


def _watch_clock(endpoint: str, total: int, stop: threading.Event, quiet: bool, tls=None) -> None:
    """Progress bar from ``sim/v1/clock`` (a read-only client of its own)."""
    import zenoh

    from proto.envelope import decode
    from proto.errors import WireError
    from proto.keys import SIM_CLOCK_KEY
    from proto.sim import SimClock
    from services.zconfig import ZenohSettings, build_config

    last = [0]

    def on_clock(sample) -> None:
        try:
            last[0] = decode(sample.payload.to_bytes(), SimClock).tick
        except WireError:
            pass

    try:
        session = zenoh.open(build_config(ZenohSettings(connect=(endpoint,), tls=tls)))
    except zenoh.ZError:
        return
    try:
        sub = session.declare_subscriber(SIM_CLOCK_KEY, on_clock)
        while not stop.wait(0.25):
            if not quiet:
                print("\r" + _progress(last[0], total), end="", file=sys.stderr, flush=True)
        sub.undeclare()
    finally:
        session.close()
        if not quiet:
            print("\r" + _progress(last[0], total), file=sys.stderr, flush=True)


def secure_material(out: Path, certs: str | None, vehicle_ids: list[str], endpoint_ip: str = "127.0.0.1"):
    """Certificates and the ACL for a secure run (created under OUT/certs when missing)."""
    from deploy.acl import write_acl
    from deploy.certs import init_ca, issue

    certs_dir = Path(certs) if certs else out / "certs"
    if not (certs_dir / "ca.crt").is_file():
        init_ca(certs_dir)
    for name in ("router", "harness", *vehicle_ids):
        if not (certs_dir / name / "tls.crt").is_file():
            issue(certs_dir, name, ips=(endpoint_ip,))
    acl = certs_dir / "acl.json5"
    write_acl(vehicle_ids, acl)
    return certs_dir, acl


def run_scenario(scenario_path: str, mode: str, out: Path, port: int = 0, secure: bool = False,
                 certs: str | None = None, quiet: bool = False, extra_harness_args: tuple[str, ...] = (),
                 stop: threading.Event | None = None) -> RunResult:
    """Play one scenario through the real distributed stack and return where its record is."""
    from sim_harness.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    ids = [v.id for v in scenario.vehicles]
    out.mkdir(parents=True, exist_ok=True)
    port = port or free_tcp_port()
    proto_ = "tls" if secure else "tcp"
    endpoint = f"{proto_}/127.0.0.1:{port}"
    record = out / "record.jsonl"
    sec_args: list[str] = []
    router_extra: list[str] = []
    tls = None
    if secure:
        certs_dir, acl = secure_material(out, certs, ids)
        sec_args = ["--secure", "--certs", str(certs_dir)]
        router_extra = ["--acl", str(acl)]
        from deploy.certs import tls_files_for

        tls = tls_files_for(str(certs_dir), "harness")
    stop = stop or threading.Event()
    t0 = time.monotonic()
    total_ticks = int(round(scenario.duration_s / scenario.control_dt))
    with ProcessGroup(log_dir=out / "logs") as group:
        group.start("router", v2v_argv("router", "--listen", endpoint, *sec_args, *router_extra))
        if not wait_for_port(port, timeout_s=15):
            raise RuntimeError(f"router did not listen on {endpoint} (see {out / 'logs' / 'router.log'})")
        # lockstep is the deterministic mode: a generous query deadline keeps a busy shared
        # machine from turning late answers into UNVERIFIED; realtime keeps the 40 ms default
        deadline = ["--query-deadline-ms", str(LOCKSTEP_QUERY_DEADLINE_MS)] if mode == "lockstep" else []
        for vid in ids:
            group.start(f"vehicle-{vid}", v2v_argv("vehicle", "--id", vid, "--connect", endpoint,
                                                   *deadline, *sec_args))
        harness = group.start("harness", v2v_argv("harness", scenario_path, "--connect", endpoint,
                                                  "--mode", mode, "--record", str(record),
                                                  *sec_args, *extra_harness_args))
        watcher_stop = threading.Event()
        watcher = threading.Thread(target=_watch_clock, args=(endpoint, total_ticks, watcher_stop, quiet, tls),
                                   daemon=True)
        watcher.start()
        try:
            while harness.poll() is None and not stop.is_set():
                dead = [n for n, ok in group.alive().items() if not ok and n != "harness"]
                if dead:
                    raise RuntimeError(f"process(es) exited early: {', '.join(dead)} "
                                       f"(logs in {out / 'logs'})")
                time.sleep(0.1)
        finally:
            watcher_stop.set()
            watcher.join(timeout=3)
            codes = group.stop_all(grace_s=3.0)
    return RunResult(record, harness.returncode, codes, time.monotonic() - t0)


def run(args: argparse.Namespace) -> int:
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        res = run_scenario(args.scenario, args.mode, Path(args.out), args.port, args.secure, args.certs,
                           args.quiet, stop=stop)
    except (ValueError, RuntimeError, OSError) as e:
        print(f"v2v up: {e}", file=sys.stderr)
        return 2
    print(f"run record: {res.record_path}  (logs: {res.record_path.parent / 'logs'}; "
          f"{res.wall_s:.1f} s wall)")
    from services.report import print_record_summary

    print_record_summary(res.record_path)
    return 0 if res.harness_rc == 0 else 1
