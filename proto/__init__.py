"""The wire contract: message dataclasses, msgpack envelope, key expressions, scan codec.

No Zenoh import here: everything is plain data so that the same pipeline runs in one
process and across processes.
"""

from proto.control import ControlCommand
from proto.envelope import decode, encode, open_envelope, registered_kinds
from proto.errors import WireError
from proto.fdii import ATTACK_CLASSES, FdiiReport, UnsafePolygon, Verdict
from proto.occupied import OccupiedArea, OccupiedAreas
from proto.scan import BodySize, Pose, ScanFrame, SensorModel
from proto.sim import SimClock, SimLidar, SimMap, SimState, Wall
from proto.wire import SCHEMA_VERSION, WireLimits

__all__ = [
    "ATTACK_CLASSES", "BodySize", "ControlCommand", "FdiiReport", "OccupiedArea", "OccupiedAreas",
    "Pose", "SCHEMA_VERSION", "ScanFrame", "SensorModel", "SimClock", "SimLidar", "SimMap",
    "SimState", "UnsafePolygon", "Verdict", "Wall", "WireError", "WireLimits", "decode", "encode",
    "open_envelope", "registered_kinds",
]
