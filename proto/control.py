"""Control command (vehicle -> harness) on ``v2v/v1/veh/{id}/cmd``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from proto.envelope import message
from proto.keys import check_vehicle_id
from proto.scan import _vid
from proto.sim import CONTROL_MODELS
from proto.wire import Reader, pack_array


#: the longest ControlCommand.reason kept (the wire's default string limit is 256)
MAX_REASON_CHARS = 240


@message
@dataclass(frozen=True, eq=False)
class ControlCommand:
    """The input u[t] for tick ``tick`` (answers the SimState of that tick).

    ``u`` follows ``model``: double integrator (dvx, dvy) or bicycle (v [m/s], psi [rad]).
    ``degraded`` with a ``reason`` marks a braking command after a failed or infeasible
    solve (fail safe). ``fdii_seq`` is the LiDAR frame whose unsafe region was used.
    """

    KIND = "ControlCommand"
    vehicle_id: str
    tick: int
    stamp_ns: int
    model: str
    u: np.ndarray
    degraded: bool = False
    reason: str = ""
    solve_ms: float = 0.0
    fdii_seq: int = -1
    lidar_seq: int = -1
    """Seq of the newest LiDAR frame this vehicle had processed when it sent the command."""

    def __post_init__(self) -> None:
        check_vehicle_id(self.vehicle_id)
        if self.model not in CONTROL_MODELS:
            raise ValueError(f"ControlCommand.model {self.model!r} not in {CONTROL_MODELS}")
        object.__setattr__(self, "u", np.asarray(self.u, dtype=np.float64).reshape(-1))
        # the reason is for people; cut to what the wire carries, so that a long one (an
        # exception's text) never gets a braking command refused on decode
        if len(self.reason) > MAX_REASON_CHARS:
            object.__setattr__(self, "reason", self.reason[:MAX_REASON_CHARS - 3] + "...")

    def to_body(self) -> dict[str, Any]:
        return {"vehicle_id": self.vehicle_id, "tick": self.tick, "stamp_ns": self.stamp_ns,
                "model": self.model, "u": pack_array(self.u), "degraded": self.degraded,
                "reason": self.reason, "solve_ms": self.solve_ms, "fdii_seq": self.fdii_seq,
                "lidar_seq": self.lidar_seq}

    @classmethod
    def from_body(cls, r: Reader) -> "ControlCommand":
        return cls(_vid(r), r.int("tick", 0, 2**63 - 1), r.int("stamp_ns", 0, 2**63 - 1),
                   r.str("model", CONTROL_MODELS), r.array("u", np.float64, (None,), max_elements=8,
                                                           lo=-1e3, hi=1e3),
                   r.bool("degraded"), r.str("reason"), r.float("solve_ms", 0.0, 1e7),
                   r.int("fdii_seq", -1, 2**63 - 1, default=-1), r.int("lidar_seq", -1, 2**63 - 1, default=-1))
