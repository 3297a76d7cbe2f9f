"""0.2 m / 0.2 deg pose error on the shared poses and 2 cm range noise: no false NEO/PRA."""

import math

import pytest

from .harness_scenes import covered, fdii_for, frames, scenario

ATTACKS = {"NEO", "PRA1", "PRA2", "PRA3"}


@pytest.mark.parametrize("seed", [11, 12, 13, 14])
def test_attack_free_no_false_alarm(seed):
    sc = scenario("attack_free", seed=seed,
                  noise={"pose_position_stddev": 0.2, "pose_yaw_stddev": math.radians(0.2)})
    for truth, lidar, sim in frames(sc, seed=seed, n_frames=2):
        for vid in lidar:
            assert lidar[vid].sensor.pose_position_stddev_m == pytest.approx(0.2)
            rep = fdii_for(lidar, vid, sim)
            assert rep.attack_class not in ATTACKS, (seed, vid, rep.attack_class,
                                                     [(v.verdict, v.evidence) for v in rep.verdicts])
            for oid, fp in truth.footprints.items():
                if oid != vid:
                    assert covered(rep, fp, tol_m=0.0), (seed, vid, oid)
