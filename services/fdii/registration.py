"""Relative pose registration of a neighbour's scan to the victim's frame (beyond the paper).

The paper takes the shared poses x_j as exact. With a stated pose error (e.g. 0.2 m /
0.2 deg, GNSS-grade), every comparison of the victim's points with a neighbour's areas
must allow k (sigma_A + sigma_j) + k (sigma_yaw,A + sigma_yaw,j) d: about 1.2 m at k = 3,
which swallows most of what Lemma 2 tells apart (a PRA2 cylinder of 1.3 m radius that j
partly sees reads PRA3). What Lemma 2 needs is not the world pose but the *relative* pose
of j's frame in A's frame, and that the two scans measure directly: both LiDARs see the
same walls, parked objects and each other's bodies (each vehicle knows its own body box
exactly in its own frame).

:func:`register` estimates the 2-D rigid correction M = (t, theta) about j's sensor
position c that maps j's believed frame onto A's believed frame, by robust point-to-line
ICP on the bird's-eye view of both scans' obstacle returns (z > zeta^z), with each
vehicle's own body outline (the edges the other can see) added to its own point set.
Its result is kept only if it is *checked*:

- at least ``min_inliers`` correspondences within the final gate;
- the correction lies within the prior bound (k (sigma_A + sigma_j), and likewise for yaw):
  a correction the stated bounds rule out is a wrong minimum, not a measurement;
- the vehicles' own body outlines support it, and the neighbour's own returns on the
  victim's body (which no spoofer of the victim's LiDAR can move) pin it in every direction
  the default map's walls leave free (:func:`wall_pins`: the walls fix the direction across
  them when the victim's wall returns that the neighbour's match fix it even without those
  in any one spoof window, and the neighbour's wall returns alone agree with the estimate
  there; the translation landscape's rival peaks are then looked for along the walls only,
  and the anchor's pin along them counts only faces within ``max_anchor_face_deg`` of that
  direction);
- the estimate is well conditioned in *every* direction (checked by register_view): the Gauss-Newton covariance
  ``covariance_inflation`` s^2 H^-1 (s: the inlier residual scale, floored at the range
  noise) gives sigma_t = sqrt(lambda_max) and sigma_theta below the prior ones. A street of
  two parallel walls leaves the along-street direction free: then H is near singular there,
  sigma_t is large and the registration is refused (the stated bounds stay);
- sigma_t and sigma_theta are floored (``min_position_stddev_m``, ``min_yaw_stddev_rad``)
  for what the model leaves out (objects moving within the stamp skew, surface sampling).

A checked registration replaces j's pose by the corrected one and j's stated pose sigmas by
(sigma_t, sigma_theta) *relative to A*: in the pair tests A's own pose sigma is then 0
(both sets of points are in A's frame). Against the default map (world frame) j's points
carry A's bound plus the registration's (``NeighbourView.map_pose_stddev``).

Threat model: only one LiDAR is compromised. Spoofed points in A's scan have no
counterpart in j's (j sees through them or is shadowed): they fall outside the gate. A
removal hides returns from A: j's points there have no counterpart either. Both are a small
share of the correspondences (walls, bodies, other objects), and the Huber-weighted estimate
must also fit the neighbour's returns on the victim's own body, which the victim's LiDAR
cannot touch (a compromised victim could copy its other returns elsewhere). The walls' part
assumes more: the spoofer injects and removes returns within one azimuth window of at most
``spoof_window_deg`` (40 deg) of A's scan, so it cannot rewrite A's wall returns wherever
they are seen. An attacker that shifts all of A's wall returns (and the objects with them)
across the street moves the walls' fix with them and is not caught where j sees only one
face of A; against such an attacker set ``spoof_window_deg`` to 0 (the anchor then pins
every direction, as before the walls' part; about half the registrations are lost).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, fields, replace

import numpy as np
from scipy.ndimage import distance_transform_edt
from scipy.spatial import cKDTree

from proto.scan import Pose
from services.perception.observation import observe_above
from services.perception.prune import map_mask_bounded


@dataclass(frozen=True)
class RegistrationConfig:
    """Parameters of :func:`register` (see the module docstring)."""

    enabled: bool = True
    cell_m: float = 0.1
    """Bird's-eye-view grid the points are thinned to (one mean point per cell)."""
    normal_neighbours: int = 6
    """Points per local line fit (the target's normals)."""
    min_linearity: float = 0.6
    """A target point whose local fit is less line-like than this is matched point-to-point."""
    final_gate_m: float = 0.3
    """Correspondence gate at convergence [m]."""
    max_iterations: int = 40
    min_inliers: int = 40
    covariance_inflation: float = 10.0
    """Factor on s^2 H^-1: neighbouring residuals are not independent (surfaces sampled on a grid)."""
    min_position_stddev_m: float = 0.05
    min_yaw_stddev_rad: float = math.radians(0.05)
    max_points: int = 2000
    """At most this many thinned source points are used (evenly strided)."""
    min_peak_margin: float = 8.0
    """The estimate's translation must explain this many more source points than any offset
    more than ``peak_separation_m`` away (translation_peak), else it is ambiguous."""
    peak_separation_m: float = 0.3
    """Peaks of the translation landscape closer than this are one peak."""
    peak_candidates: int = 6
    """Landscape peaks scored again with the surfaces' orientation (translation_peak)."""
    min_anchor_returns: int = 10
    """At convergence at least this many of the neighbour's returns must lie on the victim's
    own body outline (anchor_support: the one structure a spoofer of the victim's LiDAR
    cannot move) ..."""
    min_anchor_pin: float = 2.0
    """... and their outline normals must pin the translation in every direction the default
    map's walls leave free with this many returns' worth (lambda_min of sum n n^T: a corner,
    not one side, of the car; with the walls fixing one direction, sum (n . u)^2 along the
    free one over the faces facing it, anchor_support)."""
    min_anchor_share: float = 0.8
    """... and at least this share of the neighbour's returns near the victim's outline must
    lie on it (a fit that moves part of the victim's car off its outline is wrong)."""
    min_body_support: int = 10
    """At convergence at least this many returns must lie on the vehicles' own body
    outlines (body_support; 0: not required)."""
    min_wall_pin: float = 40.0
    """The default map's walls fix a direction v of the translation (:func:`wall_pins`) when
    the victim's wall returns matched by the neighbour's give at least this many returns'
    worth along v (sum (n . v)^2 over distinct victim returns, n the map's wall normal) ..."""
    spoof_window_deg: float = 40.0
    """... also without the victim's returns in any one azimuth window this wide (seen from
    the victim's sensor): the widest window a spoofer of the victim's LiDAR is assumed to
    inject or remove returns in (the harness's spoof cylinder of 1.3 m spans it from 3.6 m
    on). An attacker who rewrites the victim's wall returns over more than one such window
    is outside this model; 0 switches the walls' part off (the landscape and the anchor then
    judge every direction, as against an attacker who may move any return) ..."""
    max_wall_disagreement_m: float = 0.1
    """... and the neighbour's wall returns alone agree with the estimate along v within this
    (the mean point-to-wall residual along v: objects that pulled the fit off the walls
    leave the direction to the anchor)."""
    max_anchor_face_deg: float = 30.0
    """With one direction fixed by the walls, the anchor's pin along the free direction u
    counts only returns on faces whose normal is within this angle of u (a face at a
    shallow angle to u barely limits a shift along u within the gate)."""

    def __post_init__(self) -> None:
        if not (isinstance(self.max_anchor_face_deg, (int, float)) and 0.0 <= self.max_anchor_face_deg <= 90.0):
            raise ValueError("RegistrationConfig.max_anchor_face_deg must be in [0, 90]")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "enabled":
                if not isinstance(v, bool):
                    raise ValueError("RegistrationConfig.enabled must be a bool")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"RegistrationConfig.{f.name} must be a finite number >= 0, got {v!r}")
        if self.cell_m <= 0 or self.final_gate_m <= 0 or self.normal_neighbours < 3:
            raise ValueError("RegistrationConfig: cell_m and final_gate_m must be > 0, normal_neighbours >= 3")
        if not 0.0 <= self.min_linearity < 1.0:
            raise ValueError("RegistrationConfig.min_linearity must be in [0, 1)")


