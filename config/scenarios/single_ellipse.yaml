name: single_ellipse
description: One elongated obstacle (ellipse 30 m x 10 m semi-axes) turned across the track.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 340.0, y: 0.0}
obstacles:
  - {id: 1, x: 170.0, y: 5.0, a: 30.0, b: 10.0, yaw: 0.6}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 280.0
