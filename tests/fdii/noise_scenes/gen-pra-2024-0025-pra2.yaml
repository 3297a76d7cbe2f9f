# generated: v2v scenario generate --kind PRA --seed 2024; verified by a full run
name: gen-pra-2024-0025-pra2
seed: 1564406668
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [-100.315, -233.963]
    end: [39.477, -226.323]
    height: 3.3
    thickness: 0.5
vehicles:
- id: A
  pose: [-29.886, -239.901, 0.0028]
  size: [4.48, 1.9, 1.52]
  speed: 0.85
  lidar: {channels: 32, horizontal_resolution: 0.4, range: 51.2, height: 1.78, noise_stddev: 0.021}
- id: B
  pose: [-2.483, -238.404, -3.0609]
  size: [3.99, 1.76, 1.73]
  speed: 0.84
  lidar: {channels: 32, horizontal_resolution: 0.4, range: 63.4, height: 2.11, noise_stddev: 0.03}
- id: C
  pose: [-42.616, -236.965, -3.0741]
  size: [4.78, 1.72, 1.45]
  speed: 0.4
  lidar: {channels: 32, horizontal_resolution: 0.3, range: 38.5, height: 1.65, noise_stddev: 0.01}
- id: D
  pose: [7.044, -234.251, -3.099]
  size: [4.57, 1.96, 1.46]
  speed: 0.62
  lidar: {channels: 32, horizontal_resolution: 0.3, range: 68.3, height: 1.87, noise_stddev: 0.026}
- id: E
  pose: [-11.554, -238.872, 0.0876]
  size: [5.19, 2.01, 1.46]
  speed: 0.49
  lidar: {channels: 16, horizontal_resolution: 0.2, range: 50.6, height: 1.67, noise_stddev: 0.023}
obstacles:
- id: hidden
  kind: pedestrian
  position: [-16.549, -238.974]
  radius: 0.26
  height: 1.75
- id: box0
  kind: box
  position: [-5.252, -243.131]
  size: [3.35, 1.72, 1.53]
  yaw: 0.0546
- id: ped1
  kind: pedestrian
  position: [-32.648, -245.042]
  radius: 0.32
  height: 1.73
  velocity: [-0.52, -0.03]
- id: box2
  kind: box
  position: [-55.032, -233.04]
  size: [3.38, 1.67, 1.11]
  yaw: 0.0546
- id: box3
  kind: box
  position: [-39.652, -245.011]
  size: [3.31, 1.5, 1.11]
  yaw: 0.0546
expect: {A: PRA2, B: NONE, C: NONE, D: NONE, E: NONE}
attack:
  kind: PRA
  victim: A
  center: [-20.862, -239.408]
  radius: 1.21
  height: 1.56
