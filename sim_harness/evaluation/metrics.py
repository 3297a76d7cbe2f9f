"""Metrics per scene and over a suite (issue 9).

Coverage is EXACT polygon clipping, not sampling: a real obstacle's footprint F (convex) is
cut by every unsafe polygon P (convex) in turn with ``subtract_convex`` (disjoint convex
pieces of F \\ P), so ``covered = 1 - area(F \\ union P) / area(F)`` up to float rounding.

Which obstacles count (per vehicle frame): non-vehicle real objects (scenario obstacles
and the AO object) whose footprint meets the region the vehicle asked its neighbours about
(its ROI: the bounding box of its occupied areas, i.e. boxes, residual and clutter clusters
with their shadows, reported bodies and what they hide, +4 m: ``VehicleBrain._roi``; a
68 m square about the vehicle when it asked nothing), split by who saw them in that frame
(ground-truth returns, spoofed beams excluded):

- ``coverage_min`` (the issue-9 target): obstacles a neighbour within communication range
  had returns on. Theorem 1 itself covers those in I_A cap I_j; where the victim has no view
  the product keeps the neighbours' areas (``unsafe_region.reported_pieces``), so this
  counts both (docs/coverage-issue9.md);
- ``coverage_min_self_seen``: obstacles the vehicle itself had returns on (in or out of ROI);
- ``coverage_min_any``: the union of both.

"Had returns on" is the truth's ``returns_per_object``: every return on the object,
including those at or below the ground threshold zeta^z, which no detector can tell from
the ground (the truth separates them only for the AO object). An obstacle seen only so
counts as seen though the seeing vehicle has no evidence of it (docs/coverage-issue9.md,
the residual misses).

``unsafe_area_ratio``: total unsafe-polygon area over the footprint area of the real
objects it should contain (counted obstacles + other vehicles whose footprint meets the
unsafe region): 1 is tight, > 1 conservative, < 1 something real is missing.

Closed loop (vehicles with ``controller: mpc``): ``collision`` (any vehicle, from the
harness), ``min_clearance_m`` (MPC vehicle footprint to any other real footprint, at LiDAR
frame resolution), ``goal_reached``/``time_to_goal_s`` (within 1 m of the goal),
``phantom_stop`` (goal not reached, no collision, slower than 0.2 m/s at the end).
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict

import numpy as np

from proto.fdii import ATTACK_CLASSES
from services.perception.geometry import bbox_overlap, clip_convex, convex_hull, polygon_area, subtract_convex
from sim_harness.evaluation.baselines import ATTACKS, PAPER_LUMP, REMOVAL, MethodFrame, correct, is_attack

CLASSES = ATTACK_CLASSES  # NONE NEO PRA1 PRA2 PRA3 AO UNVERIFIED
GOAL_TOL_M = 1.0


# --- geometry ---------------------------------------------------------------------------------
def coverage_fraction(footprint: np.ndarray, unsafe: list[np.ndarray], max_pieces: int = 4000) -> float:
    """|F cap union(unsafe)| / |F| exactly (convex F and convex unsafe pieces)."""
    f = convex_hull(np.asarray(footprint, float).reshape(-1, 2))
    area = polygon_area(f)
    if area <= 0:
        return 1.0
    rest = [f]
    for p in unsafe:
        p = np.asarray(p, float).reshape(-1, 2)
        if p.shape[0] < 3:
            continue
        p = convex_hull(p)
        nxt = []
        for r in rest:
            nxt.extend(subtract_convex(r, p) if bbox_overlap(r, p) else [r])
        rest = nxt
        if not rest:
            return 1.0
        if len(rest) > max_pieces:  # pathological: fall back to a 1 cm grid
            return _coverage_grid(f, unsafe, 0.01)
    left = sum(polygon_area(r) for r in rest)
    return float(min(1.0, max(0.0, 1.0 - left / area)))


def _coverage_grid(f: np.ndarray, unsafe: list[np.ndarray], step: float) -> float:
    from services.perception.geometry import points_in_convex

    lo, hi = f.min(axis=0), f.max(axis=0)
    g = np.stack(np.meshgrid(np.arange(lo[0] + step / 2, hi[0], step), np.arange(lo[1] + step / 2, hi[1], step)),
                 -1).reshape(-1, 2)
    g = g[points_in_convex(g, f)]
    if g.shape[0] == 0:
        return 1.0
    m = np.zeros(g.shape[0], bool)
    for p in unsafe:
        if np.asarray(p).shape[0] >= 3:
            m |= points_in_convex(g, convex_hull(np.asarray(p, float)))
    return float(m.mean())


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-12), 0, 1)
    return np.hypot(*(p - (a + t[:, None] * ab)).T)


def polygon_distance(p: np.ndarray, q: np.ndarray) -> float:
    """Distance between two convex polygons (0 if they overlap)."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    if clip_convex(convex_hull(p), convex_hull(q)).shape[0] >= 3:
        return 0.0
    d = math.inf
    for a, b in ((p, q), (q, p)):
        for i in range(len(b)):
            d = min(d, float(_seg_dist(a, b[i], b[(i + 1) % len(b)]).min()))
    return d


