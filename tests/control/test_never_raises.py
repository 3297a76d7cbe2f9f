"""The controller's contract: a failure never raises out of a control tick; it brakes, says
why, and is counted (services.control.mpc.SafeController.step, services.node.brain.on_state)."""

from __future__ import annotations

import numpy as np
import pytest

from proto.envelope import encode
from proto.sim import SimState
from services.control import MpcConfig, SafeController, double_integrator
from services.control import polygons as poly
from services.node.brain import VehicleBrain, VehicleConfig

GOAL = np.array([10.0, 0.0])
X = np.array([0.0, 0.0, 2.0, 0.0])          # driving at 2 m/s toward the goal


def _boom(*_a, **_k):
    raise KeyError("a bug")


def test_an_unforeseen_failure_inside_step_brakes_and_is_counted(monkeypatch):
    ctrl = SafeController(MpcConfig(prebuild=False))
    square = poly.regular_polygon((5.0, 3.0), 0.5, 4)
    monkeypatch.setattr(ctrl, "_motion", _boom)
    res = ctrl.step(X, [square], GOAL, [True], 0.0)
    assert res.degraded and res.reason.startswith("internal error: KeyError")
    assert ctrl.internal_errors == 1
    x1 = double_integrator(ctrl.config.dt).f(X, res.u)
    assert np.hypot(*x1[2:4]) < np.hypot(*X[2:4])                      # it brakes
    monkeypatch.undo()
    again = ctrl.step(X, [square], GOAL, [True], 0.0)                   # and recovers next tick
    assert not again.degraded and ctrl.internal_errors == 1


@pytest.mark.parametrize("bad", [None, "x", np.zeros(3), [np.nan] * 4])
def test_brake_accepts_any_state(bad):
    res = SafeController(MpcConfig(prebuild=False)).brake(bad, "no unsafe region")
    assert res.degraded and res.reason == "no unsafe region" and np.isfinite(res.u).all()


def test_a_tick_whose_unsafe_region_cannot_be_built_brakes(monkeypatch):
    brain = VehicleBrain(VehicleConfig("A"))
    monkeypatch.setattr(brain.fdii, "unsafe_polygons", _boom)
    out = brain.on_state(encode(SimState("A", 7, 700_000_000, "double_integrator", X, GOAL, 3)))
    assert out.msg.degraded and "internal error building the unsafe region" in out.msg.reason
    assert brain.counters["control_input_error"] == 1
    x1 = double_integrator(0.03).f(X, np.asarray(out.msg.u))
    assert np.hypot(*x1[2:4]) < np.hypot(*X[2:4])


def test_a_long_internal_error_still_reaches_the_harness_as_a_brake(monkeypatch):
    """Review: an exception's text of 300 characters made a reason the harness's decoder
    refused (256), so the braking command was dropped and the car coasted."""
    from proto.control import ControlCommand
    from proto.envelope import decode

    ctrl = SafeController(MpcConfig(prebuild=False))
    monkeypatch.setattr(ctrl, "_motion", lambda *a, **k: (_ for _ in ()).throw(KeyError("k" * 300)))
    res = ctrl.step(X, [], GOAL)
    cmd = ControlCommand("A", 7, 1, "double_integrator", res.u, res.degraded, res.reason)
    back = decode(encode(cmd), ControlCommand)
    assert back.degraded and back.reason.startswith("internal error: KeyError") and len(back.reason) <= 240


def test_the_node_shell_can_always_get_a_brake_for_a_state():
    brain = VehicleBrain(VehicleConfig("A"))
    out = brain.brake_command(encode(SimState("A", 7, 700_000_000, "double_integrator", X, GOAL, 3)), "tick failed")
    assert out is not None and out.msg.degraded and out.msg.tick == 7 and out.msg.reason == "tick failed"
    x1 = double_integrator(0.03).f(X, np.asarray(out.msg.u))
    assert np.hypot(*x1[2:4]) < np.hypot(*X[2:4])
    assert brain.brake_command(b"not a state", "x") is None


def test_a_brake_keeps_the_holds_floor():
    """Review: every brake reset the hold's floor, which only rises while the walking-speed
    bound is not kept; after a brake a held car could start deeper."""
    ctrl = SafeController(MpcConfig(prebuild=False))
    ctrl._floor, ctrl._rebase = -0.3, True
    ctrl.brake(X, "test")
    assert ctrl._floor == -0.3 and ctrl._rebase is True and ctrl._U is None
