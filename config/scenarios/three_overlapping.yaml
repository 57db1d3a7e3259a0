name: three_overlapping
description: A chain of three rocks across the track; neighbouring safety zones overlap.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 380.0, y: 0.0}
obstacles:
  - {id: 1, x: 170.0, y: -24.0, radius: 10.0}
  - {id: 2, x: 180.0, y: 2.0, radius: 10.0}
  - {id: 3, x: 190.0, y: 28.0, radius: 10.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 330.0
