"""Configuration of the safe controller (paper sec. 4.C, eq. 5), validated at start-up."""

from __future__ import annotations

import math
from dataclasses import dataclass

MODELS = ("double_integrator", "bicycle")
SOLVERS = ("daqp", "qpoases", "qrqp", "osqp")

#: default admissible input set U of eq. 5 per model: (u_min, u_max)
#: double integrator: u = (dv_x, dv_y) in m/s per step (eq. fblinear);
#: bicycle: u = (v in m/s, steering psi in rad) (eq. 3).
DEFAULT_U = {
    "double_integrator": ((-0.3, -0.3), (0.3, 0.3)),
    "bicycle": ((-2.0, -0.6), (6.0, 0.6)),
}
#: default admissible state set X of eq. 5: box bounds, +-inf = unbounded.
#: double integrator: (x, y, v_x, v_y), speed components within 3 m/s; bicycle: (phi, x, y).
#: |dv| <= 0.3 m/s per 0.03 s step is 10 m/s^2, so T = 10 steps can shed 3 m/s: the horizon
#: always sees a stop, which the DCBF on a position barrier (relative degree 2) needs.
DEFAULT_X = {
    "double_integrator": ((-math.inf, -math.inf, -3.0, -3.0), (math.inf, math.inf, 3.0, 3.0)),
    "bicycle": ((-math.inf,) * 3, (math.inf,) * 3),
}
NX = {"double_integrator": 4, "bicycle": 3}
NU = 2


def _floats(name: str, value, n: int) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in value)
    except TypeError as exc:
        raise ValueError(f"{name} must be a sequence of {n} numbers, got {value!r}") from exc
    if len(out) != n or any(math.isnan(v) for v in out):
        raise ValueError(f"{name} must hold {n} numbers (no NaN), got {value!r}")
    return out


