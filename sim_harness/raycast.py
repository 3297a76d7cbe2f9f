"""Ray casting on open3d's ``RaycastingScene``: one scene per tick, all sensors in one call.

:class:`LidarCaster` turns :class:`sim_harness.lidar.SensorRequest` s into
:class:`sim_harness.lidar.LidarScan` s (CARLA ``sensor.lidar.ray_cast`` semantics, see
:mod:`sim_harness.lidar`).
"""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d

from sim_harness.lidar import NOISE_CLIP_SIGMAS, LidarScan, SensorRequest
from sim_harness.meshes import Mesh


class CastScene:
    """One tick's ray-casting scene: static map plus dynamic meshes, with object bookkeeping."""

    def __init__(self, static, dynamic_meshes: list[Mesh]) -> None:
        sv, sf, s_owner, s_refl, s_names = static
        dv, df, d_owner, d_refl, d_names = _merge(dynamic_meshes, len(s_names))
        self.names: tuple[str, ...] = s_names + d_names
        self.owner = np.concatenate([s_owner, d_owner])
        self.refl = np.concatenate([s_refl, d_refl])
        self.scene = o3d.t.geometry.RaycastingScene()
        self.dynamic_id = -1
        if len(sf):
            self.scene.add_triangles(o3d.core.Tensor(sv), o3d.core.Tensor(sf))
        if len(df):
            self.dynamic_id = self.scene.add_triangles(o3d.core.Tensor(dv), o3d.core.Tensor(df))
        self.offset = len(sf)
        self.ground_refl = 1.0

    def first_hit(self, origins: np.ndarray, dirs: np.ndarray, nthreads: int = 0):
        """Distance to the first hit (inf: none), owning triangle index and object index (-1)."""
        rays = np.concatenate([np.broadcast_to(origins, dirs.shape), dirs], axis=-1).reshape(-1, 6)
        return self.cast_rays(rays, nthreads)

    def cast_rays(self, rays: np.ndarray, nthreads: int = 0):
        """:meth:`first_hit` for an (N, 6) array of rays (origin, unit direction)."""
        rays = np.ascontiguousarray(rays, dtype=np.float32)
        out = self.scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=nthreads)
        t = out["t_hit"].numpy()
        prim = out["primitive_ids"].numpy().astype(np.int64)
        tri = np.where(out["geometry_ids"].numpy() == self.dynamic_id, prim + self.offset, prim)
        hit = np.isfinite(t)
        tri = np.where(hit, tri, 0)
        obj = np.where(hit, self.owner[tri] if len(self.owner) else -1, -1)
        return t, tri, obj


#: Height of the horizontal probe rays that find each column's nearest footprint [m].
PROBE_Z_M = 0.02


