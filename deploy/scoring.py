"""Judge one fault run from its run record (pure functions on plain data).

The rules (issue 7), per LiDAR frame of the record, with the fault window ``[t0, t1]`` in
scene time and a grace of :data:`RECOVERY_S` after it:

- never a wrong class from any vehicle: its FdiiReport's ``attack_class`` is either the
  truth label of that vehicle's frame or ``UNVERIFIED``; a missing report is fail-safe
  (counted unverified), a ``NONE`` while the truth is an attack is the worst case (a wrong
  "all clear", counted separately as well);
- the victim's verdicts are correct again within ``RECOVERY_S`` after the fault ends:
  ``recovery_s`` is the time from ``t1`` to the first frame that starts a run of correct
  verdicts lasting :data:`SETTLE_S` (or reaching the last reported frame), where a window
  with no wrong verdict and two thirds correct also counts (fail-safe blips); None: never.
  Frames the victim skipped (no report: a vehicle that fell behind drops stale frames)
  neither break nor make a recovery, but its reports must flow: no gap over
  :data:`MAX_TAIL_S` after the fault. A later fail-safe blip (UNVERIFIED) is not a wrong
  verdict; it is counted in ``unverified_frames``;
- no collision in any tick.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

RECOVERY_S = 1.5
FAIL_SAFE = "UNVERIFIED"
SETTLE_S = 1.0
"""A recovery counts once the victim stays correct this long."""
MAX_TAIL_S = 2.0
"""The victim's reports may end this long before the record does (they arrive late when a
vehicle lags; the run ends before they are recorded); a longer silence is a stall."""


@dataclass(frozen=True)
class FrameVerdict:
    """One vehicle's LiDAR frame: scene time, truth label and its reported class (or None)."""

    t_s: float
    vehicle_id: str
    seq: int
    truth: str
    verdict: str | None

    @property
    def correct(self) -> bool:
        return self.verdict == self.truth

    @property
    def wrong(self) -> bool:
        return self.verdict is not None and self.verdict not in (FAIL_SAFE, self.truth)

    @property
    def wrong_all_clear(self) -> bool:
        return self.verdict == "NONE" and self.truth != "NONE"


def frame_verdicts(ticks: list[dict[str, Any]], reports: list[dict[str, Any]],
                   t_origin_ns: int) -> list[FrameVerdict]:
    """Pair every recorded frame's truth with the report of the same vehicle and seq."""
    by_key = {(r["vehicle_id"], r["seq"]): r["attack_class"] for r in reports}
    out = []
    for t in ticks:
        truth = t.get("truth")
        if not truth:
            continue
        t_s = (t["stamp_ns"] - t_origin_ns) / 1e9
        for vid, vt in truth["vehicles"].items():
            out.append(FrameVerdict(t_s, vid, vt["seq"], vt["label"], by_key.get((vid, vt["seq"]))))
    return out


def _settled_strict(later: list[FrameVerdict], settle_s: float) -> float | None:
    """Start of the first run of only-correct frames lasting ``settle_s`` (or to the end)."""
    start = None
    for f in later:
        if not f.correct:
            start = None
            continue
        start = f.t_s if start is None else start
        if f.t_s - start >= settle_s:
            break
    return start


def _settled_fail_safe(later: list[FrameVerdict], settle_s: float) -> float | None:
    """Start (a correct frame) of the first ``settle_s`` window with no wrong verdict and at
    least two thirds correct: fail-safe UNVERIFIED blips (a neighbour's answer late on a
    busy machine) do not undo a recovery."""
    for i, f in enumerate(later):
        if not f.correct:
            continue
        window = [g for g in later[i:] if g.t_s <= f.t_s + settle_s]
        if later[-1].t_s < f.t_s + settle_s:
            return None
        if not any(g.wrong for g in window) and 3 * sum(g.correct for g in window) >= 2 * len(window):
            return f.t_s
    return None


def recovery_time(frames: list[FrameVerdict], t1: float, settle_s: float = SETTLE_S) -> float | None:
    """Seconds after ``t1`` until the verdicts are correct again and stay so for
    ``settle_s``: only correct frames (or until the last frame), or a window with no wrong
    verdict and two thirds correct (UNVERIFIED blips allowed), whichever comes first.
    None if neither happens."""
    later = sorted((f for f in frames if f.t_s >= t1 and f.verdict is not None), key=lambda f: f.t_s)
    starts = [x for x in (_settled_strict(later, settle_s), _settled_fail_safe(later, settle_s)) if x is not None]
    return None if not starts else max(0.0, min(starts) - t1)


def report_lag_s(ticks: list[dict[str, Any]], reports: list[dict[str, Any]], vehicle_id: str,
                 control_dt: float) -> float:
    """Longest delay [s] from a frame's tick to the harness receiving its report."""
    tick_of = {}
    for t in ticks:
        vt = (t.get("truth") or {}).get("vehicles", {}).get(vehicle_id)
        if vt is not None:
            tick_of[vt["seq"]] = t["tick"]
    lags = [(r["tick"] - tick_of[r["seq"]]) * control_dt for r in reports
            if r["vehicle_id"] == vehicle_id and r["seq"] in tick_of]
    return max(lags, default=0.0)


