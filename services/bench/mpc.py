"""``v2v bench mpc``: MPC-DCBF step time, ours vs do-mpc (the paper's tool), same problem.

Reach-avoid scene of sec. 5.B in closed loop with the double integrator (eq. fblinear):
start (-14.34, 137.05) at rest, goal (-5.00, 135.25), a 14-gon of 1 m inradius centred at
(-9.5, 136.2) (the printed h1..h14 cannot bound a region). The methods run interleaved in
one process, each in its own closed loop. min_hbar is the clearance of the continuous
segment between steps from the raw polygon minus the ego radius (>= 0: the car stays out).
do-mpc (IPOPT) gets the DCBF with the exact non-smooth hbar = max_l h_l, as in the paper.
A second table runs our bicycle (eq. 3) at T = 20 with five polygons.

Every step is timed twice: wall clock (``median_ms``, ``p95_ms``, ``p99_ms``, ``max_ms``) and
the thread's CPU time (``cpu_*``, which excludes the time the OS ran other processes), and
``preempted`` counts the steps during which the process was switched out involuntarily
(getrusage ru_nivcsw): on a shared 2-core machine under load one preemption adds a whole
scheduler slice (~4 ms) to that step's wall time. Goal tolerance: 0.05 m for the double
integrator, ``GOAL_TOL_M["bicycle"]`` for the bicycle, which cannot move sideways
(nonholonomic) and with the identity weights of eq. 5 keeps a few cm of lateral error;
``closest_m`` is the smallest distance to the goal reached.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import time
import warnings

import numpy as np

from services.control import MpcConfig, SafeController
from services.control import polygons as poly
from services.control.qp import model_of

HELP = "MPC-DCBF step time: ours vs do-mpc on the paper's reach-avoid scene"

START, GOAL = np.array([-14.34, 137.05]), np.array([-5.00, 135.25])
#: a vertex (not a face) points at the start: a face orthogonal to the start-goal line
#: is a stable deadlock of any goal-reference MPC-CBF (ours and do-mpc alike)
POLYGON = poly.regular_polygon((-9.5, 136.2), 1.0, 14, np.deg2rad(13.79))
GOAL_TOL_M = {"double_integrator": 0.05, "bicycle": 0.10}


def bicycle_polygons() -> list[np.ndarray]:
    d = (GOAL - START) / np.linalg.norm(GOAL - START)
    n = np.array([-d[1], d[0]])

    def at(s, o):
        return START + s * d + o * n
    return [poly.regular_polygon(at(4.7, 2.3), 1.0, 14), poly.regular_polygon(at(2.0, -1.9), 0.6, 6),
            poly.regular_polygon(at(7.0, -2.0), 0.5, 5), poly.regular_polygon(at(3.0, 3.5), 0.5, 8),
            poly.regular_polygon(at(8.5, 2.5), 0.4, 4)]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print {\"rows\": [...]}")
    parser.add_argument("--steps", type=int, default=1500, help="closed-loop step cap")
    parser.add_argument("--horizons", default="10,20")
    parser.add_argument("--no-do-mpc", action="store_true", help="skip do-mpc")
    parser.add_argument("--no-bicycle", action="store_true", help="skip the bicycle table")


class _Ours:
    def __init__(self, cfg: MpcConfig) -> None:
        t0 = time.perf_counter()
        self.ctrl = SafeController(cfg)
        self.build_ms = (time.perf_counter() - t0) * 1e3

    def __call__(self, x, polygons, goal):
        return self.ctrl.step(x, polygons, goal).u


class _DoMpc:
    """The same problem in do-mpc 5 (discrete model, IPOPT), exact non-smooth hbar."""

    def __init__(self, cfg: MpcConfig, polygons: list[np.ndarray]) -> None:
        import casadi as ca
        import do_mpc                                        # bench-only extra
        try:                  # do-mpc relies on CasADi's legacy numpy dispatch (casadi #2959)
            ca.GlobalOptions.setNumpyMode(-1)
        except AttributeError:
            pass
        t0 = time.perf_counter()
        m = model_of(cfg)
        model = do_mpc.model.Model("discrete")
        x = model.set_variable("_x", "x", (m.nx, 1))
        u = model.set_variable("_u", "u", (m.nu, 1))
        model.set_rhs("x", m.f_sym(x, u))
        model.setup()
        mpc = do_mpc.controller.MPC(model)
        mpc.settings.n_horizon = cfg.horizon
        mpc.settings.t_step = cfg.dt
        mpc.settings.store_full_solution = False
        mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0}
        self._xr = ca.DM(np.r_[GOAL, 0.0, 0.0])
        e = x - self._xr
        mpc.set_objective(lterm=ca.sumsqr(e) + ca.sumsqr(u), mterm=ca.sumsqr(e))
        lo, hi = cfg.input_bounds
        mpc.bounds["lower", "_u", "u"], mpc.bounds["upper", "_u", "u"] = np.array(lo), np.array(hi)
        xlo, xhi = cfg.state_bounds
        mpc.bounds["lower", "_x", "x"], mpc.bounds["upper", "_x", "x"] = np.array(xlo), np.array(xhi)
        xn = m.f_sym(x, u)
        for k, v in enumerate(polygons):
            a, b = poly.half_planes(v)
            b = poly.inflate(b, cfg.ego_radius_m)
            hb = lambda s: ca.mmax(ca.mtimes(ca.DM(a), s) + ca.DM(b))   # noqa: E731
            dcbf = (1.0 - cfg.gamma) * hb(x[0:2]) - hb(xn[0:2])          # <= 0
            mpc.set_nl_cons(f"dcbf{k}", dcbf, ub=0.0)
        with warnings.catch_warnings():   # "rterm was not set": R is in lterm, as in eq. 5
            warnings.filterwarnings("ignore", message="rterm was not set")
            mpc.setup()
        self.mpc, self._started = mpc, False
        self.build_ms = (time.perf_counter() - t0) * 1e3

    def __call__(self, x, polygons, goal):
        if not self._started:
            self.mpc.x0 = x
            self.mpc.u0 = np.array([1.0, 0.0])                # paper: initial guess [1, 0]
            self.mpc.set_initial_guess()
            self._started = True
        return np.asarray(self.mpc.make_step(x.reshape(-1, 1))).reshape(-1)


def _closed_loop(methods: dict, model, x0, polygons, ego_r, steps: int) -> list[dict]:
    """Interleave the methods step by step; each has its own state."""
    st = {k: {"x": x0.copy(), "ms": [], "cpu": [], "pre": 0, "hmin": np.inf, "done": False,
              "closest": np.inf} for k in methods}
    pos, tol = list(model.pos), GOAL_TOL_M[model.name]
    for _ in range(steps):
        for name, fn in methods.items():
            s = st[name]
            if s["done"]:
                continue
            n0 = resource.getrusage(resource.RUSAGE_SELF).ru_nivcsw
            c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
            u = fn(s["x"], polygons, GOAL)
            t1, c1 = time.perf_counter_ns(), time.thread_time_ns()
            s["pre"] += resource.getrusage(resource.RUSAGE_SELF).ru_nivcsw > n0
            s["ms"].append((t1 - t0) * 1e-6)
            s["cpu"].append((c1 - c0) * 1e-6)
            xn = model.f(s["x"], u)
            clear = min(poly.segment_distance(s["x"][pos], xn[pos], v) for v in polygons) - ego_r
            s["hmin"], s["x"] = min(s["hmin"], clear), xn
            dist = float(np.linalg.norm(xn[pos] - GOAL))
            s["closest"], s["done"] = min(s["closest"], dist), dist < tol
        if all(s["done"] for s in st.values()):
            break
    rows = []
    for name, s in st.items():
        ms, cpu = np.asarray(s["ms"]), np.asarray(s["cpu"])
        rows.append({"method": name, "median_ms": float(np.median(ms)),
                     "p95_ms": float(np.percentile(ms, 95)), "p99_ms": float(np.percentile(ms, 99)),
                     "max_ms": float(ms.max()), "cpu_median_ms": float(np.median(cpu)),
                     "cpu_p95_ms": float(np.percentile(cpu, 95)),
                     "cpu_p99_ms": float(np.percentile(cpu, 99)), "cpu_max_ms": float(cpu.max()),
                     "preempted": int(s["pre"]), "steps": int(len(ms)), "reached": s["done"],
                     "goal_tol_m": tol, "closest_m": float(s["closest"]),
                     "min_hbar": float(s["hmin"]), "build_ms": float(methods[name].build_ms)})
    return rows


def machine() -> dict:
    from services.bench.machine import cpu_model

    cpu = cpu_model()
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "loadavg": list(os.getloadavg())}


def run(args: argparse.Namespace) -> int:
    rows = []
    for T in (int(t) for t in args.horizons.split(",")):
        cfg = MpcConfig(model="double_integrator", horizon=T, gamma=0.2, dt=0.03)
        methods = {"ours": _Ours(cfg)}
        if not args.no_do_mpc:
            methods["do-mpc"] = _DoMpc(cfg, [POLYGON])
        x0 = np.r_[START, 0.0, 0.0]
        for r in _closed_loop(methods, model_of(cfg), x0, [POLYGON], cfg.ego_radius_m, args.steps):
            rows.append({"model": "double_integrator", "T": T, **r})
    for base in [r for r in rows if r["method"] == "ours"]:
        for r in rows:
            if r["T"] == base["T"] and r["method"] != "ours":
                r["speedup_vs_ours"] = r["median_ms"] / base["median_ms"]
    bicycle_rows = []
    if not args.no_bicycle:
        cfg = MpcConfig(model="bicycle", horizon=20, gamma=0.2, max_polygons=5)
        d = GOAL - START
        x0 = np.r_[np.arctan2(d[1], d[0]), START]
        for r in _closed_loop({"ours": _Ours(cfg)}, model_of(cfg), x0, bicycle_polygons(),
                              cfg.ego_radius_m, args.steps):
            bicycle_rows.append({"model": "bicycle", "T": 20, "polygons": 5, **r})
    out = {"machine": machine(), "rows": rows, "bicycle_rows": bicycle_rows}
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    m = out["machine"]
    print(f"cpu: {m['cpu']}  cores: {m['cores']}  python {m['python']}")
    print(f"load average (1, 5, 15 min): {m['loadavg']}")
    hdr = f"{'model':18} {'method':8} {'T':>3} {'median':>8} {'p95':>8} {'p99':>8} {'max':>8} " \
          f"{'cpu p95':>8} {'preempt':>7} {'steps':>6} {'reached':>7} {'min_hbar':>9} " \
          f"{'build':>8} {'x slower':>8}"
    print(hdr)
    for r in rows + bicycle_rows:
        print(f"{r['model']:18} {r['method']:8} {r['T']:>3} {r['median_ms']:8.3f} {r['p95_ms']:8.3f} "
              f"{r['p99_ms']:8.3f} {r['max_ms']:8.3f} {r['cpu_p95_ms']:8.3f} {r['preempted']:>7} "
              f"{r['steps']:>6} {str(r['reached']):>7} {r['min_hbar']:9.4f} "
              f"{r['build_ms']:8.0f} {r.get('speedup_vs_ours', 1.0):8.1f}")
    return 0
