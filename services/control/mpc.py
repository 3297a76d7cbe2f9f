"""SafeController: MPC with discrete-time control barrier functions (paper eq. 5).

Each ``step`` takes the current state, the unsafe polygons from FDII (world frame, not yet
inflated) and the reference, and returns the first input of the optimal sequence. The QP
(see :mod:`services.control.qp` for the exact treatment of hbar = max_l h_l) is built once
per polygon count 0..max_polygons (at construction) and warm-started from the shifted
previous solution, which also picks the active face per polygon and step. A failed or
unsafe solve never raises: the result is a braking command with ``degraded=True`` and the
reason, and the warm start is reset so the next frame retries from scratch.

The applied step is checked against the DCBF of eq. 5 on the exact model. For the nonlinear
bicycle (eq. 3) the SQP's linearisation error can miss it by ~1e-3 m: then the first
speed v is scaled toward 0 (v = 0 keeps the car where it is, which meets eq. 5 from
outside) to the largest scale that meets it exactly, re-simulated with the exact step,
and the shifted warm start is kept, so the next SQP starts from a nearby solution instead
of the cold [1, 0] guess and the same miss does not repeat forever. The linearisation
point of the bicycle keeps |v| >= 1 m/s (the paper's guess): at v = 0 the Euler step of
eq. 3 has no derivative in the steering psi, and the SQP would stay parked at v = 0.

Inside an inflated polygon's margin (hbar(x[0]) < 0 but hbar(x[0]) >= -ego_radius, i.e.
the raw polygon is not entered; FDII's polygons jitter by mm-cm between LiDAR frames) the
controller solves normally: the DCBF hbar(x[1]) >= (1 - gamma) hbar(x[0]) of eq. 5 then
demands a recovery of gamma |hbar(x[0])| per step, the applied step is checked against it
exactly, and the result says ``recovering: ...`` with ``degraded=False``. Only a reference
point inside the raw polygon, bad input or a failed solve brake.

With a goal position as reference, :mod:`services.control.reference` may replace it by a
waypoint of the shortest path around the inflated polygons (``MpcConfig.reference_planner``).

Moving obstacles. The paper's eq. 5 treats each frame's unsafe region as static. A polygon
the caller marks as ``moving`` (FDII's unsafe region: it may hold a walking pedestrian; not
the map's walls) holds its content at the LiDAR stamp; ``age_s`` later that content lies
within the polygon grown by c age_s (every face moved out by it: b_l - c age_s; c =
``MpcConfig.obstacle_speed_mps``), whichever way it walks at speed <= c, and t steps later
within its reachable set, the polygon grown by c (age_s + t dt). The DCBF of predicted step
t is taken against the reachable set of that step (:mod:`services.control.qp`):

  h_l(s, t) = a_l . s + b_l - c age_s - c dt w_t,      w_t = min(t, N)
  h(x[t+1], t+1) >= (1 - gamma) h(x[t], t)             (eq. 5 on the growing set)

Passive safety (a collision, if any, happens with the car at rest: safety against a
pedestrian walking into a car at rest is not claimed, no control of the ego gives it) fixes
how long the growth counts: for as long as the car takes to stop. The plan is solved with
N = tau / dt, tau = ``MpcConfig.obstacle_lookahead_s`` (the double integrator's braking time
from its speed bound). A car that can be at rest after one step (:meth:`SafeController.
_stoppable`: every speed component within one step's input bound) gets a second candidate,
the creep: N = 1 and every speed component at x[1] within that bound too (``vcap``), so it
stays stoppable. The creep is applied if it keeps its one step of growth (sigma = 0, sigma
below) and is the cheaper of the two (eq. 5's cost plus rho sigma); a creep that cannot
keep even that step gives no passive safety, and the full plan's least violation stands (a
car waiting in a pedestrian's path crept back at 0.3 m/s while it walked in, then escaped
too late; issue 9). Near a moving polygon the car thus either keeps the braking-time
distance c (age_s + tau) or creeps at a speed it can shed in one step. At rest next to the
margin a creeping car needs h >= c dt / gamma (one step of growth under eq. 5). What is not
given: a pedestrian walking at 1.4 m/s straight at a car that stands 0.1 m outside its
margin reaches about 0.2 m into that margin before the car's escape (least violation, below)
outruns it -- a pedestrian walking into a car at rest is the case not claimed.

Least violation. The DCBF rows of the moving polygons are relaxed by one slack sigma >= 0
with an exact penalty (cost rho sigma + sigma^2, rho = ``qp.SLACK_WEIGHT`` far above the
multipliers of the hard problem): sigma = 0 and the solution is the hard one whenever that
is feasible. When it is not (the walking-speed bound closes in faster than the car can back
off), the car takes the input that minimises the worst shortfall of the bound, i.e. the
best escape its input bounds allow, instead of braking, which in front of a walking
pedestrian leaves the car in its path (issue 9: the former fallback, the lookahead held as
a static margin re-based at the current depth every step, let a car at 1.5 m/s drive across
a pedestrian's path while the pedestrian closed in, and it walked into the car's flank). The
map's walls and the state bounds X stay hard; the result says "walking-speed bound relaxed
by sigma m"; the applied step is checked against eq. 5 relaxed by the same sigma.

Hold. Escaping at full effort is right for a car in motion, not for one that can be at rest
after this step (passive safety: it may stop instead). When the bound cannot be kept and
the car is stoppable (only then: a held car that sped up is no longer held; review of the
hold), the lookahead's growth is held as a
static margin (eq. 5 on the polygon grown by c (age_s + tau), no growth within the horizon)
with a depth floor F (:meth:`SafeController._hold`, :meth:`SafeController._track_floor`):
the depth D <= 0 in that margin, certified as F = D on every step where the bound is kept
and only rising (F = max(F, D)) while it is not. The car may leave the margin, but neither
drive deeper nor stay while a polygon that comes closer pushes it deeper than F less a band
of FDII's frame-to-frame jitter (``MpcConfig.hold_jitter_m``; without it every jitter
sample deeper than the shallowest one seen sent a car at rest next to a standing
pedestrian off at full effort): then the hold does not solve and the least-violation input
stands (the car backs off as fast as the content actually approaches; it escapes at full
effort, the creep is no way out once it cannot keep its step). A car put inside the margin
(the observed polygon itself within the ego radius when F was certified: one that appeared
around the car, or FDII's jitter) holds whatever depth it has, as for static polygons.
c = 0 is the paper's static model.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .config import MpcConfig
from .faces import FaceCache, largest_safe_scale, step_shortfall
from .models import rollout
from .qp import SLACK_WEIGHT, build, model_of
from .reference import VisibilityPlanner


@dataclass(frozen=True, eq=False)
class ControlResult:
    """u: input to apply; predicted_states: (T+1, nx) (braking rollout when degraded);
    min_hbar: min over polygons of the inflated hbar at the current state (+inf if none,
    >= 0 means the ego footprint is outside every unsafe polygon); reference_point: the
    position the MPC tracked this step (the goal or a detour waypoint; None if braking)."""

    u: np.ndarray
    degraded: bool
    reason: str
    solve_ms: float
    predicted_states: np.ndarray
    min_hbar: float
    reference_point: np.ndarray | None = None


class _Compiled:
    """One built QP function with zero-copy numpy buffers (CasADi FunctionBuffer).

    ``faces`` is the (A, B) pair last written into ``p``: FaceCache hands out the same
    read-only arrays while FDII's polygons do not change, so they are copied only then."""

    def __init__(self, qp, nU: int, nX: int) -> None:
        self.qp, self.lay = qp, qp.offsets
        self.p, self.U, self.X, self.check = (np.zeros(qp.n_param), np.zeros(nU),
                                              np.zeros(nX), np.zeros(4))
        self.n_out = nU + nX
        self.warm = self.lay["warm"].start
        self.faces: tuple | None = None
        self.buf, self.eval = qp.fn.buffer()
        self.buf.set_arg(0, memoryview(self.p))
        for k, out in enumerate((self.U, self.X, self.check)):
            self.buf.set_res(k, memoryview(out))


