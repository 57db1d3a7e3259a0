name: start_inside_zone
description: >
  The vehicle starts inside the safety zone (radius 19.6 m) of a rock ahead to port, 10.9 m from
  its surface; holding the course would pass it with 2 m clearance (a collision). It must be led
  radially out (sector 3) and then to the goal.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 300.0, y: 0.0}
obstacles:
  - {id: 1, x: 16.0, y: 10.0, radius: 8.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 240.0
