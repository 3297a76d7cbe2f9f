"""Every Zenoh key expression of the product, built and parsed in this one module.

The schema version is part of each key (``v2v/v1/...``, ``sim/v1/...``), so peers speaking
an incompatible contract never meet on the same keys (the same trick as ROS 2 ``rmw_zenoh``
type hashes).

==========================================  =====================  ===========================
key                                         from -> to             payload
==========================================  =====================  ===========================
``v2v/v1/veh/{id}/scan``                    vehicle -> anyone      ScanFrame (put + queryable)
``v2v/v1/veh/{id}/occupied``                vehicle -> anyone      OccupiedAreas
``v2v/v1/veh/{id}/fdii``                    vehicle -> anyone      FdiiReport
``v2v/v1/veh/{id}/cmd``                     vehicle -> harness     ControlCommand
``v2v/v1/veh/{id}/status``                  vehicle -> anyone      VehicleStatus (queryable)
``v2v/v1/alive/{id}``                       vehicle liveliness     (token, no payload)
``sim/v1/veh/{id}/lidar``                   harness -> vehicle     SimLidar
``sim/v1/veh/{id}/state``                   harness -> vehicle     SimState
``sim/v1/map``                              harness -> vehicles    SimMap (queryable)
``sim/v1/clock``                            harness -> anyone      SimClock
==========================================  =====================  ===========================
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from proto.errors import WireError
from proto.wire import SCHEMA_VERSION

V2V_PREFIX = f"v2v/v{SCHEMA_VERSION}"
SIM_PREFIX = f"sim/v{SCHEMA_VERSION}"

#: Vehicle ids are key-expression chunks: no '/', '*', '$', '?', '#'.
_ID_RE = re.compile(r"^[A-Za-z0-9_-]{1,32}$")

VEHICLE_TOPICS = ("scan", "occupied", "fdii", "cmd", "status")
SIM_VEHICLE_TOPICS = ("lidar", "state")


def check_vehicle_id(vehicle_id: str) -> str:
    """Return ``vehicle_id`` if it is a valid id (1-32 of ``[A-Za-z0-9_-]``), else raise ValueError."""
    if not isinstance(vehicle_id, str) or not _ID_RE.match(vehicle_id):
        raise ValueError(f"invalid vehicle id {vehicle_id!r}: use 1-32 characters of [A-Za-z0-9_-]")
    return vehicle_id


def vehicle_key(vehicle_id: str, topic: str) -> str:
    """``v2v/v1/veh/{id}/{topic}`` for one of :data:`VEHICLE_TOPICS`."""
    if topic not in VEHICLE_TOPICS:
        raise ValueError(f"unknown vehicle topic {topic!r}")
    return f"{V2V_PREFIX}/veh/{check_vehicle_id(vehicle_id)}/{topic}"


def alive_key(vehicle_id: str) -> str:
    """Liveliness token key ``v2v/v1/alive/{id}``."""
    return f"{V2V_PREFIX}/alive/{check_vehicle_id(vehicle_id)}"


def sim_vehicle_key(vehicle_id: str, topic: str) -> str:
    """``sim/v1/veh/{id}/{topic}`` for one of :data:`SIM_VEHICLE_TOPICS`."""
    if topic not in SIM_VEHICLE_TOPICS:
        raise ValueError(f"unknown sim topic {topic!r}")
    return f"{SIM_PREFIX}/veh/{check_vehicle_id(vehicle_id)}/{topic}"


SIM_MAP_KEY = f"{SIM_PREFIX}/map"
SIM_CLOCK_KEY = f"{SIM_PREFIX}/clock"
ALIVE_WILDCARD = f"{V2V_PREFIX}/alive/*"
V2V_WILDCARD = f"{V2V_PREFIX}/**"
SIM_WILDCARD = f"{SIM_PREFIX}/**"


def all_vehicle_topic_wildcard(topic: str) -> str:
    """``v2v/v1/veh/*/{topic}``: one topic of every vehicle."""
    if topic not in VEHICLE_TOPICS:
        raise ValueError(f"unknown vehicle topic {topic!r}")
    return f"{V2V_PREFIX}/veh/*/{topic}"


def all_cmd_wildcard() -> str:
    return all_vehicle_topic_wildcard("cmd")


@dataclass(frozen=True)
class ParsedKey:
    """A parsed vehicle key: which family (``v2v``/``sim``), which vehicle, which topic."""

    family: str
    vehicle_id: str
    topic: str


