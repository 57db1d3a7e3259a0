name: strong_cross_current
description: A rock on the track in a strong southward cross current (0.6 m/s, 30 % of cruise).
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 400.0, y: 0.0}
current: {vx: 0.0, vy: -0.6}
obstacles:
  - {id: 1, x: 200.0, y: 0.0, radius: 15.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 330.0
