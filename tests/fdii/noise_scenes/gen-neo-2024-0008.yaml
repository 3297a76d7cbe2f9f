# generated: v2v scenario generate --kind NEO --seed 2024; verified by a full run
name: gen-neo-2024-0008
seed: 2101328043
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [-191.67, 130.771]
    end: [-291.234, 229.194]
    height: 5.4
    thickness: 0.5
  - start: [-201.099, 121.234]
    end: [-300.662, 219.657]
    height: 3.0
    thickness: 0.5
vehicles:
- id: A
  pose: [-244.999, 176.395, 2.3665]
  size: [3.81, 1.81, 1.59]
  speed: 0.54
  lidar: {channels: 32, horizontal_resolution: 0.2, range: 60.2, height: 1.88, noise_stddev: 0.017}
- id: B
  pose: [-237.577, 169.254, 2.3833]
  size: [4.69, 2.0, 1.75]
  speed: 0.69
  lidar: {channels: 16, horizontal_resolution: 0.4, range: 55.8, height: 2.07, noise_stddev: 0.011}
- id: C
  pose: [-236.93, 163.552, -0.7569]
  size: [4.34, 1.77, 1.44]
  speed: 0.13
  lidar: {channels: 32, horizontal_resolution: 0.3, range: 60.3, height: 1.78, noise_stddev: 0.014}
- id: D
  pose: [-262.92, 194.307, 2.3296]
  size: [5.07, 1.94, 1.6]
  speed: 0.74
  lidar: {channels: 16, horizontal_resolution: 0.3, range: 50.5, height: 1.93, noise_stddev: 0.011}
obstacles:
- id: box0
  kind: box
  position: [-237.872, 159.766]
  size: [1.28, 1.7, 1.21]
  yaw: 2.362
- id: box1
  kind: box
  position: [-265.912, 187.484]
  size: [3.79, 0.82, 1.64]
  yaw: 2.362
- id: ped2
  kind: pedestrian
  position: [-233.818, 155.179]
  radius: 0.33
  height: 1.52
  velocity: [-0.24, 0.24]
- id: ped3
  kind: pedestrian
  position: [-233.166, 169.808]
  radius: 0.35
  height: 1.51
  velocity: [-0.85, 0.84]
expect: {A: NEO, B: NONE, C: NONE, D: NONE}
attack:
  kind: NEO
  victim: A
  center: [-252.149, 183.61]
  radius: 0.73
  height: 1.46
  point_budget: 200
