"""speed6's fast paths give the plain computations' results bit for bit (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import distance_transform_edt

from services.fdii.registration import _landscape
from services.perception.geometry import hbar

seeds = st.integers(0, 2**32 - 1)


def _ref_landscape(near: np.ndarray, si: np.ndarray, offs: np.ndarray, g: float) -> np.ndarray:
    """The direct formula per offset (the code before the table of terms)."""
    m, shape = offs.size, near.shape[1:]
    score = np.empty((m, m))
    near_x, near_y = near[0].ravel(), near[1].ravel()
    cy = si[:, 1:2] + offs[None, :]
    flat_y = si[:, 0:1] * shape[1] + cy
    for a, ox in enumerate(offs):
        cx, at = si[:, 0:1] + ox, flat_y + ox * shape[1]
        dx, dy = near_x.take(at) - cx, near_y.take(at) - cy
        d = np.sqrt((dx * dx + dy * dy).astype(np.float64)) * g
        score[a] = np.exp(-0.5 * (d / g) ** 2).sum(axis=0)
    return score


@settings(max_examples=150, deadline=None)
@given(seeds)
def test_landscape_matches_the_direct_formula(seed: int) -> None:
    rng = np.random.default_rng(seed)
    k = int(rng.integers(1, 8))
    shape = (int(rng.integers(2 * k + 3, 120)), int(rng.integers(2 * k + 3, 120)))
    occ = np.ones(shape, dtype=bool)
    nf = int(rng.integers(1, 40))
    occ[rng.integers(0, shape[0], nf), rng.integers(0, shape[1], nf)] = False
    near = distance_transform_edt(occ, return_distances=False, return_indices=True)
    n = int(rng.integers(1, 4 * shape[0] * shape[1] // (2 * k + 1) ** 2 + 2))  # both of _landscape's paths
    si = np.stack([rng.integers(k, shape[0] - k, n), rng.integers(k, shape[1] - k, n)], axis=1)
    offs = np.arange(-k, k + 1)
    g = float(rng.choice([0.1, 0.05, rng.uniform(0.01, 1.0)]))
    assert _landscape(near, si, offs, g).tobytes() == _ref_landscape(near, si, offs, g).tobytes()


def _ref_hbar(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """geometry.hbar before the transposed max: the row-wise max of x a^T + b."""
    h = pts @ a.T
    h += b[None, :]
    return h.max(axis=1)


@settings(max_examples=200, deadline=None)
@given(seeds, st.sampled_from([0, 1, 2, 7, 300, 5000, 9000]), st.integers(1, 40))
def test_hbar_matches_the_row_max(seed: int, n: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(n, 2)) * rng.uniform(0.1, 100.0)
    if n > 2 and rng.random() < 0.3:
        pts[rng.integers(0, n, 2)] = np.nan
    a = rng.normal(size=(m, 2))
    a /= np.hypot(a[:, 0], a[:, 1])[:, None]
    b = rng.normal(size=m) * 10.0
    assert hbar(pts, a, b).tobytes() == _ref_hbar(pts, a, b).tobytes()
