"""The world: static default map plus dynamic actors, their dynamics and collisions.

Vehicles move by the kinematic bicycle model of the paper's eq. (3), discretised by forward
differences (state (phi, x, y), input (v [m/s], psi [rad])), or by the feedback-linearised
double integrator of section 5.B (state (x, y, vx, vy), input (dvx, dvy)), with the
paper's matrices: A = [[1,0,dt,0],[0,1,0,dt],[0,0,1,0],[0,0,0,1]] and B = [[b,0],[0,b],
[1,0],[0,1]] with b = 0.0045 as printed (a consistent zero-order hold would give dt/2 =
0.015; the paper's value is kept so the plant matches the controller's model). A vehicle's
(x, y) is its body centre here (the paper's front-axle reference point is not modelled).
Pedestrians, cylinders and boxes move at constant velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_harness.geometry import convex_overlap, rect_footprint, wall_footprint
from sim_harness.meshes import Mesh, box_mesh, cylinder_mesh
from sim_harness.scenario import Scenario, VehicleConfig
from sim_harness.validate import attack_object_footprint, obstacle_footprint

#: The paper's double-integrator position gain (section 5.B, eq. 11).
DI_B_POS = 0.0045
GROUND_NAME = "map:ground"
AO_NAME = "attack:AO"
GROUND_HALF_SIZE_M = 2000.0


@dataclass
class VehicleState:
    cfg: VehicleConfig
    x: np.ndarray
    """Bicycle: (phi, x, y); double integrator: (x, y, vx, vy)."""
    yaw_rad: float
    u: np.ndarray
    """The input applied at the last step (held when a command is missing)."""

    @property
    def model(self) -> str:
        """SimState.model: ``none`` when the harness drives it, else its dynamics."""
        return "none" if self.cfg.controller == "none" else self.cfg.dynamics

    @property
    def xy(self) -> tuple[float, float]:
        if self.cfg.dynamics == "bicycle":
            return float(self.x[1]), float(self.x[2])
        return float(self.x[0]), float(self.x[1])

    def footprint(self) -> np.ndarray:
        return rect_footprint(*self.xy, self.yaw_rad, self.cfg.size.length_m, self.cfg.size.width_m)


def _initial_state(v: VehicleConfig) -> VehicleState:
    x, y, yaw = v.pose
    if v.dynamics == "bicycle":
        return VehicleState(v, np.array([yaw, x, y]), yaw, np.array([v.speed, 0.0]))
    return VehicleState(v, np.array([x, y, v.speed * math.cos(yaw), v.speed * math.sin(yaw)]), yaw,
                        np.zeros(2))


def step_bicycle(x: np.ndarray, u: np.ndarray, dt: float, wheelbase_m: float) -> np.ndarray:
    """Paper eq. (4): forward-difference kinematic bicycle."""
    phi, px, py = x
    v, psi = u
    return np.array([phi + dt * v / wheelbase_m * math.sin(psi), px + dt * v * math.cos(phi + psi),
                     py + dt * v * math.sin(phi + psi)])


def step_double_integrator(x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """Paper eq. (11): (x, y, vx, vy) with input (dvx, dvy)."""
    px, py, vx, vy = x
    return np.array([px + dt * vx + DI_B_POS * u[0], py + dt * vy + DI_B_POS * u[1], vx + u[0], vy + u[1]])


def wall_mesh(name: str, start_m, end_m, thickness_m: float, height_m: float, piece_m: float = 5.0) -> Mesh:
    """A wall as boxes of at most ``piece_m`` length (long thin triangles slow the BVH)."""
    (x0, y0), (x1, y1) = start_m, end_m
    length = math.hypot(x1 - x0, y1 - y0)
    n = max(1, math.ceil(length / piece_m))
    yaw = math.atan2(y1 - y0, x1 - x0)
    vs, fs = [], []
    for k in range(n):
        f = (k + 0.5) / n
        b = box_mesh(name, x0 + f * (x1 - x0), y0 + f * (y1 - y0), yaw, length / n, thickness_m, height_m)
        fs.append(b.triangles + 8 * k)
        vs.append(b.vertices_m)
    return Mesh(name, np.concatenate(vs), np.concatenate(fs))


class World:
    """Static map meshes (built once) and the dynamic actors of one scenario."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        g = GROUND_HALF_SIZE_M
        cx, cy, _ = scenario.vehicles[0].pose
        self.static_meshes: list[Mesh] = [box_mesh(GROUND_NAME, cx, cy, 0.0, 2 * g, 2 * g, 0.1, z0_m=-0.1)]
        self.wall_footprints: dict[str, np.ndarray] = {}
        for i, w in enumerate(scenario.walls):
            (x0, y0), (x1, y1) = w.start_m, w.end_m
            name = f"map:wall{i}"
            self.static_meshes.append(wall_mesh(name, w.start_m, w.end_m, w.thickness_m, w.height_m))
            self.wall_footprints[name] = wall_footprint(w.start_m, w.end_m, w.thickness_m)
        self.vehicles: dict[str, VehicleState] = {v.id: _initial_state(v) for v in scenario.vehicles}
        self.obstacle_xy: dict[str, np.ndarray] = {o.id: np.array(o.position, dtype=float)
                                                   for o in scenario.obstacles}
        self.time_s = 0.0

    # --- geometry -------------------------------------------------------------------
    def dynamic_meshes(self) -> list[Mesh]:
        out = []
        for vid, st in self.vehicles.items():
            s = st.cfg.size
            out.append(box_mesh(vid, *st.xy, st.yaw_rad, s.length_m, s.width_m, s.height_m))
        for o in self.scenario.obstacles:
            x, y = self.obstacle_xy[o.id]
            if o.kind == "box":
                out.append(box_mesh(o.id, x, y, o.yaw, o.size[0], o.size[1], o.size[2],
                                    reflectivity=o.reflectivity))
            else:
                out.append(cylinder_mesh(o.id, x, y, o.radius, o.height, reflectivity=o.reflectivity))
        a = self.scenario.attack
        if a is not None and a.kind == "AO":
            if a.size is not None:
                out.append(box_mesh(AO_NAME, *a.center, a.yaw, *a.size, reflectivity=a.reflectivity))
            else:
                out.append(cylinder_mesh(AO_NAME, *a.center, a.radius, a.height, reflectivity=a.reflectivity))
        return out

    def footprints(self) -> dict[str, np.ndarray]:
        """Every real (non-map) object's footprint polygon, world frame: vehicles, obstacles, AO."""
        fp = {vid: st.footprint() for vid, st in self.vehicles.items()}
        for o in self.scenario.obstacles:
            moved = o.__class__(**{**o.__dict__, "position": tuple(self.obstacle_xy[o.id])})
            fp[o.id] = obstacle_footprint(moved)
        a = self.scenario.attack
        if a is not None and a.kind == "AO":
            fp[AO_NAME] = attack_object_footprint(a)
        return fp

    def collisions(self) -> list[tuple[str, str]]:
        """(vehicle id, other object) pairs whose footprints overlap now."""
        fp = self.footprints()
        fp.update(self.wall_footprints)
        names = list(fp)
        centre = np.array([fp[n].mean(axis=0) for n in names])
        radius = np.array([np.linalg.norm(fp[n] - c, axis=1).max() for n, c in zip(names, centre)])
        out, ids = [], list(self.vehicles)
        for i, vid in enumerate(ids):
            k = names.index(vid)
            near = np.linalg.norm(centre - centre[k], axis=1) <= radius + radius[k]
            for j in np.flatnonzero(near):
                name = names[j]
                if name == vid or (name in self.vehicles and ids.index(name) < i):
                    continue
                if convex_overlap(fp[vid], fp[name]):
                    out.append((vid, name))
        return out

    # --- dynamics -------------------------------------------------------------------
    def step(self, dt: float, inputs: dict[str, np.ndarray]) -> None:
        """Advance by ``dt``. ``inputs`` maps vehicle id -> u for vehicles with controller mpc;
        a missing id holds the previous input (bicycle) or applies no velocity change (double
        integrator). Vehicles with controller none keep their constant speed."""
        for vid, st in self.vehicles.items():
            if st.cfg.controller == "mpc" and vid in inputs:
                u = np.asarray(inputs[vid], dtype=float).reshape(-1)
                if u.size == 2 and np.isfinite(u).all():
                    st.u = u
            elif st.cfg.dynamics == "double_integrator":
                st.u = np.zeros(2)
            if st.cfg.dynamics == "bicycle":
                st.x = step_bicycle(st.x, st.u, dt, st.cfg.wheelbase)
                st.yaw_rad = float(st.x[0])
            else:
                st.x = step_double_integrator(st.x, st.u, dt)
                if math.hypot(st.x[2], st.x[3]) > 0.05:
                    st.yaw_rad = math.atan2(st.x[3], st.x[2])
        for o in self.scenario.obstacles:
            self.obstacle_xy[o.id] = self.obstacle_xy[o.id] + dt * np.asarray(o.velocity)
        self.time_s += dt