def _roi_box_poly(roi) -> np.ndarray:
    x0, y0, x1, y1 = roi
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def _meets(fp: np.ndarray, box: np.ndarray) -> bool:
    return bbox_overlap(fp, box) and clip_convex(convex_hull(fp), box).shape[0] >= 3


# --- one scene -------------------------------------------------------------------------------------
def _truth_lite_inprocess(ft) -> dict:
    return {"footprints": {k: np.asarray(v, float) for k, v in ft.footprints.items()},
            "vehicles": {vid: {"label": vt.label, "seq": vt.seq, "returns": dict(vt.returns_per_object)}
                         for vid, vt in ft.vehicles.items()}}


def _verdict_rows(verdicts) -> list[dict]:
    """Verdicts with their evidence numbers, and where the subject is (centroid, area of its polygon)."""
    out = []
    for v in verdicts:
        if isinstance(v, dict):
            row = {k: v[k] for k in ("subject", "index", "verdict", "attack_class", "neighbours", "evidence")}
            poly = np.asarray(v.get("polygon_m") or np.zeros((0, 2)), float).reshape(-1, 2)
        else:
            row = {"subject": v.subject, "index": v.index, "verdict": v.verdict, "attack_class": v.attack_class,
                   "neighbours": list(v.neighbours), "evidence": dict(v.evidence)}
            poly = np.asarray(v.polygon_m, float).reshape(-1, 2)
        if poly.shape[0]:
            row["centroid_m"] = [round(float(x), 2) for x in poly.mean(axis=0)]
            row["area_m2"] = round(polygon_area(convex_hull(poly)), 2) if poly.shape[0] >= 3 else 0.0
        out.append(row)
    return out


def scene_from_inprocess(sc, res, brains, methods) -> dict:
    """Scene metrics of an in-process run whose brains are :class:`runner.EvalBrain`."""
    truth = [_truth_lite_inprocess(ft) for ft in res.truth]
    preds = {m: {vid: {seq: f[m] for seq, f in b.fdii.frames.items() if m in f} for vid, b in brains.items()}
             for m in methods}
    rois = {vid: dict(b.fdii.roi) for vid, b in brains.items()}
    reports = {vid: {seq: (r.neighbours_used, _verdict_rows(r.verdicts)) for seq, r in b.fdii.reports.items()}
               for vid, b in brains.items()}
    traj = {vid: [np.asarray(x, float) for x in xs] for vid, xs in res.trajectories.items()}
    coll = sorted({tuple(c) for c in res.collisions})
    return scene_metrics(sc, truth, preds, rois, reports, traj, coll, list(res.failures), res.frame_ms)


def scene_from_record(sc, rec) -> dict:
    """Scene metrics (``ours`` only) of a run record of the distributed stack."""
    truth, frame_ticks = [], []
    for t in rec.frames():
        tr = t["truth"]
        truth.append({"footprints": {k: np.asarray(v, float) for k, v in tr["footprints"].items()},
                      "vehicles": {vid: {"label": v["label"], "seq": v["seq"], "returns": v.get("returns_per_object")
                                         or {}} for vid, v in tr["vehicles"].items()}})
        frame_ticks.append(t["tick"])
    preds: dict = {"ours": defaultdict(dict)}
    reports: dict = defaultdict(dict)
    for r in rec.reports:
        preds["ours"][r["vehicle_id"]][r["seq"]] = MethodFrame(
            r["attack_class"], [np.asarray(u["vertices_m"], float) for u in r["unsafe_region"]],
            float(sum((r.get("stage_ms") or {}).values())))
        reports[r["vehicle_id"]][r["seq"]] = (r.get("neighbours_used", []), _verdict_rows(r["verdicts"]))
    traj: dict = defaultdict(list)
    for t in rec.ticks:
        for vid, x in t["states"].items():
            traj[vid].append(np.asarray([np.nan if v is None else v for v in x], float))
    coll = sorted({tuple(c) for t in rec.ticks for c in t.get("collisions", [])})
    failures = list((rec.summary or {}).get("failures", []))
    ms = [float(t["timings_ms"]["vehicles_ms"]) for t in rec.frames() if "vehicles_ms" in t.get("timings_ms", {})]
    return scene_metrics(sc, truth, {"ours": dict(preds["ours"])}, {}, dict(reports), dict(traj), coll, failures, ms)


