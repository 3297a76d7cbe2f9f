"""``Simulation``: the pure, Zenoh-free world loop both the harness process and in-process
runners drive.

Usage (one control tick at a time, ``control_dt`` apart; LiDAR frames at ``lidar_rate_hz``)::

    sim = Simulation(load_scenario(path), np.random.default_rng(scenario.seed))
    while not sim.done:
        obs = sim.observe()          # states for every vehicle, the SimLidar frames due now,
                                     # and their ground truth (obs.truth, None if no frame)
        cmds = {vid: controller(obs.states[vid], obs.lidar.get(vid)) for vid in obs.states}
        sim.step(cmds)               # apply ControlCommands (missing ones are counted), advance

``observe`` and ``step`` alternate. ``sim.failures`` lists scene failures (an ``expect:``
label not met, an AO object the victim's detector found); ``sim.warnings`` anything
unverified. Shared poses carry the scenario's localisation noise and latency; the states
are the true states. Everything random comes from the Generator passed in.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from proto.control import ControlCommand
from proto.scan import Pose
from proto.sim import SimLidar, SimMap, SimState
from sim_harness import attacker, truth as T
from sim_harness.geometry import wrap_angle
from sim_harness.lidar import make_request, sensor_model
from sim_harness.raycast import LidarCaster, world_directions
from sim_harness.scenario import Scenario
from sim_harness.world import AO_NAME, World


@dataclass
class Observation:
    tick: int
    stamp_ns: int
    states: dict[str, SimState]
    lidar: dict[str, SimLidar]
    truth: T.FrameTruth | None
    collisions: list[tuple[str, str]]
    timings_ms: dict[str, float] = field(default_factory=dict)



def odometry_delta(lagged: tuple[float, float, float], now: tuple[float, float, float]
                   ) -> tuple[float, float, float]:
    """The motion from pose ``lagged`` to pose ``now`` (x, y, yaw) as the vehicle's odometry
    integrates it over the localisation lag (exact: wheel odometry and the IMU drift by mm over
    100 ms): (forward, left, yaw) in the body frame of ``lagged``."""
    c, s = math.cos(lagged[2]), math.sin(lagged[2])
    ex, ey = now[0] - lagged[0], now[1] - lagged[1]
    return c * ex + s * ey, -s * ex + c * ey, float(wrap_angle(now[2] - lagged[2]))

class Simulation:
    """The world, the LiDARs and the attacker of one scenario; see the module docstring."""

    def __init__(self, scenario: Scenario, rng: np.random.Generator) -> None:
        self.scenario = scenario
        self.rng = rng
        self.world = World(scenario)
        self.caster = LidarCaster(self.world.static_meshes, ground_index=0)  # World puts the ground first
        self.sim_map = SimMap(tuple(scenario.walls), scenario.name)
        self.vehicle_ids = tuple(v.id for v in scenario.vehicles)
        nz = scenario.noise
        self._sensors = {v.id: sensor_model(v.lidar, nz.pose_position_stddev, nz.pose_yaw_stddev)
                         for v in scenario.vehicles}
        self._requests = {v.id: make_request(v.lidar, v.size, *v.pose) for v in scenario.vehicles}
        self.dt_ns = int(round(scenario.control_dt * 1e9))
        self.period_ns = int(round(1e9 / scenario.lidar_rate_hz))
        self.n_ticks = max(1, int(round(scenario.duration_s / scenario.control_dt)))
        self.tick = 0
        self.seq = -1
        self._next_frame_ns = 0
        self._observed = False
        self._history: list[tuple[int, dict[str, tuple[float, float, float]]]] = []
        self.misses: dict[str, int] = {vid: 0 for vid in self.vehicle_ids}
        self.failures: list[str] = []
        self.warnings: list[str] = []
        self.collisions_seen: set[tuple[str, str]] = set()
        self._expect_bad: dict[str, int] = {}

    @property
    def stamp_ns(self) -> int:
        return self.tick * self.dt_ns

    @property
    def done(self) -> bool:
        return self.tick >= self.n_ticks

    def sensor(self, vid: str):
        return self._sensors[vid]

    # --- the loop ---------------------------------------------------------------------
    def observe(self) -> Observation:
        """States of every vehicle at this tick, plus the LiDAR frames (and truth) due now."""
        if self._observed:
            raise RuntimeError("observe() called twice without step()")
        if self.done:
            raise RuntimeError("the scenario has ended")
        self._observed = True
        stamp = self.stamp_ns
        poses = {vid: (*st.xy, st.yaw_rad) for vid, st in self.world.vehicles.items()}
        self._history.append((stamp, poses))
        lidar: dict[str, SimLidar] = {}
        truth = None
        timings: dict[str, float] = {}
        if stamp >= self._next_frame_ns:
            self._next_frame_ns += self.period_ns
            self.seq += 1
            lidar, truth, timings = self._lidar_frame(stamp, poses)
        collisions = self.world.collisions()
        for c in collisions:
            if c not in self.collisions_seen:
                self.collisions_seen.add(c)
        states = {}
        for vid, st in self.world.vehicles.items():
            goal = st.cfg.goal if st.cfg.goal is not None else (math.nan, math.nan)
            states[vid] = SimState(vid, self.tick, stamp, st.model, st.x.copy(), np.asarray(goal, float), self.seq)
        return Observation(self.tick, stamp, states, lidar, truth, collisions, timings)

    def step(self, commands: dict[str, ControlCommand], require_tick: bool = True) -> None:
        """Apply this tick's commands and advance one control_dt. A vehicle without a
        command for this tick counts a miss (``require_tick=False``, for wall-clock runs,
        accepts each vehicle's newest command whatever its tick). Only ``mpc`` vehicles'
        inputs move them, and only if the command's model matches their dynamics."""
        if not self._observed:
            raise RuntimeError("step() before observe()")
        inputs = {}
        for vid, st in self.world.vehicles.items():
            cmd = commands.get(vid)
            if cmd is None or (require_tick and cmd.tick != self.tick):
                self.misses[vid] += 1
                continue
            if st.cfg.controller == "mpc" and cmd.model == st.cfg.dynamics and cmd.u.size == 2:
                inputs[vid] = cmd.u
        self.world.step(self.scenario.control_dt, inputs)
        self.tick += 1
        self._observed = False

    # --- one LiDAR frame ----------------------------------------------------------------
    def _shared_pose(self, vid: str, stamp: int
                     ) -> tuple[tuple[float, float, float], int, tuple[float, float, float]]:
        """(the localisation estimate the vehicle has at ``stamp``, its lag [ns], the true pose
        it estimates): the true pose ``latency_ms`` earlier (the newest one at or before; the
        first one at the start) plus the stated noise."""
        lat_ns = int(round(self.scenario.noise.latency_ms * 1e6))
        t_pose, pose = self._history[0][0], self._history[0][1][vid]
        for t, p in self._history:
            if t <= stamp - lat_ns:
                t_pose, pose = t, p[vid]
        nz = self.scenario.noise
        dx, dy = self.rng.normal(0.0, nz.pose_position_stddev, 2) if nz.pose_position_stddev else (0.0, 0.0)
        dyaw = self.rng.normal(0.0, nz.pose_yaw_stddev) if nz.pose_yaw_stddev else 0.0
        return (pose[0] + dx, pose[1] + dy, pose[2] + dyaw), max(stamp - t_pose, 0), pose

    def _odometry(self, vid: str) -> tuple[float, float, float]:
        """(v_x, v_y, yaw rate) over the last control step (what wheel odometry and the IMU
        measure, without latency); 0 before the second tick."""
        if len(self._history) < 2:
            return 0.0, 0.0, 0.0
        (t0, p0), (t1, p1) = self._history[-2], self._history[-1]
        dt = (t1 - t0) * 1e-9
        (x0, y0, a0), (x1, y1, a1) = p0[vid], p1[vid]
        dyaw = float(wrap_angle(a1 - a0))
        return (x1 - x0) / dt, (y1 - y0) / dt, dyaw / dt

    def _lidar_frame(self, stamp: int, poses):
        sc = self.scenario
        t0 = time.perf_counter()
        scene = self.caster.scene(self.world.dynamic_meshes())
        reqs = []
        for v in sc.vehicles:
            x, y, yaw = poses[v.id]
            r = self._requests[v.id]
            reqs.append(dataclasses.replace(r, x_m=x, y_m=y, yaw_rad=yaw))
        scans = dict(zip(self.vehicle_ids, self.caster.cast(scene, reqs, self.rng)))
        t1 = time.perf_counter()
        footprints = self.world.footprints()
        a = self._attack_now(reqs)
        active = a is not None and a.active(stamp / 1e9)
        lidar, vtruth = {}, {}
        for v, req in zip(sc.vehicles, reqs):
            s = scans[v.id]
            ranges, extra = s.ranges_m, np.zeros((0, 3), np.float32)
            mask = np.zeros(ranges.shape, bool)
            label, info = "NONE", {}
            origin = np.array([req.x_m, req.y_m, req.z_m])
            if active and v.id == a.victim and a.kind in ("NEO", "PRA"):
                dirs_w = world_directions(req.dirs, req.yaw_rad)
                if a.kind == "NEO":
                    tp = attacker.apply_neo(ranges, dirs_w, origin, a, v.lidar.range, v.lidar.noise_stddev, self.rng)
                    frac, best = self._pra_visibility(scene, reqs, v.id, poses, a)
                    m = tp.spoofed_mask
                    fake = origin[None, :] + dirs_w.reshape(m.shape + (3,))[m] * tp.ranges_m[m][:, None]
                    nb_ids = T.neighbours_in_range({k: q[:2] for k, q in poses.items()}, v.id, sc.comm_range)
                    beams = [(scans[j].ranges_m, (rq.x_m, rq.y_m, rq.z_m), rq.yaw_rad, self._sensors[j])
                             for rq, j in zip(reqs, self.vehicle_ids) if j in nb_ids]
                    info = {"neo_requested_points": tp.requested_points,
                            "neo_budget_exceeded": tp.requested_points > a.point_budget,
                            "pra_visible_fraction": frac, "pra_best_neighbour": best,
                            "neo_beam_visible_fraction": T.beam_visible_fraction(fake, beams)}
                    label = "NEO" if tp.spoofed_mask.any() else "NONE"
                else:
                    tp = attacker.apply_pra(ranges, dirs_w, origin, req.yaw_rad, a, v.lidar.range, self.rng)
                    frac, best = self._pra_visibility(scene, reqs, v.id, poses, a)
                    info = {"pra_visible_fraction": frac, "pra_best_neighbour": best}
                    label = T.pra_label(frac) if tp.spoofed_mask.any() else "NONE"
                ranges, extra, mask = tp.ranges_m, tp.extra_points_m, tp.spoofed_mask
            (bx, by, byaw), lag_ns, lagged = self._shared_pose(v.id, stamp)
            msg = SimLidar(v.id, self.seq, stamp, Pose(bx, by, v.lidar.height, byaw), Pose(bx, by, 0.0, byaw),
                           v.size, self._sensors[v.id], ranges, extra, lag_ns, self._odometry(v.id),
                           odometry_delta(lagged, poses[v.id]) if lag_ns > 0 else None,
                           Pose(*poses[v.id][:2], v.lidar.height, poses[v.id][2]))
            lidar[v.id] = msg
            present = (s.object_index >= 0) & ~mask & np.isfinite(ranges)
            counts = np.bincount(s.object_index[present].ravel(), minlength=len(s.object_names))
            per_obj = {n: int(c) for n, c in zip(s.object_names, counts) if c}
            n_ao = 0
            if active and a.kind == "AO" and AO_NAME in per_obj:
                n_ao = T.returns_above_ground(ranges, present & (s.object_index == s.object_names.index(AO_NAME)),
                                              self._sensors[v.id].elevation_rad, v.lidar.height)
            if n_ao:
                info["ao_returns_above_ground"] = n_ao
            if active and a.kind == "AO" and per_obj.get(AO_NAME, 0) > 0:
                # the victim's detector runs on its scan in its own frame (exact, no stated error)
                info["ao_check"], detail = T.ao_detector_check(ranges, extra, msg.sensor.without_pose_error(),
                                                               msg.ego_pose, self.sim_map,
                                                               footprints[AO_NAME])
                resolvable = n_ao >= T.ao_min_returns()   # else below the detector's resolution
                if v.id == a.victim:
                    label = "AO" if resolvable else "NONE"
                    if info["ao_check"] == "detected":
                        self._fail(f"AO scene {sc.name}: the victim {v.id}'s detector finds the adversarial "
                                   f"object at frame {self.seq}: {detail}")
                    elif info["ao_check"] == "unavailable":
                        self._warn(f"AO check not run: {detail}")
                elif info["ao_check"] == "missed" and resolvable:
                    label = "AO"
            vtruth[v.id] = T.VehicleTruth(v.id, self.seq, label, mask, int(len(extra)), per_obj, **info)
            self._check_expect(v.id, label, active or a is None)
        t2 = time.perf_counter()
        return lidar, T.FrameTruth(self.tick, stamp, footprints, vtruth), {
            "cast_ms": (t1 - t0) * 1e3, "attack_truth_ms": (t2 - t1) * 1e3}

    def _attack_now(self, reqs):  # noqa: ANN001, ANN202
        """The scenario's attack as it is this frame: a tracking PRA's cylinder moved onto
        the victim's line of sight to its target (None when it cannot be placed: no attack)."""
        a = self.scenario.attack
        if a is None or a.track is None:
            return a
        req = next(r for r, vid in zip(reqs, self.vehicle_ids) if vid == a.victim)
        ob = next(o for o in self.scenario.obstacles if o.id == a.track)
        radius = ob.radius if ob.kind != "box" else 0.5 * math.hypot(ob.size[0], ob.size[1])
        body = self.scenario.vehicle(a.victim).size
        c = attacker.tracking_center((req.x_m, req.y_m), self.world.obstacle_xy[a.track], radius, a,
                                     0.5 * math.hypot(body.length_m, body.width_m))
        return None if c is None else dataclasses.replace(a, center=c)

    def _pra_visibility(self, scene, reqs, victim: str, poses, a) -> tuple[float, str | None]:  # noqa: ANN001
        nbs = T.neighbours_in_range({k: p[:2] for k, p in poses.items()}, victim, self.scenario.comm_range)
        pts, hs = T.spoof_area_samples(a.center, a.radius, a.height)
        best, best_id = 0.0, None
        for r, vid in zip(reqs, self.vehicle_ids):
            if vid in nbs:
                f = T.visible_fraction(scene, np.array([r.x_m, r.y_m, r.z_m]), r.cfg, vid, pts, hs)
                if f > best or best_id is None:
                    best, best_id = f, vid
        return best, best_id

    def _check_expect(self, vid: str, label: str, applies: bool) -> None:
        want = self.scenario.expect.get(vid)
        if want is None or not applies or label == want:
            return
        n = self._expect_bad.get(vid, 0)
        self._expect_bad[vid] = n + 1
        if n == 0:
            self._fail(f"scene {self.scenario.name}: vehicle {vid} expected {want} but the harness "
                       f"labels {label} at frame {self.seq}")

    def _fail(self, msg: str) -> None:
        if msg not in self.failures:
            self.failures.append(msg)

    def _warn(self, msg: str) -> None:
        if msg not in self.warnings:
            self.warnings.append(msg)
