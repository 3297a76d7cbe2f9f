"""Play a compose plan on isolated hosts: start, supervise, restart per policy, stop.

:class:`Swarm` owns one :class:`deploy.netns.Topology` and one process per
:class:`deploy.compose.HostPlan`. It emulates what the Docker engine does for the file:
routers are waited for (their TCP port answers) before dependants start, a process that
exits is restarted according to its ``restart:`` policy (Docker's: ``on-failure`` for a
non-zero exit, ``always``/``unless-stopped`` for any), and every unexpected exit is kept as
a crash. It samples each process's RSS (psutil), and :meth:`Swarm.stop_all` sends SIGTERM,
waits, SIGKILLs what hangs and reports it. Only processes it started are ever signalled.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import psutil

from deploy.compose import HostPlan
from deploy.netns import Host, NetnsError, Topology, ns_sysctls, run_in

ROUTER_PORT = 7447
ROUTER_LAUNCHER = ("import argparse, sys; from services import router as r; "
                   "p = argparse.ArgumentParser(prog='v2v router'); r.add_arguments(p); "
                   "sys.exit(r.run(p.parse_args(sys.argv[1:])))")
"""Plays ``zenohd`` as ``v2v router`` without importing every other subcommand, so a router
restart costs what zenohd's does (milliseconds), not the full CLI's start-up."""
RESTART_BACKOFF_S = 0.1
"""Docker's first restart delay (it doubles, capped at 1 s here to keep runs short)."""


@dataclass
class Proc:
    """One supervised service process (the same record across restarts)."""

    plan: HostPlan
    host: Host
    argv: list[str]
    env: dict[str, str]
    log: Path
    popen: subprocess.Popen | None = None
    starts: int = 0
    crashes: list[tuple[float, int]] = field(default_factory=list)
    """(wall time, exit code) of exits nobody asked for."""
    exits: list[tuple[float, int]] = field(default_factory=list)
    expect_exit: bool = False
    """Set by a fault (SIGKILL) or by the runner: the next exit is not a crash."""
    max_rss_mb: float = 0.0
    next_restart: float | None = None
    exit_noted: bool = False
    hold: bool = False
    """No automatic restart of the current run (like ``docker kill``: a manual stop)."""

    @property
    def name(self) -> str:
        return self.plan.hostname

    @property
    def pid(self) -> int | None:
        return self.popen.pid if self.popen is not None else None

    def alive(self) -> bool:
        return self.popen is not None and self.popen.poll() is None


def restart_wanted(policy: str, code: int) -> bool:
    """Docker's decision for an exit with ``code`` under restart ``policy``."""
    if policy in ("always", "unless-stopped"):
        return True
    return policy.startswith("on-failure") and code != 0


def networks_of(plans: list[HostPlan]) -> tuple[str, ...]:
    """Every network some plan joins, in first-seen order (one bridge each)."""
    return tuple(dict.fromkeys(n for p in plans for n in p.networks))


def is_router(plan: HostPlan) -> bool:
    return plan.argv[:1] == ("router",)