@dataclass(frozen=True)
class MpcConfig:
    """MPC-DCBF settings (eq. 5).

    ``gamma`` is the DCBF decay rate of eq. 5, 0 < gamma <= 1. ``q_diag``, ``r_diag`` and
    ``f_diag`` are the diagonals of Q, R and F (identity by default, as in sec. 5.B).
    ``ego_radius_m`` inflates every unsafe polygon so that the whole car stays out.
    ``sqp_iterations`` is the number of Gauss-Newton iterations for the nonlinear bicycle
    (the linear double integrator needs exactly one QP). ``None`` bounds take the model
    defaults in :data:`DEFAULT_U` / :data:`DEFAULT_X`. ``prebuild`` builds the QP for every
    polygon count 0..max_polygons at start-up (no build hitch in the loop); False builds
    each count on first use (tests, tools).

    ``reference_planner`` (on by default): when :meth:`SafeController.step` gets a goal
    position (not a full state) and the straight segment to the goal crosses an inflated
    polygon, the MPC reference becomes the first waypoint of the visibility-graph shortest
    path around the polygons (:mod:`services.control.reference`), placed a further
    ``waypoint_clearance_m`` outside the inflated faces; it moves to the next waypoint
    within ``waypoint_switch_m``. Liveness only: the DCBF constraints keep safety.

    ``obstacle_speed_mps``: the largest speed of whatever a polygon marked ``moving`` holds
    (:meth:`SafeController.step`); the DCBF of each predicted step then holds against the
    polygon's reachable set under that bound, for as long as the car takes to stop (passive
    safety, see :mod:`services.control.mpc`). The default 1.5 m/s bounds a walking pedestrian
    (a brisk walk is about 1.4 m/s); 0 is the paper's static model. It does not bound a
    running person or a driving vehicle: anything faster needs a larger bound.
    ``obstacle_lookahead_s``: the time the car needs to stop when it cannot stop in one step;
    the default 0.3 s is the double integrator's (3 m/s shed at 0.3 m/s per 0.03 s step).
    ``hold_jitter_m``: how much deeper than its floor the hold lets a stoppable car's depth in
    a moving polygon's lookahead margin be before it counts as "the content came closer"
    (:meth:`SafeController._hold`): FDII's polygon of a standing pedestrian moves by mm-cm
    from frame to frame, and without the band every sample deeper than the shallowest one
    seen sent the car off at full effort (least violation). A pedestrian walking at the
    bound covers the default 5 cm in 33 ms (about one control step), so it delays the escape
    by about that; 0 is the hold without a band.
    """

    model: str = "double_integrator"
    horizon: int = 20
    gamma: float = 0.2
    dt: float = 0.03
    max_polygons: int = 8
    max_faces: int = 16
    ego_radius_m: float = 1.0
    u_min: tuple[float, ...] | None = None
    u_max: tuple[float, ...] | None = None
    x_min: tuple[float, ...] | None = None
    x_max: tuple[float, ...] | None = None
    q_diag: tuple[float, ...] | None = None
    r_diag: tuple[float, ...] | None = None
    f_diag: tuple[float, ...] | None = None
    wheelbase_m: float = 4.0
    sqp_iterations: int = 2
    solver: str = "daqp"
    feasibility_tol: float = 1e-6
    prebuild: bool = True
    reference_planner: bool = True
    waypoint_clearance_m: float = 0.15
    waypoint_switch_m: float = 0.5
    obstacle_speed_mps: float = 1.5
    obstacle_lookahead_s: float = 0.3
    hold_jitter_m: float = 0.05

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {self.model!r}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {self.solver!r}")
        for name in ("horizon", "max_polygons", "max_faces", "sqp_iterations"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        if self.max_faces < 3:
            raise ValueError(f"max_faces must be >= 3, got {self.max_faces}")
        if not 0.0 < float(self.gamma) <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma!r}")
        for name in ("dt", "wheelbase_m", "feasibility_tol"):
            value = float(getattr(self, name))
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"{name} must be positive and finite, got {value!r}")
        for name in ("waypoint_clearance_m", "waypoint_switch_m", "obstacle_speed_mps",
                     "obstacle_lookahead_s", "hold_jitter_m"):
            value = float(getattr(self, name))
            if not (value >= 0.0 and math.isfinite(value)):
                raise ValueError(f"{name} must be >= 0 and finite, got {value!r}")
        if not isinstance(self.reference_planner, bool):
            raise ValueError(f"reference_planner must be a bool, got {self.reference_planner!r}")
        if not (float(self.ego_radius_m) >= 0.0 and math.isfinite(self.ego_radius_m)):
            raise ValueError(f"ego_radius_m must be >= 0 and finite, got {self.ego_radius_m!r}")
        nx = NX[self.model]
        u_lo, u_hi = self.input_bounds
        x_lo, x_hi = self.state_bounds
        if any(lo > hi for lo, hi in zip(u_lo, u_hi)) or any(lo > hi for lo, hi in zip(x_lo, x_hi)):
            raise ValueError("bounds must satisfy min <= max componentwise")
        if not all(math.isfinite(v) for v in u_lo + u_hi):
            raise ValueError("input bounds must be finite")
        if not all(lo <= 0.0 <= hi for lo, hi in zip(u_lo, u_hi)):
            raise ValueError("the braking input u = 0 must lie inside [u_min, u_max]")
        for name, n in (("q_diag", nx), ("f_diag", nx), ("r_diag", NU)):
            value = getattr(self, name)
            if value is not None and any(v < 0 for v in _floats(name, value, n)):
                raise ValueError(f"{name} must be >= 0")
        if self.r_diag is not None and min(_floats("r_diag", self.r_diag, NU)) <= 0:
            raise ValueError("r_diag must be > 0 (R positive definite keeps the QP strictly convex)")

    @property
    def growth_steps(self) -> int:
        """N: the steps of the horizon over which a moving polygon grows (the lookahead
        ``obstacle_lookahead_s`` in steps of ``dt``, at most the horizon)."""
        return min(self.horizon, math.ceil(float(self.obstacle_lookahead_s) / float(self.dt) - 1e-9))

    @property
    def nx(self) -> int:
        return NX[self.model]

    @property
    def nu(self) -> int:
        return NU

    @property
    def input_bounds(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        lo, hi = DEFAULT_U[self.model]
        lo = lo if self.u_min is None else _floats("u_min", self.u_min, NU)
        hi = hi if self.u_max is None else _floats("u_max", self.u_max, NU)
        return lo, hi

    @property
    def state_bounds(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        lo, hi = DEFAULT_X[self.model]
        lo = lo if self.x_min is None else _floats("x_min", self.x_min, self.nx)
        hi = hi if self.x_max is None else _floats("x_max", self.x_max, self.nx)
        return lo, hi

    def weights(self) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        """Diagonals (Q, R, F) of eq. 5; identity unless configured."""
        q = (1.0,) * self.nx if self.q_diag is None else _floats("q_diag", self.q_diag, self.nx)
        r = (1.0,) * NU if self.r_diag is None else _floats("r_diag", self.r_diag, NU)
        f = (1.0,) * self.nx if self.f_diag is None else _floats("f_diag", self.f_diag, self.nx)
        return q, r, f
