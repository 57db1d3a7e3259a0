name: time_varying_current
description: >
  A tidal-like cross current, 0.4 m/s north-east on average, modulated by +-50 % with a 200 s
  period, past two rocks.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 420.0, y: 0.0}
current: {vx: 0.2, vy: 0.35, amplitude: 0.5, period: 200.0}
obstacles:
  - {id: 1, x: 150.0, y: 0.0, radius: 12.0}
  - {id: 2, x: 290.0, y: -6.0, radius: 16.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 330.0
