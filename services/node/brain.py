"""The vehicle's brain: everything one vehicle does per frame, as plain functions of bytes.

The same object runs inside the Zenoh node (:mod:`services.node.node`) and in the
in-process runner (:mod:`services.inprocess`), and both feed it the same encoded messages,
so the two give the same verdicts. Data flow per LiDAR frame (DESIGN.md section 2)::

    SimLidar -> encode ScanFrame (codec) -> perceive own scan -> OccupiedAreas
             -> plan neighbour queries (range, view overlap, ROI)
             -> neighbours' ScanFrames (or none: late/missing) -> FDII -> FdiiReport
    SimState -> MPC-DCBF on the latest unsafe region -> ControlCommand

Every decode goes through the strict wire contract; bad input raises WireError to the
shell, which counts it. Missing evidence never removes an obstacle (the FDII marks it
UNVERIFIED and keeps it in the unsafe region).
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from proto import keys
from proto.control import ControlCommand
from proto.envelope import decode, encode
from proto.errors import WireError
from proto.fdii import FdiiReport
from proto.occupied import OccupiedAreas
from proto.scan import ScanFrame
from proto.scan_codec import encode_scan
from proto.sim import SimLidar, SimMap, SimState
from services.node.fdii_adapter import FdiiStage, neighbour_view
from services.node.frames import FrameRing, StoredFrame, column_window, crop, direct_window, mm_box, window_view
from services.node.localisation import own_frame, pose_at_stamp
from services.node.plausibility import Plausibility
from services.perception.geometry import oriented_rectangle

log = logging.getLogger("v2v.vehicle")


#: Secure mode: a neighbour's message more than this far from our clock is stale/future [s].
FRESHNESS_WINDOW_S = 2.0
#: How much further than k sigma the ego pose may lie from the shared one before it is
#: counted (the shared pose's odometry step over the lag, rounding) [m].
EGO_SLACK_M = 0.5


class QueryRefused(Exception):
    """A neighbour's scan query we cannot answer; ``cause`` is counted, text is replied."""

    def __init__(self, message: str, cause: str) -> None:
        super().__init__(message)
        self.cause = cause


@dataclass(frozen=True)
class VehicleConfig:
    """A vehicle's behaviour; validated at start-up."""

    vehicle_id: str
    comm_range_m: float = 100.0
    """Neighbours further than this are not asked [m]."""
    query_deadline_s: float = 0.040
    """Answers arriving later than this after our frame are ignored (-> UNVERIFIED) [s]."""
    history_s: float = 1.0
    """How long our own frames are kept for neighbours' queries [s]."""
    codec_step_m: float = 0.01
    """Range quantisation of the scan codec [m] (error <= step/2)."""
    roi_margin_m: float = 4.0
    """Margin around our boxes and residual clusters in the region we ask about [m]."""
    max_stamp_skew_s: float = 0.05
    """A neighbour frame further than this from our stamp is stale: not used [s]. Half a
    10 Hz LiDAR period: the neighbour's frame from the period before (100 ms older, what a
    late neighbour would otherwise answer with) is never evidence, since a car that moved
    in those 100 ms would be "seen through" where our scan has it (no motion bound enters
    the tolerances). Unsynchronised sensors up to 50 ms apart are still paired; that motion
    is not bounded either."""
    prefetch_margin_m: float = 2.0
    """Early query: before perceiving a frame we already ask for the previous frame's ROI
    grown by this much (what we and the obstacles move in one LiDAR period); an answer
    that does not cover the new ROI is asked again (see ``VehicleBrain.covers``) [m]."""
    max_neighbours: int = 0
    """Ask at most this many neighbours per frame, nearest first (0: every neighbour in range
    with a view). Fewer answers cost less CPU and bandwidth in dense traffic; what only the
    others could see stays UNVERIFIED (never "no obstacle")."""
    prefetch: bool = True
    """Send the early query at all (False: ask only after perceiving, one round trip more)."""
    controller: str = "auto"
    """``auto`` (the model the harness reports), or ``none``."""

    def __post_init__(self) -> None:
        keys.check_vehicle_id(self.vehicle_id)
        checks = {"comm_range_m": (1.0, 10_000.0), "query_deadline_s": (0.001, 5.0),
                  "history_s": (0.05, 60.0), "codec_step_m": (0.001, 0.1),
                  "roi_margin_m": (0.0, 50.0), "prefetch_margin_m": (0.0, 50.0),
                  "max_stamp_skew_s": (0.0, 10.0)}
        for name, (lo, hi) in checks.items():
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"VehicleConfig.{name}={v!r} must be in [{lo}, {hi}]")
        if isinstance(self.max_neighbours, bool) or not isinstance(self.max_neighbours, int) \
                or not 0 <= self.max_neighbours <= 1000:
            raise ValueError(f"VehicleConfig.max_neighbours={self.max_neighbours!r} must be an integer in [0, 1000]")
        if not isinstance(self.prefetch, bool):
            raise ValueError("VehicleConfig.prefetch must be true or false")
        if self.controller not in ("auto", "none"):
            raise ValueError("VehicleConfig.controller must be 'auto' or 'none'")


