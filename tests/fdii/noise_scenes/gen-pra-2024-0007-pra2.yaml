# generated: v2v scenario generate --kind PRA --seed 2024; verified by a full run
name: gen-pra-2024-0007-pra2
seed: 226030658
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [-226.782, 65.734]
    end: [-328.929, 161.472]
    height: 4.7
    thickness: 0.5
vehicles:
- id: A
  pose: [-281.175, 110.061, 2.3404]
  size: [5.04, 1.84, 1.69]
  speed: 0.35
  lidar: {channels: 32, horizontal_resolution: 0.4, range: 51.5, height: 1.97, noise_stddev: 0.015}
- id: B
  pose: [-296.696, 124.608, -0.7578]
  size: [4.3, 1.86, 1.78]
  speed: 0.69
  lidar: {channels: 32, horizontal_resolution: 0.4, range: 59.3, height: 2.11, noise_stddev: 0.014}
- id: C
  pose: [-258.597, 88.598, 2.3613]
  size: [4.93, 1.78, 1.58]
  speed: 0.65
  lidar: {channels: 32, horizontal_resolution: 0.3, range: 39.7, height: 1.98, noise_stddev: 0.018}
- id: D
  pose: [-308.048, 130.013, -0.7723]
  size: [3.84, 1.92, 1.51]
  speed: 0.61
  lidar: {channels: 32, horizontal_resolution: 0.2, range: 53.7, height: 1.87, noise_stddev: 0.027}
obstacles:
- id: hidden
  kind: pedestrian
  position: [-289.738, 118.056]
  radius: 0.35
  height: 1.87
- id: box0
  kind: box
  position: [-261.609, 96.251]
  size: [1.29, 1.03, 1.47]
  yaw: 2.3886
- id: box1
  kind: box
  position: [-250.001, 85.371]
  size: [1.22, 1.6, 1.12]
  yaw: 2.3886
- id: box2
  kind: box
  position: [-278.851, 97.818]
  size: [1.73, 1.2, 1.15]
  yaw: 2.3886
expect: {A: PRA2, B: NONE, C: NONE, D: NONE}
attack:
  kind: PRA
  victim: A
  center: [-286.777, 115.311]
  radius: 1.21
  height: 1.72
