"""Vehicle models of the paper: the kinematic bicycle (eq. 3, forward Euler) and the
feedback-linearised double integrator of the case study (eq. fblinear, sec. 5.B).

Each model gives the discrete step ``x[t+1] = f(x[t], u[t])`` both in numpy (closed loop,
checks) and in CasADi symbols (the MPC), and says where the position s = (x, y) sits in
the state so that the barrier h_l(s) = a_l . s + b_l can be evaluated on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass(frozen=True, eq=False)
class DoubleIntegrator:
    """x[k+1] = A x[k] + B u[k], state (x, y, v_x, v_y), input u = (dv_x, dv_y) (eq. fblinear).

    A and B are exactly as printed in sec. 5.B for dt = 0.03: the position rows of B read
    0.0045, which is 10 dt^2/2 rather than dt^2/2 = 0.00045; we keep the printed value.
    For another dt the same structure is used with dt in A and 5 dt^2 in B.
    """

    dt: float = 0.03
    A: np.ndarray = field(init=False)
    B: np.ndarray = field(init=False)
    name: str = "double_integrator"
    nx: int = 4
    nu: int = 2
    pos: tuple[int, int] = (0, 1)
    linear: bool = True

    def __post_init__(self) -> None:
        dt = float(self.dt)
        b_pos = 0.0045 if dt == 0.03 else 5.0 * dt * dt
        A = np.array([[1, 0, dt, 0], [0, 1, 0, dt], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
        B = np.array([[b_pos, 0], [0, b_pos], [1, 0], [0, 1]], dtype=float)
        A.setflags(write=False)
        B.setflags(write=False)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)

    def f(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.A @ x + self.B @ u

    def f_sym(self, x, u):
        return ca.mtimes(ca.DM(self.A), x) + ca.mtimes(ca.DM(self.B), u)

    def max_step_m(self, x: np.ndarray, u_lim: np.ndarray, x_lo, x_hi) -> float:
        """Upper bound on |s[t+1] - s[t]| over the horizon: dt |v| + b |u| with |v| the larger
        of the current speed and the speed bound of X (inf if X leaves the speed unbounded)."""
        vb = math.hypot(max(abs(x_lo[2]), abs(x_hi[2])), max(abs(x_lo[3]), abs(x_hi[3])))
        v = max(vb, math.hypot(float(x[2]), float(x[3])))
        return self.dt * v + float(self.B[0, 0]) * math.hypot(float(u_lim[0]), float(u_lim[1]))

    def brake(self, x: np.ndarray, u_min: np.ndarray, u_max: np.ndarray) -> np.ndarray:
        """Drive the velocity to zero as fast as the input bounds allow."""
        return np.clip(-np.asarray(x, dtype=float)[2:4], u_min, u_max)


@dataclass(frozen=True, eq=False)
class Bicycle:
    """Kinematic bicycle of eq. 3 discretised by forward differencing (eq. bicycle-discrete).

    State (phi, x, y): heading and the position of the front-axle reference point;
    input (v, psi): forward speed in m/s and steering angle in rad; wheelbase l in m.
    Within one Euler step the reference point moves on a straight segment.
    """

    dt: float = 0.03
    wheelbase_m: float = 4.0
    name: str = "bicycle"
    nx: int = 3
    nu: int = 2
    pos: tuple[int, int] = (1, 2)
    linear: bool = False

    def f(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        phi, px, py = x
        v, psi = u
        dt, l = self.dt, self.wheelbase_m
        return np.array([phi + dt * v / l * np.sin(psi),
                         px + dt * v * np.cos(phi + psi),
                         py + dt * v * np.sin(phi + psi)])

    def f_sym(self, x, u):
        dt, l = self.dt, self.wheelbase_m
        return ca.vertcat(x[0] + dt * u[0] / l * ca.sin(u[1]),
                          x[1] + dt * u[0] * ca.cos(x[0] + u[1]),
                          x[2] + dt * u[0] * ca.sin(x[0] + u[1]))

    def max_step_m(self, x: np.ndarray, u_lim: np.ndarray, x_lo, x_hi) -> float:
        """Upper bound on |s[t+1] - s[t]|: dt max |v| (the Euler step moves the point by dt v)."""
        return self.dt * float(u_lim[0])

    def brake(self, x: np.ndarray, u_min: np.ndarray, u_max: np.ndarray) -> np.ndarray:
        """Stop: v = 0 (the kinematic model has no momentum), wheels straight."""
        return np.clip(np.zeros(2), u_min, u_max)


def double_integrator(dt: float = 0.03) -> DoubleIntegrator:
    """The case study's feedback-linearised model (eq. fblinear)."""
    return DoubleIntegrator(dt=dt)


def bicycle(wheelbase_m: float = 4.0, dt: float = 0.03) -> Bicycle:
    """The kinematic bicycle of eq. 3 (paper: l = 4 m, dt = 0.03 s)."""
    return Bicycle(dt=dt, wheelbase_m=wheelbase_m)


def rollout(model, x0: np.ndarray, us: np.ndarray) -> np.ndarray:
    """States x[0..T] from x0 under the inputs us (T, nu)."""
    xs = [np.asarray(x0, dtype=float)]
    for u in us:
        xs.append(model.f(xs[-1], u))
    return np.array(xs)