class SafeController:
    """MPC-DCBF for the double integrator (eq. fblinear) or the kinematic bicycle (eq. 3).

    ``reference`` in :meth:`step` is either a full state x_r (nx,) or a goal position (2,):
    then the other components are 0 (double integrator: stop at the goal) or free (bicycle
    heading: its weights in Q and F are set to 0).
    """

    def __init__(self, config: MpcConfig) -> None:
        self.config = config
        self.model = model_of(config)
        t0 = time.perf_counter()
        self._compiled: dict[int, _Compiled] = {}
        for n in range(config.max_polygons + 1) if config.prebuild else (0, 1):
            self._compiled[n] = self._compile(n)
        self.build_ms = (time.perf_counter() - t0) * 1e3
        self._u_lo, self._u_hi = (np.asarray(v, dtype=float) for v in config.input_bounds)
        self._u_lim = np.maximum(np.abs(self._u_lo), np.abs(self._u_hi))
        self._x_lo, self._x_hi = config.state_bounds
        q, r, f = config.weights()
        self._q, self._r, self._f = np.asarray(q), np.asarray(r), np.asarray(f)
        i = self.model.pos[0]
        if list(self.model.pos) != [i, i + 1]:
            raise ValueError("the model's position (x, y) must be adjacent state components")
        self._s = slice(i, i + 2)                                 # s = x[pos], as a view
        self._reach = self.config.horizon + 1.0 / self.config.gamma + 1.0   # _reachable
        self._g1 = 1.0 - float(config.gamma)
        self._faces = FaceCache(config.max_polygons, config.max_faces, config.ego_radius_m)
        steps = np.arange(config.horizon + 1)
        self._w_full = np.minimum(steps, config.growth_steps).astype(float)   # w_t, N = tau/dt
        self._w_one = np.minimum(steps, 1).astype(float)                      # N = 1
        self._planner = VisibilityPlanner(config.waypoint_clearance_m, config.waypoint_switch_m)
        self._plan_faces: tuple = (None, None)      # (FaceCache's B, B grown by c tau)
        self.internal_errors = 0                    # step()s that braked on an unforeseen exception
        self.reset()

    def _compile(self, n: int) -> _Compiled:
        T, m = self.config.horizon, self.model
        return _Compiled(build(self.config, n), m.nu * T, m.nx * (T + 1))

    def reset(self) -> None:
        """Forget the warm start (the next step starts from the initial guess)."""
        self._U: np.ndarray | None = None
        self._X: np.ndarray | None = None
        self._sigma = 0.0
        self._floor: float | None = None
        self._rebase = False
        self._w = self._w_full
        self._vcap = np.inf

    # --- the controller -------------------------------------------------------------------
    def step(self, x, polygons, reference, moving=None, age_s: float = 0.0) -> ControlResult:
        """One MPC-DCBF step (eq. 5). Never raises: bad input or a failed solve gives a
        braking command with ``degraded=True`` and the reason.

        ``moving`` (one bool per polygon, default all False): whose content may move at up to
        ``obstacle_speed_mps``; ``age_s``: time since the polygons were observed (the LiDAR
        stamp of the FDII report; negative clock skew counts as 0). See the module doc.

        Anything unforeseen inside (a bug, a solver plugin's own exception) also brakes, with
        ``internal error: ...`` as the reason, and is counted in ``internal_errors``."""
        t0 = time.perf_counter()
        x, ok = self._as_state(x)
        if not ok:
            return self._brake(x, t0, f"bad state: expected {self.model.nx} finite values", np.nan)
        try:
            return self._step(x, polygons, reference, moving, age_s, t0)
        except Exception as exc:  # noqa: BLE001 -- the contract: a failure brakes, it never raises
            self.internal_errors += 1
            return self._brake(x, t0, f"internal error: {type(exc).__name__}: {exc}", np.nan)

    def brake(self, x, reason: str) -> ControlResult:
        """The degraded braking command for state ``x`` (for a caller whose own input to
        :meth:`step`, e.g. the unsafe region, could not be built: no evidence never drives on)."""
        return self._brake(self._as_state(x)[0], time.perf_counter(), reason, np.nan)

    def _as_state(self, x) -> tuple[np.ndarray, bool]:
        """(a state of the model's size to brake from, whether ``x`` was one: finite, nx values);
        a wrong size gives zeros, non-finite entries 0."""
        try:
            a = np.asarray(x, dtype=float).reshape(-1)
        except (ValueError, TypeError):
            a = np.zeros(0)
        if a.shape != (self.model.nx,):
            return np.zeros(self.model.nx), False
        return (a, True) if np.isfinite(a).all() else (np.nan_to_num(a), False)

    def _step(self, x: np.ndarray, polygons, reference, moving, age_s, t0: float) -> ControlResult:
        """:meth:`step` for a finite state of the model's size."""
        nu = self.model.nu
        s0 = x[self._s]
        try:
            A, B, counts, grow, B_plan = self._motion(polygons, x, moving, age_s)
            h0 = A @ s0 + B                                       # h_l(s0)  (n, F)
            hbar0 = h0.max(axis=1)
            r = np.asarray(reference, dtype=float).reshape(-1)
            if not np.isfinite(r).all():
                raise ValueError("reference must be finite")
            if B_plan is B:
                r, detour = self._plan(r, s0, A, B, counts, h0, hbar0)
            else:
                r, detour = self._plan(r, s0, A, B_plan, counts, A @ s0 + B_plan, None)
            xr, wq, wf = self._reference(r, detour)
        except (ValueError, TypeError) as exc:
            return self._brake(x, t0, f"bad input: {exc}", np.nan)
        r_ego = self.config.ego_radius_m
        hbar_list = hbar0.tolist()
        min_hbar = min(hbar_list) if hbar_list else np.inf
        reason = ""
        if hbar_list and min_hbar < 0.0:
            k = hbar_list.index(min_hbar)
            if min_hbar < -r_ego:
                return self._brake(x, t0, f"inside unsafe polygon {k} (raw polygon entered, "
                                   f"hbar={min_hbar:.3f} m)", min_hbar)
            reason = f"recovering: inside inflated margin of polygon {k} by {-min_hbar:.3f} m"
        self._w, self._vcap = self._w_full, np.inf
        U_new, X_new, fail, note = self._attempt(x, xr, wq, wf, A, B, h0, hbar0, grow)
        sigma, stoppable = self._sigma, self._stoppable(x)
        if not fail and grow.any() and stoppable:
            # passive safety: the content may walk for as long as the car takes to stop; a car
            # that can be, and stays, at rest-able speed after this step (every speed component
            # within one step's input bound at x[1]) needs one step of growth only
            self._w, self._vcap = self._w_one, float(self._u_lim.max())
            U_p, X_p, fail_p, note_p = self._attempt(x, xr, wq, wf, A, B, h0, hbar0, grow)
            # the creep's case for itself is passive safety: with its one step of growth kept
            # (sigma = 0). A creep that cannot keep even that gives no guarantee, and its
            # one-step shortfall is no measure against the full plan's over the braking time:
            # then the full plan's least violation (the best escape) stands. Otherwise the
            # cheaper of the two (eq. 5's cost plus rho sigma) is taken
            if not fail_p and self._sigma > self.config.feasibility_tol:
                note += f" (creep rejected: its one step of growth short by {self._sigma:.3f} m)"
            elif not fail_p and (self._cost(U_p, X_p, xr, wq, wf, self._sigma)
                                 < self._cost(U_new, X_new, xr, wq, wf, sigma)):
                U_new, X_new, note, sigma = U_p, X_p, note_p + " (creeping: passive safety)", self._sigma
            self._w, self._vcap, self._sigma = self._w_full, np.inf, sigma   # the applied plan's slack
        if grow.any() and not fail:
            self._track_floor(hbar0, grow, age_s, sigma)
        if not fail and sigma > self.config.feasibility_tol:
            note += f" (walking-speed bound relaxed by {sigma:.3f} m: least violation)"
            if stoppable:
                held_try = self._hold(x, xr, wq, wf, A, B, s0, grow, age_s)
                if held_try is not None:
                    U_new, X_new, note_h = held_try
                    note = (" (walking-speed bound not keepable, car stoppable: lookahead held "
                            "as a static margin, depth " + note_h + ")")
        if fail:
            return self._brake(x, t0, fail, min_hbar)
        self._U, self._X = U_new, X_new
        return ControlResult(u=U_new[:nu].copy(), degraded=False, reason=(reason + note).strip(),
                             solve_ms=(time.perf_counter() - t0) * 1e3,
                             predicted_states=X_new, min_hbar=min_hbar,
                             reference_point=xr[self._s].copy())

    def _hold(self, x, xr, wq, wf, A, B, s0, grow, age_s):
        """The hold (module doc): eq. 5 on the polygons grown by the lookahead as a static
        margin, B_s = B - g N (no growth within the horizon), with a margin depth that does not
        grow while the walking-speed bound cannot be kept: the floor F <= 0 of
        :meth:`_track_floor`. Polygon l's rows are re-based by
        shift_l = max(min(hbar_l(s0), 0), F - eps - c_l age_s), eps = ``hold_jitter_m``:
        shallower than the floor less the band it keeps its current depth (the rows of eq. 5
        demand no recovery that a car at rest cannot give in one step), deeper it must
        recover, so the car may leave the margin but neither drive deeper nor stay while a
        polygon that comes closer by more than FDII's frame-to-frame jitter pushes it deeper. A car put
        there (the observed polygon itself within the ego radius when the floor was last
        certified: one that appeared around the car, or FDII's jitter) holds whatever depth
        it has each step, as for static polygons (F = -inf). (U, X, note), or None if that
        does not solve: then the least-violation solution stands."""
        Bs = B - (grow * self.config.growth_steps)[:, None]
        hbar0s = (A @ s0 + Bs).max(axis=1)
        if not len(hbar0s) or hbar0s.min() < -self.config.ego_radius_m:
            return None
        aged = self._aged(grow, age_s)
        depth = min(float((hbar0s + aged).min()), 0.0)
        floor = -np.inf if self._rebase else self._floor
        shift = np.maximum(np.minimum(hbar0s, 0.0), floor - aged - self.config.hold_jitter_m)
        Bh = Bs - shift[:, None]
        h0h = A @ s0 + Bh
        hbar0h = h0h.max(axis=1)
        w, self._w = self._w, np.zeros_like(self._w)
        U, X, fail = self._solve(x, xr, wq, wf, A, Bh, h0h, hbar0h, hbar0h.tolist(),
                                 np.zeros_like(grow))
        self._w = w
        if fail:
            return None
        return U, X, (f"{-depth:.3f} m held" if self._rebase
                      else f"{-depth:.3f} m, floor {-floor:.3f} m")

    def _track_floor(self, hbar0, grow, age_s, sigma) -> None:
        """The hold's depth floor F (:meth:`_hold`): the depth D <= 0 of the car in the margin of
        the polygons grown by c tau (measured without the age growth). Certified afresh,
        F = D, on every step where the walking-speed bound is kept (sigma = 0); while it is
        not, F = max(F, D): it only rises, so stopping and starting again does not reset it.
        Whether the car was put there (:meth:`_hold`) is decided at the same certification."""
        aged = self._aged(grow, age_s)
        D = min(float((hbar0 - grow * self.config.growth_steps + aged).min()), 0.0)
        if sigma <= self.config.feasibility_tol or self._floor is None:
            self._floor = D
            # put there: the observed polygon itself within the ego radius when certified
            self._rebase = bool(float((hbar0 + aged).min()) < 0.0)
        else:
            self._floor = max(self._floor, D)

    def _aged(self, grow, age_s) -> np.ndarray:
        """c_l age_s per polygon (grow = c_l dt): how far its content may have walked since the stamp."""
        return grow / float(self.config.dt) * max(float(age_s), 0.0)

    def _cost(self, U, X, xr, wq, wf, sigma) -> float:
        """Eq. 5's cost of a plan (stage weights wq, terminal wf, R) plus rho sigma."""
        e = X[1:] - xr
        q = (e[:-1] ** 2 @ wq).sum() + e[-1] ** 2 @ wf
        return float(q + (U.reshape(-1, self.model.nu) ** 2 @ self._r).sum() + SLACK_WEIGHT * sigma)

    def _stoppable(self, x) -> bool:
        """Can the car be at rest after one step? (double integrator: every speed component
        within one step's input bound; bicycle: v is an input, so always.)"""
        if not self.model.linear:
            return True
        return bool((np.abs(x[2:4]) <= self._u_lim + 1e-12).all())

    def _attempt(self, x, xr, wq, wf, A, B, h0, hbar0, grow):
        """:meth:`_solve`, and if that fails inside a margin, once more with the margin
        re-based: (U, X, failure reason or "", note for the result's reason)."""
        hbar_list = hbar0.tolist()
        min_hbar = min(hbar_list) if hbar_list else np.inf
        U_new, X_new, fail = self._solve(x, xr, wq, wf, A, B, h0, hbar0, hbar_list, grow)
        if fail and hbar_list and -self.config.ego_radius_m <= min_hbar < 0.0:
            # exact recovery infeasible from here (e.g. the double integrator at rest cannot
            # gain gamma |hbar| in one step): re-base the margin at the current depth, i.e.
            # the DCBF of eq. 5 on the polygon inflated by r + hbar(x0) (still >= the raw
            # polygon): the depth may not grow, the raw polygon is never entered
            shift = np.minimum(hbar0, 0.0)
            hbar_s = hbar0 - shift
            U_new, X_new, fail = self._solve(x, xr, wq, wf, A, B - shift[:, None],
                                             h0 - shift[:, None], hbar_s, hbar_s.tolist(), grow)
            return U_new, X_new, fail, " (exact recovery infeasible, margin re-based: depth held)"
        return U_new, X_new, fail, ""

    def _motion(self, polygons, x, moving, age_s):
        """(A, B, counts, g, B_plan): the inflated faces of the polygons, a moving one grown by
        c age_s (B - c age_s, module doc); g = c dt, its growth per step of the lookahead; and
        the faces the reference planner routes around: grown by c tau, once per FaceCache
        rebuild, so the planner's graph stays cached between LiDAR frames (liveness only).
        More polygons than ``max_polygons``: those the car cannot reach within the horizon
        (the bound of :meth:`_reachable` with the largest step d over the horizon) are dropped
        before any are merged (:class:`services.control.faces.FaceCache`)."""
        age = float(age_s)
        if not math.isfinite(age):
            raise ValueError(f"age_s must be finite, got {age_s!r}")
        speeds = None
        if moving is not None:
            m = np.asarray(moving, dtype=bool).reshape(-1)
            if m.shape != (len(polygons),):
                raise ValueError(f"moving must hold one flag per polygon ({len(polygons)}), got {m.shape}")
            speeds = np.where(m, float(self.config.obstacle_speed_mps), 0.0)
        reach = None
        if len(polygons) > self.config.max_polygons:
            cs = np.zeros(len(polygons)) if speeds is None else speeds
            d = self.model.max_step_m(x, self._u_lim, self._x_lo, self._x_hi)
            reach = self._reach * (d + cs * float(self.config.dt)) + cs * max(age, 0.0)
        A, B0, counts, c = self._faces(polygons, x[self._s], speeds, reach)
        if not c.any():
            return A, B0, counts, c, B0
        if self._plan_faces[0] is not B0:
            B_plan = B0 - (c * float(self.config.obstacle_lookahead_s))[:, None]
            B_plan.setflags(write=False)
            self._plan_faces = (B0, B_plan)
        grow = c * float(self.config.dt) if self.config.growth_steps else np.zeros_like(c)
        return A, (B0 - (c * age)[:, None] if age > 0.0 else B0), counts, grow, self._plan_faces[1]

    def _solve(self, x, xr, wq, wf, A_all, B_all, h0_all, hbar0_all, hbar_list, grow_all):
        """Solve the QP on the reachable polygons; (U, X, "") or (None, None, failure reason).
        One call of the built function does the warm start, the face choice, the QP and the
        check of the applied step against the DCBF of eq. 5 (:mod:`services.control.qp`);
        the polygons :meth:`_reachable` drops cannot miss it (see there)."""
        nx = self.model.nx
        A, B, grow = self._reachable(x, A_all, B_all, hbar_list, grow_all)
        n = len(B)
        c = self._compiled.get(n) or self._compiled.setdefault(n, self._compile(n))
        p, lay = c.p, c.lay
        p[lay["x0"]], p[lay["xr"]], p[lay["wq"]], p[lay["wf"]] = x, xr, wq, wf
        if self._U is None:
            p[c.warm] = 0.0
        else:
            p[lay["uprev"]], p[lay["xprev"]], p[c.warm] = self._U, self._X.reshape(-1), 1.0
        if n and (c.faces is None or c.faces[0] is not A or c.faces[1] is not B
                  or A.flags.writeable or B.flags.writeable):
            p[lay["A"]], p[lay["B"]] = A.reshape(-1), B.reshape(-1)
            c.faces = (A, B)
        p[lay["grow"]], p[lay["wsteps"]], p[lay["vcap"]] = grow, self._w, self._vcap
        try:
            c.eval()
        except RuntimeError as exc:                               # a plugin that throws
            return None, None, f"{self.config.solver} failed: " + str(exc).splitlines()[0]
        viol, n_finite, short, self._sigma = c.check.tolist()
        if n_finite != c.n_out:
            return None, None, f"{self.config.solver} returned non-finite values"
        if not viol <= self.config.feasibility_tol:                # NaN fails too
            return None, None, (f"QP infeasible or failed ({self.config.solver}, "
                                f"constraint violation {viol:.2e})")
        U_new, X_new = c.U.copy(), c.X.reshape(-1, nx).copy()
        if n and not short <= self.config.feasibility_tol:         # NaN fails too
            if self.model.linear:
                return None, None, f"applied step misses the DCBF by {short:.2e} m"
            relaxed = grow_all * self._w[1] - self._sigma * (grow_all > 0.0)
            return self._shorten(x, U_new, X_new, A_all, B_all, h0_all, hbar0_all, short, relaxed)
        return U_new, X_new, ""

    def _shorten(self, x, U, X, A, B, h0, hbar0, short, grow):
        """Nonlinear model (eq. 3): scale the first speed v by the largest s in [0, 1] whose
        exact step meets eq. 5 (closed form, then re-simulated and re-checked; halving if
        rounding disagrees, v = 0 last). (U, X, "") with the re-simulated prediction, or a
        failure reason (inside the margin v = 0 does not recover, so no s may qualify)."""
        nu, pos, tol = self.model.nu, self._s, self.config.feasibility_tol
        s = largest_safe_scale(A, B, h0, hbar0, X[1, pos] - x[pos], self._g1, grow)
        for k in range(12):
            if s < 0.0:
                break
            trial = s * 0.5 ** k if k < 11 else 0.0
            u0 = U[:nu].copy()
            u0[0] *= trial
            x1 = self.model.f(x, u0)
            if step_shortfall(A, B, h0, hbar0, x1[pos], self._g1, grow) <= tol:
                U = U.copy()
                U[:nu] = u0
                return U, rollout(self.model, x, U.reshape(-1, nu)), ""
        return None, None, (f"applied step misses the DCBF by {short:.2e} m "
                            "(linearisation error) and no shorter step meets it")

    def _plan(self, r, s0, A, B, counts, h0, hbar0):
        """A goal position r (2,) -> (the detour waypoint while the straight line is blocked,
        True), else (r, False)."""
        if not self.config.reference_planner or len(B) == 0 or r.shape != (2,):
            return r, False
        return self._planner.reference(s0, r, A, B, counts, h0, hbar0)

    def _reachable(self, x, A, B, hbar_list, grow):
        """Drop the polygons the car cannot affect within the horizon (exact, not a heuristic):
        if hbar(x[0]) >= (T + 1/gamma) (d + g) with d the largest step |s[t+1] - s[t]| and g
        the polygon's growth per step, then for the face attaining hbar(x[0]), h_l(x[t], t) >=
        hbar(x[0]) - t (d + g) >= (d + g) / gamma, so h_l(x[t+1], t+1) >= h_l(x[t], t) - (d + g)
        >= (1 - gamma) h_l(x[t], t) and h_l >= 0 on every step: eq. 5 holds whatever the
        inputs, and the constraints would be inactive. In particular the applied step meets the
        check of :func:`services.control.faces.step_shortfall` on them (that face has h_l(x[0])
        = hbar(x[0]) >= 0 and h_l(x[1]) - g >= (1 - gamma) hbar(x[0]), with a slack of
        (T + 1) gamma (d + g) far above the solver's tolerance on the bounds)."""
        if not hbar_list:
            return A, B, grow
        d = self.model.max_step_m(x, self._u_lim, self._x_lo, self._x_hi)
        keep = [h < self._reach * (d + g) for h, g in zip(hbar_list, grow.tolist())]
        if all(keep):
            return A, B, grow
        return A[keep], B[keep], grow[keep]

    def _reference(self, r: np.ndarray, detour: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_r, Q diag, F diag) for a finite reference r: a state (nx,) or a position (2,).
        A detour waypoint is passed through, not stopped at: the double integrator's
        velocity weights are 0 there."""
        nx = self.model.nx
        if r.shape == (nx,):
            return r, self._q, self._f
        if r.shape != (2,):
            raise ValueError(f"reference must have {nx} or 2 entries, got {r.shape}")
        xr = np.zeros(nx)
        xr[self._s] = r
        if self.model.linear and not detour:
            return xr, self._q, self._f
        wq, wf = self._q.copy(), self._f.copy()
        if self.model.linear:
            wq[2:] = wf[2:] = 0.0                                # pass through the waypoint
        else:
            wq[0] = wf[0] = 0.0                                  # bicycle heading is free
        return xr, wq, wf

    def _brake(self, x: np.ndarray, t0: float, reason: str, min_hbar: float) -> ControlResult:
        """Degraded braking command (model.brake) and its rollout; resets the warm start but
        not the hold's floor (it only rises while the walking-speed bound is not kept: a brake
        in between does not let a car held beside an approaching pedestrian start deeper)."""
        floor, rebase = self._floor, self._rebase
        self.reset()
        self._floor, self._rebase = floor, rebase
        u = self.model.brake(x, self._u_lo, self._u_hi)
        xs = [x]
        for _ in range(self.config.horizon):
            xs.append(self.model.f(xs[-1], self.model.brake(xs[-1], self._u_lo, self._u_hi)))
        return ControlResult(u=u, degraded=True, reason=reason,
                             solve_ms=(time.perf_counter() - t0) * 1e3,
                             predicted_states=np.array(xs), min_hbar=float(min_hbar))
