# generated: v2v scenario generate --kind NEO --seed 2024; verified by a full run
name: gen-neo-2024-0006
seed: 374023220
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [-4.703, -13.719]
    end: [21.993, 123.712]
    height: 5.0
    thickness: 0.5
  - start: [-16.615, -11.405]
    end: [10.081, 126.026]
    height: 5.7
    thickness: 0.5
vehicles:
- id: A
  pose: [4.692, 55.764, 1.4304]
  size: [4.25, 2.0, 1.77]
  speed: 0.96
  lidar: {channels: 32, horizontal_resolution: 0.3, range: 51.0, height: 2.02, noise_stddev: 0.023}
- id: B
  pose: [-5.367, 24.12, -1.7579]
  size: [4.74, 1.86, 1.7]
  speed: 0.72
  lidar: {channels: 32, horizontal_resolution: 0.3, range: 52.2, height: 1.96, noise_stddev: 0.027}
- id: C
  pose: [-3.831, 32.031, -1.7884]
  size: [4.84, 2.03, 1.7]
  speed: 0.19
  lidar: {channels: 32, horizontal_resolution: 0.2, range: 50.7, height: 1.98, noise_stddev: 0.03}
- id: D
  pose: [-1.665, 43.181, -1.8168]
  size: [4.23, 1.72, 1.75]
  speed: 0.56
  lidar: {channels: 32, horizontal_resolution: 0.4, range: 52.6, height: 2.08, noise_stddev: 0.015}
obstacles:
- id: box0
  kind: box
  position: [2.963, 33.873]
  size: [2.81, 1.51, 1.79]
  yaw: 1.3789
- id: box1
  kind: box
  position: [12.201, 81.434]
  size: [3.95, 1.76, 1.44]
  yaw: 1.3789
- id: box2
  kind: box
  position: [-6.948, 30.232]
  size: [1.65, 1.84, 1.73]
  yaw: 1.3789
expect: {A: NEO, B: NONE, C: NONE, D: NONE}
attack:
  kind: NEO
  victim: A
  center: [7.616, 68.424]
  radius: 0.9
  height: 1.59
  point_budget: 100
