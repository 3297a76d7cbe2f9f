# generated: v2v scenario generate --kind PRA --seed 2024; verified by a full run
name: gen-pra-2024-0004-pra2
seed: 70648371
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [70.401, 41.855]
    end: [205.639, 78.059]
    height: 5.8
    thickness: 0.5
vehicles:
- id: A
  pose: [136.549, 65.451, 0.2863]
  size: [4.69, 1.92, 1.76]
  speed: 0.79
  lidar: {channels: 32, horizontal_resolution: 0.4, range: 37.5, height: 2.05, noise_stddev: 0.027}
- id: B
  pose: [155.911, 70.634, 0.258]
  size: [4.45, 1.96, 1.62]
  speed: 0.43
  lidar: {channels: 16, horizontal_resolution: 0.4, range: 38.1, height: 1.93, noise_stddev: 0.02}
- id: C
  pose: [117.584, 64.123, -2.8955]
  size: [5.18, 1.85, 1.46]
  speed: 0.37
  lidar: {channels: 32, horizontal_resolution: 0.3, range: 55.2, height: 1.79, noise_stddev: 0.029}
obstacles:
- id: hidden
  kind: pedestrian
  position: [147.375, 68.554]
  radius: 0.38
  height: 1.83
- id: ped0
  kind: pedestrian
  position: [125.484, 70.647]
  radius: 0.36
  height: 1.67
  velocity: [1.13, 0.3]
- id: box1
  kind: box
  position: [163.452, 68.37]
  size: [4.31, 1.79, 1.4]
  yaw: 0.2616
- id: ped2
  kind: pedestrian
  position: [157.707, 79.798]
  radius: 0.31
  height: 1.53
  velocity: [-0.16, -0.04]
expect: {A: PRA2, B: NONE, C: NONE}
attack:
  kind: PRA
  victim: A
  center: [144.593, 67.604]
  radius: 0.99
  height: 1.71
