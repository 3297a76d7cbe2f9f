# Paper scene 2: NEO, a fake cylinder (r = 1 m) 8 m ahead of A.
# Paper section 5.A: Agents A and B at (-54.34, 137.05) and (-34.34, 137.05), both heading +x;
# the attacker injects a non-existing cylinder into A's scan (point budget 200).
name: paper-neo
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
    pose: [-34.34, 137.05, 0.0]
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
