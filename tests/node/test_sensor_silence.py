"""A sensor-bus outage (no LiDAR frame for ``sensor_silence_s``) is counted once and logged
with its end (issue 7, bandwidth-6mbit: a vehicle silently stopped getting its frames)."""

from __future__ import annotations

import logging

import pytest

from services.node.node import NodeSettings, VehicleNode
from services.zconfig import ZenohSettings


class _Brain:
    vehicle_id = "A"

    def set_codec(self, **kw) -> None:
        return None


def _node(silence_s: float = 1.5) -> VehicleNode:
    return VehicleNode(_Brain(), NodeSettings(ZenohSettings(connect=("tcp/127.0.0.1:7447",)),
                                              sensor_silence_s=silence_s))


def test_no_frame_yet_is_not_an_outage() -> None:
    n = _node()
    n._check_sensor_bus(100.0)
    assert n.counters["sensor_silence"] == 0


def test_one_outage_counted_once_and_its_end_logged(caplog: pytest.LogCaptureFixture) -> None:
    n = _node(1.5)
    n._last_lidar = 10.0
    n._check_sensor_bus(11.0)
    assert n.counters["sensor_silence"] == 0
    with caplog.at_level(logging.WARNING, logger="v2v.vehicle"):
        for t in (11.6, 12.0, 13.0):
            n._check_sensor_bus(t)
        assert n.counters["sensor_silence"] == 1
        n._last_lidar = 13.1
        n._check_sensor_bus(13.2)
    assert "no sensor frame" in caplog.text and "back after 3.1 s" in caplog.text
    n._check_sensor_bus(20.0)
    assert n.counters["sensor_silence"] == 2


def test_silence_setting_validated() -> None:
    with pytest.raises(ValueError, match="sensor_silence_s"):
        NodeSettings(ZenohSettings(connect=("tcp/127.0.0.1:7447",)), sensor_silence_s=0.0)
