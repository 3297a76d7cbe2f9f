# AO (not in the paper): a low box (0.45 m) 10 m ahead of A, in every vehicle's world.
# Paper section 5.A layout: A at (-54.34, 137.05) heading +x, a pedestrian at (-42.34, 137.05);
# it is below the geometric detector's height prior, so A's detector misses it; its returns stay as residual points.
name: ao-low-object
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
  kind: AO
  victim: A
  center: [-44.34, 136.2]
  size: [1.2, 0.8, 0.45]
  height: 0.45
expect:
  A: AO
