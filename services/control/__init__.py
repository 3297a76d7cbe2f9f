"""Safe control (paper sec. 4.C): MPC with discrete-time control barrier functions on the
unsafe polygons from FDII, for the kinematic bicycle (eq. 3) and the feedback-linearised
double integrator of the case study (eq. fblinear)."""

from .config import MpcConfig
from .models import bicycle, double_integrator
from .mpc import ControlResult, SafeController

__all__ = ["MpcConfig", "SafeController", "ControlResult", "double_integrator", "bicycle"]
