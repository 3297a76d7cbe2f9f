"""Whether a perception still holds for newer reported bodies (no need to perceive again).

A vehicle perceives its scan as soon as it arrives, with the bodies its neighbours reported
last; their replies then report where the bodies are now. :func:`perceive` uses the bodies
only to explain points (section 4.A: a neighbour's own body is explained by that
neighbour); everything after that step (the detector's boxes O^b_k, the residual O^u and
its clusters) is a function of the points left. So if the new bodies explain exactly the
same points, one by one, in the same order, the perception is the one :func:`perceive`
would return (up to the bodies it records), and only what is built from the bodies
themselves (their areas and shadows) has to be built again.
"""

from __future__ import annotations

import numpy as np

from services.perception.bodies import KnownBody, as_known_bodies, body_point_mask
from services.perception.config import PerceptionConfig
from services.perception.pipeline import Perception, body_tolerance_m


def _own_points(p: Perception) -> np.ndarray:
    """Mask of the points perceive() gave to the perceiving vehicle's own body: every point
    of ``points_m`` ends in a reported body, a box, a residual cluster or the clutter,
    except those."""
    used = np.zeros(p.points_m.shape[0], dtype=bool)
    for b in (*p.bodies, *p.boxes):
        used[b.indices] = True
    for c in p.residual_clusters:
        used[c] = True
    used[p.clutter_idx] = True
    return ~used


def same_explanation(p: Perception, known_bodies, config: PerceptionConfig) -> bool:  # noqa: ANN001
    """True iff :func:`perceive` with ``known_bodies`` (in this order) explains exactly the
    points ``p`` explains by bodies: the same vehicles, each the same points.

    Runs perceive's body step (its tolerance, its greedy order, the same masks on the same
    candidate points) against ``p``'s points; the detector is not run again."""
    kbs: list[KnownBody] = list(as_known_bodies(known_bodies))
    pts = p.points_m
    free = ~_own_points(p)
    got: list[tuple[str, np.ndarray]] = []
    for kb in kbs:
        cand = np.nonzero(free)[0]
        if cand.size == 0:
            break
        tol = body_tolerance_m(pts, kb, p.sensor, p.sensor_xyz, config)
        m = body_point_mask(pts[cand], kb, tol)
        if m.any():
            idx = cand[m]
            free[idx] = False
            got.append((kb.vehicle_id, idx))
    if len(got) != len(p.bodies):
        return False
    return all(vid == b.vehicle_id and np.array_equal(idx, b.indices) for (vid, idx), b in zip(got, p.bodies))
