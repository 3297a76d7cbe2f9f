# Fault-suite scene (v2v swarm --faults, tests/faults): the paper's NEO scene (section 5.A)
# with a third vehicle C beside A (left lane), so A keeps a neighbour when one is killed or
# frozen.
# 8 s at 10 Hz: faults run in [2, 5] s, recovery is checked until 6.5 s.
name: faults-neo-swarm
seed: 1
duration_s: 8.0
lidar_rate_hz: 10
control_dt: 0.03
map:
  walls:
    - {start: [-80.0, 131.0], end: [10.0, 131.0], height: 4.0, thickness: 0.5}
    - {start: [-80.0, 143.5], end: [10.0, 143.5], height: 4.0, thickness: 0.5}
vehicles:
  - id: A
    pose: [-54.34, 137.05, 0.0]
  - id: B
    pose: [-34.34, 137.05, 0.0]
  - id: C
    pose: [-50.34, 140.3, 0.0]
obstacles:
  - {id: ped1, kind: pedestrian, position: [-42.34, 137.05], radius: 0.3, height: 1.8}
attack:
  kind: NEO
  victim: A
  center: [-46.34, 137.05]
  radius: 1.0
  height: 1.8
expect:
  A: NEO
  B: NONE
  C: NONE