class LidarCaster:
    """Casts many sensors' scans against a static scene plus this tick's dynamic meshes.

    The static meshes are merged once; :meth:`scene` builds a fresh ``RaycastingScene`` from
    the cached static arrays and the merged dynamic triangles (a few hundred: well under a
    millisecond), and :meth:`cast` casts every sensor's rays in one multithreaded call.

    Analytic ground (exact): with ``ground_index`` naming the flat ground mesh (top at
    z = 0), the ground is not put into the ray-casting scene (its huge triangles slow every
    ray down) but intersected in closed form, and the nearer of the two hits wins. And as
    every other mesh stands on the ground (vertical extrusions from z = 0, as
    :func:`box_mesh` and :func:`cylinder_mesh` build them), a ray can only meet an object
    where its horizontal projection crosses that object's footprint: one horizontal probe
    ray per column just above the ground finds the nearest footprint along that azimuth,
    and a downward ray whose ground point is nearer than that is not cast at all.
    """

    def __init__(self, static_meshes: list[Mesh], ground_index: int | None = None) -> None:
        self._ground = ground_index
        self._ground_refl = 1.0
        if ground_index is not None:
            g = static_meshes[ground_index]
            self._ground_refl = g.reflectivity
            static_meshes = list(static_meshes)
            static_meshes[ground_index] = Mesh(g.name, np.zeros((0, 3)), np.zeros((0, 3), np.int64), g.reflectivity)
        self._static = _merge(static_meshes, 0)
        self._cache: dict[int, tuple] = {}

    def scene(self, dynamic_meshes: list[Mesh]) -> CastScene:
        return CastScene(self._static, dynamic_meshes)

    def cast(self, scene: CastScene | list[Mesh], requests: list[SensorRequest],
             rng: np.random.Generator, nthreads: int = 0) -> list[LidarScan]:
        """One scan per request; ``scene`` is a :class:`CastScene` or this tick's dynamic meshes."""
        if not isinstance(scene, CastScene):
            scene = self.scene(scene)
        if not requests:
            return []
        pre = [self._static_part(r) for r in requests]
        culled = [np.zeros(r.skip_m.size, bool) for r in requests]
        if self._ground is not None:
            probes = np.concatenate([self._probe_rays(r) for r in requests])
            t_p, _, _ = scene.cast_rays(probes, nthreads)
            start = 0
            for k, (p, r) in enumerate(zip(pre, requests)):
                w = r.cfg.columns
                d2 = r.probe_skip_m + t_p[start:start + w]
                start += w
                culled[k] = p["ground_ok"] & (p["g_h"] < np.tile(d2 - 1e-3, r.cfg.channels))
        sels = [np.flatnonzero(~c) for c in culled]
        rays = np.empty((sum(x.size for x in sels), 6), np.float32)
        start = 0
        for r, sel in zip(requests, sels):
            dw = world_directions(r.dirs.reshape(-1, 3)[sel], r.yaw_rad)
            skip = r.skip_m.reshape(-1)[sel]
            block = rays[start:start + sel.size]
            block[:, 0] = r.x_m + dw[:, 0] * skip
            block[:, 1] = r.y_m + dw[:, 1] * skip
            block[:, 2] = r.z_m + dw[:, 2] * skip
            block[:, 3:] = dw
            start += sel.size
        t_c, tri_c, obj_c = scene.cast_rays(rays, nthreads)
        scene.ground_refl = self._ground_refl
        scans, start = [], 0
        ground = -1 if self._ground is None else self._ground
        for p, r, sel, cul in zip(pre, requests, sels, culled):
            rng_max = r.cfg.range
            tc = t_c[start:start + sel.size] + r.skip_m.reshape(-1)[sel]
            tri_s = tri_c[start:start + sel.size]
            obj_s = obj_c[start:start + sel.size]
            start += sel.size
            if self._ground is not None:
                tg = p["t_g"][sel]
                gsel = p["ground_ok"][sel] & (tg < tc)
                tc = np.where(gsel, tg, tc)
                tri_s = np.where(gsel, -1, tri_s)
                obj_s = np.where(gsel, ground, obj_s)
                ci = np.flatnonzero(cul & (p["t_g"] <= rng_max))
            else:
                ci = np.zeros(0, np.int64)
            keep = tc <= rng_max
            idx = np.concatenate([ci, sel[keep]])
            dist = np.concatenate([p["t_g"][ci] if ci.size else np.zeros(0), tc[keep]])
            tri = np.concatenate([np.full(ci.size, -1, np.int64), tri_s[keep]])
            obj = np.concatenate([np.full(ci.size, ground, np.int64), obj_s[keep]])
            scans.append(_finish(r, idx, dist, tri, obj, scene, rng))
        return scans

    def _static_part(self, r: SensorRequest) -> dict:
        """Yaw-independent ground geometry of a sensor's rays (cached per ray table)."""
        key = id(r.skip_m)
        hit = self._cache.get(key)
        if hit is not None and hit[0] is r.skip_m and hit[1] == r.z_m:
            return hit[2]
        dz = r.dirs.reshape(-1, 3)[:, 2].astype(np.float64)
        down = dz < -1e-9
        with np.errstate(divide="ignore"):
            t_g = np.where(down, r.z_m / -dz, np.inf)
        part = {"t_g": t_g, "g_h": t_g * r.horizontal_norm, "ground_ok": down & (t_g > r.skip_m.reshape(-1))}
        self._cache[key] = (r.skip_m, r.z_m, part)
        return part

    def _probe_rays(self, r: SensorRequest) -> np.ndarray:
        az = r.cfg.azimuth_start_rad + r.cfg.azimuth_step_rad * np.arange(r.cfg.columns) + r.yaw_rad
        probe = np.zeros((r.cfg.columns, 6), np.float32)
        probe[:, 0] = r.x_m + np.cos(az) * r.probe_skip_m
        probe[:, 1] = r.y_m + np.sin(az) * r.probe_skip_m
        probe[:, 2] = PROBE_Z_M
        probe[:, 3] = np.cos(az)
        probe[:, 4] = np.sin(az)
        return probe