def _xy(state: np.ndarray, dynamics: str) -> tuple[float, float]:
    return (float(state[1]), float(state[2])) if dynamics == "bicycle" else (float(state[0]), float(state[1]))


def _fallback_roi(fp: np.ndarray, margin: float = 4.0, ahead: float = 30.0):
    c = fp.mean(axis=0)
    r = ahead + margin
    return (c[0] - r, c[1] - r, c[0] + r, c[1] + r)


def scene_metrics(sc, truth: list[dict], preds: dict, rois: dict, reports: dict, traj: dict, collisions: list,
                  failures: list, frame_ms: list) -> dict:
    vids = [v.id for v in sc.vehicles]
    vcfg = {v.id: v for v in sc.vehicles}
    methods = list(preds)
    labels: dict[str, list[str]] = {v: [] for v in vids}
    seqs: dict[str, list[int]] = {v: [] for v in vids}
    pred_cls = {m: {v: [] for v in vids} for m in methods}
    cov = {m: {"nb": [], "self": [], "any": []} for m in methods}
    ratios = {m: [] for m in methods}
    cov_miss: dict = {m: [] for m in methods}
    cov_miss_self: dict = {m: [] for m in methods}
    cov_victim: dict = {m: [] for m in methods}
    n_full = {m: [0, 0] for m in methods}  # [fully covered, counted] (vehicle frame, nb-seen obstacle) pairs
    victim_id = sc.attack.victim if sc.attack is not None else None
    ms = {m: [] for m in methods}
    counted_obstacles = 0
    wrong_evidence = []
    for fi, ft in enumerate(truth):
        fps = ft["footprints"]
        obstacles = [n for n in fps if n not in vcfg]
        for vid in vids:
            vt = ft["vehicles"].get(vid)
            if vt is None:
                continue
            seq = vt["seq"]
            labels[vid].append(vt["label"])
            seqs[vid].append(seq)
            roi = rois.get(vid, {}).get(seq) or _fallback_roi(fps[vid])
            roi_box = _roi_box_poly(roi)
            me = fps[vid].mean(axis=0)
            nbs = [u for u in vids if u != vid and u in ft["vehicles"]
                   and math.hypot(*(fps[u].mean(axis=0) - me)) <= sc.comm_range]
            seen_nb = [n for n in obstacles if _meets(fps[n], roi_box)
                       and any(ft["vehicles"][u]["returns"].get(n, 0) > 0 for u in nbs)]
            seen_self = [n for n in obstacles if vt["returns"].get(n, 0) > 0]
            counted_obstacles += len(seen_nb)
            for m in methods:
                mf = preds[m].get(vid, {}).get(seq)
                if mf is None:
                    pred_cls[m][vid].append("MISSING")
                    continue
                pred_cls[m][vid].append(mf.cls)
                ms[m].append(mf.ms)
                c = {n: coverage_fraction(fps[n], mf.unsafe) for n in set(seen_nb) | set(seen_self)}
                if seen_nb:
                    worst = min(seen_nb, key=lambda n: c[n])
                    cov[m]["nb"].append(c[worst])
                    n_full[m][0] += sum(c[n] >= 1.0 - 1e-9 for n in seen_nb)
                    n_full[m][1] += len(seen_nb)
                    if vid == victim_id:
                        cov_victim[m].append(c[worst])
                    if c[worst] < 1.0 - 1e-9 and len(cov_miss[m]) < 6:
                        cov_miss[m].append({"vehicle": vid, "frame": fi, "obstacle": worst,
                                            "covered": round(c[worst], 4), "truth": vt["label"], "pred": mf.cls})
                if seen_self:
                    ws = min(seen_self, key=lambda n: c[n])
                    cov[m]["self"].append(c[ws])
                    if c[ws] < 1.0 - 1e-9 and len(cov_miss_self[m]) < 6:
                        cov_miss_self[m].append({"vehicle": vid, "frame": fi, "obstacle": ws, "covered": round(c[ws], 4),
                                                 "returns": vt["returns"].get(ws, 0), "truth": vt["label"],
                                                 "pred": mf.cls})
                if c:
                    cov[m]["any"].append(min(c.values()))
                ua = sum(polygon_area(convex_hull(np.asarray(p, float))) for p in mf.unsafe
                         if np.asarray(p).shape[0] >= 3)
                real = [fps[n] for n in set(seen_nb) | set(seen_self)]
                real += [fps[u] for u in vids if u != vid and any(_meets(fps[u], convex_hull(np.asarray(p, float)))
                                                                  for p in mf.unsafe if np.asarray(p).shape[0] >= 3)]
                ra = sum(polygon_area(convex_hull(f)) for f in real)
                if ra > 0:
                    ratios[m].append(ua / ra)
                if m == "ours" and mf.cls != vt["label"] and len(wrong_evidence) < 8:
                    used, verdicts = reports.get(vid, {}).get(seq, ((), []))
                    wrong_evidence.append({"vehicle": vid, "frame": fi, "seq": seq, "truth": vt["label"],
                                           "pred": mf.cls, "neighbours_used": list(used), "verdicts": verdicts})
    out: dict = {"name": sc.name, "source": sc.source, "n_vehicles": len(vids),
                 "attack": None if sc.attack is None else {"kind": sc.attack.kind, "victim": sc.attack.victim},
                 "scene_label": _scene_label(sc, labels), "frames": sum(len(x) for x in labels.values()),
                 "truth": labels, "seq": seqs, "failures": failures, "collisions": [list(c) for c in collisions],
                 "obstacle_frames_counted": counted_obstacles,
                 "frame_ms_all_vehicles": float(np.mean(frame_ms)) if frame_ms else None}
    per = {}
    for m in methods:
        n_ok = n = 0
        for vid in vids:
            for t, p in zip(labels[vid], pred_cls[m][vid]):
                n += 1
                n_ok += correct(m, t, p)
        per[m] = {"pred": pred_cls[m], "frame_accuracy": n_ok / n if n else None,
                  "coverage_min": min(cov[m]["nb"]) if cov[m]["nb"] else None,
                  "coverage_misses": cov_miss[m], "coverage_misses_self_seen": cov_miss_self[m],
                  "coverage_min_attack_victim": min(cov_victim[m]) if cov_victim[m] else None,
                  "coverage_full_pairs": n_full[m],
                  "coverage_min_self_seen": min(cov[m]["self"]) if cov[m]["self"] else None,
                  "coverage_min_any": min(cov[m]["any"]) if cov[m]["any"] else None,
                  "unsafe_area_ratio": float(np.mean(ratios[m])) if ratios[m] else None,
                  "ms_per_frame": float(np.mean(ms[m])) if ms[m] else None,
                  "detection_latency_frames": _latency(m, labels, pred_cls[m])}
    out["methods"] = per
    out.update(_closed_loop(sc, truth, traj, collisions))
    for k in ("frame_accuracy", "coverage_min", "unsafe_area_ratio", "detection_latency_frames"):
        out[k] = per.get("ours", per[methods[0]])[k]
    out["pred"] = per.get("ours", per[methods[0]])["pred"]
    out["wrong_frames_evidence"] = wrong_evidence
    return out


