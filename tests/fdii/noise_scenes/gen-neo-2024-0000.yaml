# generated: v2v scenario generate --kind NEO --seed 2024; verified by a full run
name: gen-neo-2024-0000
seed: 300311521
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [-300.034, 239.677]
    end: [-177.332, 307.088]
    height: 4.5
    thickness: 0.5
  - start: [-306.104, 250.726]
    end: [-183.402, 318.137]
    height: 3.1
    thickness: 0.5
vehicles:
- id: A
  pose: [-240.716, 277.083, 0.486]
  size: [4.44, 1.88, 1.69]
  speed: 0.82
  lidar: {channels: 16, horizontal_resolution: 0.4, range: 54.3, height: 1.92, noise_stddev: 0.025}
- id: B
  pose: [-261.891, 265.77, 0.5011]
  size: [4.46, 1.92, 1.74]
  speed: 0.32
  lidar: {channels: 16, horizontal_resolution: 0.2, range: 69.8, height: 2.11, noise_stddev: 0.029}
- id: C
  pose: [-250.811, 271.858, 0.4735]
  size: [4.62, 1.72, 1.67]
  speed: 0.44
  lidar: {channels: 16, horizontal_resolution: 0.2, range: 35.2, height: 1.98, noise_stddev: 0.013}
- id: D
  pose: [-231.881, 286.365, -2.6373]
  size: [4.86, 2.02, 1.4]
  speed: 0.08
  lidar: {channels: 16, horizontal_resolution: 0.3, range: 68.5, height: 1.66, noise_stddev: 0.019}
obstacles:
- id: ped0
  kind: pedestrian
  position: [-263.748, 272.389]
  radius: 0.33
  height: 1.51
  velocity: [0.49, 0.27]
- id: ped1
  kind: pedestrian
  position: [-220.984, 296.129]
  radius: 0.33
  height: 1.54
  velocity: [-0.25, -0.13]
- id: box2
  kind: box
  position: [-209.737, 301.9]
  size: [1.56, 1.12, 1.25]
  yaw: 0.5024
- id: ped3
  kind: pedestrian
  position: [-255.229, 265.422]
  radius: 0.28
  height: 1.63
  velocity: [-0.23, -0.13]
expect: {A: NEO, B: NONE, C: NONE, D: NONE}
attack:
  kind: NEO
  victim: A
  center: [-232.327, 281.134]
  radius: 0.64
  height: 1.9
  point_budget: 200
