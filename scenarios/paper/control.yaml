# Paper section 5.B: the safe-control case: reach-and-avoid from (-14.34, 137.05) to
# (-5.00, 135.25) with the feedback-linearised double integrator (dt = 0.03) and the MPC.
# A pedestrian stands ahead, near the straight line to the goal; B, parked ahead, is the
# neighbour that shares its scan.
name: paper-control
seed: 1
duration_s: 14.0
lidar_rate_hz: 10
control_dt: 0.03
map:
  walls:
    - {start: [-80.0, 131.0], end: [10.0, 131.0], height: 4.0, thickness: 0.5}
    - {start: [-80.0, 143.5], end: [10.0, 143.5], height: 4.0, thickness: 0.5}
vehicles:
  - id: A
    pose: [-14.34, 137.05, 0.0]
    controller: mpc
    dynamics: double_integrator
    goal: [-5.00, 135.25]
  - id: B
    pose: [5.66, 137.05, 3.14159]
obstacles:
  - {id: ped1, kind: pedestrian, position: [-9.5, 136.3], radius: 0.3, height: 1.8}
expect:
  A: NONE
  B: NONE
