"""Figures (matplotlib, Agg): the paper's Figs. 4-6 for one frame, and the suite figures.

:func:`write_scene_figures` (what ``v2v demo`` calls) takes a scenario and an
``InprocessResult`` or a run record (path or ``RunRecord``), replays the seeded harness with
the recorded vehicle states to get that frame's scans back (the harness is deterministic
for a seed and the states), and draws, from above: walls, vehicles, real obstacles, the
attack cylinder / AO object; the joint point cloud (victim and neighbour in different
colours, spoofed points marked); the occupied areas (the report's verdict polygons); the
unsafe region; and the trajectory of the MPC vehicles.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon as MplPolygon  # noqa: E402

from services.node.localisation import own_frame  # noqa: E402
from sim_harness.evaluation.baselines import ATTACKS, METHODS  # noqa: E402

VERDICT_COLOUR = {"REAL": "tab:green", "FAKE": "tab:red", "HIDDEN": "tab:purple", "UNVERIFIED": "tab:orange",
                  "DISAGREE": "tab:brown", "EXPLAINED": "tab:gray"}


def _xy(state, dynamics: str):
    state = np.asarray(state, float)
    return (state[1], state[2]) if dynamics == "bicycle" else (state[0], state[1])


def _normalise(scenario, result) -> tuple[dict, list[dict], list]:
    """(reports {vid: [report dict]}, truth per frame [dict], states per tick {vid: [x]})."""
    from sim_harness.record import RunRecord, read_record, report_fields

    if isinstance(result, (str, Path)):
        result = read_record(result)
    if isinstance(result, RunRecord):
        reports: dict = {}
        for r in result.reports:
            reports.setdefault(r["vehicle_id"], []).append(r)
        states: dict = {}
        for t in result.ticks:
            for vid, x in t["states"].items():
                states.setdefault(vid, []).append(np.array([np.nan if v is None else v for v in x], float))
        truth = [t["truth"] for t in result.frames()]
        return reports, truth, states
    reports = {vid: [report_fields(r) for r in rs] for vid, rs in result.reports.items()}
    truth = [{"footprints": {k: np.asarray(v).tolist() for k, v in ft.footprints.items()},
              "vehicles": {vid: {"label": vt.label, "seq": vt.seq} for vid, vt in ft.vehicles.items()}}
             for ft in result.truth]
    return reports, truth, result.trajectories


def replay_frame(scenario, states: dict, frame_index: int):
    """The Observation (scans + truth) of LiDAR frame ``frame_index``, vehicles forced to the recorded states."""
    from sim_harness.engine import Simulation

    sim = Simulation(scenario, np.random.default_rng(scenario.seed))
    k = -1
    while not sim.done:
        for vid, xs in states.items():
            if sim.tick < len(xs) and vid in sim.world.vehicles and np.all(np.isfinite(xs[sim.tick])):
                sim.world.vehicles[vid].x = np.asarray(xs[sim.tick], float).copy()
        obs = sim.observe()
        if obs.lidar:
            k += 1
            if k == frame_index:
                return obs
        sim.step({})
    return None


def _world_points(m):
    """World xyz of a SimLidar's returns, and a per-point flag: off-grid (injected) point."""
    from services.perception.observation import observe

    o = observe(m.ranges_m, m.extra_points_m, m.sensor, m.pose)
    return o.points_m, o.channel, o.column


