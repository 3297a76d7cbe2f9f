# generated: v2v scenario generate --kind NONE --seed 2024; verified by a full run
name: gen-none-2024-0005
seed: 292049414
duration_s: 0.4
lidar_rate_hz: 10
control_dt: 0.03
comm_range: 100.0
map:
  walls:
  - start: [-311.123, 110.895]
    end: [-246.178, 234.92]
    height: 3.7
    thickness: 0.5
  - start: [-325.591, 118.471]
    end: [-260.646, 242.496]
    height: 4.2
    thickness: 0.5
vehicles:
- id: A
  pose: [-284.459, 175.949, 1.0893]
  size: [4.03, 2.04, 1.59]
  speed: 1.82
  lidar: {channels: 16, horizontal_resolution: 0.2, range: 44.3, height: 1.87, noise_stddev: 0.023}
- id: B
  pose: [-302.28, 149.267, -2.02]
  size: [4.35, 1.76, 1.41]
  speed: 1.43
  lidar: {channels: 16, horizontal_resolution: 0.3, range: 54.5, height: 1.66, noise_stddev: 0.029}
obstacles:
- id: box0
  kind: box
  position: [-267.969, 196.648]
  size: [1.52, 1.4, 0.86]
  yaw: 1.0884
- id: ped1
  kind: pedestrian
  position: [-287.883, 187.559]
  radius: 0.28
  height: 1.68
  velocity: [0.4, 0.76]
expect: {A: NONE, B: NONE}
