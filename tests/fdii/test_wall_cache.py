"""The kept wall shadows are exactly wall_shadow's, and cannot be changed by a caller."""

import numpy as np
import pytest

from proto.sim import Wall
from services.fdii.pipeline import _wall_shadow_at
from services.perception.occupied_area import wall_shadow
from services.perception.prune import wall_footprint


def test_kept_wall_shadow_is_wall_shadow_and_read_only() -> None:
    w = Wall((-20.0, 5.0), (30.0, 6.0), 3.5, 0.5)
    for xyz, margin in (((0.0, 0.0, 1.7), 0.0), ((3.0, -1.0, 1.9), 0.6)):
        got = _wall_shadow_at((w.start_m, w.end_m, w.height_m, w.thickness_m), (*xyz, 60.0, margin))
        want = wall_shadow(wall_footprint(w), w.height_m, np.array(xyz), 60.0, margin)
        for g, e in zip(got, want):
            assert np.array_equal(g, e)
            with pytest.raises(ValueError):
                g[0] = 0.0
        again = _wall_shadow_at((w.start_m, w.end_m, w.height_m, w.thickness_m), (*xyz, 60.0, margin))
        assert again is got