def scene_figure(scenario, obs, reports_at_frame: dict, victim: str, neighbour: str | None, states: dict,
                 path: Path, title_extra: str = "") -> Path:
    """One frame from above (Figs. 4-6): scene, joint point cloud, occupied areas, unsafe region, trajectory."""
    fig, ax = plt.subplots(figsize=(11, 6.5))
    for w in scenario.walls:
        ax.plot([w.start_m[0], w.end_m[0]], [w.start_m[1], w.end_m[1]], color="k", lw=3, solid_capstyle="butt")
    ax.plot([], [], color="k", lw=3, label="walls (map)")
    fps = obs.truth.footprints
    vids = {v.id for v in scenario.vehicles}
    for name, fp in fps.items():
        fp = np.asarray(fp)
        if name in vids:
            col = "tab:blue" if name == victim else ("tab:green" if name == neighbour else "0.5")
            ax.add_patch(MplPolygon(fp, closed=True, fc=col, ec="k", alpha=0.35))
            ax.text(*fp.mean(axis=0), name, ha="center", va="center", fontsize=10, weight="bold")
        elif name.startswith("attack:"):
            ax.add_patch(MplPolygon(fp, closed=True, fc="gold", ec="darkorange", lw=1.5, alpha=0.6,
                                    label="adversarial object (AO)"))
        else:
            ax.add_patch(MplPolygon(fp, closed=True, fc="saddlebrown", ec="k", alpha=0.8))
    ax.add_patch(MplPolygon(np.zeros((3, 2)), fc="saddlebrown", ec="k", alpha=0.8, label="real obstacles"))
    a = scenario.attack
    if a is not None and a.kind in ("NEO", "PRA"):
        ax.add_patch(Circle(a.center, a.radius, fill=False, ls="--", ec="red", lw=1.5,
                            label=f"attack cylinder ({a.kind})"))
    # joint point cloud
    spoof_pts = []
    for vid, colour in ((victim, "tab:blue"), (neighbour, "tab:green")):
        if vid is None or vid not in obs.lidar:
            continue
        m = obs.lidar[vid] if vid != victim else own_frame(obs.lidar[vid])   # as the vehicle placed it
        pts, ch, col = _world_points(m)
        vt = obs.truth.vehicles[vid]
        spoofed = ch < 0
        on = ch >= 0
        if vt.spoofed_mask.any():
            spoofed[on] = vt.spoofed_mask[ch[on], col[on]]
        keep = pts[:, 2] > 0.15
        ax.scatter(pts[keep & ~spoofed, 0], pts[keep & ~spoofed, 1], s=0.6, c=colour, alpha=0.6,
                   label=f"{vid}'s point cloud")
        spoof_pts.append(pts[spoofed])
    if spoof_pts and sum(len(p) for p in spoof_pts):
        sp = np.vstack(spoof_pts)
        ax.scatter(sp[:, 0], sp[:, 1], s=4, c="red", marker="x", lw=0.6, label="spoofed points")
    rep = reports_at_frame.get(victim)
    verdict_txt = "no report"
    if rep is not None:
        first = {}
        for v in rep["verdicts"]:
            poly = np.asarray(v["polygon_m"], float)
            if poly.shape[0] >= 3:
                c = VERDICT_COLOUR.get(v["verdict"], "k")
                lab = None if v["verdict"] in first else f"occupied area: {v['verdict']}"
                first[v["verdict"]] = 1
                ax.add_patch(MplPolygon(poly, closed=True, fill=False, ec=c, lw=1.2, ls=":", label=lab))
        lab = "unsafe region"
        for u in rep["unsafe_region"]:
            poly = np.asarray(u["vertices_m"], float)
            if poly.shape[0] >= 3:
                ax.add_patch(MplPolygon(poly, closed=True, fc="red", ec="red", alpha=0.18, hatch="//", label=lab))
                lab = None
        verdict_txt = rep["attack_class"]
    for v in scenario.vehicles:
        xs = states.get(v.id, [])
        if v.controller == "mpc" and xs:
            p = np.array([_xy(x, v.dynamics) for x in xs])
            ax.plot(p[:, 0], p[:, 1], "-", color="m", lw=2, label=f"{v.id} MPC trajectory")
            if v.goal is not None:
                ax.plot(*v.goal, marker="*", ms=14, color="m", ls="none", label=f"{v.id} goal")
    truth_lab = obs.truth.vehicles[victim].label
    ax.set_title(f"{scenario.name} frame {obs.truth.vehicles[victim].seq}: {victim} verdict {verdict_txt} "
                 f"(truth {truth_lab}){title_extra}")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    ctr = np.asarray(fps[victim]).mean(axis=0)
    focus = [ctr]
    if a is not None:
        focus.append(np.asarray(a.center))
    if neighbour is not None and neighbour in fps:
        focus.append(np.asarray(fps[neighbour]).mean(axis=0))
    for v in scenario.vehicles:
        if v.goal is not None:
            focus.append(np.asarray(v.goal))
    f = np.array(focus)
    lo, hi = f.min(axis=0) - 10, f.max(axis=0) + 10
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, markerscale=4)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_scene_figures(scenario, inprocess_result_or_record, out_dir, frames: str = "last") -> list[Path]:
    """Scene figures (PNG) of the victim (attack victim, else the first vehicle) for the demo.

    ``frames``: ``last`` (the last LiDAR frame), ``first`` or ``all``. Returns the written paths.
    """
    out = Path(out_dir)
    reports, truth, states = _normalise(scenario, inprocess_result_or_record)
    if not truth:
        return []
    victim = scenario.attack.victim if scenario.attack is not None else scenario.vehicles[0].id
    idx = {"last": [len(truth) - 1], "first": [0], "all": list(range(len(truth)))}[frames]
    paths = []
    for k in idx:
        seq = truth[k]["vehicles"][victim]["seq"]
        at = {vid: next((r for r in rs if r["seq"] == seq), None) for vid, rs in reports.items()}
        rep = at.get(victim)
        used = list(rep.get("neighbours_used", [])) if rep else []
        obs = replay_frame(scenario, states, k)
        if obs is None:
            continue
        if used:
            nb = used[0]
        else:
            others = [v.id for v in scenario.vehicles if v.id != victim]
            c = np.asarray(obs.truth.footprints[victim]).mean(axis=0)
            nb = min(others, key=lambda o: float(np.hypot(*(np.asarray(obs.truth.footprints[o]).mean(axis=0) - c))),
                     default=None)
        safe = scenario.name.replace("/", "_").replace("+", "_")
        paths.append(scene_figure(scenario, obs, at, victim, nb, states, out / f"{safe}-{victim}-frame{seq}.png"))
    return paths


