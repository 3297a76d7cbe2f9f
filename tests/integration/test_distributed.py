"""The distributed stack (router + harness + one process per vehicle) on loopback."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest

from services.inprocess import run_inprocess
from services.launch import run_scenario
from services.procs import v2v_argv
from services.report import record_verdicts
from sim_harness.scenario import load_scenario

from .conftest import PAPER

pytestmark = pytest.mark.integration


@pytest.mark.parametrize("scene,secure", [("neo", False), ("pra2", False), ("ao", False), ("pra3", True)])
def test_distributed_lockstep_equals_inprocess(scene, secure, tmp_path):
    """Same scene, same seed: v2v up (lockstep; plain or --secure: mutual TLS, ACL, signed
    messages) and --inprocess give the same verdicts, frame by frame, and both match the
    ground truth."""
    path = PAPER / f"{scene}.yaml"
    res = run_scenario(str(path), "lockstep", tmp_path / "up", quiet=True, secure=secure)
    assert res.harness_rc == 0
    assert all(code is not None for code in res.codes.values()), "a process was left running"
    dist = record_verdicts(res.record_path)
    inproc = run_inprocess(load_scenario(path), record_path=tmp_path / "inproc.jsonl")
    local = record_verdicts(inproc.record_path)
    assert dist == local
    for vid, row in dist.items():
        assert row["pred"] == row["truth"], (vid, row)


def test_vehicle_stops_cleanly_on_sigterm(router, tmp_path):
    """A vehicle waiting for the harness's map stops within 2 s of SIGTERM, exit code 0 or 3."""
    endpoint, group = router
    proc = group.start("vehicle", v2v_argv("vehicle", "--id", "A", "--connect", endpoint))
    time.sleep(3.0)  # session open, liveliness declared, waiting for the map
    assert proc.poll() is None
    t0 = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(timeout=10)
    assert time.monotonic() - t0 < 2.0
    assert rc in (0, 3)


def test_vehicle_refuses_bad_configuration(tmp_path):
    bad = tmp_path / "v.yaml"
    bad.write_text("comm_range_m: -5\n")
    r = subprocess.run(v2v_argv("vehicle", "--id", "A", "--config", str(bad)), capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "comm_range_m" in r.stderr
    bad.write_text("no_such_field: 1\n")
    r = subprocess.run(v2v_argv("vehicle", "--id", "A", "--config", str(bad)), capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "no_such_field" in r.stderr
    r = subprocess.run(v2v_argv("vehicle", "--id", "A/B"), capture_output=True, text=True, timeout=60,
                       env={**os.environ, "V2V_VEHICLE_ID": ""})
    assert r.returncode == 2 and "invalid vehicle id" in r.stderr