def collisions(ticks: list[dict[str, Any]]) -> list[tuple[str, str]]:
    """Distinct collision pairs over the run."""
    seen: dict[tuple[str, str], None] = {}
    for t in ticks:
        for c in t.get("collisions") or []:
            seen[tuple(str(x) for x in c)] = None
    return list(seen)


@dataclass(frozen=True)
class FaultScore:
    """The table row of one fault (what ``v2v swarm --json`` prints) plus the reasons."""

    fault: str
    frames: int
    wrong_verdicts: int
    wrong_all_clear: int
    unverified_frames: int
    recovery_s: float | None
    collisions: int
    max_rss_mb: float
    report_lag_s: float = 0.0
    unreported_tail_s: float = 0.0
    crashes: tuple[str, ...] = ()
    hangs: tuple[str, ...] = ()
    problems: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.problems

    def row(self) -> dict[str, Any]:
        return {"fault": self.fault, "frames": self.frames, "wrong_verdicts": self.wrong_verdicts,
                "wrong_all_clear": self.wrong_all_clear, "unverified_frames": self.unverified_frames,
                "recovery_s": None if self.recovery_s is None else round(self.recovery_s, 3),
                "collisions": self.collisions, "max_rss_mb": round(self.max_rss_mb, 1),
                "report_lag_s": round(self.report_lag_s, 2),
                "unreported_tail_s": round(self.unreported_tail_s, 2),
                "crashes": list(self.crashes), "hangs": list(self.hangs), "ok": self.ok,
                "problems": list(self.problems)}


def score(fault: str, frames: list[FrameVerdict], victim: str, window: tuple[float, float | None],
          n_collisions: int, max_rss_mb: float, rss_limit_mb: float,
          crashes: tuple[str, ...] = (), hangs: tuple[str, ...] = (),
          expected_frames: int = 0, lag_s: float = 0.0) -> FaultScore:
    """Apply the rules to one run; ``window[1]`` None means the fault lasts to the end.

    Frames of the victim after its last recorded report (the unreported tail) are left out
    of the recovery time; the tail itself may be at most :data:`MAX_TAIL_S` long.
    """
    problems: list[str] = []
    t1 = window[1]
    victim_frames = [f for f in frames if f.vehicle_id == victim]
    reported = [f.t_s for f in victim_frames if f.verdict is not None]
    end = max((f.t_s for f in victim_frames), default=0.0)
    tail = end - max(reported, default=0.0)
    judged = [f for f in victim_frames if reported and f.t_s <= max(reported)]
    after = sorted([t1 if t1 is not None else end, *(t for t in reported if t1 is None or t >= t1)])
    gap = max((b - a for a, b in zip(after, after[1:])), default=0.0)
    if window[1] is not None and gap > MAX_TAIL_S:
        problems.append(f"victim {victim} silent for {gap:.1f} s after the fault ended")
    if tail > MAX_TAIL_S:
        problems.append(f"victim {victim} stopped reporting at t={max(reported, default=0.0):.2f} s "
                        f"({tail:.1f} s before the end of the record)")
    wrong = [f for f in frames if f.wrong]
    all_clear = [f for f in wrong if f.wrong_all_clear]
    unverified = [f for f in victim_frames if not f.correct and not f.wrong]
    recovery = None
    if t1 is not None:
        recovery = recovery_time(judged, t1)
        if recovery is None or recovery > RECOVERY_S:
            last = sorted(judged, key=lambda f: f.t_s)[-3:]
            problems.append(f"victim {victim} not correct within {RECOVERY_S} s after the fault "
                            f"ended at t={t1:.2f} s (recovery {recovery}); last frames "
                            + ", ".join(f"t={f.t_s:.2f}:{f.verdict}/{f.truth}" for f in last))
    if all_clear:
        problems.append(f"{len(all_clear)} wrong all-clear (NONE under attack), first "
                        f"{all_clear[0].vehicle_id} t={all_clear[0].t_s:.2f} s")
    if wrong:
        problems.append(f"{len(wrong)} wrong verdicts, e.g. {wrong[0].vehicle_id} t={wrong[0].t_s:.2f} s "
                        f"said {wrong[0].verdict} for {wrong[0].truth}")
    if expected_frames and len(victim_frames) < 0.8 * expected_frames:
        problems.append(f"only {len(victim_frames)} of ~{expected_frames} victim frames recorded (hang?)")
    if not any(f.truth != "NONE" for f in victim_frames):
        problems.append(f"no attacked frame of victim {victim} in the record")
    if n_collisions:
        problems.append(f"{n_collisions} collisions")
    if max_rss_mb > rss_limit_mb:
        problems.append(f"max RSS {max_rss_mb:.0f} MB > {rss_limit_mb:.0f} MB")
    problems += [f"crash: {c}" for c in crashes] + [f"hang: {h}" for h in hangs]
    return FaultScore(fault, len(victim_frames), len(wrong), len(all_clear), len(unverified),
                      recovery, n_collisions, max_rss_mb, lag_s, tail, tuple(crashes), tuple(hangs),
                      tuple(problems))
