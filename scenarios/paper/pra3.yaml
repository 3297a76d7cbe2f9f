# Paper scene 4: PRA3, spoof cylinder r = 0.4 m 8 m ahead of A.
# Paper section 5.A: Agents A and B at (-54.34, 137.05) and (-34.34, 137.05), both heading +x;
# from B the spoof area is fully behind the pedestrian.
name: paper-pra3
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
  kind: PRA
  victim: A
  center: [-46.34, 137.05]
  radius: 0.4
  height: 1.8
expect:
  A: PRA3
  B: NONE
