# generated: v2v scenario generate --kind PRA --seed 2024; verified by a full run
name: gen-pra-2024-0019-pra2
seed: 1478970647
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [318.669, 191.563]
    end: [242.247, 74.262]
    height: 4.8
    thickness: 0.5
vehicles:
- id: A
  pose: [284.592, 130.22, -2.1463]
  size: [4.33, 1.98, 1.75]
  speed: 0.54
  lidar: {channels: 16, horizontal_resolution: 0.2, range: 51.7, height: 2.16, noise_stddev: 0.016}
- id: B
  pose: [272.719, 111.996, -2.201]
  size: [4.28, 1.93, 1.76]
  speed: 0.3
  lidar: {channels: 32, horizontal_resolution: 0.3, range: 56.8, height: 2.18, noise_stddev: 0.024}
obstacles:
- id: hidden
  kind: pedestrian
  position: [277.962, 119.976]
  radius: 0.36
  height: 1.82
- id: ped0
  kind: pedestrian
  position: [299.032, 138.576]
  radius: 0.32
  height: 1.58
  velocity: [0.34, 0.52]
- id: box1
  kind: box
  position: [289.771, 144.368]
  size: [1.76, 1.73, 1.12]
  yaw: -2.1482
expect: {A: PRA2, B: NONE}
attack:
  kind: PRA
  victim: A
  center: [279.907, 123.029]
  radius: 1.43
  height: 1.73
