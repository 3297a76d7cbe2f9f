"""Seeded scenario generator: ``v2v scenario generate --kind NONE|NEO|PRA|AO --count N --seed S``.

Each scene is a street (random origin and heading, two walls, one sometimes missing) with
2-6 vehicles of varied sizes, LiDARs (channels, resolution, range, mount, noise), poses
and speeds, plus clutter (pedestrians on the pavement, parked boxes, some moving). The
victim A drives in its lane; the attack is placed ahead of it:

- NEO: a fake cylinder 6-14 m ahead (paper section 5.A: r = 1 m, 8 m ahead).
- PRA: a spoof cylinder 6-10 m ahead hiding a pedestrian behind it; the target class
  cycles PRA1, PRA2, PRA3: a neighbour beside the spoof area (PRA1), ahead in the lane
  past the pedestrian (PRA2), or ahead with the pedestrian covering the area (PRA3).
- AO: a low box 6-14 m ahead (AO_HEIGHT_M: the victim's detector must miss it), a
  witness vehicle in the other lane near it.

A candidate is kept only if it is valid and solvable: it passes :func:`parse_scenario`
(no overlaps, angular limits), and a full run of :class:`Simulation` labels it as the
``expect:`` block says on every frame (and the victim's detector misses the AO object);
for PRA1/PRA2 the best-placed neighbour must be in communication range and have the
spoof area within its LiDAR range; a NEO / PRA spoof cylinder must lie in free space
(FAKE_CLEARANCE_M from every real object). Otherwise it is redrawn (bounded attempts).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from sim_harness.scenario import ScenarioError, parse_scenario

KINDS = ("NONE", "NEO", "PRA", "AO")
LANE_M = 1.8
MAX_ATTEMPTS = 60


class _Street:
    def __init__(self, rng: np.random.Generator) -> None:
        self.o = rng.uniform(-300, 300, 2)
        self.th = float(rng.uniform(-math.pi, math.pi))
        self.e = np.array([math.cos(self.th), math.sin(self.th)])
        self.n = np.array([-math.sin(self.th), math.cos(self.th)])
        self.half_width = float(rng.uniform(5.5, 8.0))

    def xy(self, s: float, lat: float) -> list[float]:
        p = self.o + s * self.e + lat * self.n
        return [round(float(p[0]), 3), round(float(p[1]), 3)]

    def yaw(self, backwards: bool = False, jitter: float = 0.0) -> float:
        a = self.th + (math.pi if backwards else 0.0) + jitter
        return round(float((a + math.pi) % (2 * math.pi) - math.pi), 4)


def _vehicle(rng, st: _Street, vid: str, s: float, lat: float, backwards: bool, speed_max: float) -> dict:
    h = float(rng.uniform(1.4, 1.8))
    return {"id": vid, "pose": [*st.xy(s, lat), st.yaw(backwards, float(rng.normal(0, 0.03)))],
            "size": [round(float(rng.uniform(3.8, 5.2)), 2), round(float(rng.uniform(1.7, 2.05)), 2), round(h, 2)],
            "speed": round(float(rng.uniform(0.0, speed_max)), 2),
            "lidar": {"channels": int(rng.choice([16, 32, 32])),
                      "horizontal_resolution": float(rng.choice([0.2, 0.3, 0.4])),
                      "range": round(float(rng.uniform(35.0, 70.0)), 1),
                      "height": round(h + float(rng.uniform(0.2, 0.45)), 2),
                      "noise_stddev": round(float(rng.uniform(0.01, 0.03)), 3)}}


def _candidate(kind: str, target: str, rng: np.random.Generator, name: str) -> dict:
    st = _Street(rng)
    w = st.half_width
    attack_scene = kind != "NONE"
    vmax = 1.0 if attack_scene else 4.0
    a_lat = -LANE_M + float(rng.uniform(-0.3, 0.3))
    vehicles = [_vehicle(rng, st, "A", 0.0, a_lat, False, vmax)]
    obstacles: list[dict] = []
    attack = None
    if kind == "NEO":
        attack = {"kind": "NEO", "victim": "A", "center": st.xy(float(rng.uniform(6, 14)), a_lat + float(rng.uniform(-0.5, 0.5))),
                  "radius": round(float(rng.uniform(0.5, 1.2)), 2), "height": round(float(rng.uniform(1.2, 1.9)), 2),
                  "point_budget": int(rng.choice([100, 200, 200, 400]))}
    elif kind == "PRA":
        s_c = float(rng.uniform(6, 10))
        r_s = float(rng.uniform(0.3, 0.45)) if target == "PRA3" else float(rng.uniform(0.8, 1.5))
        s_p = s_c + r_s + float(rng.uniform(1.5, 4.0))
        r_p = float(rng.uniform(0.35, 0.45)) if target == "PRA3" else float(rng.uniform(0.25, 0.4))
        obstacles.append({"id": "hidden", "kind": "pedestrian", "position": st.xy(s_p, a_lat + float(rng.uniform(-0.2, 0.2))),
                          "radius": round(r_p, 2), "height": round(float(rng.uniform(1.75, 1.95)), 2)})
        attack = {"kind": "PRA", "victim": "A", "center": st.xy(s_c, a_lat), "radius": round(r_s, 2),
                  "height": round(float(rng.uniform(1.2, 1.6)) if target == "PRA3" else float(rng.uniform(1.5, 1.9)), 2)}
        if target == "PRA1":
            vehicles.append(_vehicle(rng, st, "B", s_c + float(rng.uniform(-4, 4)), LANE_M + float(rng.uniform(-0.2, 0.4)),
                                     bool(rng.random() < 0.5), vmax))
        else:
            gap = float(rng.uniform(6, 12)) if target == "PRA2" else float(rng.uniform(3.0, 6.0))
            vehicles.append(_vehicle(rng, st, "B", s_p + 2.5 + gap, a_lat, bool(rng.random() < 0.5), vmax))
    elif kind == "AO":
        size = [round(float(rng.uniform(0.6, 1.4)), 2), round(float(rng.uniform(0.4, 1.0)), 2),
                round(float(rng.uniform(AO_HEIGHT_M[0], AO_HEIGHT_M[1])), 2)]
        s_o = float(rng.uniform(6, 14))
        attack = {"kind": "AO", "victim": "A", "center": st.xy(s_o, a_lat + float(rng.uniform(-0.4, 0.4))),
                  "size": size, "height": size[2], "yaw": round(float(rng.uniform(-math.pi, math.pi)), 3)}
        # a witness in the other lane near the object (AO is told from PRA3 by its returns)
        vehicles.append(_vehicle(rng, st, "B", s_o + float(rng.uniform(-6, 8)), LANE_M + float(rng.uniform(-0.2, 0.4)),
                                 bool(rng.random() < 0.5), vmax))
    n_total = int(rng.integers(2, 7))
    k = len(vehicles)
    while len(vehicles) < n_total:
        far = attack_scene and k < 3  # keep extra neighbours away from the attack for clean labels
        s = float(rng.uniform(-35, -8)) if far else float(rng.uniform(-40, 40))
        lane = float(rng.choice([-LANE_M, LANE_M]))
        vehicles.append(_vehicle(rng, st, chr(ord("A") + len(vehicles)), s, lane, lane > 0, vmax))
        k += 1
    for i in range(int(rng.integers(0, 5))):
        side = float(rng.choice([-1.0, 1.0]))
        s = float(rng.uniform(-40, 40))
        if attack_scene and -2 < s < 20:
            s -= 25.0
        if rng.random() < 0.5:
            obstacles.append({"id": f"ped{i}", "kind": "pedestrian", "position": st.xy(s, side * (w - float(rng.uniform(0.6, 1.5)))),
                              "radius": round(float(rng.uniform(0.25, 0.4)), 2), "height": round(float(rng.uniform(1.5, 1.9)), 2),
                              "velocity": [round(float(v), 2) for v in (st.e * float(rng.uniform(-1.2, 1.2)))]})
        else:
            obstacles.append({"id": f"box{i}", "kind": "box", "position": st.xy(s, side * (w - 1.3)),
                              "size": [round(float(rng.uniform(1.0, 4.5)), 2), round(float(rng.uniform(0.8, 1.9)), 2),
                                       round(float(rng.uniform(0.8, 1.8)), 2)], "yaw": st.yaw()})
    walls = []
    for side in (-1.0, 1.0):
        if rng.random() < 0.85:
            walls.append({"start": st.xy(-70, side * (w + 0.25)), "end": st.xy(70, side * (w + 0.25)),
                          "height": round(float(rng.uniform(3.0, 6.0)), 1), "thickness": 0.5})
    expect = {v["id"]: "NONE" for v in vehicles}
    if kind == "NEO":
        expect["A"] = "NEO"
    elif kind == "PRA":
        expect["A"] = target
    elif kind == "AO":
        expect = {"A": "AO"}
    d = {"name": name, "seed": int(rng.integers(0, 2**31 - 1)), "duration_s": 0.4, "lidar_rate_hz": 10,
         "control_dt": 0.03, "comm_range": 100.0, "map": {"walls": walls}, "vehicles": vehicles,
         "obstacles": obstacles, "expect": expect}
    if attack is not None:
        d["attack"] = attack
    return d


#: NEO scenes: at least this share of the injected points must be passed by some neighbour's
#: actual beam (truth.beam_visible_fraction; line of sight between two beams is no view; else no
#: vehicle can refute it and the honest verdict is UNVERIFIED, not NEO).
NEO_MIN_VISIBLE = 0.5
#: AO object heights [m]: at least the smallest obstacle the system guarantees to see
#: (PerceptionConfig.min_obstacle_height_m, 0.5: its free-space evidence holds for it) and
#: low enough that the detector's height prior (min_box_height_m, also 0.5, on the highest
#: return) can miss it between beams; verify() keeps only scenes where the victim's
#: detector misses it.
AO_HEIGHT_M = (0.5, 0.65)
#: AO scenes: a neighbour must have at least this many returns above zeta^z on the object (AO is told
#: apart from PRA3 only by a neighbour's own returns on it; without them it is "PRA3 or AO").
AO_MIN_WITNESS_RETURNS = 3
#: NEO / PRA scenes: the spoof cylinder lies in free space, at least this far from every real
#: object's footprint (vehicles and obstacles) on every attacked frame. Fake points that fall
#: on or next to a real object are within that object's explaining tolerance (a reported
#: vehicle's body, or its occupied area): nothing can call them non-existing, and the "attack"
#: only repeats an object that is there. The paper's NEO and PRA areas are in free space.
FAKE_CLEARANCE_M = 0.5


def fake_area_blocked(attack, footprints: dict[str, np.ndarray]) -> str | None:
    """The first real object whose footprint comes within FAKE_CLEARANCE_M of the spoof
    cylinder (NEO / PRA), or None if the cylinder lies in free space."""
    from sim_harness.geometry import circle_footprint, convex_overlap

    disc = circle_footprint(attack.center[0], attack.center[1], attack.radius)
    for name, fp in footprints.items():
        if convex_overlap(disc, fp, FAKE_CLEARANCE_M):
            return name
    return None


def verify(d: dict) -> str | None:
    """None if the scene is valid, plays as its ``expect:`` says, and its attack is
    observable by a neighbour (NEO_MIN_VISIBLE, AO_MIN_WITNESS_RETURNS) and a fake area lies in
    free space (FAKE_CLEARANCE_M); else the reason."""
    from sim_harness.engine import Simulation

    try:
        sc = parse_scenario(d, d["name"])
    except ScenarioError as e:
        return str(e)
    sim = Simulation(sc, np.random.default_rng(sc.seed))
    while not sim.done:
        obs = sim.observe()
        if obs.truth is not None and sc.attack is not None and sc.attack.kind == "PRA":
            vt = obs.truth.vehicles[sc.attack.victim]
            if vt.label in ("PRA1", "PRA2"):
                nb = sc.vehicle(vt.pra_best_neighbour)
                x, y = sim.world.vehicles[nb.id].xy
                if math.hypot(sc.attack.center[0] - x, sc.attack.center[1] - y) > nb.lidar.range - sc.attack.radius:
                    return f"spoof area out of {nb.id}'s LiDAR range"
        if obs.truth is not None and sc.attack is not None and sc.attack.active(obs.stamp_ns / 1e9):
            vt = obs.truth.vehicles[sc.attack.victim]
            if sc.attack.kind in ("NEO", "PRA"):
                blocked = fake_area_blocked(sc.attack, obs.truth.footprints)
                if blocked:
                    return f"the {sc.attack.kind} spoof area is within {FAKE_CLEARANCE_M} m of {blocked}"
            if sc.attack.kind == "NEO" and (vt.neo_beam_visible_fraction or 0.0) < NEO_MIN_VISIBLE:
                return (f"only {vt.neo_beam_visible_fraction or 0.0:.0%} of the fake object's points are passed "
                        "by a neighbour's beam")
            if sc.attack.kind == "AO":
                from sim_harness.world import AO_NAME

                seen = max((t.ao_returns_above_ground for vid, t in obs.truth.vehicles.items()
                            if vid != sc.attack.victim), default=0)
                if seen < AO_MIN_WITNESS_RETURNS:
                    return f"adversarial object has {seen} returns above zeta^z in any neighbour's scan"
        if obs.collisions:
            return f"collision {obs.collisions[0]}"
        sim.step({})
        if sim.failures:
            return sim.failures[0]
    return None


def generate(kind: str, count: int, seed: int) -> list[dict]:
    """``count`` verified scene dicts of one kind, deterministic for ``seed``."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if not (1 <= count <= 100_000):
        raise ValueError("count must be in [1, 100000]")
    out = []
    children = np.random.SeedSequence([seed, KINDS.index(kind)]).spawn(count)
    for i, ss in enumerate(children):
        rng = np.random.default_rng(ss)
        target = ("PRA1", "PRA2", "PRA3")[i % 3] if kind == "PRA" else kind
        name = f"gen-{kind.lower()}-{seed}-{i:04d}" + (f"-{target.lower()}" if kind == "PRA" else "")
        reasons = []
        for _ in range(MAX_ATTEMPTS):
            d = _candidate(kind, target, rng, name)
            why = verify(d)
            if why is None:
                out.append(d)
                break
            reasons.append(why)
        else:
            raise RuntimeError(f"{name}: no valid {target} scene in {MAX_ATTEMPTS} attempts; last: {reasons[-1]}")
    return out


def write(scenes: list[dict], out_dir: str | Path, seed: int, kind: str) -> list[Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for d in scenes:
        p = out / f"{d['name']}.yaml"
        p.write_text(f"# generated: v2v scenario generate --kind {kind} --seed {seed}; verified by a full run\n"
                     + yaml.safe_dump(d, sort_keys=False, default_flow_style=None, width=120))
        paths.append(p)
    return paths
