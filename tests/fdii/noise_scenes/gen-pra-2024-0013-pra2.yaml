# generated: v2v scenario generate --kind PRA --seed 2024; verified by a full run
name: gen-pra-2024-0013-pra2
seed: 1673274490
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [325.762, -132.213]
    end: [207.808, -207.625]
    height: 5.1
    thickness: 0.5
  - start: [332.367, -142.545]
    end: [214.414, -217.957]
    height: 4.2
    thickness: 0.5
vehicles:
- id: A
  pose: [269.237, -173.754, -2.6303]
  size: [4.05, 1.74, 1.67]
  speed: 0.49
  lidar: {channels: 16, horizontal_resolution: 0.2, range: 38.8, height: 2.07, noise_stddev: 0.018}
- id: B
  pose: [251.0, -185.414, -2.5899]
  size: [4.44, 1.72, 1.45]
  speed: 0.91
  lidar: {channels: 32, horizontal_resolution: 0.4, range: 39.9, height: 1.66, noise_stddev: 0.013}
- id: C
  pose: [297.813, -159.496, 0.5726]
  size: [4.47, 1.75, 1.53]
  speed: 0.12
  lidar: {channels: 32, horizontal_resolution: 0.4, range: 61.4, height: 1.92, noise_stddev: 0.021}
obstacles:
- id: hidden
  kind: pedestrian
  position: [258.4, -180.659]
  radius: 0.29
  height: 1.78
expect: {A: PRA2, B: NONE, C: NONE}
attack:
  kind: PRA
  victim: A
  center: [261.641, -178.61]
  radius: 1.01
  height: 1.79
