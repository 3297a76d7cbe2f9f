"""The convexified MPC-DCBF problem (eq. 5) as one CasADi function, built once.

Decision variable: the input sequence U = (u[0], ..., u[T-1]) (condensed form). The
states are x[t] ~= xbar[t] + Gamma[t] (U - ubar) from the linearisation of x[t+1] =
f(x[t], u[t]) along the rollout (xbar, ubar); for the linear double integrator this is
exact and ubar = 0, for the bicycle it is a Gauss-Newton (SQP) step, iterated
``sqp_iterations`` times inside the function.

The non-smooth hbar = max_l h_l is handled exactly by choosing, per polygon and step,
one face l_t (outside this module, from the shifted previous solution) and imposing

  t = 0:      h_{l_0}(x[1]) >= (1 - gamma) hbar(x[0])          (R1, x[0] known)
  t >= 1:     h_{l_t}(x[t+1]) >= (1 - gamma) h_{l_t}(x[t])      (R1)
              h_{l_t}(x[t]) >= (1 - gamma)^t min(hbar(x[0]), 0)  (R2)

Since hbar(x[1]) >= h_{l_0}(x[1]), every feasible applied step satisfies the paper's DCBF
hbar(x[1]) - hbar(x[0]) >= -gamma hbar(x[0]) exactly, not a smoothed surrogate; and with
h_{l_0}(x[0]) >= 0 (the face is chosen so) the whole segment [x[0], x[1]] stays in the
half-plane h_{l_0} >= 0, i.e. outside the polygon between samples too. The predicted
steps t >= 1 use the DCBF of the chosen face (a convex inner approximation of the safe
set along each predicted segment). R2 is h_{l_t}(x[t]) >= 0 whenever x[0] is outside the
inflated polygon; inside its margin (hbar(x[0]) < 0, raw polygon not entered) it is the
lower bound the DCBF chain itself implies, so the horizon recovers geometrically toward
hbar = 0 instead of being infeasible. One function is built per polygon count (see :func:`build`).

Parameter vector (``layout``): x0, x_r, Q diag, F diag, ubar, a (P*T*2), b (P*T),
hbar0 (P), for P = the number of polygons of this frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from .config import MpcConfig
from .models import bicycle, double_integrator

_SOLVER_OPTS = {
    "daqp": {},
    "qpoases": {"printLevel": "none"},
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False},
    "osqp": {"osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "polish": True}},
}


@dataclass(frozen=True, eq=False)
class QpFunction:
    fn: ca.Function          # p -> (U, X, viol)
    offsets: dict[str, slice]
    n_param: int
    n_rows: int
    data: ca.Function        # p -> (H, g, A, lba, uba), for inspection
    solver: ca.Function      # the conic


def _layout(nx: int, nU: int, P: int, T: int) -> dict[str, slice]:
    sizes = [("x0", nx), ("xr", nx), ("wq", nx), ("wf", nx), ("ubar", nU),
             ("a", P * T * 2), ("b", P * T), ("hbar0", P)]
    out, k = {}, 0
    for name, n in sizes:
        out[name] = slice(k, k + n)
        k += n
    return out


def model_of(cfg: MpcConfig):
    """The model named by ``cfg`` (eq. fblinear or eq. 3)."""
    if cfg.model == "double_integrator":
        return double_integrator(cfg.dt)
    return bicycle(cfg.wheelbase_m, cfg.dt)


def _linear_cost(model, T: int, r_diag, x0, xr, wq, wf):
    """Eq. 5's cost for the linear model in condensed form, collected by weight.

    x[t] = A^t x0 + Gamma_t U, so sum_t (x[t] - x_r)' W_t (x[t] - x_r) + U' R U has
    H = 2 (R + sum_j w_j M_j) and g = 2 sum_j w_j (P_j x0 - q_j x_r,j) with the constant
    M_j = sum_t Gamma_t[j]' Gamma_t[j], P_j = sum_t Gamma_t[j]' A^t[j], q_j = sum_t
    Gamma_t[j]' (stage weights wq over t < T, terminal wf at t = T). The same H and g as
    summing Gamma_t' W Gamma_t per step, for about a tenth of the operations per solve.
    """
    A, B = np.asarray(model.A, float), np.asarray(model.B, float)
    nx, nu = B.shape
    nU = nu * T
    gam = [np.zeros((nx, nU))]
    At = [np.eye(nx)]
    for t in range(T):
        G = A @ gam[-1]
        G[:, t * nu:(t + 1) * nu] += B
        gam.append(G)
        At.append(A @ At[-1])
    H = ca.SX(ca.DM(np.diag(np.tile(np.asarray(r_diag, float), T))))
    g = ca.SX.zeros(nU)
    for w, steps in ((wq, range(1, T)), (wf, (T,))):
        if len(steps) == 0:
            continue                                   # T = 1: no stage term
        for j in range(nx):
            M = sum(np.outer(gam[t][j], gam[t][j]) for t in steps)
            P = sum(np.outer(gam[t][j], At[t][j]) for t in steps)
            q = sum(gam[t][j] for t in steps)
            H += w[j] * ca.DM(M)
            g += w[j] * (ca.mtimes(ca.DM(P), x0) - ca.DM(q) * xr[j])
    return 2.0 * H, 2.0 * g


@lru_cache(maxsize=64)
def build(cfg: MpcConfig, n_polygons: int) -> QpFunction:
    """Build the QP function for ``cfg`` with exactly ``n_polygons`` unsafe polygons.

    One function per polygon count (0..max_polygons) instead of padded slots: padding rows
    with lba = -inf still cost the dense active-set solver ~4x at 8 slots. Memoised on the
    frozen config, so controllers with equal configs share the built functions.
    """
    model = model_of(cfg)
    nx, nu, T, P = model.nx, model.nu, cfg.horizon, n_polygons
    nU, g1 = nu * T, 1.0 - float(cfg.gamma)
    lay = _layout(nx, nU, P, T)
    n_param = lay["hbar0"].stop
    p = ca.SX.sym("p", n_param)
    x0, xr, wq, wf = (p[lay[k]] for k in ("x0", "xr", "wq", "wf"))
    ubar = ca.SX.zeros(nU) if model.linear else p[lay["ubar"]]
    a = ca.reshape(p[lay["a"]], 2, P * T)          # column (pp * T + t)
    b, hbar0 = p[lay["b"]], p[lay["hbar0"]]
    _, r_diag, _ = cfg.weights()
    x_lo, x_hi = (np.asarray(v) for v in cfg.state_bounds)

    xs, us = ca.SX.sym("xs", nx), ca.SX.sym("us", nu)
    fx = model.f_sym(xs, us)
    lin = ca.Function("lin", [xs, us], [fx, ca.jacobian(fx, xs), ca.jacobian(fx, us)])

    gam, cvec = [ca.SX.zeros(nx, nU)], [x0]
    xb = x0
    for t in range(T):
        ut = ubar[t * nu:(t + 1) * nu]
        xn, At, Bt = lin(xb, ut)
        G = ca.mtimes(At, gam[-1])
        G[:, t * nu:(t + 1) * nu] = G[:, t * nu:(t + 1) * nu] + Bt
        gam.append(G)
        cvec.append(xn - ca.mtimes(G, ubar))
        xb = xn
    if model.linear:
        H, g = _linear_cost(model, T, r_diag, x0, xr, wq, wf)
    else:
        H = ca.SX(ca.diag(ca.DM(np.tile(r_diag, T))))
        g = ca.SX.zeros(nU)
        for t in range(1, T + 1):
            w = wf if t == T else wq
            GW = gam[t].T * ca.repmat(w.T, nU, 1)
            H += ca.mtimes(GW, gam[t])
            g += ca.mtimes(GW, cvec[t] - xr)
        H, g = 2.0 * H, 2.0 * g

    rows, lba, uba = [], [], []
    comp = [j for j in range(nx) if np.isfinite(x_lo[j]) or np.isfinite(x_hi[j])]
    for t in range(1, T + 1):
        for j in comp:
            rows.append(gam[t][j, :])
            lba.append(x_lo[j] - cvec[t][j])
            uba.append(x_hi[j] - cvec[t][j])
    ix, iy = model.pos
    for pp in range(P):
        for t in range(T):
            k = pp * T + t
            ak, bk = a[:, k], b[k]
            hn_row = ak[0] * gam[t + 1][ix, :] + ak[1] * gam[t + 1][iy, :]
            hn_c = ak[0] * cvec[t + 1][ix] + ak[1] * cvec[t + 1][iy] + bk
            if t == 0:
                rows.append(hn_row)
                lba.append(g1 * hbar0[pp] - hn_c)
            else:
                h_row = ak[0] * gam[t][ix, :] + ak[1] * gam[t][iy, :]
                h_c = ak[0] * cvec[t][ix] + ak[1] * cvec[t][iy] + bk
                rows.append(hn_row - g1 * h_row)
                lba.append(g1 * h_c - hn_c)
                rows.append(h_row)
                lba.append(g1 ** t * ca.fmin(hbar0[pp], 0.0) - h_c)
            uba += [ca.inf] * (1 if t == 0 else 2)
    A = ca.vertcat(*rows) if rows else ca.SX(0, nU)
    lba_v = ca.vertcat(*lba) if lba else ca.SX(0, 1)
    uba_v = ca.vertcat(*[ca.SX(v) for v in uba]) if uba else ca.SX(0, 1)
    data = ca.Function("qp_data", [p], [H, g, A, lba_v, uba_v], {"cse": True})

    u_lo, u_hi = (np.tile(np.asarray(v, dtype=float), T) for v in cfg.input_bounds)
    opts = dict(_SOLVER_OPTS[cfg.solver], error_on_fail=False)
    solver = ca.conic("dcbf_qp", cfg.solver, {"h": H.sparsity(), "a": A.sparsity()}, opts)

    pm = ca.MX.sym("p", n_param)
    U = pm[lay["ubar"]]
    iters = 1 if model.linear else cfg.sqp_iterations
    for _ in range(iters):
        pk = ca.vertcat(pm[:lay["ubar"].start], U, pm[lay["ubar"].stop:])
        Hk, gk, Ak, lk, uk = data(pk)
        U = solver(h=Hk, g=gk, a=Ak, lba=lk, uba=uk, lbx=u_lo, ubx=u_hi, x0=U)["x"]
    AU = ca.mtimes(Ak, U)                              # never trust a solver's status alone
    viol = ca.mmax(ca.vertcat(lk - AU, AU - uk, ca.DM(u_lo) - U, U - ca.DM(u_hi), 0))
    xsym = [pm[lay["x0"]]]
    for t in range(T):
        xsym.append(model.f_sym(xsym[-1], U[t * nu:(t + 1) * nu]))
    X = ca.vertcat(*xsym)                              # x[0], x[1], ... stacked
    fn = ca.Function("mpc_dcbf", [pm], [U, X, viol])
    return QpFunction(fn=fn, offsets=lay, n_param=n_param, n_rows=int(A.size1()),
                      data=data, solver=solver)