def world_directions(dirs_sensor: np.ndarray, yaw_rad: float) -> np.ndarray:
    """Rotate sensor-frame directions (..., 3) by the sensor yaw into the world frame."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    d = dirs_sensor
    out = np.empty(d.shape, dtype=d.dtype)
    out[..., 0] = c * d[..., 0] - s * d[..., 1]
    out[..., 1] = s * d[..., 0] + c * d[..., 1]
    out[..., 2] = d[..., 2]
    return out


def _merge(meshes: list[Mesh], first_index: int):
    if not meshes:
        return (np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32), np.zeros(0, np.int32),
                np.zeros(0), ())
    vs, fs, own, refl, base = [], [], [], [], 0
    for k, m in enumerate(meshes):
        vs.append(m.vertices_m)
        fs.append(m.triangles + base)
        base += len(m.vertices_m)
        own.append(np.full(len(m.triangles), first_index + k, np.int32))
        refl.append(np.full(len(m.triangles), m.reflectivity))
    return (np.concatenate(vs).astype(np.float32), np.concatenate(fs).astype(np.uint32),
            np.concatenate(own), np.concatenate(refl), tuple(m.name for m in meshes))


def _finish(r: SensorRequest, idx: np.ndarray, dist: np.ndarray, tri: np.ndarray, obj: np.ndarray,
            scene: CastScene, rng: np.random.Generator) -> LidarScan:
    """Returns within range (flat beam ``idx``, distance, triangle (-1: ground), object):
    drop-off (general, then intensity) and range noise along the ray, into a LidarScan."""
    cfg = r.cfg
    shape = r.skip_m.shape
    d = dist.astype(np.float32)
    ti = tri
    if len(scene.refl):
        rho = scene.refl.astype(np.float32)[np.maximum(ti, 0)]
        rho[ti < 0] = scene.ground_refl
    else:
        rho = np.full(idx.size, scene.ground_refl, np.float32)
    intensity = rho * np.exp(np.float32(-cfg.atmosphere_attenuation_rate) * d)
    keep = None
    if cfg.dropoff_general_rate > 0:
        keep = rng.random(idx.size, dtype=np.float32) >= cfg.dropoff_general_rate
    low = np.flatnonzero(intensity <= cfg.dropoff_intensity_limit)
    if cfg.dropoff_zero_intensity > 0 and low.size:
        keep = np.ones(idx.size, bool) if keep is None else keep
        limit = max(cfg.dropoff_intensity_limit, 1e-9)
        p_keep = 1.0 - cfg.dropoff_zero_intensity * (1.0 - intensity[low] / limit)
        keep[low] &= rng.random(low.size, dtype=np.float32) < p_keep
    if keep is not None:
        idx, d, intensity, obj = idx[keep], d[keep], intensity[keep], obj[keep]
    noise = rng.standard_normal(idx.size, dtype=np.float32)
    np.clip(noise, -NOISE_CLIP_SIGMAS, NOISE_CLIP_SIGMAS, out=noise)
    noise *= np.float32(cfg.noise_stddev)
    n = r.skip_m.size
    ranges = np.full(n, np.nan, np.float32)
    ranges[idx] = np.maximum(d + noise, 0.0)
    oid = np.full(n, -1, np.int32)
    oid[idx] = obj
    inten = np.full(n, np.nan, np.float32)
    inten[idx] = intensity
    return LidarScan(ranges.reshape(shape), oid.reshape(shape), inten.reshape(shape), scene.names)
