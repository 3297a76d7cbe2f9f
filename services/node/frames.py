"""The vehicle's own recent frames: a one-second ring buffer and column cropping.

A neighbour's query names a stamp and a world-frame region of interest; the answer is the
frame nearest that stamp cropped to the columns whose rays can reach the region (less to
send than the full scan, and exactly the rays that carry evidence about the region).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable

import numpy as np

from proto.scan import ScanFrame
from proto.sim import SimLidar


def column_window(lidar: SimLidar, roi_m: tuple[float, float, float, float] | None,
                  margin_columns: int = 2) -> tuple[int, int]:
    """Columns ``(start, count)`` of ``lidar.sensor`` whose azimuths cover ``roi_m``.

    The ROI is an axis-aligned world box (xmin, ymin, xmax, ymax). From outside a convex
    region every ray that meets it lies within the arc spanned by its corners (< pi), so
    the window is that arc plus a margin. A sensor inside the ROI gets the full scan.
    """
    s = lidar.sensor
    if roi_m is None:
        return 0, s.columns
    xmin, ymin, xmax, ymax = roi_m
    px, py, yaw = lidar.pose.x_m, lidar.pose.y_m, lidar.pose.yaw_rad
    if xmin <= px <= xmax and ymin <= py <= ymax:
        return 0, s.columns
    corners = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax]])
    ang = np.arctan2(corners[:, 1] - py, corners[:, 0] - px) - yaw
    ref = math.atan2((ymin + ymax) / 2 - py, (xmin + xmax) / 2 - px) - yaw
    d = (ang - ref + math.pi) % (2 * math.pi) - math.pi
    lo, hi = ref + float(d.min()), ref + float(d.max())
    step = s.azimuth_step_rad
    c_lo = math.floor((lo - s.azimuth_start_rad) / step) - margin_columns
    c_hi = math.ceil((hi - s.azimuth_start_rad) / step) + margin_columns
    count = c_hi - c_lo + 1
    if count >= s.columns:
        return 0, s.columns
    return c_lo % s.columns, count


def crop(lidar: SimLidar, start: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Ranges of columns ``start .. start+count-1`` (wrapping) and the off-grid returns
    whose azimuth falls inside that window (none is dropped inside it)."""
    s = lidar.sensor
    cols = (start + np.arange(count)) % s.columns
    ranges = lidar.ranges_m[:, cols]
    extra = lidar.extra_points_m
    if count >= s.columns or extra.shape[0] == 0:
        return ranges, extra
    return ranges, _extra_in_window(extra, s, start, count)


def _extra_in_window(extra: np.ndarray, s, start: int, count: int) -> np.ndarray:  # noqa: ANN001
    """The off-grid returns (sensor frame) whose azimuth falls in columns ``start ..
    start+count-1`` (half a column of slack at the far end: none is dropped inside it)."""
    az = np.arctan2(extra[:, 1], extra[:, 0])
    rel = (az - (s.azimuth_start_rad + start * s.azimuth_step_rad)) % (2 * math.pi)
    return extra[rel <= (count + 0.5) * s.azimuth_step_rad]