def _scene_label(sc, labels) -> str:
    if sc.attack is not None and sc.attack.victim in labels:
        att = [x for x in labels[sc.attack.victim] if x != "NONE"]
        if att:
            return Counter(att).most_common(1)[0][0]
        return "NONE"
    return "NONE"


def _latency(method: str, labels: dict, pred: dict) -> int | None:
    """Frames from a vehicle's first attacked frame to the first correct class (max over victims)."""
    worst = None
    for vid, ls in labels.items():
        first = next((i for i, t in enumerate(ls) if t in ATTACKS), None)
        if first is None:
            continue
        hit = next((i for i in range(first, len(ls)) if ls[i] in ATTACKS and correct(method, ls[i], pred[vid][i])),
                   None)
        lat = None if hit is None else hit - first
        if lat is None:
            return None
        worst = lat if worst is None else max(worst, lat)
    return worst


def _closed_loop(sc, truth, traj, collisions) -> dict:
    mpc = [v for v in sc.vehicles if v.controller == "mpc"]
    out = {"collision": bool(collisions), "min_clearance_m": None, "goal_reached": None, "time_to_goal_s": None,
           "phantom_stop": None}
    if not mpc:
        return out
    clear = math.inf
    for ft in truth:
        fps = ft["footprints"]
        for v in mpc:
            for n, fp in fps.items():
                if n != v.id:
                    clear = min(clear, polygon_distance(fps[v.id], fp))
    out["min_clearance_m"] = None if clear == math.inf else clear
    reached, ttg, phantom = [], [], []
    for v in mpc:
        xs = traj.get(v.id, [])
        if v.goal is None or not xs:
            continue
        pts = np.array([_xy(x, v.dynamics) for x in xs])
        d = np.hypot(pts[:, 0] - v.goal[0], pts[:, 1] - v.goal[1])
        hit = np.nonzero(d <= GOAL_TOL_M)[0]
        reached.append(bool(hit.size))
        ttg.append(float(hit[0] * sc.control_dt) if hit.size else None)
        k = min(5, len(pts) - 1)
        speed = float(np.hypot(*(pts[-1] - pts[-1 - k])) / (k * sc.control_dt)) if k > 0 else 0.0
        phantom.append(bool(not hit.size and not collisions and speed < 0.2))
    if reached:
        out["goal_reached"] = all(reached)
        out["time_to_goal_s"] = None if any(t is None for t in ttg) else max(ttg)
        out["phantom_stop"] = any(phantom)
    return out


