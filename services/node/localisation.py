"""The vehicle's pose at its scan's stamp: the localisation estimate, which has latency,
brought forward with the odometry (what a real stack does before it shares a pose).

The harness's ``SimLidar`` carries the estimate for ``stamp_ns - pose_lag_ns`` and the
odometry twist (v_x, v_y, yaw rate) at ``stamp_ns``. Over the lag L the vehicle moved by
about (v_x L, v_y L, omega L) (constant twist, first order): the error left is a L^2 / 2 for
an acceleration a (1.5 cm at 3 m/s^2 over 100 ms), against up to v L (0.96 m at 9.6 m/s)
if the lagged pose were shared as it is. But a point-mass car's heading follows its
velocity and swings at low speed (its yaw rate over the last control step is no rate over
the lag): an MPC-driven car under a 100 ms lag read NEO on 92 of 140 attack-free frames of
the paper's control scene, its parked neighbour on 80. So where the harness gives it, the
odometry's own delta over the lag (``SimLidar.odom_delta``, body frame at the lagged pose)
is composed with the estimate instead, as a stack does. FDII's tolerances come from the
stated pose uncertainty (``SensorModel.pose_position_stddev_m``), which covers the
localisation noise, not a lag: without this step a 100 ms lag made neighbours see the
victim's real obstacles in their free space (false NEO, and a NEO area is removed from the
unsafe region).
"""

from __future__ import annotations

import dataclasses
import math

from proto.scan import Pose
from proto.sim import SimLidar


def shift_pose(p: Pose, dx_m: float, dy_m: float, dyaw_rad: float) -> Pose:
    return Pose(p.x_m + dx_m, p.y_m + dy_m, p.z_m, p.yaw_rad + dyaw_rad)


def compose_pose(p: Pose, forward_m: float, left_m: float, dyaw_rad: float) -> Pose:
    """p followed by a motion given in p's own frame (the odometry's delta)."""
    c, s = math.cos(p.yaw_rad), math.sin(p.yaw_rad)
    return Pose(p.x_m + c * forward_m - s * left_m, p.y_m + s * forward_m + c * left_m, p.z_m, p.yaw_rad + dyaw_rad)


def pose_at_stamp(lidar: SimLidar) -> SimLidar:
    """``lidar`` with ``pose`` and ``body_pose`` brought from ``stamp_ns - pose_lag_ns`` to
    ``stamp_ns`` (module doc): composed with the odometry's delta over the lag where the
    harness gives it, else with the twist at the stamp (constant twist, first order); the
    same object when there is no lag."""
    if lidar.pose_lag_ns == 0:
        return lidar
    if lidar.odom_delta is not None:
        return dataclasses.replace(lidar, pose=compose_pose(lidar.pose, *lidar.odom_delta),
                                   body_pose=compose_pose(lidar.body_pose, *lidar.odom_delta), pose_lag_ns=0)
    lag_s = lidar.pose_lag_ns * 1e-9
    vx, vy, wz = lidar.odom_twist
    d = (vx * lag_s, vy * lag_s, wz * lag_s)
    return dataclasses.replace(lidar, pose=shift_pose(lidar.pose, *d), body_pose=shift_pose(lidar.body_pose, *d),
                               pose_lag_ns=0)


def own_frame(lidar: SimLidar) -> SimLidar:
    """The frame the vehicle places its own scan in: ``lidar`` at its ``ego_pose`` (the pose
    of the vehicle's own state, the frame its controller steers in) with the sensor's stated
    pose error 0, or ``lidar`` itself when the harness gives no ego pose (then the vehicle's
    own areas carry its own stated error, as before).

    The stated pose error is the error of what the vehicle *shares* (``lidar.pose``, sent to
    its neighbours with its scan); its own returns are exact relative to itself and to the
    state its controller uses. Placed at the shared pose instead, every area of its own was
    grown by its own k-sigma bound (0.6 m under 0.2 m noise) around the car that must keep
    out of it, and the bound entered its comparisons with the neighbours twice (theirs are
    already bounded by both vehicles' sigmas). The body pose keeps its offset from the sensor
    pose (the mounting).

    This models an error on the shared pose only: the harness's controller state, default map
    and goal are exact. On a real car the controller runs on the same localisation it shares;
    there the own scan needs no own sigma in the controller's frame either, but the
    neighbours' data, the map's walls and the own-footprint cut do, and that split is not
    built (README, own frame)."""
    e = lidar.ego_pose
    if e is None:
        return lidar
    p, b = lidar.pose, lidar.body_pose
    c, s = math.cos(p.yaw_rad), math.sin(p.yaw_rad)     # the body in the sensor's frame
    fx, fy = c * (b.x_m - p.x_m) + s * (b.y_m - p.y_m), -s * (b.x_m - p.x_m) + c * (b.y_m - p.y_m)
    body = compose_pose(Pose(e.x_m, e.y_m, b.z_m, e.yaw_rad), fx, fy, b.yaw_rad - p.yaw_rad)
    return dataclasses.replace(lidar, pose=e, body_pose=body, sensor=lidar.sensor.without_pose_error(), pose_lag_ns=0,
                               odom_delta=None)
