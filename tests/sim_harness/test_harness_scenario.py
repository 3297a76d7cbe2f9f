"""Scenario loader: shipped scenes load; unknown fields and bad values name file and field."""

from __future__ import annotations

import copy

import pytest
import yaml

from sim_harness.scenario import ScenarioError, load_scenario, parse_scenario
from harness_testutil import PAPER, small_scene


def test_every_shipped_scene_loads():
    files = sorted(PAPER.parent.rglob("*.yaml"))
    names = {f.stem for f in files}
    assert {"attack_free", "neo", "pra2", "pra3", "pra1", "ao", "control"} <= names
    for f in files:
        sc = load_scenario(f)
        assert sc.vehicles and sc.source == str(f)


def test_paper_coordinates_and_defaults():
    sc = load_scenario(PAPER / "pra2.yaml")
    assert sc.vehicle("A").pose[:2] == (-54.34, 137.05)
    assert sc.vehicle("B").pose[:2] == (-34.34, 137.05)
    assert sc.obstacles[0].position == (-42.34, 137.05)
    assert sc.attack.center == (-46.34, 137.05) and sc.attack.radius == 1.3
    lid = sc.vehicle("A").lidar
    assert (lid.channels, lid.upper_fov, lid.lower_fov, lid.horizontal_resolution, lid.range,
            lid.height, lid.noise_stddev) == (32, 10.0, -30.0, 0.2, 50.0, 1.8, 0.02)
    ctl = load_scenario(PAPER / "control.yaml").vehicle("A")
    assert ctl.pose[:2] == (-14.34, 137.05) and ctl.goal == (-5.0, 135.25)
    assert ctl.controller == "mpc" and ctl.dynamics == "double_integrator"


@pytest.mark.parametrize("path,where", [
    (("bogus",), "bogus"),
    (("vehicles", 0, "colour"), "vehicles[0].colour"),
    (("vehicles", 0, "lidar", "chanels"), "vehicles[0].lidar.chanels"),
    (("obstacles", 0, "mass"), "obstacles[0].mass"),
])
def test_unknown_field_names_file_and_field(tmp_path, path, where):
    d = small_scene()
    node = d
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = 1
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(d))
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    msg = str(e.value)
    assert str(f) in msg and where in msg and "unknown field" in msg


@pytest.mark.parametrize("mutate,where,problem", [
    (lambda d: d["vehicles"][0].update(pose=[0, 0]), "vehicles[0].pose", "3 numbers"),
    (lambda d: d["vehicles"][0]["lidar"].update(channels=0), "vehicles[0].lidar", "channels"),
    (lambda d: d["vehicles"][1].update(id="A"), "vehicles[1].id", "duplicate"),
    (lambda d: d.update(attack={"kind": "PRA", "victim": "Z", "center": [8, 0]}), "attack.victim", "not a vehicle"),
    (lambda d: d.update(attack={"kind": "PRA", "victim": "A", "center": [3, 0], "radius": 2.0}),
     "attack.radius", "max_angle_deg"),
    (lambda d: d["obstacles"][0].update(position=[0.5, 0.0]), "vehicles[0]", "overlaps obstacles[0]"),
    (lambda d: d.update(expect={"A": "PRA2"}), "expect.A", "no attack"),
    (lambda d: d["vehicles"][0].update(controller="mpc"), "vehicles[0].goal", "needs a goal"),
])
def test_bad_values_are_explained(mutate, where, problem):
    d = copy.deepcopy(small_scene())
    mutate(d)
    with pytest.raises(ScenarioError) as e:
        parse_scenario(d, "mem.yaml")
    assert "mem.yaml" in str(e.value) and where in str(e.value) and problem in str(e.value)


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "nope.yaml")
    f = tmp_path / "x.yaml"
    f.write_text("name: [unclosed")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(f)
