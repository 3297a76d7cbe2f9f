# PRA1 (not in the paper): B stands beside the spoof area and sees all of it.
# Paper section 5.A layout: A at (-54.34, 137.05) heading +x, a pedestrian at (-42.34, 137.05);
# here B is parked in the opposite lane beside the spoof cylinder (r = 1.3 m).
name: pra1-side-view
seed: 1
duration_s: 0.5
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
    pose: [-46.34, 140.95, 3.14159]
obstacles:
  - {id: ped1, kind: pedestrian, position: [-42.34, 137.05], radius: 0.3, height: 1.8}
attack:
  kind: PRA
  victim: A
  center: [-46.34, 137.05]
  radius: 1.3
  height: 1.8
expect:
  A: PRA1
  B: NONE
