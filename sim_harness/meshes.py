"""Triangle meshes of the world's objects (world frame), for :mod:`sim_harness.raycast`.

Every mesh except the ground stands on z = 0 (a vertical extrusion of its footprint), which
the caster's ground shortcut relies on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh of one object in the world frame, with its name and reflectivity."""

    name: str
    vertices_m: np.ndarray
    triangles: np.ndarray
    reflectivity: float = 1.0


def box_mesh(name: str, x_m: float, y_m: float, yaw_rad: float, length_m: float, width_m: float,
             height_m: float, z0_m: float = 0.0, reflectivity: float = 1.0) -> Mesh:
    """A yawed box standing on ``z0_m``."""
    sx = np.array([-1, 1, 1, -1, -1, 1, 1, -1]) * length_m / 2
    sy = np.array([-1, -1, 1, 1, -1, -1, 1, 1]) * width_m / 2
    sz = np.array([0, 0, 0, 0, 1, 1, 1, 1]) * height_m + z0_m
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    v = np.stack([x_m + c * sx - s * sy, y_m + s * sx + c * sy, sz], axis=1)
    f = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                  [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    return Mesh(name, v, f, reflectivity)


def cylinder_mesh(name: str, x_m: float, y_m: float, radius_m: float, height_m: float,
                  sides: int = 24, reflectivity: float = 1.0) -> Mesh:
    """A vertical prism with ``sides`` faces approximating a cylinder standing on the ground."""
    a = 2 * math.pi * np.arange(sides) / sides
    ring = np.stack([x_m + radius_m * np.cos(a), y_m + radius_m * np.sin(a)], axis=1)
    v = np.concatenate([np.c_[ring, np.zeros(sides)], np.c_[ring, np.full(sides, height_m)],
                        [[x_m, y_m, 0.0], [x_m, y_m, height_m]]])
    i = np.arange(sides)
    j = (i + 1) % sides
    side = np.concatenate([np.stack([i, j, j + sides], 1), np.stack([i, j + sides, i + sides], 1)])
    caps = np.concatenate([np.stack([np.full(sides, 2 * sides), j, i], 1),
                           np.stack([np.full(sides, 2 * sides + 1), i + sides, j + sides], 1)])
    return Mesh(name, v, np.concatenate([side, caps]), reflectivity)