def parse_key(key: str) -> ParsedKey:
    """Inverse of :func:`vehicle_key`, :func:`sim_vehicle_key` and :func:`alive_key`.

    Raises WireError (cause ``"params"``) for any other key, including other schema versions.
    """
    parts = str(key).split("/")
    if len(parts) == 5 and parts[2] == "veh":
        fam = f"{parts[0]}/{parts[1]}"
        if fam == V2V_PREFIX and parts[4] in VEHICLE_TOPICS and _ID_RE.match(parts[3]):
            return ParsedKey("v2v", parts[3], parts[4])
        if fam == SIM_PREFIX and parts[4] in SIM_VEHICLE_TOPICS and _ID_RE.match(parts[3]):
            return ParsedKey("sim", parts[3], parts[4])
    if len(parts) == 4 and f"{parts[0]}/{parts[1]}" == V2V_PREFIX and parts[2] == "alive" \
            and _ID_RE.match(parts[3]):
        return ParsedKey("v2v", parts[3], "alive")
    raise WireError(f"not a key of this contract (schema v{SCHEMA_VERSION}): {key!r}", "params")


def all_keys(vehicle_ids: list[str]) -> list[str]:
    """Every concrete key the product uses for these vehicles (documentation and ACLs)."""
    keys: list[str] = [SIM_MAP_KEY, SIM_CLOCK_KEY]
    for v in vehicle_ids:
        keys += [vehicle_key(v, t) for t in VEHICLE_TOPICS]
        keys.append(alive_key(v))
        keys += [sim_vehicle_key(v, t) for t in SIM_VEHICLE_TOPICS]
    return keys


# --- the neighbour scan query: v2v/v1/veh/{id}/scan?stamp=<ns>;roi=<xmin>,<ymin>,<xmax>,<ymax>

MAX_PARAMS_CHARS = 512


@dataclass(frozen=True)
class ScanQuery:
    """A neighbour's request: the frame nearest ``stamp_ns``, cropped to the columns that
    see the world-frame box ``roi_m = (xmin, ymin, xmax, ymax)`` (None: the whole scan)."""

    stamp_ns: int
    roi_m: tuple[float, float, float, float] | None = None

    def to_parameters(self) -> str:
        s = f"stamp={int(self.stamp_ns)}"
        if self.roi_m is not None:
            s += ";roi=" + ",".join(f"{v:.3f}" for v in self.roi_m)
        return s


def parse_scan_query(parameters: str, max_abs_coord_m: float = 1e6) -> ScanQuery:
    """Strict parser for the scan query's parameters; WireError (``"params"``) on anything odd."""
    import math

    if not isinstance(parameters, str):
        raise WireError("query parameters must be a string", "params")
    if len(parameters) > MAX_PARAMS_CHARS:
        raise WireError(f"query parameters longer than {MAX_PARAMS_CHARS} chars", "params")
    fields: dict[str, str] = {}
    for part in parameters.split(";") if parameters else []:
        if not part:
            continue
        name, sep, value = part.partition("=")
        if not sep or name not in ("stamp", "roi") or name in fields:
            raise WireError(f"bad query parameter {part[:40]!r} (expected stamp=..;roi=..)", "params")
        fields[name] = value
    if "stamp" not in fields:
        raise WireError("query needs stamp=<ns>", "params")
    s = fields["stamp"]
    if not (s.isascii() and s.isdigit()) or len(s) > 20:
        raise WireError(f"stamp must be a non-negative integer of ns, got {s[:40]!r}", "params")
    stamp = int(s)
    if stamp >= 2**63:
        raise WireError("stamp out of range", "params")
    roi = None
    if "roi" in fields:
        try:
            vals = tuple(float(v) for v in fields["roi"].split(","))
        except ValueError:
            raise WireError(f"roi must be 4 numbers, got {fields['roi'][:60]!r}", "params") from None
        if len(vals) != 4 or not all(math.isfinite(v) and abs(v) <= max_abs_coord_m for v in vals):
            raise WireError("roi must be 4 finite numbers xmin,ymin,xmax,ymax", "params")
        if vals[0] > vals[2] or vals[1] > vals[3]:
            raise WireError("roi needs xmin <= xmax and ymin <= ymax", "params")
        roi = (vals[0], vals[1], vals[2], vals[3])
    return ScanQuery(stamp, roi)
