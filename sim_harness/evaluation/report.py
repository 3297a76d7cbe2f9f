"""DIR/summary.json and DIR/report.md: the four methods side by side."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path

from sim_harness.evaluation.baselines import ATTACKS, METHODS
from sim_harness.evaluation.metrics import aggregate


def _clean(v):
    if isinstance(v, dict):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if hasattr(v, "item"):
        return v.item()
    return v


def summarize(scenes: list[dict], methods: list[str], wall_s: float | None = None) -> dict:
    """The summary.json object: top-level keys of issue 9 are the product's (``ours``)."""
    open_loop = [s for s in scenes if not s.get("closed_loop")]
    closed = [s for s in scenes if s.get("closed_loop")]
    primary = "ours" if "ours" in methods else methods[0]
    by_noise = defaultdict(list)
    for s in open_loop:
        by_noise[s.get("noise", "none")].append(s)
    base = by_noise.get("none") or open_loop  # the headline numbers: the noise-free runs
    main = aggregate(base, primary)
    per_method = {m: aggregate(base, m) for m in methods}
    per_method_noise = {n: {m: aggregate(ss, m) for m in methods if any(m in s.get("methods", {}) for s in ss)}
                        for n, ss in by_noise.items()}
    cl_noise: dict[str, dict] = {}
    for s in closed:
        cl_noise.setdefault(s.get("noise", "none"), {}).setdefault(s["name"], {})[s.get("drive", "ours")] = {
            k: s.get(k) for k in ("collision", "min_clearance_m", "goal_reached", "time_to_goal_s", "phantom_stop",
                                  "collisions")} | {"coverage_min": s["methods"].get(s.get("drive", "ours"), {})
                                                    .get("coverage_min") if "methods" in s else None}
    # the headline closed loop: noise-free, as the open-loop figures (or the one setting run)
    head_noise = "none" if "none" in cl_noise or not cl_noise else sorted(cl_noise)[0]
    cl = cl_noise.get(head_noise, {})
    out = {"scenes": [_scene_brief(s) for s in scenes], "confusion": main["confusion"], "tpr": main["tpr"],
           "closed_loop_by_method": closed_loop_by_method(cl, methods),
           "fpr": main["fpr"], "coverage_min": main["coverage_min"],
           "collisions": sum(bool(s.get("collision")) for s in closed
                             if s.get("drive", "ours") == primary and s.get("noise", "none") == head_noise),
           "frames": main["frames"],
           "methods": per_method, "by_noise": per_method_noise, "closed_loop": cl,
           "closed_loop_by_noise": {n: {"closed_loop": c, "closed_loop_by_method": closed_loop_by_method(c, methods)}
                                    for n, c in cl_noise.items() if n != head_noise},
           "errors": [{"name": s["name"], "error": s["error"]} for s in scenes if "error" in s],
           "failing": failing_scenes(open_loop), "wall_s": wall_s,
           "scene_wall_s_mean": (sum(s.get("wall_s", 0) for s in scenes) / len(scenes)) if scenes else None}
    return _clean(out)


