name: crossing_mover_deleteall
description: >-
  crossing_mover with a sonar stack that publishes DELETEALL followed by its complete list in
  every message (the RViz-friendly way); the mover's velocity must survive the DELETEALL.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 400.0, y: 0.0}
obstacles:
  - {id: 1, x: 200.0, y: -100.0, radius: 8.0, vx: 0.0, vy: 1.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0, list_style: deleteall}
max_time: 320.0
