name: symmetric_axis
description: Goal straight behind a rock, vehicle exactly on the symmetry axis (side choice).
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 320.0, y: 0.0}
obstacles:
  - {id: 1, x: 160.0, y: 0.0, radius: 15.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 280.0
