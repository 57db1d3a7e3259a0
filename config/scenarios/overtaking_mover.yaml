name: overtaking_mover
description: A slow vessel ahead on the same course (0.8 m/s east); the vehicle overtakes it.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 450.0, y: 0.0}
obstacles:
  - {id: 1, x: 80.0, y: 1.0, radius: 6.0, vx: 0.8, vy: 0.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 400.0