def mm_box(roi_m: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """The ROI box widened to whole millimetres: exactly what a neighbour parses from the
    query (``ScanQuery.to_parameters`` writes 3 decimals), so both sides compute the same
    column window from it."""
    x0, y0, x1, y1 = roi_m
    return (math.floor(x0 * 1e3) / 1e3, math.floor(y0 * 1e3) / 1e3, math.ceil(x1 * 1e3) / 1e3,
            math.ceil(y1 * 1e3) / 1e3)


def window_view(view, sf: ScanFrame, roi_m):  # noqa: ANN001, ANN201
    """A neighbour's decoded answer cut down to the columns it sends for ``roi_m`` (an early
    answer for a wider ROI then holds exactly what the answer for this ROI would: the same
    columns by :func:`column_window` and the off-grid returns by :func:`crop`'s rule). An
    answer that is already that window, or does not hold it, is returned as it is. A full
    scan holds every window, also one that wraps past its last column."""
    from dataclasses import replace

    w = None if roi_m is None else direct_window(sf, roi_m)
    full = sf.column_count >= sf.sensor.columns
    if w is None or (w[0], w[1]) == (sf.column_start, sf.column_count) or (w[2] + w[1] > sf.column_count
                                                                            and not full):
        return view
    start, count, lo = w
    extra = np.asarray(view.extra_points_m)
    if extra.shape[0]:
        extra = _extra_in_window(extra, sf.sensor, start, count)
    # a full scan holds a window that wraps past its last column too (the columns modulo n)
    ranges = view.ranges_m[:, lo:lo + count] if lo + count <= sf.column_count else \
        view.ranges_m[:, (lo + np.arange(count)) % sf.sensor.columns]
    return replace(view, ranges_m=ranges, extra_points_m=extra, column_start=start)


def direct_window(sf: ScanFrame, roi_m) -> tuple[int, int, int] | None:  # noqa: ANN001
    """(start, count, lo): the columns ``sf``'s sender sends for ``roi_m`` (column_window
    from the pose it reports) and where they begin among ``sf``'s own columns; None when it
    would send the full scan. They are all in ``sf`` iff ``lo + count <= sf.column_count``."""
    n = sf.sensor.columns
    start, count = column_window(sf, roi_m)
    if count >= n:
        return None
    return start, count, (start - sf.column_start) % n


class StoredFrame:
    """One of our own frames: the raw scan and its full ScanFrame, encoded on first use
    (``full`` may be given ready, or as a function that builds it; thread-safe, once)."""

    __slots__ = ("lidar", "_full", "_make", "_lock")

    def __init__(self, lidar: SimLidar, full: ScanFrame | Callable[[], ScanFrame]) -> None:
        self.lidar = lidar
        self._full, self._make = (None, full) if callable(full) else (full, None)
        self._lock = threading.Lock()

    @property
    def full(self) -> ScanFrame:
        if self._full is None:
            with self._lock:
                if self._full is None:
                    self._full = self._make()
        return self._full


class FrameRing:
    """Thread-safe ring of the last ``history_s`` seconds of our own frames.

    The vehicle loop appends; the query worker reads. ``nearest`` can wait a little for a
    frame at or after the requested stamp (a neighbour asking for the frame we are about to
    receive).
    """

    def __init__(self, history_s: float = 1.0) -> None:
        if not (0.05 <= history_s <= 60.0):
            raise ValueError("history_s must be in [0.05, 60] s")
        self._history_ns = int(history_s * 1e9)
        self._frames: deque[StoredFrame] = deque()
        self._cond = threading.Condition()

    def append(self, frame: StoredFrame) -> None:
        with self._cond:
            self._frames.append(frame)
            newest = frame.lidar.stamp_ns
            while self._frames and newest - self._frames[0].lidar.stamp_ns > self._history_ns:
                self._frames.popleft()
            self._cond.notify_all()

    def __len__(self) -> int:
        with self._cond:
            return len(self._frames)

    def latest(self) -> StoredFrame | None:
        with self._cond:
            return self._frames[-1] if self._frames else None

    def nearest(self, stamp_ns: int, wait_s: float = 0.0, tolerance_ns: int = 0) -> StoredFrame | None:
        """The frame whose stamp is nearest ``stamp_ns``; None if the ring is empty or the
        nearest frame is further than the history window from the request.

        With ``wait_s`` > 0, waits up to that long for a frame stamped at or after
        ``stamp_ns - tolerance_ns`` before answering.
        """
        with self._cond:
            if wait_s > 0:
                self._cond.wait_for(
                    lambda: bool(self._frames) and self._frames[-1].lidar.stamp_ns >= stamp_ns - tolerance_ns,
                    timeout=wait_s)
            if not self._frames:
                return None
            best = min(self._frames, key=lambda f: abs(f.lidar.stamp_ns - stamp_ns))
            if abs(best.lidar.stamp_ns - stamp_ns) > self._history_ns:
                return None
            return best
