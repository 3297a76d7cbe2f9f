# generated: v2v scenario generate --kind AO --seed 2024; verified by a full run
name: gen-ao-2024-0001
seed: 1736107364
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [223.723, 142.315]
    end: [244.776, 3.907]
    height: 5.1
    thickness: 0.5
  - start: [238.332, 144.537]
    end: [259.386, 6.129]
    height: 3.4
    thickness: 0.5
vehicles:
- id: A
  pose: [239.839, 73.961, -1.3717]
  size: [3.97, 1.81, 1.55]
  speed: 0.92
  lidar: {channels: 16, horizontal_resolution: 0.2, range: 66.0, height: 1.77, noise_stddev: 0.028}
- id: B
  pose: [245.204, 64.166, -1.4623]
  size: [5.19, 1.87, 1.7]
  speed: 0.2
  lidar: {channels: 32, horizontal_resolution: 0.4, range: 44.3, height: 1.97, noise_stddev: 0.022}
- id: C
  pose: [237.699, 87.6, -1.4438]
  size: [4.05, 1.8, 1.71]
  speed: 0.86
  lidar: {channels: 32, horizontal_resolution: 0.3, range: 37.7, height: 2.14, noise_stddev: 0.029}
- id: D
  pose: [234.388, 109.363, -1.455]
  size: [4.79, 1.89, 1.74]
  speed: 0.11
  lidar: {channels: 32, horizontal_resolution: 0.2, range: 50.8, height: 1.96, noise_stddev: 0.012}
- id: E
  pose: [246.152, 55.965, 1.6885]
  size: [4.29, 1.85, 1.77]
  speed: 0.61
  lidar: {channels: 32, horizontal_resolution: 0.4, range: 67.4, height: 2.22, noise_stddev: 0.024}
obstacles:
- id: ped0
  kind: pedestrian
  position: [234.36, 79.793]
  radius: 0.31
  height: 1.52
  velocity: [0.06, -0.39]
- id: ped1
  kind: pedestrian
  position: [244.492, 92.997]
  radius: 0.27
  height: 1.67
  velocity: [0.09, -0.59]
- id: box2
  kind: box
  position: [251.866, 45.26]
  size: [1.87, 1.7, 0.92]
  yaw: -1.4198
expect: {A: AO}
attack:
  kind: AO
  victim: A
  center: [241.07, 64.786]
  size: [1.2, 0.78, 0.5]
  height: 0.5
  yaw: -3.084
