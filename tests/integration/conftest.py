"""Fixtures for tests that start real processes and a real Zenoh router on loopback."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from services.procs import ProcessGroup, free_tcp_port, v2v_argv, wait_for_port

REPO = Path(__file__).resolve().parents[2]
PAPER = REPO / "scenarios" / "paper"


@pytest.fixture
def router(tmp_path):
    """A `v2v router` on a free loopback port; yields its endpoint, stops it after."""
    port = free_tcp_port()
    with ProcessGroup(log_dir=tmp_path / "logs") as g:
        g.start("router", v2v_argv("router", "--listen", f"tcp/127.0.0.1:{port}"))
        assert wait_for_port(port, timeout_s=15), "router did not start"
        yield f"tcp/127.0.0.1:{port}", g


def long_scene(tmp_path: Path, duration_s: float = 8.0) -> Path:
    """The paper's PRA2 scene, longer (for realtime tests that poke the running service)."""
    text = (PAPER / "pra2.yaml").read_text()
    lines = [("duration_s: %.1f" % duration_s) if ln.startswith("duration_s:") else ln for ln in text.splitlines()]
    p = tmp_path / "long-pra2.yaml"
    p.write_text("\n".join(lines) + "\n")
    return p


def wait_until(pred, timeout_s: float, step_s: float = 0.1) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step_s)
    return False
