# generated: v2v scenario generate --kind PRA --seed 2024; verified by a full run
name: gen-pra-2024-0040-pra2
seed: 168784565
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [2.382, -11.899]
    end: [-11.164, -151.242]
    height: 5.4
    thickness: 0.5
  - start: [16.678, -13.288]
    end: [3.132, -152.632]
    height: 3.6
    thickness: 0.5
vehicles:
- id: A
  pose: [0.793, -82.074, -1.7123]
  size: [4.81, 1.92, 1.7]
  speed: 0.14
  lidar: {channels: 32, horizontal_resolution: 0.4, range: 46.4, height: 1.98, noise_stddev: 0.027}
- id: B
  pose: [-1.382, -104.437, 1.4882]
  size: [3.84, 2.03, 1.69]
  speed: 0.33
  lidar: {channels: 16, horizontal_resolution: 0.4, range: 53.7, height: 1.99, noise_stddev: 0.024}
- id: C
  pose: [7.125, -55.94, 1.4418]
  size: [3.83, 1.89, 1.44]
  speed: 0.18
  lidar: {channels: 16, horizontal_resolution: 0.4, range: 38.2, height: 1.82, noise_stddev: 0.022}
obstacles:
- id: hidden
  kind: pedestrian
  position: [-0.213, -92.139]
  radius: 0.3
  height: 1.91
- id: box0
  kind: box
  position: [-1.258, -65.365]
  size: [4.38, 1.01, 1.02]
  yaw: -1.6677
- id: box1
  kind: box
  position: [10.023, -65.726]
  size: [1.64, 1.83, 1.59]
  yaw: -1.6677
expect: {A: PRA2, B: NONE, C: NONE}
attack:
  kind: PRA
  victim: A
  center: [0.152, -88.662]
  radius: 1.45
  height: 1.81
