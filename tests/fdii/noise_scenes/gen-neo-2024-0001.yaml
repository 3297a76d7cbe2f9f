# generated: v2v scenario generate --kind NEO --seed 2024; verified by a full run
name: gen-neo-2024-0001
seed: 931120520
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [331.665, 107.423]
    end: [202.834, 52.628]
    height: 4.6
    thickness: 0.5
  - start: [337.702, 93.23]
    end: [208.871, 38.435]
    height: 3.1
    thickness: 0.5
vehicles:
- id: A
  pose: [269.519, 74.69, -2.7697]
  size: [4.56, 1.92, 1.51]
  speed: 0.56
  lidar: {channels: 32, horizontal_resolution: 0.3, range: 51.8, height: 1.94, noise_stddev: 0.025}
- id: B
  pose: [279.903, 75.071, 0.4397]
  size: [3.99, 1.78, 1.56]
  speed: 0.23
  lidar: {channels: 32, horizontal_resolution: 0.2, range: 65.0, height: 1.91, noise_stddev: 0.022}
obstacles:
- id: ped0
  kind: pedestrian
  position: [300.38, 78.777]
  radius: 0.34
  height: 1.56
  velocity: [0.12, 0.05]
- id: box1
  kind: box
  position: [247.24, 69.831]
  size: [3.49, 1.21, 1.54]
  yaw: -2.7394
- id: box2
  kind: box
  position: [249.883, 57.563]
  size: [3.17, 1.52, 1.29]
  yaw: -2.7394
expect: {A: NEO, B: NONE}
attack:
  kind: NEO
  victim: A
  center: [262.532, 71.528]
  radius: 1.15
  height: 1.8
  point_budget: 400
