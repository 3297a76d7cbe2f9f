"""A group of child processes started with ``subprocess`` (never fork after zenoh.open).

Used by ``v2v up``, ``v2v demo`` and the integration tests: start each service as its own
process, stop them all (SIGTERM, then SIGKILL after a grace period), and never leave one
behind. Only processes this group started are signalled, by their PID.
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


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def v2v_argv(*args: str) -> list[str]:
    """``python -m services.cli ARGS``: the console script of this interpreter's install."""
    return [sys.executable, "-m", "services.cli", *args]


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log_path: Path | None


@dataclass
class ProcessGroup:
    """Children by name; ``stop_all`` ends them in reverse start order."""

    log_dir: Path | None = None
    children: list[Child] = field(default_factory=list)

    def start(self, name: str, argv: list[str], env: dict[str, str] | None = None,
              capture: bool = False) -> subprocess.Popen:
        log_path = None
        if capture:
            stdout = subprocess.PIPE
        elif self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            log_path = self.log_dir / f"{name}.log"
            stdout = open(log_path, "wb")  # noqa: SIM115 - closed by the child's lifetime
        else:
            stdout = subprocess.DEVNULL
        full_env = dict(os.environ)
        full_env.setdefault("PYTHONUNBUFFERED", "1")
        if env:
            full_env.update(env)
        proc = subprocess.Popen(argv, stdout=stdout, stderr=subprocess.STDOUT, env=full_env,
                                start_new_session=True)
        if stdout not in (subprocess.PIPE, subprocess.DEVNULL):
            stdout.close()
        self.children.append(Child(name, proc, log_path))
        return proc

    def get(self, name: str) -> subprocess.Popen:
        for c in self.children:
            if c.name == name:
                return c.proc
        raise KeyError(name)

    def alive(self) -> dict[str, bool]:
        return {c.name: c.proc.poll() is None for c in self.children}

    def stop(self, name: str, grace_s: float = 3.0) -> int | None:
        for c in self.children:
            if c.name == name:
                return stop_process(c.proc, grace_s)
        raise KeyError(name)

    def stop_all(self, grace_s: float = 3.0) -> dict[str, int | None]:
        for c in reversed(self.children):
            if c.proc.poll() is None:
                try:
                    c.proc.send_signal(signal.SIGTERM)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + grace_s
        codes: dict[str, int | None] = {}
        for c in reversed(self.children):
            codes[c.name] = stop_process(c.proc, max(0.0, deadline - time.monotonic()))
        return codes

    def __enter__(self) -> "ProcessGroup":
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()


def stop_process(proc: subprocess.Popen, grace_s: float = 10.0) -> int | None:
    """SIGTERM ``proc`` (one we started), SIGKILL it after ``grace_s``; its exit code."""
    if proc.poll() is None:
        try:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
        except ProcessLookupError:
            pass
    return proc.returncode


def wait_for_port(port: int, host: str = "127.0.0.1", timeout_s: float = 10.0) -> bool:
    """True once something accepts TCP connections on ``host:port``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return True
        except OSError:
            time.sleep(0.05)
    return False