@dataclass(frozen=True)
class Registration:
    """The correction M (t [m], theta [rad] about ``pivot_xy``) and its 1-sigma bounds.

    ``ok`` is False (with ``reason``) when the estimate failed a check; then nothing is applied."""

    ok: bool
    reason: str
    t_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    theta_rad: float = 0.0
    pivot_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))
    position_stddev_m: float = math.inf
    yaw_stddev_rad: float = math.inf
    inliers: int = 0
    rms_m: float = math.nan

    def apply_xy(self, xy: np.ndarray) -> np.ndarray:
        """M(p) = R(theta) (p - c) + c + t for points (n, 2)."""
        c, s = math.cos(self.theta_rad), math.sin(self.theta_rad)
        d = np.asarray(xy, float) - self.pivot_xy
        return np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], axis=1) + self.pivot_xy + self.t_xy

    def apply_pose(self, pose: Pose) -> Pose:
        """The pose moved by M (position and yaw)."""
        x, y = self.apply_xy(np.array([[pose.x_m, pose.y_m]]))[0]
        return Pose(float(x), float(y), pose.z_m, pose.yaw_rad + self.theta_rad)


#: No points (n, 2 empty): _rows without point targets.
_NO_XY = np.zeros((0, 2))

#: thin's cell key is i_x * _KEY_STRIDE + i_y (cells ordered by i_x, then i_y).
_KEY_STRIDE = 4_000_003


def _kd_tree(points_xy: np.ndarray) -> cKDTree:
    """The k-d tree of the nearest-point queries: split by the sliding-midpoint rule (not the
    median; faster to build and to query on these clouds). The queries are exact: the same
    nearest points and distances as with the default tree (only which of two points at
    exactly the same distance comes first could differ)."""
    return cKDTree(points_xy, leafsize=8, balanced_tree=False)


def thin(points_xy: np.ndarray, cell_m: float) -> np.ndarray:
    """One mean point per occupied ``cell_m`` grid cell (the bird's-eye view, evenly weighted),
    the cells in the order of their key i_x * 4000003 + i_y (i = floor(p / cell_m)).

    Where the points span a small grid (at most 8 cells per point, or 2^16) the cells are
    numbered on that dense grid by a count per cell (row-major: the same order as the key's
    while the i_y span is below the key's stride and the key does not overflow) instead of a
    sort; the means are the same per-cell sums in point order (np.bincount) either way."""
    p = np.asarray(points_xy, float)
    fin = np.isfinite(p)
    if not fin.all():
        p = p[fin[:, 0] & fin[:, 1]]
    if p.shape[0] == 0:
        return np.zeros((0, 2))
    key = np.floor(p / cell_m).astype(np.int64)
    ix, iy = key[:, 0], key[:, 1]
    x0, y0 = int(ix.min()), int(iy.min())
    nx, ny = int(ix.max()) - x0 + 1, int(iy.max()) - y0 + 1
    small_keys = -(1 << 40) < x0 and x0 + nx < (1 << 40)  # |i_x| * 4000003 + |i_y| < 2^63
    if small_keys and ny < _KEY_STRIDE and nx * ny <= max(8 * p.shape[0], 1 << 16):
        cell = (ix - x0) * ny + (iy - y0)
        occupied = np.zeros(nx * ny, dtype=bool)
        occupied[cell] = True
        occupied = np.flatnonzero(occupied)
        rank = np.empty(nx * ny, np.int32)  # the occupied cells' order on the grid
        rank[occupied] = np.arange(occupied.size, dtype=np.int32)
        inv = rank[cell]
        counts = np.bincount(inv, minlength=occupied.size)
    else:
        _, inv, counts = np.unique(ix * _KEY_STRIDE + iy, return_inverse=True, return_counts=True)
        inv = inv.ravel()
    out = np.stack([np.bincount(inv, p[:, 0], counts.size), np.bincount(inv, p[:, 1], counts.size)], axis=1)
    return out / counts[:, None]


