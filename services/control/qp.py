"""The convexified MPC-DCBF problem (eq. 5) as one CasADi function, built once.

Decision variable: the input sequence U = (u[0], ..., u[T-1]) (condensed form). The
states are x[t] ~= xbar[t] + Gamma[t] (U - ubar) from the linearisation of x[t+1] =
f(x[t], u[t]) along the rollout (xbar, ubar); for the linear double integrator this is
exact and ubar = 0, for the bicycle it is a Gauss-Newton (SQP) step, iterated
``sqp_iterations`` times inside the function.

The non-smooth hbar = max_l h_l is handled exactly by choosing, per polygon and step,
one face l_t (outside this module, from the shifted previous solution) and imposing

  t = 0:      h_{l_0}(x[1], 1) >= (1 - gamma) hbar(x[0])          (R1, x[0] known)
  t >= 1:     h_{l_t}(x[t+1], t+1) >= (1 - gamma) h_{l_t}(x[t], t)  (R1)
              h_{l_t}(x[t], t) >= (1 - gamma)^t min(hbar(x[0]), 0)  (R2)

with h_l(s, t) = a_l . s + b_l - g w_t: a polygon whose content may move at up to c m/s
(``MpcConfig.obstacle_speed_mps``; g = c dt per step, 0 for a static one) grows by g per
step while the car may still be moving, w_t = min(t, N) a parameter of each solve
(``wsteps``, set by the controller: the lookahead's steps, or N = 1 for the passive-safety
creep of a car that can stop in one step), so the barrier at step t is the one of the
polygon's step-t reachable set, grown by g w_t (faces moved out).

Least violation: the rows (R1, R2) of the moving polygons (g > 0) carry a slack sigma >= 0,

  row(U) + sigma >= lower bound,     cost J(U) + rho sigma + sigma^2,

one sigma for all of them (it bounds the worst shortfall). rho = ``SLACK_WEIGHT`` is an
exact penalty: if the hard problem is feasible and rho exceeds the sum of its multipliers of
those rows, the optimum has sigma = 0 and is the hard one; otherwise sigma is the smallest
worst shortfall the input bounds allow. The static polygons' rows and the state bounds X
stay hard (sigma's column is 0 there); ``check`` reports sigma, and the applied step's
shortfall is taken against eq. 5 relaxed by it.

Since hbar(x[1]) >= h_{l_0}(x[1]), every feasible applied step satisfies the paper's DCBF
hbar(x[1]) - hbar(x[0]) >= -gamma hbar(x[0]) exactly, not a smoothed surrogate; and with
h_{l_0}(x[0]) >= 0 (the face is chosen so) the whole segment [x[0], x[1]] stays in the
half-plane h_{l_0} >= 0, i.e. outside the polygon between samples too. The predicted
steps t >= 1 use the DCBF of the chosen face (a convex inner approximation of the safe
set along each predicted segment). R2 is h_{l_t}(x[t]) >= 0 whenever x[0] is outside the
inflated polygon; inside its margin (hbar(x[0]) < 0, raw polygon not entered) it is the
lower bound the DCBF chain itself implies, so the horizon recovers geometrically toward
hbar = 0 instead of being infeasible. One function is built per polygon count (see :func:`build`).

The per-frame bookkeeping runs inside the same function, so one call does a whole solve
(each numpy call on these tiny arrays costs microseconds): the warm start (the shifted
previous solution), h_l(x[0]) and hbar(x[0]), the face choice l_t of
:func:`services.control.faces.select_faces` (symbolic running argmax, same choice) and,
after the QP, the exact check of the applied step against eq. 5 of
:func:`services.control.faces.step_shortfall`. The numpy functions stay the reference;
a property test compares both on random geometry.

Parameter vector (``offsets``): x0, x_r, Q diag, F diag, U_prev (nu T), X_prev
(nx (T+1)), warm (1: shift U_prev, X_prev; 0: the initial guess), A (P*F*2), B (P*F)
(all faces of the P polygons of this frame, padded to F by repeating a face), grow (P: g
per polygon), wsteps (T+1: w_t), vcap (1: a bound on each speed component at x[1], +inf
but for the passive-safety creep). The QP data function takes the inner vector
(``data_offsets``): x0, x_r, Q diag, F diag, ubar, a (P*T*2), b (P*T), hbar0 (P), grow (P),
wsteps (T+1), vcap (1); its decision vector is (U, sigma). Outputs: U, X (stacked x[0..T]) and
``check`` = (constraint violation, number of finite entries of U and X, shortfall of the
applied step, sigma).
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
    fn: ca.Function          # p -> (U, X, check)
    offsets: dict[str, slice]
    n_param: int
    n_rows: int
    data: ca.Function        # inner p -> (H, g, A, lba, uba), for inspection
    data_offsets: dict[str, slice]
    solver: ca.Function      # the conic
    select: ca.Function      # (s0, s_bar, A, B) -> (a_sel, b_sel, hbar0), see select_sym
    shortfall: ca.Function   # (s0, s1, A, B) -> shortfall, see shortfall_sym


def _slices(sizes) -> dict[str, slice]:
    out, k = {}, 0
    for name, n in sizes:
        out[name] = slice(k, k + n)
        k += n
    return out


def _layout(nx: int, nU: int, P: int, T: int) -> dict[str, slice]:
    """Inner parameter vector of the QP data (faces already chosen)."""
    return _slices([("x0", nx), ("xr", nx), ("wq", nx), ("wf", nx), ("ubar", nU),
                    ("a", P * T * 2), ("b", P * T), ("hbar0", P), ("grow", P), ("wsteps", T + 1),
                    ("vcap", 1)])


def _outer_layout(nx: int, nU: int, P: int, F: int, T: int) -> dict[str, slice]:
    """Parameter vector of the whole solve (see the module doc)."""
    return _slices([("x0", nx), ("xr", nx), ("wq", nx), ("wf", nx), ("uprev", nU),
                    ("xprev", nx * (T + 1)), ("warm", 1), ("A", P * F * 2), ("B", P * F),
                    ("grow", P), ("wsteps", T + 1), ("vcap", 1)])


def initial_guess(cfg: MpcConfig, model) -> np.ndarray:
    """u of the initial guess after a reset: 0 (linear), else the paper's [1, 0] clipped to U."""
    if model.linear:
        return np.zeros(model.nu)
    return np.clip(np.array([1.0, 0.0]), *(np.asarray(v, dtype=float) for v in cfg.input_bounds))