def figures_for_file(path, out_dir) -> list[Path]:
    """Run one scenario file in-process (product only) and write its scene figure."""
    from services.inprocess import run_inprocess
    from sim_harness.scenario import load_scenario

    sc = load_scenario(path)
    return write_scene_figures(sc, run_inprocess(sc), out_dir)


# --- suite figures -----------------------------------------------------------------------------
def confusion_figure(confusion: dict, path: Path, title: str = "confusion matrix (ours)") -> Path:
    rows = [t for t in confusion if sum(confusion[t].values())] or list(confusion)
    cols = list(next(iter(confusion.values())).keys())
    m = np.array([[confusion[r].get(c, 0) for c in cols] for r in rows], float)
    norm = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
    fig, ax = plt.subplots(figsize=(1.1 * len(cols) + 2, 0.8 * len(rows) + 1.8))
    im = ax.imshow(norm, cmap="Blues", vmin=0, vmax=1)
    for i in range(len(rows)):
        for j in range(len(cols)):
            ax.text(j, i, f"{int(m[i, j])}", ha="center", va="center",
                    color="white" if norm[i, j] > 0.5 else "black", fontsize=9)
    ax.set_xticks(range(len(cols)), cols, rotation=30)
    ax.set_yticks(range(len(rows)), rows)
    ax.set_xlabel("predicted class")
    ax.set_ylabel("true class")
    ax.set_title(title)
    fig.colorbar(im, ax=ax, label="share of the true class's frames")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def baselines_figure(methods: dict, path: Path, title: str = "baselines side by side") -> Path:
    names = [m for m in METHODS if m in methods]
    groups = list(ATTACKS) + ["FPR"]
    fig, ax = plt.subplots(figsize=(10, 4.5))
    w = 0.8 / max(len(names), 1)
    for i, m in enumerate(names):
        vals = [100 * (methods[m]["tpr"].get(c) or 0.0) for c in ATTACKS] + [100 * (methods[m]["fpr"] or 0.0)]
        ax.bar(np.arange(len(groups)) + (i - (len(names) - 1) / 2) * w, vals, w, label=m)
    ax.set_xticks(range(len(groups)), [f"{g} TPR" for g in ATTACKS] + ["FPR"])
    ax.set_ylabel("% of vehicle frames")
    ax.set_ylim(0, 105)
    ax.set_title(title)
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def suite_figures(summary: dict, out_dir) -> list[Path]:
    out = Path(out_dir)
    paths = [confusion_figure(summary["confusion"], out / "confusion_ours.png")]
    if summary.get("methods"):
        paths.append(baselines_figure(summary["methods"], out / "baselines.png"))
    return paths