class Swarm:
    """The running swarm; use as a context manager so everything is stopped and removed."""

    def __init__(self, plans: list[HostPlan], run_dir: Path, cwd: Path,
                 env_overrides: dict[str, dict[str, str]] | None = None,
                 argv_overrides: dict[str, list[str]] | None = None) -> None:
        self.plans = plans
        self.run_dir = run_dir
        self.cwd = cwd
        self.env_overrides = env_overrides or {}
        self.argv_overrides = argv_overrides or {}
        self.topo: Topology | None = None
        self.procs: dict[str, Proc] = {}
        self.stopping = False

    # --- life cycle ----------------------------------------------------------------------
    def create(self) -> None:
        """Make the hosts (one namespace per plan, named as compose names containers) with
        each service's ``sysctls:`` applied in its namespace, as Docker does."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.topo = Topology.create([(p.hostname, p.aliases, p.networks) for p in self.plans],
                                    networks=networks_of(self.plans))
        try:
            for p in self.plans:
                ns_sysctls(self.topo.host(p.hostname).ns, p.sysctls)
        except NetnsError as e:
            self.topo.destroy()
            self.topo = None
            raise NetnsError(f"services.{p.service}.sysctls: {e}") from e
        base = {k: v for k, v in os.environ.items() if k in ("PATH", "LANG", "LC_ALL", "HOME", "TERM")}
        base["PYTHONPATH"] = str(self.cwd)
        for p in self.plans:
            args = list(self.argv_overrides.get(p.hostname, p.argv))
            if args[:1] == ["router"]:
                argv = [sys.executable, "-c", ROUTER_LAUNCHER, *args[1:]]
            else:
                argv = [sys.executable, "-m", "services.cli", *args]
            env = {**base, **p.environment, **self.env_overrides.get(p.service, {}),
                   **self.env_overrides.get(p.hostname, {})}
            self.procs[p.hostname] = Proc(p, self.topo.host(p.hostname), argv, env,
                                          self.run_dir / f"{p.hostname}.log")

    def start(self, name: str) -> Proc:
        """Start (or start again) service process ``name``."""
        pr = self.procs[name]
        pr.popen = run_in(pr.host, pr.argv, pr.env, pr.log, cwd=str(self.cwd))
        pr.starts += 1
        pr.expect_exit = False
        pr.exit_noted = False
        pr.hold = False
        pr.next_restart = None
        return pr

    def start_all(self, ready_timeout_s: float = 20.0, only: tuple[str, ...] | None = None) -> None:
        """Start every process (of the services ``only``) in dependency order; routers must
        answer before the rest."""
        for p in self.plans:
            if only is not None and p.service not in only:
                continue
            pr = self.start(p.hostname)
            if is_router(p):
                self.wait_port(pr, ROUTER_PORT, ready_timeout_s)

    def wait_port(self, pr: Proc, port: int, timeout_s: float) -> None:
        """Wait until ``pr``'s host accepts TCP on ``port`` (what a health check asks)."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if not pr.alive():
                raise RuntimeError(f"{pr.name} exited with {pr.popen.returncode} while starting; "
                                   f"see {pr.log}")
            try:
                socket.create_connection((pr.host.addr, port), 0.5).close()
                return
            except OSError:
                time.sleep(0.1)
        raise RuntimeError(f"{pr.name} did not listen on {pr.host.addr}:{port} within {timeout_s} s")

    def supervise(self) -> None:
        """One pass: note exits, apply restart policies, sample memory (call often)."""
        now = time.monotonic()
        for pr in self.procs.values():
            if pr.popen is None:
                continue
            code = pr.popen.poll()
            if code is None:
                self._sample(pr)
                continue
            if not pr.exit_noted:
                pr.exit_noted = True
                pr.exits.append((time.time(), code))
                if not pr.expect_exit:
                    pr.crashes.append((time.time(), code))
                if restart_wanted(pr.plan.restart, code) and not self.stopping and not pr.hold:
                    pr.next_restart = now + min(1.0, RESTART_BACKOFF_S * 2 ** max(0, pr.starts - 1))
            if pr.next_restart is not None and now >= pr.next_restart:
                self.start(pr.name)

    def _sample(self, pr: Proc) -> None:
        try:
            rss = psutil.Process(pr.popen.pid).memory_info().rss / 2**20
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            return
        pr.max_rss_mb = max(pr.max_rss_mb, rss)

    def signal(self, name: str, sig: int, expect_exit: bool = False, hold: bool = False) -> None:
        """Send ``sig`` to service process ``name`` (only ever a process this swarm started).

        ``expect_exit``: the exit that follows is not a crash; ``hold``: and no restart policy
        applies to it (a manual stop; :meth:`start` brings it back).
        """
        pr = self.procs[name]
        if pr.alive():
            pr.expect_exit = pr.expect_exit or expect_exit
            pr.hold = pr.hold or hold
            os.kill(pr.popen.pid, sig)

    def stop_all(self, grace_s: float = 3.0) -> list[str]:
        """SIGCONT + SIGTERM everything (reverse start order); SIGKILL after ``grace_s``.

        Returns the names of processes that did not stop on SIGTERM (hangs).
        """
        hung = []
        self.stopping = True
        live = [pr for pr in reversed(list(self.procs.values())) if pr.alive()]
        for pr in live:
            pr.expect_exit = True
            pr.next_restart = None
            os.kill(pr.popen.pid, signal.SIGCONT)
            os.kill(pr.popen.pid, signal.SIGTERM)
        t_end = time.monotonic() + grace_s
        for pr in live:
            try:
                pr.popen.wait(max(0.05, t_end - time.monotonic()))
            except subprocess.TimeoutExpired:
                hung.append(pr.name)
                pr.popen.kill()
                pr.popen.wait(5)
        for pr in live:
            pr.exits.append((time.time(), pr.popen.returncode))
            pr.exit_noted = True
        return hung

    def destroy(self) -> list[str]:
        """Stop everything still running and remove the hosts; returns cleanup problems."""
        for pr in self.procs.values():
            if pr.alive():
                pr.popen.kill()
                pr.popen.wait(5)
        problems = self.topo.destroy() if self.topo is not None else []
        self.topo = None
        return problems

    def __enter__(self) -> "Swarm":
        self.create()
        return self

    def __exit__(self, *exc: object) -> None:
        self.destroy()
