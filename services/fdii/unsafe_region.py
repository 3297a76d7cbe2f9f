"""Unsafe region (paper Theorem 1): (cup_k U_Ak) cap (cup_m U_jm), restricted to I_j, as half-planes.

For each victim area a (a box U_Ak or a residual cluster U^u_A) and each neighbour j whose
view of a is complete (every sample of a inside I_j and outside j's blind disc is either
in j's free space or in one of j's areas), a is replaced by the exact convex pieces
a cap U_jm (``verified``) plus a \\ I_j and a cap blind_j (``unverified``: j saw nothing
there). With several such neighbours the pieces are united (sound if any one is honest).
Without one, or when the verdict is UNVERIFIED / DISAGREE, a stays whole. A NEO box thus
vanishes exactly because a cap U_jm is empty where j saw free space.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from proto.fdii import UnsafePolygon
from services.fdii.neighbour import NeighbourData
from services.fdii.scan_match import inside_any
from services.fdii.visibility import in_free_space, margin_for
from services.perception.geometry import (clip_convex, convex_hull, halfplanes, inflate, points_in_convex,
                                          polygon_area, regular_polygon, sample_polygon, subtract_convex)
from services.perception.occupied_area import Area


@dataclass(frozen=True, eq=False)
class Piece:
    """One convex piece of the unsafe region and why it is unsafe (UnsafePolygon.SOURCES)."""

    polygon_m: np.ndarray
    source: str


def view_polygons(nb: NeighbourData, sides: int, k_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """(I_j, blind_j): I_j inscribed in the evidence disc shrunk by the visibility margin, and
    j's blind disc (under its steepest beam) grown by it, circumscribed."""
    c = nb.sensor_xyz[:2]
    view = float(nb.free.view_m - margin_for(nb.sensor, np.array(nb.free.view_m), k_sigma))
    near = float(nb.free.near_m + margin_for(nb.sensor, np.array(nb.free.near_m), k_sigma))
    return regular_polygon(c, max(view, 1e-3), sides), regular_polygon(c, max(near, 1e-3), sides, outer=True)


def neighbour_saw_all(area: Area, nb: NeighbourData, i_j: np.ndarray, blind_j: np.ndarray, spacing_m: float,
                      k_sigma: float) -> bool:
    """Every sample of a within I_j and outside j's blind disc is in j's free space or in U_j."""
    s = sample_polygon(area.polygon_m, spacing_m)
    if s.shape[0] == 0:
        return True
    s = s[points_in_convex(s, i_j) & ~points_in_convex(s, blind_j)]
    if s.shape[0] == 0:
        return True
    d = np.hypot(s[:, 0] - nb.sensor_xyz[0], s[:, 1] - nb.sensor_xyz[1])
    margin = margin_for(nb.sensor, d, k_sigma)
    ok = in_free_space(nb.free, s, margin)
    if ok.all():
        return True
    rest = ~ok
    # between two columns a sample may be up to one column gap off j's sampled rays
    ok[rest] = inside_any(s[rest], nb.areas, d[rest] * nb.sensor.azimuth_step_rad + nb.sensor.noise_bound_m)
    return bool(ok.all())


def pieces_for(area: Area, nb: NeighbourData, i_j: np.ndarray, blind_j: np.ndarray) -> list[Piece]:
    """Theorem 1 for one victim area and one neighbour: a cap U_jm, plus a \\ I_j and a cap blind_j."""
    out = [Piece(p, "verified") for u in nb.areas if not u.empty
           for p in [clip_convex(area.polygon_m, u.polygon_m)] if p.shape[0] >= 3]
    out += [Piece(p, "unverified") for p in subtract_convex(area.polygon_m, i_j)]
    nb_blind = clip_convex(area.polygon_m, blind_j)
    if nb_blind.shape[0] >= 3:
        out.append(Piece(nb_blind, "unverified"))
    return out


def region_for_area(area: Area, verdict: str, neighbours: list[NeighbourData], views: dict[str, tuple],
                    spacing_m: float, k_sigma: float) -> tuple[list[Piece], float]:
    """Pieces replacing one victim area, and the overlap area |a cap U_j| [m^2] of the pieces kept."""
    if area.empty:
        return [], 0.0
    if verdict in ("UNVERIFIED", "DISAGREE"):
        return [Piece(area.polygon_m, "unverified" if verdict == "UNVERIFIED" else "disagree")], 0.0
    pieces: list[Piece] = []
    used = False
    for nb in neighbours:
        i_j, blind_j = views[nb.vehicle_id]
        if not neighbour_saw_all(area, nb, i_j, blind_j, spacing_m, k_sigma):
            continue
        used = True
        pieces += pieces_for(area, nb, i_j, blind_j)
    if not used:
        return [Piece(area.polygon_m, "unverified")], 0.0
    return pieces, float(sum(polygon_area(p.polygon_m) for p in pieces if p.source == "verified"))


def to_unsafe_polygon(piece: Piece, ego_radius_m: float) -> UnsafePolygon:
    """UnsafePolygon with h_l(s) = a_l . s + b_l (<= 0 inside, hbar = max_l h_l >= 0 outside)."""
    poly = convex_hull(piece.polygon_m)
    if ego_radius_m > 0:
        poly = inflate(poly, ego_radius_m)
    a, b = halfplanes(poly)
    return UnsafePolygon(poly, a, b, piece.source)