@dataclass
class OwnFrame:
    """Our frame in flight: the raw scan, what we published, and what we ask about."""

    lidar: SimLidar
    stored: StoredFrame
    occupied: OccupiedAreas
    occupied_bytes: bytes
    perception: Any
    roi_m: tuple[float, float, float, float] | None
    """What to ask neighbours about; None: nothing to verify this frame."""
    t_received: float = field(default_factory=time.perf_counter)
    encode_kw: dict = field(default_factory=dict)
    own: SimLidar | None = None
    """``lidar`` in the vehicle's own frame (localisation.own_frame), what it perceived and
    what its FDII runs on; None: the same as ``lidar``."""

    @property
    def own_lidar(self) -> SimLidar:
        return self.lidar if self.own is None else self.own

    @property
    def scan_bytes(self) -> bytes:
        """The full compressed scan as published on ``v2v/v1/veh/<id>/scan`` (encoded on
        first use: the node sends its queries first, then publishes it while they fly)."""
        return encode(self.stored.full, **self.encode_kw)


@dataclass(frozen=True)
class Outgoing:
    """A message and its encoding, ready to publish."""

    msg: Any
    data: bytes


class VehicleBrain:
    """One vehicle's logic; not thread-safe except :meth:`answer_query` (uses the ring)."""

    def __init__(self, config: VehicleConfig, fdii: FdiiStage | None = None,
                 controller_factory=None) -> None:
        self.config = config
        self.vehicle_id = config.vehicle_id
        self.ring = FrameRing(config.history_s)
        self.fdii = fdii or FdiiStage()
        self.static_map: SimMap | None = None
        self.neighbour_poses: dict[str, tuple[int, float, float]] = {}
        self.counters: Counter[str] = Counter()
        self.plausible = Plausibility()
        self.last_report: FdiiReport | None = None
        self._controller_factory = controller_factory
        self._controller = None
        self._encode_kw: dict[str, Any] = {}
        self._verifier = None
        self._latest_lidar_seq = -1
        self._latest_stamp_ns = -1
        self._body = None
        self._guard = None
        self._last_roi: tuple[float, float, float, float] | None = None

    def set_codec(self, encode_kw: dict[str, Any], verifier=None) -> None:
        """Secure mode (issue 8): sign what we send; accept neighbours' messages only if
        signed by the vehicle they claim to be from, and fresh (stamp window around our
        own clock, per-sender ordering)."""
        from proto.auth import FreshnessGuard

        self._encode_kw = dict(encode_kw)
        self._verifier = verifier
        self._guard = FreshnessGuard(window_ns=int(FRESHNESS_WINDOW_S * 1e9)) if verifier is not None else None

    def warm_up(self) -> float:
        """Run the whole frame pipeline once on a synthetic scan (imports, caches, first-call
        costs) so the first real frame meets the query deadline. Returns the time taken [s]."""
        from proto.scan import BodySize, Pose, SensorModel

        t0 = time.perf_counter()
        columns = 1800
        sensor = SensorModel(np.radians(np.linspace(10.0, -30.0, 32)), -math.pi, 2 * math.pi / columns, columns,
                             50.0, 0.06)
        el = sensor.elevation_rad[:, None]
        ranges = np.where(el < 0, 1.8 / np.sin(-np.minimum(el, -1e-3)), np.nan) * np.ones((1, columns))
        ranges = np.where(ranges > 50.0, np.nan, ranges).astype(np.float32)
        ranges[20:32, 0:20] = 8.0  # something to detect ahead
        me = VehicleBrain(VehicleConfig("warmup"), FdiiStage(self.fdii.config))
        nb = VehicleBrain(VehicleConfig("warmup2"), FdiiStage(self.fdii.config))
        m = encode(SimMap())
        for b, x in ((me, 0.0), (nb, 15.0)):
            b.on_map(m)
            b._frame = b.on_lidar(encode(SimLidar(b.vehicle_id, 0, 0, Pose(x, 0, 1.8, 0), Pose(x, 0, 0, 0),
                                                 BodySize(), sensor, ranges)))
        params = me.plan_queries(me._frame, ["warmup2"])
        replies = {n: nb.answer_query(p) for n, p in params}
        me.on_neighbour_replies(me._frame, replies, [])
        return time.perf_counter() - t0

    def _decode_v2v(self, data: bytes, expect: type, expect_vehicle: str | None = None, ordered: bool = True):
        """Strict decode; in secure mode also signature, signer == sender, freshness."""
        if self._verifier is None:
            msg = decode(data, expect)
            if expect_vehicle is not None and msg.vehicle_id != expect_vehicle:
                raise WireError(f"{expect.KIND} from {msg.vehicle_id!r} on {expect_vehicle!r}'s key", "mismatch")
            return msg
        from proto.auth import decode_authenticated

        now = self._latest_stamp_ns if self._latest_stamp_ns >= 0 else None
        return decode_authenticated(data, expect, self._verifier, self._guard if now is not None else None,
                                    now or 0, expect_vehicle=expect_vehicle, ordered=ordered)

    # ---- inputs from the harness ------------------------------------------------------
    def on_map(self, data: bytes) -> None:
        self.static_map = decode(data, SimMap)

    def on_lidar(self, data: bytes) -> OwnFrame | None:
        """Our own scan: store it (encoded for the V2V link on first use), perceive it."""
        lidar = self.receive_lidar(data)
        return None if lidar is None else self.perceive_frame(lidar)

    def receive_lidar(self, data: bytes) -> SimLidar | None:
        """Decode and store our own scan (neighbours may ask for it from now on); None
        before the default map arrived."""
        lidar: SimLidar = decode(data, SimLidar)
        if lidar.vehicle_id != self.vehicle_id:
            raise WireError(f"SimLidar for {lidar.vehicle_id} on {self.vehicle_id}'s key", "params")
        lidar = pose_at_stamp(lidar)           # the lagged localisation estimate, at the stamp
        if self.static_map is None:
            self.counters["lidar_before_map"] += 1
            return None
        step = self.config.codec_step_m

        def full() -> ScanFrame:
            return ScanFrame(self.vehicle_id, lidar.seq, lidar.stamp_ns, lidar.pose, lidar.body_pose, lidar.body,
                             lidar.sensor, encode_scan(lidar.ranges_m, lidar.extra_points_m, step),
                             0, lidar.sensor.columns)
        stored = StoredFrame(lidar, full)
        self.ring.append(stored)
        self._latest_lidar_seq = lidar.seq
        self._latest_stamp_ns = lidar.stamp_ns
        self._body = lidar.body
        return lidar

    def perceive_frame(self, lidar: SimLidar) -> OwnFrame:
        """Perception of our stored scan: occupied areas and the region we ask about."""
        stored = self.ring.nearest(lidar.stamp_ns)
        if stored is None or stored.lidar is not lidar:
            raise ValueError("perceive_frame: give it the frame receive_lidar returned")
        own = own_frame(lidar)
        if own is not lidar:
            self._check_ego(lidar, own)
        perception, occupied = self.fdii.perceive_own(own, self.static_map)
        if own is not lidar:   # what we publish carries the pose we share, as our scan does
            occupied = replace(occupied, pose=lidar.pose)
        roi = self._roi(occupied, lidar, own)
        self._last_roi = roi
        return OwnFrame(lidar, stored, occupied, encode(occupied, **self._encode_kw), perception, roi,
                        encode_kw=self._encode_kw, own=None if own is lidar else own)

    def _check_ego(self, shared: SimLidar, own: SimLidar) -> None:
        """Count (and log once) an ego pose further from the shared pose than the stated error
        allows (k sigma plus ``EGO_SLACK_M``): the two frames would then disagree, e.g. a
        harness that mixes up vehicles. The own frame is still used: it is the frame of the
        state the controller steers by."""
        bound = self.fdii.config.perception.k_sigma * shared.sensor.pose_position_stddev_m + EGO_SLACK_M
        d = math.hypot(own.pose.x_m - shared.pose.x_m, own.pose.y_m - shared.pose.y_m)
        if d > bound:
            self.counters["ego_pose_far_from_shared"] += 1
            if self.counters["ego_pose_far_from_shared"] == 1:
                log.warning("%s: ego pose %.2f m from the shared pose (bound %.2f m)", self.vehicle_id, d, bound)

    def _roi(self, occupied: OccupiedAreas, lidar: SimLidar | None = None, own: SimLidar | None = None
             ) -> tuple[float, float, float, float] | None:
        """World box we ask neighbours about: our occupied areas (obstacles and residual
        clusters with their shadows, the reported bodies and what they hide), plus a margin.
        None when there is nothing to verify (no area at all): no query is needed.

        With a stated error on the pose we share (``lidar``'s) the box also covers our own body,
        where our own frame (``own``, localisation.own_frame; default ``lidar``) has it: a
        neighbour's returns on it register its scan to our frame (services.fdii.registration)."""
        if not occupied.areas:
            return None
        polys = [a.polygon_m for a in occupied.areas]
        s = None if lidar is None else lidar.sensor
        if s is not None and lidar.body is not None and (s.pose_position_stddev_m > 0 or s.pose_yaw_stddev_rad > 0):
            bp = (own or lidar).body_pose
            polys.append(oriented_rectangle(np.array([bp.x_m, bp.y_m]), lidar.body.length_m, lidar.body.width_m,
                                            bp.yaw_rad))
        allp = np.vstack(polys)
        m = self.config.roi_margin_m
        return mm_box((float(allp[:, 0].min() - m), float(allp[:, 1].min() - m),
                       float(allp[:, 0].max() + m), float(allp[:, 1].max() + m)))

    def on_neighbour_occupied(self, data: bytes, sender: str | None = None) -> None:
        """Track neighbours' positions from their published occupied areas (``sender``:
        the vehicle whose key it arrived on; a message from anyone else is refused)."""
        occ: OccupiedAreas = self._decode_v2v(data, OccupiedAreas, expect_vehicle=sender)
        if occ.vehicle_id == self.vehicle_id:
            return
        self.neighbour_poses[occ.vehicle_id] = (occ.stamp_ns, occ.pose.x_m, occ.pose.y_m)

    # ---- neighbour queries --------------------------------------------------------------
    def plan_queries(self, frame: OwnFrame, alive: list[str]) -> list[tuple[str, str]]:
        """Which neighbours to ask, and the query parameters (stamp + ROI).

        Not asked: neighbours beyond ``comm_range_m`` or whose LiDAR cannot reach our ROI
        (no view overlap). A neighbour whose position we do not know yet is asked.
        """
        if frame.roi_m is None:
            return []
        return self._plans(frame.lidar, frame.roi_m, alive)

    def plan_prefetch(self, lidar: SimLidar, alive: list[str]) -> list[tuple[str, str]]:
        """The early queries for our new frame, sent before we perceive it: the previous
        frame's ROI grown by ``prefetch_margin_m`` (none on the first frame, after a frame
        with nothing to verify, or with ``prefetch`` off). An answer counts only if it
        covers the ROI of the frame as perceived (:meth:`covers`); else it is asked again."""
        if not self.config.prefetch or self._last_roi is None:
            return []
        m = self.config.prefetch_margin_m
        x0, y0, x1, y1 = self._last_roi
        return self._plans(lidar, mm_box((x0 - m, y0 - m, x1 + m, y1 + m)), alive)

    def covers(self, data: bytes, frame: OwnFrame, nb: str) -> bool:
        """Whether ``nb``'s early answer (bytes of its ScanFrame) is its frame for our
        stamp and holds every column of its scan that sees our ROI: the columns it would
        send for the ROI itself (column_window from the pose it reports, on the ROI as it
        goes over the wire). False for an answer that does not decode or is another frame
        (it is asked again; the second answer's errors are counted where it is used).
        on_neighbour_replies cuts a covering answer down to those columns."""
        try:
            sf: ScanFrame = self._decode_v2v(data, ScanFrame, expect_vehicle=nb, ordered=False)
        except WireError:
            return False
        if sf.stamp_ns != frame.lidar.stamp_ns:
            return False
        if frame.roi_m is None:
            return True
        if sf.column_count >= sf.sensor.columns:
            return True
        w = direct_window(sf, frame.roi_m)
        return w is not None and w[2] + w[1] <= sf.column_count

    def _plans(self, lidar: SimLidar, roi_m: tuple[float, float, float, float],
               alive: list[str]) -> list[tuple[str, str]]:
        from proto.keys import ScanQuery

        params = ScanQuery(lidar.stamp_ns, roi_m).to_parameters()
        me = lidar.pose
        out = []
        for nb in alive:
            if nb == self.vehicle_id:
                continue
            known = self.neighbour_poses.get(nb)
            if known is not None:
                d = math.hypot(known[1] - me.x_m, known[2] - me.y_m)
                if d > self.config.comm_range_m:
                    self.counters["skip_out_of_comm_range"] += 1
                    continue
                x0, y0, x1, y1 = roi_m
                dx = max(x0 - known[1], 0.0, known[1] - x1)
                dy = max(y0 - known[2], 0.0, known[2] - y1)
                if math.hypot(dx, dy) > lidar.sensor.max_range_m * 2.0:
                    self.counters["skip_no_view_overlap"] += 1
                    continue
            out.append((nb, params))
        k = self.config.max_neighbours
        if k and len(out) > k:
            def dist(item: tuple[str, str]) -> float:   # a neighbour whose position we do not know goes last
                known = self.neighbour_poses.get(item[0])
                return math.inf if known is None else math.hypot(known[1] - me.x_m, known[2] - me.y_m)
            out = sorted(out, key=lambda it: (dist(it), it[0]))[:k]
            self.counters["skip_max_neighbours"] += 1
        return out

    def answer_query(self, parameters: str, wait_s: float = 0.0) -> bytes:
        """Our frame nearest the requested stamp, cropped to the columns that see the ROI."""
        try:
            q = keys.parse_scan_query(parameters)
        except WireError as e:
            raise QueryRefused(f"bad parameters: {e}", "params") from None
        stored = self.ring.nearest(q.stamp_ns, wait_s=wait_s)
        if stored is None:
            raise QueryRefused(f"no frame near stamp {q.stamp_ns}", "no_frame")
        lidar = stored.lidar
        if abs(lidar.stamp_ns - q.stamp_ns) > self.config.max_stamp_skew_s * 1e9:
            raise QueryRefused(f"no frame within {self.config.max_stamp_skew_s} s of {q.stamp_ns}", "no_frame")
        start, count = column_window(lidar, q.roi_m)
        if count >= lidar.sensor.columns:
            frame = stored.full
        else:
            ranges, extra = crop(lidar, start, count)
            frame = ScanFrame(self.vehicle_id, lidar.seq, lidar.stamp_ns, lidar.pose, lidar.body_pose,
                              lidar.body, lidar.sensor, encode_scan(ranges, extra, self.config.codec_step_m),
                              start, count)
        return encode(frame, **self._encode_kw)

    def on_neighbour_replies(self, frame: OwnFrame, replies: dict[str, bytes],
                             missing: list[str]) -> Outgoing:
        """Decode the neighbours' answers, check them, run FDII, keep the unsafe region."""
        views = []
        missing = list(missing)
        for nb, data in sorted(replies.items()):
            try:
                sf: ScanFrame = self._decode_v2v(data, ScanFrame, expect_vehicle=nb, ordered=False)
                self.plausible.check_reply(sf, nb, frame.lidar, self.config.max_stamp_skew_s)
                views.append(window_view(neighbour_view(sf), sf, frame.roi_m))
            except WireError as e:
                self.counters[f"bad_reply_{e.cause}"] += 1
                missing.append(nb)
                continue
            self.neighbour_poses[nb] = (sf.stamp_ns, sf.pose.x_m, sf.pose.y_m)
        report = self.fdii.assess(frame.own_lidar, frame.perception, views, missing, self.static_map)
        self.last_report = report
        return Outgoing(report, encode(report, **self._encode_kw))

    # ---- control ------------------------------------------------------------------------
    @property
    def fdii_seq(self) -> int:
        """Seq of the newest frame whose FDII is done (-1: none yet)."""
        return self.last_report.seq if self.last_report is not None else -1

    def peek_state(self, data: bytes) -> SimState:
        st: SimState = decode(data, SimState)
        if st.vehicle_id != self.vehicle_id:
            raise WireError(f"SimState for {st.vehicle_id} on {self.vehicle_id}'s key", "params")
        return st

    def on_state(self, data: bytes) -> Outgoing | None:
        """One control tick: MPC-DCBF on the latest unsafe region (brake if it fails).

        Runs in the node's control thread: it only reads ``last_report`` (replaced, never
        mutated, by the perception thread)."""
        st = self.peek_state(data)
        model = "none" if self.config.controller == "none" else st.model
        if model == "none":
            u, degraded, reason, solve_ms = np.zeros(0), False, "", 0.0
        else:
            ctrl = self._get_controller(model)
            report = self.last_report
            try:
                polygons, moving = self.fdii.unsafe_polygons(report, st, self.static_map)
            except Exception as exc:  # noqa: BLE001 -- fail safe: no unsafe region, no driving on
                self.counters["control_input_error"] += 1
                if self.counters["control_input_error"] == 1:
                    log.exception("%s: the unsafe region for the controller failed", self.vehicle_id)
                res = ctrl.brake(st.x, f"internal error building the unsafe region: {type(exc).__name__}: {exc}")
            else:
                age_s = 0.0 if report is None else (st.stamp_ns - report.stamp_ns) * 1e-9
                before = getattr(ctrl, "internal_errors", 0)
                res = ctrl.step(st.x, polygons, st.goal_m, moving, age_s)
                if getattr(ctrl, "internal_errors", 0) > before:   # it braked on a bug: count it, say it once
                    self.counters["control_internal_error"] += 1
                    if self.counters["control_internal_error"] == 1:
                        log.error("%s: controller braked on an internal error: %s", self.vehicle_id, res.reason)
            u, degraded, reason, solve_ms = res.u, res.degraded, res.reason, res.solve_ms
        return self._command(st, model, u, degraded, reason, solve_ms)

    def _command(self, st: SimState, model: str, u: np.ndarray, degraded: bool, reason: str,
                 solve_ms: float) -> Outgoing:
        """The ControlCommand answering state ``st``, encoded."""
        cmd = ControlCommand(self.vehicle_id, st.tick, st.stamp_ns, model, u, degraded, reason, solve_ms,
                             self.last_report.seq if self.last_report is not None else -1,
                             self._latest_lidar_seq)
        return Outgoing(cmd, encode(cmd, **self._encode_kw))

    def brake_command(self, data: bytes, reason: str) -> Outgoing | None:
        """A degraded braking command for the SimState ``data``, for a control tick that failed
        past the controller's own fail-safe (the node's shell); None if even that cannot be
        built (the failure is counted there)."""
        try:
            st = self.peek_state(data)
            model = st.model
            if self.config.controller == "none" or model == "none":
                return None
            return self._command(st, model, self._get_controller(model).brake(st.x, reason).u, True, reason, 0.0)
        except Exception:  # noqa: BLE001 -- the caller has counted and logged the tick's failure
            return None

    def _get_controller(self, model: str):
        if self._controller is None or self._controller[0] != model:
            if self._controller_factory is not None:
                ctrl = self._controller_factory(model)
            else:
                from services.control import MpcConfig, SafeController

                # the whole car stays out: a disc of the body's half-diagonal around the
                # reference point covers the footprint at any heading
                ego_radius = 0.5 * math.hypot(self._body.length_m, self._body.width_m) if self._body else 2.6
                ctrl = SafeController(MpcConfig(model=model, ego_radius_m=ego_radius))
            self._controller = (model, ctrl)
        return self._controller[1]

    def status(self, shell_counters: Counter | None = None, alive: list[str] | None = None) -> dict:
        c = Counter(self.counters)
        if shell_counters:
            c.update(shell_counters)
        return {"vehicle_id": self.vehicle_id, "counters": dict(c), "alive": alive or [],
                "latest_lidar_seq": self._latest_lidar_seq,
                "last_class": self.last_report.attack_class if self.last_report else None}

    def status_bytes(self, shell_counters: Counter | None = None, alive: list[str] | None = None) -> bytes:
        import json

        return json.dumps(self.status(shell_counters, alive)).encode()