def visible_outline(footprint_m: np.ndarray, viewer_xy: np.ndarray, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples (n, 2) and outward normals (n, 2) of the footprint's edges that face ``viewer_xy``
    (the sides another LiDAR there can see), every ``spacing_m``."""
    f = np.asarray(footprint_m, float)
    ctr = f.mean(axis=0)
    pts, nrm = [], []
    for i in range(f.shape[0]):
        a, b = f[i], f[(i + 1) % f.shape[0]]
        e = b - a
        ln = float(np.hypot(*e))
        if ln < 1e-9:
            continue
        n = np.array([e[1], -e[0]]) / ln
        if np.dot(n, (a + b) / 2 - ctr) < 0:
            n = -n
        if np.dot(n, viewer_xy - (a + b) / 2) <= 0:
            continue
        k = max(int(ln / spacing_m), 1)
        s = (np.arange(k) + 0.5) / k
        pts.append(a[None, :] + s[:, None] * e[None, :])
        nrm.append(np.repeat(n[None, :], k, axis=0))
    if not pts:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(pts), np.concatenate(nrm)


def line_normals(points_xy: np.ndarray, tree: cKDTree, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(unit normals (n, 2), linearity (n,)) of each point's local fit over its k nearest points:
    the normal is the minor axis of their covariance; linearity 1 - lambda_min / lambda_max."""
    n = points_xy.shape[0]
    if n == 0:
        return np.zeros((0, 2)), np.zeros(0)
    kk = min(k, n)
    _, idx = tree.query(points_xy, k=kk)
    idx = np.asarray(idx).reshape(n, kk)
    q = points_xy[idx]
    q = q - q.mean(axis=1, keepdims=True)
    cxx = (q[:, :, 0] ** 2).mean(axis=1)
    cyy = (q[:, :, 1] ** 2).mean(axis=1)
    cxy = (q[:, :, 0] * q[:, :, 1]).mean(axis=1)
    major = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
    tr, det = cxx + cyy, cxx * cyy - cxy ** 2
    disc = np.sqrt(np.maximum(tr ** 2 / 4 - det, 0.0))
    lmax, lmin = tr / 2 + disc, np.maximum(tr / 2 - disc, 0.0)
    lin = np.where(lmax > 1e-12, 1.0 - lmin / np.maximum(lmax, 1e-12), 0.0)
    return np.stack([-np.sin(major), np.cos(major)], axis=1), lin


def _clamped(step: np.ndarray, gate_m: float, yaw_m: float) -> np.ndarray:
    """A Gauss-Newton step no longer than the gate in translation and the yaw bound in yaw."""
    out = np.asarray(step, float).copy()
    n = float(np.hypot(out[0], out[1]))
    if n > gate_m:
        out[:2] *= gate_m / n
    out[2] = float(np.clip(out[2], -max(yaw_m, 1e-6), max(yaw_m, 1e-6)))
    return out


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def register(target_xy: np.ndarray, source_xy: np.ndarray, pivot_xy: np.ndarray, prior_position_m: float,
             prior_yaw_rad: float, noise_m: float, cfg: RegistrationConfig,
             target_fixed: tuple[np.ndarray, np.ndarray] | None = None,
             target_wall_normals: np.ndarray | None = None, source_on_wall: np.ndarray | None = None,
             target_sensor_xy: np.ndarray | None = None,
             source_fixed: tuple[np.ndarray, np.ndarray] | None = None) -> Registration:
    """M = (t, theta) about ``pivot_xy`` with M(source) on target (robust point-to-line ICP).

    ``target_xy``: the victim's thinned obstacle returns (its frame); ``source_xy``: the
    neighbour's (its believed frame), its own visible body outline included;
    ``target_fixed``: (points, normals) with exact normals (the victim's own visible body
    outline). ``target_wall_normals`` (n, 2): for the target points on a default-map wall
    that wall's unit normal, NaN elsewhere; ``source_on_wall``: the source points on a wall.
    Wall points are matched only to wall points, point-to-line with the map's normal: they
    fix the lateral position and the yaw and say nothing along the wall. Everything else
    (objects, bodies) is matched to everything else; its translation landscape
    (:func:`translation_peak`) must have one distinct peak where ICP ends.

    Every object point carries the normal of its surface facing the LiDAR that measured it
    (``target_sensor_xy`` for the target, ``pivot_xy`` for the source; the body outlines'
    normals face the other vehicle, ``source_fixed`` as ``target_fixed``): a point matches
    only a point whose surface faces the same way (the near and the far side of a car or a
    pedestrian, seen by two vehicles on opposite sides, are different surfaces).
    ``prior_position_m`` / ``prior_yaw_rad``: the k-sigma bounds the stated poses allow on
    the relative error (the correction must lie within them; the first gate is derived from
    them). ``noise_m``: the 1-sigma range noise (floor of the residual scale).
    """
    tgt = np.asarray(target_xy, float).reshape(-1, 2)
    src = np.asarray(source_xy, float).reshape(-1, 2)
    tw = np.full(tgt.shape, np.nan) if target_wall_normals is None else np.asarray(target_wall_normals, float)
    sw = np.zeros(src.shape[0], bool) if source_on_wall is None else np.asarray(source_on_wall, bool)
    if tw.shape != tgt.shape or sw.shape != (src.shape[0],):
        return Registration(False, "bad input: wall normals / wall mask do not fit the points")
    vals = (*np.asarray(pivot_xy, float).ravel(), prior_position_m, prior_yaw_rad, noise_m)
    if not all(math.isfinite(v) for v in vals) or min(prior_position_m, prior_yaw_rad) < 0:
        return Registration(False, "bad input: non-finite pivot or bounds")
    keep_t, keep_s = np.isfinite(tgt).all(axis=1), np.isfinite(src).all(axis=1)
    tgt, tw, src, sw = tgt[keep_t], tw[keep_t], src[keep_s], sw[keep_s]
    t_wall = np.isfinite(tw).all(axis=1)
    to = tgt[~t_wall]
    fixed_n = np.zeros((0, 2))
    if target_fixed is not None and target_fixed[0].shape[0]:
        to = np.concatenate([to, target_fixed[0]])
        fixed_n = np.asarray(target_fixed[1], float)
    tw_pts, tw_n = tgt[t_wall], tw[t_wall]
    if src.shape[0] > cfg.max_points:
        keep = np.arange(0, src.shape[0], int(math.ceil(src.shape[0] / cfg.max_points)))
        src, sw = src[keep], sw[keep]
    so, s_w = src[~sw], src[sw]
    sf_n = np.zeros((0, 2))
    if source_fixed is not None and source_fixed[0].shape[0]:
        so = np.concatenate([so, source_fixed[0]])
        sf_n = np.asarray(source_fixed[1], float)
    if tgt.shape[0] + fixed_n.shape[0] < cfg.min_inliers or src.shape[0] + sf_n.shape[0] < cfg.min_inliers:
        return Registration(False, f"too few points (victim {tgt.shape[0]}, neighbour {src.shape[0]})")
    if to.shape[0] < 3 or so.shape[0] < 3 or src.shape[0] < 3:
        return Registration(False, "no object or body returns to fix the position along the walls")
    n_free = to.shape[0] - fixed_n.shape[0]
    tree_o = _kd_tree(to)
    nrm, lin = line_normals(to[:n_free], _kd_tree(to[:n_free]) if n_free >= 3 else tree_o, cfg.normal_neighbours) \
        if n_free else (np.zeros((0, 2)), np.zeros(0))
    c = np.asarray(pivot_xy, float)
    if target_sensor_xy is not None and n_free:
        nrm = _facing(nrm, to[:n_free], np.asarray(target_sensor_xy, float))
    nrm_o = np.concatenate([nrm, fixed_n])
    line_o = np.concatenate([lin >= cfg.min_linearity, np.ones(fixed_n.shape[0], bool)])
    ns_free = so.shape[0] - sf_n.shape[0]
    s_nrm = line_normals(so[:ns_free], _kd_tree(so[:ns_free]), cfg.normal_neighbours)[0] if ns_free >= 3 \
        else np.zeros((ns_free, 2))
    s_nrm = np.concatenate([_facing(s_nrm, so[:ns_free], c), sf_n])
    orient = target_sensor_xy is not None
    tree_w = _kd_tree(tw_pts) if tw_pts.shape[0] else None
    d_max = float(np.hypot(*(np.concatenate([so, s_w]) - c).T).max())
    gate = min(max(prior_position_m + prior_yaw_rad * d_max, cfg.final_gate_m), 3.0)
    rel_o, rel_w = so - c, s_w - c

    def system(t: np.ndarray, th: float, gate_m: float) -> tuple[np.ndarray, np.ndarray, int]:
        R = _rot(th)
        po = rel_o @ R.T + c + t
        d, j = tree_o.query(po, distance_upper_bound=gate_m)
        # the matched source points (in order) and their targets, gathered once
        hit = np.flatnonzero(np.isfinite(d))
        jo = j[hit]
        if orient:
            face = _dot(nrm_o[jo], s_nrm[hit] @ R.T) > 0.0
            hit, jo = hit[face], jo[face]
        n_ok = int(hit.size)
        ln = line_o[jo]
        pt = ~ln
        jl, jp = jo[ln], jo[pt]
        J, r = _rows(po[hit[ln]], to[jl], nrm_o[jl], po[hit[pt]], to[jp], c + t)
        if tree_w is not None and rel_w.shape[0]:
            pw = rel_w @ R.T + c + t
            d, j = tree_w.query(pw, distance_upper_bound=gate_m)
            okw = np.isfinite(d)
            jw = j[okw]
            Jw, rw = _rows(pw[okw], tw_pts[jw], tw_n[jw], _NO_XY, _NO_XY, c + t)
            J, r, n_ok = np.concatenate([J, Jw]), np.concatenate([r, rw]), n_ok + int(okw.sum())
        return J, r, n_ok

    # the stated poses as a weak prior (MAP): a direction the data leave free is not pushed
    # anywhere by rounding; the covariance below is the data's alone (it shows that direction)
    sp, sy = max(prior_position_m, 1e-3) / 3.0, max(prior_yaw_rad, 1e-6) / 3.0
    prior_info = noise_m ** 2 * np.diag([1.0 / sp ** 2, 1.0 / sp ** 2, 1.0 / sy ** 2])
    t, th = np.zeros(2), 0.0
    for _ in range(2):  # ICP, then again from the translation peak if it lies elsewhere
        for _it in range(int(cfg.max_iterations)):
            J, r, n_ok = system(t, th, gate)
            if n_ok < cfg.min_inliers:
                return Registration(False, f"{n_ok} correspondences within {gate:.2f} m")
            s_h = gate / 3.0  # Huber weights at a third of the gate
            ar = np.abs(r)
            w = np.where(ar <= s_h, 1.0, s_h / np.maximum(ar, 1e-12))
            try:
                step = -np.linalg.solve(J.T @ (J * w[:, None]) + prior_info, J.T @ (w * r) + prior_info @ [*t, th])
            except np.linalg.LinAlgError:
                return Registration(False, "singular normal equations")
            step = _clamped(step, gate, prior_yaw_rad)
            t = t + step[:2]
            th += float(step[2])
            small = float(np.hypot(*step[:2])) < 1e-3 and abs(step[2]) < 2e-5
            if gate > cfg.final_gate_m:
                gate = max(cfg.final_gate_m, gate * 0.7)
            elif small:
                break
        R = _rot(th)
        po, pn = rel_o @ R.T + c + t, s_nrm @ R.T   # the source at the estimate (kept on break)
        pinned = wall_pins(tree_w, tw_n, rel_w @ R.T + c + t, target_sensor_xy, cfg)
        off, margin = translation_peak(to, po, prior_position_m, cfg, (nrm_o, pn) if orient else None, pinned)
        if margin < cfg.min_peak_margin:
            return Registration(False, f"ambiguous translation (peak margin {margin:.1f} < {cfg.min_peak_margin})")
        if float(np.hypot(*off)) <= 1.5 * cfg.cell_m:
            break
        t = t + off
    else:
        return Registration(False, "the translation peak and the ICP estimate do not agree")
    if orient and cfg.min_body_support > 0:
        body = body_support(tree_o, nrm_o, n_free, po, pn, ns_free, cfg.final_gate_m)
        if body < cfg.min_body_support:
            return Registration(False, f"the vehicles' bodies support it with {body} returns "
                                       f"(< {cfg.min_body_support})")
        # the anchor no spoofer can move: j's own returns on the victim's body outline (j's
        # LiDAR is honest, the outline exact in the victim's frame); they must be there and
        # pin the translation in every direction (a compromised victim LiDAR can copy its
        # other returns elsewhere, never j's returns on the victim's car)
        count, pin, share = anchor_support(to[n_free:], nrm_o[n_free:], po[:ns_free], pn[:ns_free], cfg.final_gate_m,
                                           prior_position_m + cfg.final_gate_m, pinned,
                                           math.radians(cfg.max_anchor_face_deg))
        if count < cfg.min_anchor_returns or pin < cfg.min_anchor_pin or share < cfg.min_anchor_share:
            return Registration(False, f"the neighbour's returns on our own body: {count}, pinning {pin:.1f} "
                                       f"in the weakest direction the walls leave, {share:.0%} of those near "
                                       f"it (need "
                                       f"{cfg.min_anchor_returns}, {cfg.min_anchor_pin}, "
                                       f"{cfg.min_anchor_share:.0%})")
    J, r, n_in = system(t, th, cfg.final_gate_m)
    if n_in < cfg.min_inliers:
        return Registration(False, f"{n_in} inliers at convergence", inliers=n_in)
    m = r.shape[0]
    s2 = max(float(r @ r) / max(m - 3, 1), noise_m ** 2)
    try:
        cov = cfg.covariance_inflation * s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return Registration(False, "degenerate geometry (singular H)", inliers=n_in)
    ev = np.linalg.eigvalsh(0.5 * (cov[:2, :2] + cov[:2, :2].T))
    sig_t = max(math.sqrt(max(float(ev[-1]), 0.0)), cfg.min_position_stddev_m)
    sig_th = max(math.sqrt(max(float(cov[2, 2]), 0.0)), cfg.min_yaw_stddev_rad)
    rms = math.sqrt(float(r @ r) / m)
    base = Registration(False, "", t, th, c, sig_t, sig_th, n_in, rms)
    if float(np.hypot(*t)) > prior_position_m or abs(th) > prior_yaw_rad:
        return replace(base, reason=f"correction ({float(np.hypot(*t)):.2f} m, {math.degrees(th):.2f} deg) "
                                    f"outside the stated bounds")
    return replace(base, ok=True, reason="registered")


def wall_normals(points_xy: np.ndarray, on_wall: np.ndarray, walls) -> np.ndarray:  # noqa: ANN001
    """(n, 2): for each point marked ``on_wall`` the unit normal of the nearest wall's centre
    line (the map's exact direction), NaN for the others."""
    out = np.full((points_xy.shape[0], 2), np.nan)
    if not walls or not on_wall.any():
        return out
    q = points_xy[on_wall]
    best = np.full(q.shape[0], np.inf)
    nrm = np.zeros((q.shape[0], 2))
    for w in walls:
        a, b = np.asarray(w.start_m, float), np.asarray(w.end_m, float)
        e = b - a
        ln = float(np.hypot(*e))
        if ln < 1e-9:
            continue
        u = np.clip(((q - a) @ e) / ln ** 2, 0.0, 1.0)
        d = np.hypot(*(q - (a + u[:, None] * e)).T)
        closer = d < best
        best[closer] = d[closer]
        nrm[closer] = np.array([-e[1], e[0]]) / ln
    out[on_wall] = nrm
    return out


def translation_peak(target_xy: np.ndarray, source_xy: np.ndarray, radius_m: float, cfg: RegistrationConfig,
                     normals: tuple[np.ndarray, np.ndarray] | None = None,
                     pinned: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """(offset [m] of the best translation of the source, its margin over the best one more than
    ``peak_separation_m`` away) on a ``cell_m`` grid within ``radius_m`` (correlative scan
    matching): the score of an offset is the sum over source points of
    exp(-d^2 / (2 cell^2)), d the distance to the nearest target point; the margin is thus
    in source points explained, a distinct peak has support no offset elsewhere has.

    ``normals`` (target, source; facing their LiDARs): the landscape's peaks (up to
    ``peak_candidates``, each more than ``peak_separation_m`` from the others) are scored
    again counting only source points with a target point of a surface facing the same way
    within ``final_gate_m`` (:func:`oriented_support`); best and margin are then those.

    ``pinned`` (m, 2): unit directions the default map's walls already fix (:func:`wall_pins`):
    only offsets within 1.5 cells of zero along each of them are candidates (a shift across
    a wall is ruled out by the wall, whatever the objects say), so the margin is the objects'
    along the directions the walls leave free."""
    g = cfg.cell_m
    # the window reaches past the peak separation, so a second peak can exist at all
    k = max(int(math.ceil(max(radius_m, cfg.peak_separation_m + 2 * g) / g)), 1)
    stride = int(math.ceil(source_xy.shape[0] / 2000)) if source_xy.shape[0] > 2000 else 1
    src = source_xy[::stride]
    # only target points the window can reach (the grid's size follows the source)
    reach = (k + 3) * g
    s_lo, s_hi = src.min(axis=0) - reach, src.max(axis=0) + reach
    target_xy = target_xy[((target_xy >= s_lo) & (target_xy <= s_hi)).all(axis=1)]
    if target_xy.shape[0] == 0:
        return np.zeros(2), 0.0
    lo = np.minimum(target_xy.min(axis=0), src.min(axis=0)) - (k + 2) * g
    hi = np.maximum(target_xy.max(axis=0), src.max(axis=0)) + (k + 2) * g
    shape = tuple(np.ceil((hi - lo) / g).astype(int) + 1)
    occ = np.ones(shape, dtype=bool)
    ti = np.floor((target_xy - lo) / g).astype(int)
    occ[ti[:, 0], ti[:, 1]] = False
    # every cell's nearest target cell (scipy's exact feature transform, as distance_transform_edt
    # builds it)
    near = distance_transform_edt(occ, return_distances=False, return_indices=True)
    si = np.floor((src - lo) / g).astype(int)
    offs = np.arange(-k, k + 1)
    score = _landscape(near, si, offs, g)
    gx, gy = np.meshgrid(offs * g, offs * g, indexing="ij")
    peaks = []
    work = score.copy()
    for n in (() if pinned is None else pinned):
        work[np.abs(gx * n[0] + gy * n[1]) > 1.5 * g] = -np.inf
    for _ in range(int(cfg.peak_candidates) if normals is not None else 2):
        a1, b1 = np.unravel_index(int(np.argmax(work)), work.shape)
        if not np.isfinite(work[a1, b1]):
            break
        peaks.append((np.array([gx[a1, b1], gy[a1, b1]]), float(work[a1, b1])))
        work[np.hypot(gx - gx[a1, b1], gy - gy[a1, b1]) <= cfg.peak_separation_m] = -np.inf
    if normals is not None:
        # a rival just past the separation still has its points within the final gate: the
        # rescoring gate is half the separation, so two peaks never share their support
        gate = min(cfg.final_gate_m, 0.5 * cfg.peak_separation_m)
        tree = _kd_tree(target_xy)
        peaks = list(zip([o for o, _ in peaks], oriented_supports(tree, normals[0], source_xy, normals[1],
                                                                  [o for o, _ in peaks], gate)))
        peaks.sort(key=lambda p: -p[1])
    if not peaks:
        return np.zeros(2), 0.0
    if len(peaks) < 2:
        return peaks[0][0], peaks[0][1]
    return peaks[0][0], peaks[0][1] - peaks[1][1]


def _landscape(near: np.ndarray, si: np.ndarray, offs: np.ndarray, g: float) -> np.ndarray:
    """translation_peak's scores (offsets x offsets): for the offset (offs[a], offs[b]) the
    sum over the source cells ``si``, in their order, of exp(-0.5 (d / g)^2), d = g times the
    distance [cells] from the moved cell to its nearest target cell (``near``: the feature
    transform). d has distance_transform_edt's floats: the squared distance summed in
    integers is the float sum of the same integer squares (exact below 2^53), so the term is
    a function of that integer s alone, read from :func:`_landscape_terms` (the same floats).
    Evaluated at the cells the window reads while they are at most _READ_CELLS times the
    grid's cells, else over the whole grid once (the same floats either way)."""
    m, shape = offs.size, near.shape[1:]
    terms = _landscape_terms(g)
    top = terms.size - 1  # every larger s has the term 0.0, as the last
    score = np.empty((m, m))
    if si.shape[0] * m * m <= _READ_CELLS * shape[0] * shape[1]:
        near_x, near_y = near[0].ravel(), near[1].ravel()  # by flat cell index x * shape[1] + y
        cy = si[:, 1:2] + offs[None, :]
        flat_y = si[:, 0:1] * shape[1] + cy
        for a, ox in enumerate(offs):
            cx, at = si[:, 0:1] + ox, flat_y + ox * shape[1]
            dx, dy = near_x.take(at) - cx, near_y.take(at) - cy
            sq = dx * dx
            sq += dy * dy
            np.minimum(sq, top, out=sq)
            score[a] = terms.take(sq).sum(axis=0)
        return score
    dx = near[0] - np.arange(shape[0], dtype=np.int64)[:, None]
    dy = near[1] - np.arange(shape[1], dtype=np.int64)[None, :]
    L = terms.take(np.minimum(dx * dx + dy * dy, top))
    for a, ox in enumerate(offs):
        score[a] = L[si[:, 0:1] + ox, si[:, 1:2] + offs[None, :]].sum(axis=0)
    return score


@functools.lru_cache(maxsize=8)
def _landscape_terms(g: float) -> np.ndarray:
    """exp(-0.5 (d / g)^2) with d = sqrt(s) g for the squared cell distances s = 0, 1, ...
    (read-only): the landscape's term of a cell, as the same float operations give it,
    up to the first s where it is 0.0 (exp underflows near s = 1491; the term does not grow
    with s, so it is 0.0 for every s from there on)."""
    n = 2048
    while True:
        d = np.sqrt(np.arange(n).astype(np.float64)) * g
        t = np.exp(-0.5 * (d / g) ** 2)
        if t[-1] == 0.0:
            t.flags.writeable = False
            return t
        n *= 2


#: _landscape reads the cells one by one while they are at most this many times the grid's
#: (measured: both ways cost about the same at 4 to 5 reads per grid cell).
_READ_CELLS = 4


def body_support(tree: cKDTree, target_normals: np.ndarray, n_target_scanned: int, source_xy: np.ndarray,
                 source_normals: np.ndarray, n_source_scanned: int, gate_m: float, k: int = 4) -> int:
    """The correspondences that involve a vehicle's own body outline (the targets from
    ``n_target_scanned`` on, the sources from ``n_source_scanned`` on), counted as real
    returns: each vehicle knows its body box exactly in its own frame, so the other's
    returns on it are the one structure whose place in both frames is known; a shift that
    aligns two look-alike surfaces of different objects does not also align the bodies.

    A real return supports at most one outline sample and an outline sample one return
    (the count is the smaller of the distinct returns and distinct samples used): the
    outlines are sampled densely, a far car may have a handful of returns on it."""
    good, jj = _oriented_neighbours(tree, target_normals, source_xy, source_normals, gate_m, k)
    # real source returns on the victim's outline
    on_tb = good & (jj >= n_target_scanned)
    src_real = np.arange(source_xy.shape[0]) < n_source_scanned
    a = _matched(on_tb[src_real], jj[src_real])
    # the neighbour's outline samples on the victim's real returns
    on_tr = good & (jj < n_target_scanned)
    b = _matched(on_tr[~src_real], jj[~src_real])
    return a + b


def anchor_support(outline_xy: np.ndarray, outline_normals: np.ndarray, source_xy: np.ndarray,
                   source_normals: np.ndarray, gate_m: float, near_m: float,
                   pinned: np.ndarray | None = None, max_face_rad: float = math.radians(30.0)
                   ) -> tuple[int, float, float]:
    """j's real returns (``source_xy``, in the victim's frame by the estimate) on the victim's
    own body outline: (how many lie within ``gate_m`` of it on a surface facing the same way,
    lambda_min of sum n n^T of the outline normals they hit, their share of all j's returns
    within ``near_m`` of the outline). The one structure no spoofer of the victim's LiDAR can
    move: at the true correction every return of j on the victim's car lies on its outline.

    ``pinned``: directions the default map's walls fix (:func:`wall_pins`); the pin is then
    taken along the direction they leave free only: sum (n . u)^2 for the unit u normal to
    the one pinned direction, over the hits whose outline normal is within ``max_face_rad``
    of +-u (a face at a shallow angle to u limits a shift along u only to about
    gate / sin(angle): the long side of a car yawed 15 deg to the walls does not anchor the
    position along them); infinite when the walls fix both."""
    if source_xy.shape[0] == 0 or outline_xy.shape[0] == 0:
        return 0, 0.0, 0.0
    tree = _kd_tree(outline_xy)
    d, j = tree.query(source_xy, k=1, distance_upper_bound=max(near_m, gate_m))
    near = np.isfinite(d)
    if not near.any():
        return 0, 0.0, 0.0
    jj = np.where(near, j, 0)
    hit = near & (d <= gate_m) & (_dot(outline_normals[jj], source_normals) > 0.0)
    if not hit.any():
        return 0, 0.0, 0.0
    n = outline_normals[jj[hit]]
    A = n.T @ n
    k = 0 if pinned is None else len(pinned)
    if k >= 2:
        pin = math.inf
    elif k == 1:
        u = np.array([-pinned[0][1], pinned[0][0]])
        nu = n @ u
        nu = nu[np.abs(nu) >= math.cos(max_face_rad)]
        pin = float(nu @ nu)
    else:
        pin = float(np.linalg.eigvalsh(A)[0])
    return int(hit.sum()), pin, float(hit.sum() / near.sum())


def wall_pins(tree_w: cKDTree | None, target_wall_normals: np.ndarray, source_wall_xy: np.ndarray,
              target_sensor_xy: np.ndarray | None, cfg: RegistrationConfig) -> np.ndarray:
    """(m, 2) unit directions v of the translation the default map's walls fix at the current
    estimate (``source_wall_xy``: j's wall returns moved by it), robust to a spoofer of the
    victim's LiDAR acting in one azimuth window (``cfg.spoof_window_deg``).

    The victim's wall returns nearest j's within the final gate (each counted once, n its
    map normal) give W = sum n n^T; an eigenvector v of W is a fixed direction when

    - sum (n . v)^2 >= ``min_wall_pin`` still holds without the returns of the worst azimuth
      window of ``spoof_window_deg`` seen from ``target_sensor_xy`` (so the returns a
      spoofer can inject or remove do not make the fix), and
    - j's wall returns alone agree with the estimate along v: |sum (n.v) r / sum (n.v)^2| <=
      ``max_wall_disagreement_m``, r the point-to-wall residuals (objects that pulled the fit
      off the walls, e.g. copies of them moved by a spoofer, leave v to the anchor).

    Two parallel walls fix the lateral direction, never the one along them. None without the
    sensor position or with ``spoof_window_deg`` 0."""
    none = np.zeros((0, 2))
    if (tree_w is None or source_wall_xy.shape[0] == 0 or target_sensor_xy is None or cfg.spoof_window_deg <= 0
            or not np.isfinite(np.asarray(target_sensor_xy, float)).all()):
        return none
    sxy = np.asarray(target_sensor_xy, float)
    d, j = tree_w.query(source_wall_xy, distance_upper_bound=cfg.final_gate_m)
    ok = np.isfinite(d)
    if not ok.any():
        return none
    jo = j[ok]
    jj = np.flatnonzero(np.bincount(jo))  # the distinct matched targets, sorted (np.unique's)
    if jj.size < cfg.min_wall_pin:
        return none
    q, n = tree_w.data[jj], target_wall_normals[jj]
    w, vecs = np.linalg.eigh(n.T @ n)
    bearing = np.arctan2(q[:, 1] - sxy[1], q[:, 0] - sxy[0])
    order = np.argsort(bearing, kind="stable")
    az = bearing[order]
    win = math.radians(cfg.spoof_window_deg)
    az2 = np.concatenate([az, az + 2.0 * math.pi])
    ends = np.searchsorted(az2, az + win, side="right")     # window [az_i, az_i + win]
    # the residuals of j's matched wall returns against the victim's, along each normal
    n_src = target_wall_normals[jo]
    r = ((source_wall_xy[ok] - tree_w.data[jo]) * n_src).sum(axis=1)
    out = []
    for i in range(2):
        v = vecs[:, i]
        if w[i] < cfg.min_wall_pin:
            continue
        g = (n[order] @ v) ** 2
        cg = np.concatenate([[0.0], np.cumsum(np.concatenate([g, g]))])
        worst = float((cg[ends] - cg[np.arange(az.size)]).max()) if win < 2.0 * math.pi else float(g.sum())
        if float(g.sum()) - worst < cfg.min_wall_pin:
            continue
        nv = n_src @ v
        den = float(nv @ nv)
        if den <= 0.0 or abs(float((nv * r).sum()) / den) > cfg.max_wall_disagreement_m:
            continue
        out.append(v)
    return np.array(out).reshape(-1, 2)


def _matched(good: np.ndarray, targets: np.ndarray) -> int:
    """min(distinct sources with a good target, distinct good targets)."""
    if good.size == 0:
        return 0
    n_src = int(good.any(axis=1).sum())
    n_tgt = int(np.count_nonzero(np.bincount(targets[good])))  # the distinct target indices
    return min(n_src, n_tgt)


def oriented_support(tree: cKDTree, target_normals: np.ndarray, source_xy: np.ndarray, source_normals: np.ndarray,
                     offset: np.ndarray, gate_m: float, k: int = 4) -> float:
    """How many source points, moved by ``offset``, have one of their ``k`` nearest target
    points within ``gate_m`` on a surface facing the same way (normals' dot product > 0),
    counted as min(distinct sources, distinct targets used): a dense outline on a few far
    returns is as much support as those returns."""
    same, jj = _oriented_neighbours(tree, target_normals, source_xy + offset, source_normals, gate_m, k)
    return float(_matched(same, jj))


def oriented_supports(tree: cKDTree, target_normals: np.ndarray, source_xy: np.ndarray, source_normals: np.ndarray,
                      offsets: list[np.ndarray], gate_m: float, k: int = 4) -> list[float]:
    """[oriented_support(..., o, ...) for o in offsets]: the same counts, every moved copy of
    the source in one nearest-target query (each point's neighbours do not depend on the others)."""
    if not offsets:
        return []
    n = source_xy.shape[0]
    moved = np.concatenate([source_xy + o for o in offsets])
    same, jj = _oriented_neighbours(tree, target_normals, moved, np.concatenate([source_normals] * len(offsets)),
                                    gate_m, k)
    return [float(_matched(same[i * n:(i + 1) * n], jj[i * n:(i + 1) * n])) for i in range(len(offsets))]


def _oriented_neighbours(tree: cKDTree, target_normals: np.ndarray, source_xy: np.ndarray,
                         source_normals: np.ndarray, gate_m: float, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(good (n, k'), target indices (n, k')): each source point's ``k`` nearest targets within
    ``gate_m`` whose surface faces the same way (normals' dot product > 0); index 0 where none."""
    d, j = tree.query(source_xy, k=min(k, tree.n), distance_upper_bound=gate_m)
    d, j = np.asarray(d).reshape(source_xy.shape[0], -1), np.asarray(j).reshape(source_xy.shape[0], -1)
    ok = np.isfinite(d)
    jj = np.where(ok, j, 0)
    return ok & (_dot(target_normals[jj], source_normals[:, None, :]) > 0.0), jj


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The 2-D dot products a . b along the last axis (broadcast), for comparisons with 0:
    (a * b).sum(axis=-1) but for the sign of a zero (numpy's sum starts from +0.0)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def _facing(normals: np.ndarray, points_xy: np.ndarray, sensor_xy: np.ndarray) -> np.ndarray:
    """The normals flipped to face the sensor that measured the points."""
    flip = _dot(sensor_xy[None, :] - points_xy, normals) < 0.0
    out = normals.copy()
    out[flip] = -out[flip]
    return out


def _rows(pl: np.ndarray, ql: np.ndarray, nl: np.ndarray, pp: np.ndarray, qp: np.ndarray, pivot: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """Jacobian rows d r / d (t_x, t_y, theta) and residuals r: one row n . (p - q) per line
    target (source ``pl`` on target ``ql`` with normal ``nl``), two rows (x and y of p - q)
    per point target (``pp`` on ``qp``; all the x rows, then all the y rows); theta about the
    moved pivot, d(R p)/d theta = perp = (-(p_y - c_y), p_x - c_x)."""
    m, k = pl.shape[0], pp.shape[0]
    J = np.empty((m + 2 * k, 3))
    r = np.empty(m + 2 * k)
    n_x, n_y = nl[:, 0], nl[:, 1]
    J[:m, 0] = n_x
    J[:m, 1] = n_y
    # n . v as numpy's row sum (n * v).sum(axis=1) gives it: n_x v_x + n_y v_y, + 0.0 (that
    # sum starts from +0.0: two -0.0 products make +0.0)
    J[:m, 2] = n_x * -(pl[:, 1] - pivot[1]) + n_y * (pl[:, 0] - pivot[0])
    J[:m, 2] += 0.0
    r[:m] = n_x * (pl[:, 0] - ql[:, 0]) + n_y * (pl[:, 1] - ql[:, 1])
    r[:m] += 0.0
    J[m:m + k, 0], J[m:m + k, 1] = 1.0, 0.0
    J[m:m + k, 2] = -(pp[:, 1] - pivot[1])
    J[m + k:, 0], J[m + k:, 1] = 0.0, 1.0
    J[m + k:, 2] = pp[:, 0] - pivot[0]
    r[m:m + k] = pp[:, 0] - qp[:, 0]
    r[m + k:] = pp[:, 1] - qp[:, 1]
    return J, r


def stated_bounds(victim_sensor, nb_sensor, k_sigma: float, separation_m: float = 0.0  # noqa: ANN001
                  ) -> tuple[float, float]:
    """(position, yaw) k-sigma bounds the stated poses allow on j's pose relative to A's, at
    j's sensor ``separation_m`` from A's: A's yaw error swings j's place in A's frame by
    sigma_yaw,A times that lever arm."""
    return (k_sigma * (victim_sensor.pose_position_stddev_m + nb_sensor.pose_position_stddev_m
                       + victim_sensor.pose_yaw_stddev_rad * max(separation_m, 0.0)),
            k_sigma * (victim_sensor.pose_yaw_stddev_rad + nb_sensor.pose_yaw_stddev_rad))


@dataclass(frozen=True, eq=False)
class VictimCloud:
    """The victim's side of every registration of a frame: its returns above the ground
    (x, y) and which of them lie on a default-map wall (found with the victim's pose bound)."""

    xy: np.ndarray
    on_wall: np.ndarray
    """(thinned once per frame, per kind: ``xy`` holds the object cells then the wall cells)"""


def victim_cloud(victim_xyz_points: np.ndarray, victim, zeta_z_m: float, k_sigma: float,  # noqa: ANN001
                 static_map=None, map_margin_m: float = 0.3, cell_m: float | None = None,  # noqa: ANN001
                 on_wall: np.ndarray | None = None) -> VictimCloud:
    """VictimCloud of A's returns (world frame as A believes it), thinned to ``cell_m``.

    ``on_wall``: the points' default-map mask (map_mask_bounded with A's pose and sensor,
    ``map_margin_m`` and ``k_sigma``, as built here) if the caller already has it (the
    perception's, perception.pipeline.prune_scan)."""
    v = np.asarray(victim_xyz_points, float).reshape(-1, 3)
    above = v[:, 2] > zeta_z_m
    if not above.all():
        v = v[above]
        on_wall = None if on_wall is None else on_wall[above]
    walls = static_map is not None and bool(static_map.walls)
    if on_wall is not None:
        on = np.asarray(on_wall, bool)
    else:
        on = map_mask_bounded(v, static_map, np.array([victim.pose.x_m, victim.pose.y_m, victim.pose.z_m]),
                              victim.sensor, map_margin_m, k_sigma) if walls else np.zeros(v.shape[0], bool)
    cell = RegistrationConfig().cell_m if cell_m is None else cell_m
    o, w = thin(v[~on, :2], cell), thin(v[on, :2], cell)
    return VictimCloud(np.concatenate([o, w]), np.concatenate([np.zeros(o.shape[0], bool), np.ones(w.shape[0], bool)]))


def register_view(cloud: VictimCloud, victim, nb, k_sigma: float, zeta_z_m: float,  # noqa: ANN001
                  cfg: RegistrationConfig, static_map=None, map_margin_m: float = 0.3):  # noqa: ANN001, ANN201
    """(j's view in A's frame, the Registration) for one neighbour view ``nb`` (NeighbourView).

    ``cloud``: A's returns (victim_cloud); ``victim``: A's own NeighbourView (pose, body);
    ``static_map``: the default map whose walls fix the lateral position and yaw (each
    side's wall returns found with its own pose bound). Refused registrations return ``nb``
    unchanged."""
    sep = math.hypot(nb.pose.x_m - victim.pose.x_m, nb.pose.y_m - victim.pose.y_m)
    pos_b, yaw_b = stated_bounds(victim.sensor, nb.sensor, k_sigma, sep)
    if not cfg.enabled or (pos_b <= 0.0 and yaw_b <= 0.0):
        return nb, Registration(False, "no stated pose error")
    walls = tuple(static_map.walls) if static_map is not None else ()
    src3 = observe_above(nb.ranges_m, nb.extra_points_m, nb.sensor, nb.pose, zeta_z_m, nb.column_start).points_m
    c = np.array([nb.pose.x_m, nb.pose.y_m])
    a_xy = np.array([victim.pose.x_m, victim.pose.y_m])
    s_wall = map_mask_bounded(src3, static_map, np.array([nb.pose.x_m, nb.pose.y_m, nb.pose.z_m]), nb.sensor,
                              map_margin_m, k_sigma) if walls else np.zeros(src3.shape[0], bool)
    src_o, src_w = thin(src3[~s_wall, :2], cfg.cell_m), thin(src3[s_wall, :2], cfg.cell_m)
    kb_j, kb_a = nb.known_body(), victim.known_body()
    s_fixed = None if kb_j is None else visible_outline(kb_j.footprint_m, a_xy, cfg.cell_m)
    src = np.concatenate([src_o, src_w] + ([s_fixed[0]] if s_fixed is not None else []))
    v, t_wall = cloud.xy, cloud.on_wall
    if src.shape[0]:  # only the part of A's view the source can reach within the first gate
        d_max = float(np.hypot(*(src - c).T).max())
        pad = pos_b + yaw_b * d_max + cfg.final_gate_m
        lo, hi = src.min(axis=0) - pad, src.max(axis=0) + pad
        keep = (v[:, 0] >= lo[0]) & (v[:, 0] <= hi[0]) & (v[:, 1] >= lo[1]) & (v[:, 1] <= hi[1])
        v, t_wall = v[keep], t_wall[keep]
    tgt, t_n = v, wall_normals(v, t_wall, walls)
    fixed = None if kb_a is None else visible_outline(kb_a.footprint_m, c, cfg.cell_m)
    noise = max(victim.sensor.noise_bound_m, nb.sensor.noise_bound_m) / 3.0
    on_wall = np.concatenate([np.zeros(src_o.shape[0], bool), np.ones(src_w.shape[0], bool)])
    reg = register(tgt, np.concatenate([src_o, src_w]), c, pos_b, yaw_b, noise, cfg, fixed, t_n, on_wall, a_xy,
                   s_fixed)
    if not reg.ok:
        return nb, reg
    # both bounds must improve: a direction the scans leave free (a street between two walls)
    # is not measured, and a correction along it would not be bounded by the stated sigmas
    if reg.position_stddev_m * k_sigma >= pos_b or reg.yaw_stddev_rad * k_sigma >= yaw_b:
        return nb, replace(reg, ok=False, reason="not better than the stated bounds in every direction")
    sig_t, sig_th = reg.position_stddev_m, reg.yaw_stddev_rad
    sensor = replace(nb.sensor, pose_position_stddev_m=sig_t, pose_yaw_stddev_rad=sig_th)
    out = replace(nb, pose=reg.apply_pose(nb.pose), sensor=sensor,
                  body_pose=None if nb.body_pose is None else reg.apply_pose(nb.body_pose),
                  map_pose_stddev=(victim.sensor.pose_position_stddev_m + sig_t
                                   + victim.sensor.pose_yaw_stddev_rad * sep,
                                   victim.sensor.pose_yaw_stddev_rad + sig_th))
    return out, reg
