name: two_overlapping
description: Two rocks whose safety zones overlap (merged into one common zone, paper 2.6).
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 360.0, y: 0.0}
obstacles:
  - {id: 1, x: 160.0, y: 12.0, radius: 10.0}
  - {id: 2, x: 180.0, y: -12.0, radius: 10.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 300.0