def face_values(A, B, S, P: int, F: int):
    """h_l(s) = a_l . s + b_l of every face at the positions S (2, K): (P*F, K), row
    pp * F + l (A (P*F*2), B (P*F) flattened row-major as FaceCache's arrays)."""
    return ca.mtimes(ca.reshape(A, 2, P * F).T, S) + ca.repmat(B, 1, S.size2())


def _faces_of(H, l: int, F: int):
    """Rows of face l of every polygon of H (P*F, K) -> (P, K)."""
    return H[l::F, :]


def select_sym(A, B, S_bar, P: int, F: int, T: int):
    """Symbolic :func:`services.control.faces.select_faces`: per polygon and step t the face
    l_t maximising min(h_l(xbar[t]), h_l(xbar[t+1])); at t = 0 only faces with h_l(x[0]) >=
    min(hbar(x[0]), 0) qualify and the largest h_l(xbar[1]) wins (this keeps the applied step
    exactly DCBF-safe, eq. 5, and the segment [x[0], x[1]] outside the polygon). A running
    argmax with strict ``>`` over l = 0..F-1 keeps the first maximiser, as numpy's argmax.

    ``S_bar``: (2, T+1) predicted positions, column 0 = x[0]. Returns (a_sel (P*T*2), b_sel
    (P*T), hbar0 (P)) as SX column vectors, in the inner layout of the QP data."""
    if P == 0:
        return ca.SX(0, 1), ca.SX(0, 1), ca.SX(0, 1)
    H = face_values(A, B, S_bar, P, F)                             # (P*F, T+1)
    A2 = ca.reshape(A, 2, P * F)
    hbar0 = _faces_of(H, 0, F)[:, 0]
    for l in range(1, F):
        hbar0 = ca.fmax(hbar0, _faces_of(H, l, F)[:, 0])
    floor = ca.fmin(hbar0, 0.0)                                    # (P, 1)
    best = ax = ay = bb = None
    for l in range(F):
        Hl = _faces_of(H, l, F)                                    # (P, T+1)
        s0 = ca.if_else(Hl[:, 0] >= floor, Hl[:, 1], -ca.inf)
        score = ca.horzcat(s0, ca.fmin(Hl[:, 1:T], Hl[:, 2:T + 1])) if T > 1 else s0
        al = [ca.repmat(A2[k, l::F].T, 1, T) for k in (0, 1)]
        bl = ca.repmat(B[l::F], 1, T)
        if best is None:
            best, ax, ay, bb = score, al[0], al[1], bl
            continue
        take = score > best
        best = ca.if_else(take, score, best)
        ax, ay, bb = (ca.if_else(take, new, old)
                      for new, old in ((al[0], ax), (al[1], ay), (bl, bb)))
    a_sel = ca.reshape(ca.vertcat(ca.reshape(ax.T, 1, P * T), ca.reshape(ay.T, 1, P * T)),
                       2 * P * T, 1)                               # (pp * T + t) * 2 + k
    return a_sel, ca.reshape(bb.T, P * T, 1), hbar0