# --- suite -------------------------------------------------------------------------------------------
def _vocab(method: str) -> list[str]:
    if method == "paper":
        return ["NONE", "NEO", "PRA1", "PRA2", PAPER_LUMP, "UNVERIFIED"]
    if method == "free_space":
        return ["NONE", "NEO", REMOVAL, "UNVERIFIED"]
    return list(CLASSES)


def aggregate(scenes: list[dict], method: str = "ours") -> dict:
    """Confusion (truth -> pred -> count), per-class TPR, FPR, coverage_min, collisions, frames."""
    conf = {t: Counter() for t in CLASSES}
    cov, cov_self, ratios, ms, lat = [], [], [], [], []
    cov_vic, full = [], [0, 0]
    collisions = frames = 0
    for s in scenes:
        if "error" in s or method not in s.get("methods", {}):
            continue
        m = s["methods"][method]
        for vid, ls in s["truth"].items():
            for t, p in zip(ls, m["pred"][vid]):
                conf.setdefault(t, Counter())[p] += 1
                frames += 1
        if m["coverage_min"] is not None:
            cov.append(m["coverage_min"])
        if m.get("coverage_min_attack_victim") is not None:
            cov_vic.append(m["coverage_min_attack_victim"])
        if m.get("coverage_full_pairs"):
            full[0] += m["coverage_full_pairs"][0]
            full[1] += m["coverage_full_pairs"][1]
        if m["coverage_min_self_seen"] is not None:
            cov_self.append(m["coverage_min_self_seen"])
        if m["unsafe_area_ratio"] is not None:
            ratios.append(m["unsafe_area_ratio"])
        if m["ms_per_frame"] is not None:
            ms.append(m["ms_per_frame"])
        if m["detection_latency_frames"] is not None:
            lat.append(m["detection_latency_frames"])
        collisions += bool(s.get("collision"))
    tpr = {}
    for c in ATTACKS:
        n = sum(conf[c].values())
        tpr[c] = (sum(k for p, k in conf[c].items() if correct(method, c, p)) / n) if n else None
    n_none = sum(conf["NONE"].values())
    fpr = (sum(k for p, k in conf["NONE"].items() if is_attack(p)) / n_none) if n_none else None
    detect = {}
    for c in ATTACKS:
        n = sum(conf[c].values())
        detect[c] = (sum(k for p, k in conf[c].items() if is_attack(p)) / n) if n else None
    vocab = _vocab(method)
    extra = sorted({p for t in conf for p in conf[t]} - set(vocab))
    return {"confusion": {t: {p: int(conf[t].get(p, 0)) for p in vocab + extra} for t in CLASSES},
            "tpr": tpr, "detect_rate": detect, "fpr": fpr,
            "unverified_rate_on_none": (conf["NONE"].get("UNVERIFIED", 0) / n_none) if n_none else None,
            "coverage_min": min(cov) if cov else None,
            "coverage_min_self_seen": min(cov_self) if cov_self else None,
            "coverage_min_attack_victim": min(cov_vic) if cov_vic else None,
            "coverage_full_share": (full[0] / full[1]) if full[1] else None,
            "coverage_pairs_counted": full[1],
            "scenes_coverage_below_1": sum(1 for c in cov if c < 1.0 - 1e-9),
            "collisions": collisions, "frames": frames,
            "unsafe_area_ratio": float(np.median(ratios)) if ratios else None,
            "ms_per_frame": float(np.mean(ms)) if ms else None,
            "detection_latency_frames_max": max(lat) if lat else None,
            "scenes": sum(1 for s in scenes if "error" not in s and method in s.get("methods", {}))}
