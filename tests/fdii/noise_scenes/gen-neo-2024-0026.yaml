# generated: v2v scenario generate --kind NEO --seed 2024; verified by a full run
name: gen-neo-2024-0026
seed: 375780468
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [-75.727, -294.856]
    end: [-188.072, -211.318]
    height: 4.5
    thickness: 0.5
  - start: [-82.737, -304.284]
    end: [-195.082, -220.746]
    height: 4.3
    thickness: 0.5
vehicles:
- id: A
  pose: [-134.356, -256.391, 2.4886]
  size: [4.14, 1.86, 1.62]
  speed: 0.2
  lidar: {channels: 16, horizontal_resolution: 0.4, range: 65.6, height: 1.9, noise_stddev: 0.016}
- id: B
  pose: [-115.188, -275.076, -0.6346]
  size: [4.05, 1.89, 1.52]
  speed: 0.38
  lidar: {channels: 32, horizontal_resolution: 0.3, range: 49.8, height: 1.76, noise_stddev: 0.021}
- id: C
  pose: [-119.129, -267.66, 2.5124]
  size: [4.65, 1.96, 1.56]
  speed: 0.81
  lidar: {channels: 16, horizontal_resolution: 0.2, range: 63.2, height: 1.97, noise_stddev: 0.015}
- id: D
  pose: [-152.813, -242.613, 2.4953]
  size: [5.19, 1.93, 1.65]
  speed: 0.66
  lidar: {channels: 16, horizontal_resolution: 0.4, range: 55.8, height: 1.91, noise_stddev: 0.022}
- id: E
  pose: [-114.091, -271.406, 2.4865]
  size: [4.53, 1.93, 1.49]
  speed: 0.14
  lidar: {channels: 16, horizontal_resolution: 0.2, range: 69.5, height: 1.69, noise_stddev: 0.02}
obstacles: []
expect: {A: NEO, B: NONE, C: NONE, D: NONE, E: NONE}
attack:
  kind: NEO
  victim: A
  center: [-142.826, -249.491]
  radius: 1.06
  height: 1.47
  point_budget: 200