def shortfall_sym(A, B, s0, s1, g1: float, P: int, F: int, grow=None):
    """Symbolic :func:`services.control.faces.step_shortfall`: max over polygons of
    (1 - gamma) hbar(x[0]) - max over faces with h_l(x[0]) >= min(hbar(x[0]), 0) of
    h_l(x[1]) - g; <= 0 iff the applied step meets the DCBF of eq. 5 with segment safety.
    ``grow`` (P): g per polygon for this step (None: 0). -inf without polygons."""
    if P == 0:
        return ca.SX(-ca.inf)
    H = face_values(A, B, ca.horzcat(s0, s1), P, F)                # (P*F, 2)
    hbar0 = _faces_of(H, 0, F)[:, 0]
    for l in range(1, F):
        hbar0 = ca.fmax(hbar0, _faces_of(H, l, F)[:, 0])
    floor, best = ca.fmin(hbar0, 0.0), None
    for l in range(F):
        Hl = _faces_of(H, l, F)
        cand = ca.if_else(Hl[:, 0] >= floor, Hl[:, 1], -ca.inf)
        best = cand if best is None else ca.fmax(best, cand)
    if grow is not None:
        best = best - grow
    return ca.mmax(g1 * hbar0 - best)


#: exact-penalty weight rho of the slack sigma on the moving polygons' DCBF rows (cost per
#: metre of relaxation, far above any multiplier of the hard problem: sigma = 0 whenever it
#: is feasible) and sigma's small quadratic weight (the QP stays strictly convex)
SLACK_WEIGHT = 1e5
SLACK_QUAD = 1.0


