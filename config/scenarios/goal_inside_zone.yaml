name: goal_inside_zone
description: >
  The goal lies inside the safety zone (radius 19.6 m) of a rock, 7 m from its surface. The
  guidance must report it and stay bounded; reaching the goal is not required.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 300.0, y: 0.0}
obstacles:
  - {id: 1, x: 300.0, y: 15.0, radius: 8.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 240.0
expect: {reached: false, collision: false}