def closed_loop_by_method(cl: dict, methods: list[str]) -> dict:
    """Per method over the closed-loop scenes it drove: how many, which collided, which ended
    in a phantom stop (goal not reached, no collision, at rest), goal reached, the smallest
    clearance and the median time to goal."""
    out = {}
    for m in [*METHODS, *[x for x in methods if x not in METHODS]]:
        rows = {name: per[m] for name, per in cl.items() if per.get(m)}
        if not rows:
            continue
        ttg = sorted(r["time_to_goal_s"] for r in rows.values() if r.get("time_to_goal_s") is not None)
        clear = [r["min_clearance_m"] for r in rows.values() if r.get("min_clearance_m") is not None]
        out[m] = {"scenes": len(rows),
                  "collisions": sorted(n for n, r in rows.items() if r.get("collision")),
                  "phantom_stops": sorted(n for n, r in rows.items() if r.get("phantom_stop")),
                  "goal_reached": sum(bool(r.get("goal_reached")) for r in rows.values()),
                  "min_clearance_m": min(clear) if clear else None,
                  "time_to_goal_median_s": ttg[len(ttg) // 2] if ttg else None}
    return out


def closed_loop_table(summary: dict) -> str:
    """Per method: collisions and phantom stops over the closed-loop scenes (with names);
    ``summary`` is summary.json or one of its ``closed_loop_by_noise`` entries."""
    by = summary.get("closed_loop_by_method") or {}
    lines = ["| method | scenes | collisions | phantom stops | goal reached | min clearance m | "
             "time to goal s (median) |", "|---|---|---|---|---|---|---|"]
    for m, r in by.items():
        def names(xs):
            return f"**{len(xs)}**: " + ", ".join(x.removeprefix("closed-") for x in xs) if xs else "0"
        lines.append(f"| {m} | {r['scenes']} | {names(r['collisions'])} | {names(r['phantom_stops'])} | "
                     f"{r['goal_reached']}/{r['scenes']} | {_num(r['min_clearance_m'])} | "
                     f"{_num(r['time_to_goal_median_s'])} |")
    return "\n".join(lines)


def _scene_brief(s: dict) -> dict:
    keep = ("name", "source", "noise", "drive", "closed_loop", "n_vehicles", "scene_label", "frames", "truth", "pred",
            "frame_accuracy", "coverage_min", "unsafe_area_ratio", "collision", "min_clearance_m", "goal_reached",
            "time_to_goal_s", "phantom_stop", "detection_latency_frames", "failures", "collisions", "wall_s",
            "error", "methods", "wrong_frames_evidence")
    return {k: s[k] for k in keep if k in s}


def failing_scenes(scenes: list[dict]) -> dict:
    """Per truth class: the product's wrong scenes with the evidence of the wrong frames."""
    out: dict = defaultdict(list)
    for s in scenes:
        if "error" in s or "ours" not in s.get("methods", {}):
            continue
        m = s["methods"]["ours"]
        for vid, ls in s["truth"].items():
            bad = [(i, t, p) for i, (t, p) in enumerate(zip(ls, m["pred"][vid])) if t != p]
            if bad:
                ev = [e for e in s.get("wrong_frames_evidence", []) if e["vehicle"] == vid][:1]
                out[bad[0][1]].append({"scene": s["name"], "noise": s.get("noise"), "vehicle": vid,
                                       "wrong_frames": len(bad), "of": len(ls),
                                       "pred": sorted({p for _, _, p in bad}), "evidence": ev})
        if m.get("coverage_min") is not None and m["coverage_min"] < 1.0 - 1e-9:
            out["coverage<1"].append({"scene": s["name"], "noise": s.get("noise"), "misses": m.get("coverage_misses")})
    return dict(out)


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.1f}"


def _num(v, fmt="{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def table(summary: dict, noise: str | None = None) -> str:
    per = summary["methods"] if noise is None else summary["by_noise"].get(noise, {})
    head = ("| method | " + " | ".join(f"{c} %" for c in ATTACKS)
            + " | FPR % | coverage_min | collisions | phantom stops | unsafe area ratio (median) | ms/frame |")
    lines = [head, "|" + "---|" * (len(ATTACKS) + 7)]
    for m in METHODS:
        if m not in per:
            continue
        a = per[m]
        loop = summary.get("closed_loop", {}) if noise in (None, "none") else \
            summary.get("closed_loop_by_noise", {}).get(noise, {}).get("closed_loop", {})
        cl = [v.get(m) for v in loop.values() if v.get(m)]
        coll = sum(bool(c["collision"]) for c in cl) if cl else None
        coll_s = f"{coll}/{len(cl)} closed-loop" if cl else "-"
        ph_s = f"{sum(bool(c['phantom_stop']) for c in cl)}/{len(cl)} closed-loop" if cl else "-"
        lines.append(f"| {m} | " + " | ".join(_pct(a["tpr"][c]) for c in ATTACKS)
                     + f" | {_pct(a['fpr'])} | {_num(a['coverage_min'], '{:.3f}')} | {coll_s} | {ph_s} | "
                     + f"{_num(a['unsafe_area_ratio'])} | {_num(a['ms_per_frame'], '{:.0f}')} |")
    return "\n".join(lines)


def coverage_table(summary: dict) -> str:
    lines = ["| method | coverage_min (nb-seen) | attack victim only | self-seen | share of obstacle-frames fully covered "
             "| obstacle-frames | scenes with coverage < 1 | UNVERIFIED on NONE % |", "|---|---|---|---|---|---|---|---|"]
    for m in METHODS:
        a = summary["methods"].get(m)
        if a is None:
            continue
        lines.append(f"| {m} | {_num(a['coverage_min'], '{:.3f}')} | {_num(a.get('coverage_min_attack_victim'), '{:.3f}')}"
                     f" | {_num(a['coverage_min_self_seen'], '{:.3f}')} | {_pct(a.get('coverage_full_share'))} % "
                     f"| {a.get('coverage_pairs_counted')} | {a['scenes_coverage_below_1']} "
                     f"| {_pct(a.get('unverified_rate_on_none'))} |")
    return "\n".join(lines)


def write_report(scenes: list[dict], out_dir: str | Path, methods: list[str], wall_s: float | None = None,
                 figures: list[Path] | None = None) -> dict:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = summarize(scenes, methods, wall_s)
    (out / "summary.json").write_text(json.dumps(s, indent=1, allow_nan=False))
    md = ["# v2v eval report", "",
          f"{len([x for x in scenes if not x.get('closed_loop')])} open-loop scene runs, {s['frames']} vehicle frames"
          + (f", wall time {wall_s:.0f} s" if wall_s else "") + ".", "",
          "Per-class columns: true-positive rate (the method's own vocabulary: `paper` lumps PRA3/AO and counts "
          "it for either; `free_space` names no type, so any declared attack counts as detected). FPR: attack "
          "declared on attack-free vehicle frames. coverage_min: smallest share of a neighbour-seen real obstacle "
          "inside the unsafe region (exact polygon clipping). collisions: MPC closed-loop scenes.", "",
          table(s), "", coverage_table(s), ""]
    for n in sorted(s["by_noise"]):
        md += [f"## noise setting `{n}`", "", table(s, n), ""]
    loops = [("## closed loop (MPC)", s)] + [(f"## closed loop (MPC) under noise `{n}`", c)
                                              for n, c in sorted(s.get("closed_loop_by_noise", {}).items())]
    for title, c in loops:
        if not c["closed_loop"]:
            continue
        md += [title, "", "Each method drives the car with its own unsafe region. collision: the car's "
               "footprint met another real footprint (harness, every control tick); phantom stop: goal not reached, "
               "no collision, at rest at the end; min clearance: at LiDAR frames.", "", closed_loop_table(c), "",
               "| scene | method | collision | min clearance m | goal reached | time to goal s | phantom stop |",
               "|---|---|---|---|---|---|---|"]
        order = {m: i for i, m in enumerate(METHODS)}
        for name, per in c["closed_loop"].items():
            for m, r in sorted(per.items(), key=lambda kv: order.get(kv[0], len(order))):
                coll = "**COLLISION**" if r["collision"] else "no"
                ph = "**PHANTOM STOP**" if r["phantom_stop"] else "no"
                md.append(f"| {name} | {m} | {coll} | {_num(r['min_clearance_m'])} | {r['goal_reached']} | "
                          f"{_num(r['time_to_goal_s'])} | {ph} |")
        md.append("")
    md += ["## confusion matrix (ours; rows truth, columns predicted)", ""]
    conf = s["confusion"]
    cols = list(next(iter(conf.values())).keys())
    md += ["| truth \\ pred | " + " | ".join(cols) + " |", "|" + "---|" * (len(cols) + 1)]
    md += [f"| {t} | " + " | ".join(str(conf[t][c]) for c in cols) + " |" for t in conf if sum(conf[t].values())]
    md.append("")
    if s["failing"]:
        md += ["## failing scenes (ours)", ""]
        for cls, rows in s["failing"].items():
            md.append(f"- **{cls}**: {len(rows)} — " + ", ".join(r["scene"] for r in rows[:12])
                      + (" ..." if len(rows) > 12 else ""))
        md.append("")
    if s["errors"]:
        md += ["## errors", ""] + [f"- {e['name']}: {e['error']}" for e in s["errors"]] + [""]
    if figures:
        import os

        md += ["## figures", ""] + [f"![{Path(p).name}]({os.path.relpath(p, out)})" for p in figures] + [""]
    (out / "report.md").write_text("\n".join(md))
    return s