def moving_mask(grow):
    """1 for a polygon that grows (its content may move), else 0 (symbolic, per polygon)."""
    return grow > 0.0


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

    The function is one MX graph of four calls: ``prep`` (SX: warm start, hbar(x[0]), face
    choice), the QP data (SX) and the conic (``sqp_iterations`` times for the bicycle), and
    ``post`` (SX: the exact rollout, the violation of the solved QP's constraints and the
    applied step's shortfall against eq. 5).
    """
    model = model_of(cfg)
    nx, nu, T, P, F = model.nx, model.nu, cfg.horizon, n_polygons, cfg.max_faces
    nU, g1 = nu * T, 1.0 - float(cfg.gamma)
    ix, iy = model.pos
    lay = _layout(nx, nU, P, T)
    out_lay = _outer_layout(nx, nU, P, F, T)
    n_param = out_lay["vcap"].stop
    data = _qp_data(cfg, model, P, lay)
    # the face choice and the applied-step check as SX functions of their own (the property
    # tests call them; the solve calls them symbolically, i.e. inlined)
    S_s, A_s, B_s = ca.SX.sym("s_bar", 2, T + 1), ca.SX.sym("A", P * F * 2), ca.SX.sym("B", P * F)
    s0_s, s1_s, g_s = ca.SX.sym("s0", 2), ca.SX.sym("s1", 2), ca.SX.sym("grow", P)
    sel = ca.Function("select", [S_s, A_s, B_s], list(select_sym(A_s, B_s, S_s, P, F, T)))
    sf = ca.Function("shortfall", [s0_s, s1_s, A_s, B_s, g_s],
                     [shortfall_sym(A_s, B_s, s0_s, s1_s, g1, P, F, g_s)])

    # --- prep: warm start and face choice (select_faces) ----------------------------------
    po = ca.SX.sym("p", n_param)
    x0 = po[out_lay["x0"]]
    uprev, xprev, warm = po[out_lay["uprev"]], po[out_lay["xprev"]], po[out_lay["warm"]]
    A_f, B_f, grow = po[out_lay["A"]], po[out_lay["B"]], po[out_lay["grow"]]
    wsteps, vcap = po[out_lay["wsteps"]], po[out_lay["vcap"]]
    U_sh = ca.vertcat(uprev[nu:], uprev[nU - nu:])                 # shifted previous input
    if not model.linear:                       # linearisation point keeps |v| >= 1 (eq. 3)
        v = [ca.if_else(ca.fabs(U_sh[k]) < 1.0, ca.if_else(U_sh[k] < 0.0, -1.0, 1.0), U_sh[k])
             for k in range(0, nU, nu)]
        U_sh = ca.vertcat(*[v[t] if j == 0 else U_sh[t * nu + j]
                            for t in range(T) for j in range(nu)])
    ubar = ca.if_else(warm, U_sh, ca.DM(np.tile(initial_guess(cfg, model), T)))
    # xbar[0] = x[0]; xbar[t] = x_prev[t + 1] (shifted), xbar[T] = x_prev[T]; cold: x[0]
    s_x0 = ca.vertcat(x0[ix], x0[iy])
    cols = [s_x0] + [ca.if_else(warm, ca.vertcat(xprev[min(t + 1, T) * nx + ix],
                                                 xprev[min(t + 1, T) * nx + iy]), s_x0)
                     for t in range(1, T + 1)]
    a_sel, b_sel, hbar0 = sel(ca.horzcat(*cols), A_f, B_f)
    inner = ca.vertcat(po[:out_lay["uprev"].start], ubar, a_sel, b_sel, hbar0, grow, wsteps, vcap)
    prep = ca.Function("prep", [po], [inner])

    # --- post: exact rollout, violation, applied-step shortfall (step_shortfall) -----------
    Zs = ca.SX.sym("Z", nU + 1)                         # (U, sigma)
    Us, sig = Zs[:nU], Zs[nU]
    Ak_s = ca.SX.sym("A", data.sparsity_out(2))
    lk_s, uk_s = ca.SX.sym("lba", data.sparsity_out(3)), ca.SX.sym("uba", data.sparsity_out(4))
    u_lo, u_hi = (np.tile(np.asarray(v, dtype=float), T) for v in cfg.input_bounds)
    AU = ca.mtimes(Ak_s, Zs)                            # never trust a solver's status alone
    viol = ca.mmax(ca.vertcat(lk_s - AU, AU - uk_s, ca.DM(u_lo) - Us, Us - ca.DM(u_hi), -sig, 0))
    xsym = [x0]
    for t in range(T):
        xsym.append(model.f_sym(xsym[-1], Us[t * nu:(t + 1) * nu]))
    X = ca.vertcat(*xsym)                               # x[0], x[1], ... stacked
    n_finite = ca.sum1(ca.fabs(ca.vertcat(Us, X)) < ca.inf)   # NaN and +-inf count 0
    # the applied step against eq. 5 (growth of step 1); a moving polygon's barrier relaxed
    # by the slack sigma (0 whenever the hard problem is feasible, see _qp_data)
    short = sf(s_x0, ca.vertcat(xsym[1][ix], xsym[1][iy]), A_f, B_f,
               wsteps[1] * grow - sig * moving_mask(grow))
    post = ca.Function("post", [po, Zs, Ak_s, lk_s, uk_s],
                       [X, ca.vertcat(viol, n_finite, short, sig)])

    opts = dict(_SOLVER_OPTS[cfg.solver], error_on_fail=False)
    solver = ca.conic("dcbf_qp", cfg.solver, {"h": data.sparsity_out(0),
                                              "a": data.sparsity_out(2)}, opts)
    pm = ca.MX.sym("p", n_param)
    pk = prep(pm)
    U = pk[lay["ubar"]]
    z_lo, z_hi = np.r_[u_lo, 0.0], np.r_[u_hi, np.inf]          # U x [0, inf) for sigma
    iters = 1 if model.linear else cfg.sqp_iterations
    for it in range(iters):
        if it:                                         # SQP: relinearise at the last U
            pk = ca.vertcat(pk[:lay["ubar"].start], U, pk[lay["ubar"].stop:])
        Hk, gk, Ak, lk, uk = data(pk)
        Z = solver(h=Hk, g=gk, a=Ak, lba=lk, uba=uk, lbx=z_lo, ubx=z_hi,
                   x0=ca.vertcat(U, 0.0))["x"]
        U = Z[:nU]
    Xk, check = post(pm, Z, Ak, lk, uk)
    fn = ca.Function("mpc_dcbf", [pm], [U, Xk, check])

    return QpFunction(fn=fn, offsets=out_lay, n_param=n_param,
                      n_rows=int(data.sparsity_out(2).size1()), data=data, data_offsets=lay,
                      solver=solver, select=sel, shortfall=sf)


def _qp_data(cfg: MpcConfig, model, P: int, lay: dict[str, slice]) -> ca.Function:
    """Inner parameter vector (faces chosen) -> (H, g, A, lba, uba) of the condensed QP."""
    nx, nu, T = model.nx, model.nu, cfg.horizon
    nU, g1 = nu * T, 1.0 - float(cfg.gamma)
    p = ca.SX.sym("p", lay["vcap"].stop)
    x0, xr, wq, wf = (p[lay[k]] for k in ("x0", "xr", "wq", "wf"))
    ubar = ca.SX.zeros(nU) if model.linear else p[lay["ubar"]]
    a = ca.reshape(p[lay["a"]], 2, P * T)          # column (pp * T + t)
    b, hbar0, grow, wst = p[lay["b"]], p[lay["hbar0"]], p[lay["grow"]], p[lay["wsteps"]]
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

    rows, lba, uba, sig_col = [], [], [], []
    comp = [j for j in range(nx) if np.isfinite(x_lo[j]) or np.isfinite(x_hi[j])]
    vcap = p[lay["vcap"]]            # |speed component| at x[1] (the passive-safety creep)
    for t in range(1, T + 1):
        for j in comp:
            lo, hi = x_lo[j], x_hi[j]
            if t == 1 and model.linear and j in (2, 3):
                lo, hi = ca.fmax(lo, -vcap), ca.fmin(hi, vcap)
            rows.append(gam[t][j, :])
            lba.append(lo - cvec[t][j])
            uba.append(hi - cvec[t][j])
            sig_col.append(0.0)                        # the state bounds X stay hard
    m = moving_mask(grow)
    ix, iy = model.pos
    for pp in range(P):
        for t in range(T):
            k = pp * T + t
            ak, bk = a[:, k], b[k]
            hn_row = ak[0] * gam[t + 1][ix, :] + ak[1] * gam[t + 1][iy, :]
            hn_c = ak[0] * cvec[t + 1][ix] + ak[1] * cvec[t + 1][iy] + bk - wst[t + 1] * grow[pp]
            if t == 0:
                rows.append(hn_row)
                lba.append(g1 * hbar0[pp] - hn_c)
            else:
                h_row = ak[0] * gam[t][ix, :] + ak[1] * gam[t][iy, :]
                h_c = ak[0] * cvec[t][ix] + ak[1] * cvec[t][iy] + bk - wst[t] * grow[pp]
                rows.append(hn_row - g1 * h_row)
                lba.append(g1 * h_c - hn_c)
                rows.append(h_row)
                lba.append(g1 ** t * ca.fmin(hbar0[pp], 0.0) - h_c)
            uba += [ca.inf] * (1 if t == 0 else 2)
            sig_col += [m[pp]] * (1 if t == 0 else 2)
    # the slack sigma >= 0: one column, in the DCBF rows of the moving polygons only
    rows = [ca.horzcat(r, c) for r, c in zip(rows, sig_col)]
    H = ca.blockcat([[H, ca.SX.zeros(nU, 1)], [ca.SX.zeros(1, nU), ca.SX(2.0 * SLACK_QUAD)]])
    g = ca.vertcat(g, SLACK_WEIGHT)
    A = ca.vertcat(*rows) if rows else ca.SX(0, nU + 1)
    lba_v = ca.vertcat(*lba) if lba else ca.SX(0, 1)
    uba_v = ca.vertcat(*[ca.SX(v) for v in uba]) if uba else ca.SX(0, 1)
    return ca.Function("qp_data", [p], [H, g, A, lba_v, uba_v], {"cse": True})
